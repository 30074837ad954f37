"""Models against mathematics: Jacobians vs finite differences, h vs h^-1, batch vs item."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.support import num_jac
from uhs_gym.geometry import wrap_angle
from uhs_gym.models import (
    Gaussian,
    Mixture,
    SensorParams,
    StudentT,
    VehicleParams,
    centre_speed,
    inverse_observe,
    inverse_observe_jacobians,
    motion,
    motion_jacobians,
    motion_scalar,
    observe,
    observe_jacobians,
)

VEH = VehicleParams()
coord = st.floats(-200, 200, allow_nan=False)
# headings concentrated near the +-pi wrap as well as anywhere
heading = st.one_of(st.floats(-math.pi, math.pi), st.floats(math.pi - 1e-3, math.pi),
                    st.floats(-math.pi, -math.pi + 1e-3))
speed = st.floats(0.0, 5.0)
# the wheels' 30° limit and beyond it, inside the model's hold at 63.4° (a kink there)
steer = st.floats(-math.radians(60.0), math.radians(60.0))




@settings(max_examples=200, deadline=None)
@given(coord, coord, heading, speed, steer, st.floats(0.001, 0.5))
def test_motion_jacobians_match_finite_differences(x, y, phi, v, a, dt):
    pose, u = np.array([x, y, phi]), np.array([v, a])
    fx, fu = motion_jacobians(pose, u, dt, VEH)
    nfx = num_jac(lambda p: motion(p, u, dt, VEH), pose, angle_rows=(2,))
    nfu = num_jac(lambda q: motion(pose, q, dt, VEH), u, angle_rows=(2,))
    np.testing.assert_allclose(fx, nfx, atol=1e-6, rtol=1e-5)
    np.testing.assert_allclose(fu, nfu, atol=1e-6, rtol=1e-5)


@settings(max_examples=200, deadline=None)
@given(coord, coord, heading, st.floats(1.0, 150.0), st.floats(-math.pi, math.pi))
def test_observation_jacobians_match_finite_differences(x, y, phi, r, b):
    pose = np.array([x, y, phi])
    lm = np.array([x + r * math.cos(b), y + r * math.sin(b)])
    hx, hm = observe_jacobians(pose, lm)
    nhx = num_jac(lambda p: observe(p, lm), pose, angle_rows=(1,))
    nhm = num_jac(lambda m: observe(pose, m), lm, angle_rows=(1,))
    np.testing.assert_allclose(hx, nhx, atol=1e-6, rtol=1e-5)
    np.testing.assert_allclose(hm, nhm, atol=1e-6, rtol=1e-5)


@settings(max_examples=200, deadline=None)
@given(coord, coord, heading, st.floats(0.5, 150.0), heading)
def test_inverse_observation_jacobians_and_round_trip(x, y, phi, r, b):
    pose, z = np.array([x, y, phi]), np.array([r, b])
    m = inverse_observe(pose, z)
    z_back = observe(pose, m)
    assert z_back[0] == pytest.approx(r, abs=1e-9)
    assert abs(wrap_angle(z_back[1] - b)) < 1e-9
    gx, gz = inverse_observe_jacobians(pose, z)
    np.testing.assert_allclose(gx, num_jac(lambda p: inverse_observe(p, z), pose), atol=1e-5)
    np.testing.assert_allclose(gz, num_jac(lambda q: inverse_observe(pose, q), z), atol=1e-5)
    # h(h^-1) identity means H_m G_z = I
    _, hm = observe_jacobians(pose, m)
    np.testing.assert_allclose(hm @ gz, np.eye(2), atol=1e-8)


def test_bearing_wraps_at_pi():
    z = observe(np.array([0.0, 0.0, math.pi - 0.01]), np.array([-10.0, -0.5]))
    assert -math.pi <= z[1] < math.pi
    assert abs(wrap_angle(z[1] - (math.atan2(-0.5, -10.0) - (math.pi - 0.01)))) < 1e-12


def test_batch_calls_equal_item_calls():
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-50, 50, (7, 2)), rng.uniform(-np.pi, np.pi, 7)])
    us = np.column_stack([rng.uniform(0, 5, 7), rng.uniform(-0.5, 0.5, 7)])
    lms = rng.uniform(-80, 80, (7, 2))
    zs = observe(poses, lms)
    batch = [motion(poses, us, 0.1, VEH), *motion_jacobians(poses, us, 0.1, VEH), zs,
             *observe_jacobians(poses, lms), inverse_observe(poses, zs),
             *inverse_observe_jacobians(poses, zs)]
    for i in range(7):
        item = [motion(poses[i], us[i], 0.1, VEH), *motion_jacobians(poses[i], us[i], 0.1, VEH),
                observe(poses[i], lms[i]), *observe_jacobians(poses[i], lms[i]),
                inverse_observe(poses[i], zs[i]), *inverse_observe_jacobians(poses[i], zs[i])]
        for b, it in zip(batch, item, strict=False):
            np.testing.assert_allclose(b[i], it, rtol=1e-12, atol=1e-12)
    # broadcasting: N particle poses against one landmark and one control
    np.testing.assert_allclose(observe(poses, lms[0]),
                               np.stack([observe(p, lms[0]) for p in poses]))
    np.testing.assert_allclose(motion(poses, us[0], 0.1, VEH),
                               np.stack([motion(p, us[0], 0.1, VEH) for p in poses]))


@settings(max_examples=100, deadline=None)
@given(coord, coord, heading, speed, steer, st.floats(0.001, 0.5))
def test_scalar_motion_equals_batched(x, y, phi, v, a, dt):
    np.testing.assert_allclose(motion_scalar(x, y, phi, v, a, dt, VEH),
                               motion(np.array([x, y, phi]), np.array([v, a]), dt, VEH),
                               rtol=1e-12, atol=1e-9)


def test_motion_is_the_thesis_model():
    # straight ahead: the encoder correction is 1 and the car moves v dt along the heading
    out = motion(np.array([1.0, 2.0, 0.3]), np.array([2.0, 0.0]), 0.5, VEH)
    np.testing.assert_allclose(out, [1.0 + math.cos(0.3), 2.0 + math.sin(0.3), 0.3])
    # steering: v = v_e / (1 - tan(a) H / L) and heading rate v tan(a) / L
    a = math.radians(20)
    v = 2.0 / (1 - math.tan(a) * 0.75 / 3.0)
    assert centre_speed(2.0, a, VEH) == pytest.approx(v)
    out = motion(np.zeros(3), np.array([2.0, a]), 0.1, VEH)
    w = v * math.tan(a) / 3.0
    np.testing.assert_allclose(out, [0.1 * (v - w * 0.4), 0.1 * w * 4.0, 0.1 * w])


def test_vehicle_params_validation_and_acfr():
    assert VehicleParams.acfr().wheelbase == 2.83
    for bad in (dict(wheelbase=0), dict(wheelbase=-1), dict(max_steer=2.0), dict(max_speed=0),
                dict(max_steer_rate=float("nan")), dict(encoder_offset=2.9, max_steer=1.2)):
        name = next(iter(bad))
        with pytest.raises(ValueError, match=name):
            VehicleParams(**bad)


def test_sensor_params_validation():
    for bad, name in ((dict(max_range=-1), "max_range"), (dict(fov_deg=0), "fov_deg"),
                      (dict(fov_deg=361), "fov_deg"), (dict(detection_prob=0), "detection_prob"),
                      (dict(clutter_rate=-0.1), "clutter_rate")):
        with pytest.raises(ValueError, match=name):
            SensorParams(**bad)


@pytest.mark.parametrize("noise", [
    Gaussian([0.3, 0.05]),
    Mixture([0.1, 0.02], weight=0.3, exp_scale=[0.5, 0.05]),
    Mixture([0.1, 0.02], weight=0.3, exp_scale=0.4, symmetric=True),
    StudentT([0.2, 0.01], dof=5.0),
])
def test_noise_moments_match_monte_carlo(noise):
    samples = noise.sample(np.random.default_rng(0), 400_000)
    assert samples.shape == (400_000, 2)
    sd = np.sqrt(np.diag(noise.cov))
    assert np.all(np.abs(samples.mean(axis=0) - noise.mean) < 4 * sd / math.sqrt(4e5))
    emp = np.cov(samples.T)
    np.testing.assert_allclose(np.diag(emp), np.diag(noise.cov), rtol=0.03)
    assert abs(emp[0, 1]) < 0.01 * sd[0] * sd[1]  # independent components
    assert noise.sample(np.random.default_rng(3), (4, 5)).shape == (4, 5, 2)


def test_mixture_is_biased_and_gaussian_is_not():
    rng = np.random.default_rng(0)
    assert np.all(Mixture([0.1, 0.01], weight=0.5).sample(rng, 100_000).mean(0) > 0.05 * np.array(
        [0.3, 0.03]))
    np.testing.assert_allclose(Gaussian([0.1, 0.01]).nominal_cov, np.diag([0.01, 1e-4]))


def test_noise_validation():
    with pytest.raises(ValueError, match="sigma"):
        Gaussian([-1.0, 0.1])
    with pytest.raises(ValueError, match="weight"):
        Mixture([0.1, 0.1], weight=1.5)
    with pytest.raises(ValueError, match="dof"):
        StudentT([0.1, 0.1], dof=0)
    with pytest.raises(ValueError, match="exp_scale"):
        Mixture([0.1, 0.1], exp_scale=[1.0, 2.0, 3.0])


@settings(max_examples=100, deadline=None)
@given(coord, coord, heading, st.floats(0.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.001, 0.5))
def test_unicycle_model_and_jacobians(x, y, phi, v, w, dt):
    veh = VehicleParams.unicycle()
    pose, u = np.array([x, y, phi]), np.array([v, w])
    out = motion(pose, u, dt, veh)
    np.testing.assert_allclose(out[:2], [x + dt * v * math.cos(phi), y + dt * v * math.sin(phi)])
    assert abs(wrap_angle(out[2] - (phi + dt * w))) < 1e-12
    fx, fu = motion_jacobians(pose, u, dt, veh)
    np.testing.assert_allclose(fx, num_jac(lambda p: motion(p, u, dt, veh), pose,
                                           angle_rows=(2,)), atol=1e-6)
    np.testing.assert_allclose(fu, num_jac(lambda q: motion(pose, q, dt, veh), u,
                                           angle_rows=(2,)), atol=1e-6)
    np.testing.assert_allclose(motion_scalar(x, y, phi, v, w, dt, veh), out, atol=1e-9)


def test_scalar_motion_with_jacobians_equals_the_vectorised_model():
    from uhs_gym.models.vehicle import motion_with_jacobians_scalar

    rng = np.random.default_rng(5)
    for veh in (VehicleParams(), VehicleParams.acfr(), VehicleParams.unicycle()):
        for _ in range(50):
            pose = rng.normal(0, 3, 3)
            u = np.array([rng.uniform(0, 5), rng.uniform(-0.5, 0.5)])
            new, fx, fu = motion_with_jacobians_scalar(*pose, *u, 0.025, veh)
            fx2, fu2 = motion_jacobians(pose, u, 0.025, veh)
            np.testing.assert_allclose(new, motion(pose, u, 0.025, veh), rtol=0, atol=1e-14)
            np.testing.assert_allclose(fx, fx2, rtol=0, atol=1e-14)
            np.testing.assert_allclose(fu, fu2, rtol=0, atol=1e-14)


def test_steering_is_held_only_where_the_model_breaks_never_past_the_pole():
    """A reading minus a noise draw can lie far beyond the wheels' limit (the §5.1.1
    mixture's steering tail reached 101° in one corridor run). Past the model's hold
    (the encoder correction reaching 2: 63.4° for this car) the model is the model there
    — never past the correction's pole at atan(L / H) = 76°, where 1 - tan(alpha) H / L
    changes sign and the car would run backwards — and its steering derivative is zero
    (finite differences agree), in every implementation. Between the wheels' 30° and the
    hold the model is the exact formula: a noisy reading at full lock is not biased."""
    from uhs_gym.models.vehicle import motion_with_jacobians_scalar, saturate_steering

    pole = math.atan(VEH.wheelbase / VEH.encoder_offset)
    hold = VEH.model_steer_limit
    assert VEH.max_steer < hold < pole
    assert 1.0 / (1.0 - math.tan(hold) * VEH.encoder_offset / VEH.wheelbase) == \
        pytest.approx(2.0)
    pose = np.array([1.0, -2.0, 3.1])
    for a in (1.2, 1.3431, pole + 0.01, 1.77, -1.3431):
        lim = math.copysign(hold, a)
        assert saturate_steering(a, VEH) == lim
        at_limit = motion(pose, np.array([3.4, lim]), 0.025, VEH)
        np.testing.assert_array_equal(motion(pose, np.array([3.4, a]), 0.025, VEH), at_limit)
        np.testing.assert_array_equal(motion_scalar(*pose, 3.4, a, 0.025, VEH), at_limit)
        # forward progress along the heading stays that of the hold (positive, bounded)
        step = at_limit[:2] - pose[:2]
        assert 0 < step @ [math.cos(3.1), math.sin(3.1)] < 3.4 * 0.025 * 2.0
        u = np.array([3.4, a])
        fx, fu = motion_jacobians(pose, u, 0.025, VEH)
        nfu = num_jac(lambda q: motion(pose, q, 0.025, VEH), u, angle_rows=(2,))
        np.testing.assert_allclose(fu, nfu, atol=1e-9)
        assert np.all(fu[:, 1] == 0.0)
        new, fx_s, fu_s = motion_with_jacobians_scalar(*pose, *u, 0.025, VEH)
        np.testing.assert_allclose(new, at_limit, rtol=0, atol=1e-14)
        np.testing.assert_allclose(fu_s, fu, rtol=0, atol=1e-14)
        np.testing.assert_allclose(fx_s, fx, rtol=0, atol=1e-14)
    # beyond the wheels' limit, inside the hold: the formula itself, and its derivative
    a = math.radians(34.0)
    v = 2.0 / (1 - math.tan(a) * 0.75 / 3.0)
    w = v * math.tan(a) / 3.0
    np.testing.assert_allclose(motion(np.zeros(3), np.array([2.0, a]), 0.1, VEH),
                               [0.1 * (v - w * 0.4), 0.1 * w * 4.0, 0.1 * w])
    u = np.array([2.0, a])
    nfu = num_jac(lambda q: motion(pose, q, 0.1, VEH), u, angle_rows=(2,))
    np.testing.assert_allclose(motion_jacobians(pose, u, 0.1, VEH)[1], nfu, atol=1e-8)


def test_readings_at_full_lock_reach_the_model_unbiased():
    """At full lock half of the noisy readings lie beyond the wheels' limit. The model
    sees them as they are: the mean steering it is evaluated at is the true 30°
    (Monte Carlo, 3° noise), where holding them to the wheels' limit would bias it by
    -sigma / sqrt(2 pi) = -1.2° (the mean of min(n, 0)) toward a wider turn."""
    from uhs_gym.models.vehicle import saturate_steering

    sigma = math.radians(3.0)
    n = np.random.default_rng(7).normal(0.0, sigma, 200_000)
    held = saturate_steering(VEH.max_steer + n, VEH)
    se = sigma / math.sqrt(n.size)
    assert abs(held.mean() - VEH.max_steer - n.mean()) < 1e-12  # nothing held at 3° noise
    assert abs(held.mean() - VEH.max_steer) < 4 * se
    wheel_held = np.minimum(VEH.max_steer + n, VEH.max_steer)
    assert wheel_held.mean() - VEH.max_steer == pytest.approx(
        -sigma / math.sqrt(2 * math.pi), abs=4 * se)
