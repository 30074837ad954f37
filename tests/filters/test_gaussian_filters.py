"""EKF-SLAM and UKF-SLAM against mathematics: textbook Kalman algebra, Monte Carlo
moments, chi-square consistency, PSD covariances, association quality."""

import math

import gymnasium as gym
import numpy as np
import pytest

import filters
import uhs_gym
from agents import WaypointController
from filters import EKFSLAM, UKFSLAM, SLAMBelief
from filters.sigma_points import CentralDifference, MerweScaled
from tests.support import monte_carlo
from uhs_gym.metrics import chi2_band, map_metrics
from uhs_gym.models import (
    VehicleParams,
    inverse_observe,
    motion,
    motion_jacobians,
    observe,
    observe_jacobians,
)
from uhs_lab import make_slam_env, run_episode

R = np.diag([0.1**2, math.radians(1.0) ** 2])
Q = np.diag([0.3**2, math.radians(3.0) ** 2])


def mapped_filter(cls, n_landmarks=6, seed=0, **kw):
    rng = np.random.default_rng(seed)
    f = cls(motion_noise_cov=Q, sensor_noise_cov=R, **kw)
    f.reset(np.array([1.0, -2.0, 0.4]), np.diag([0.04, 0.04, 0.003]))
    lms = rng.uniform(-30, 30, (n_landmarks, 2))
    z = observe(f.x[:3], lms) + rng.normal(0, [0.1, 0.01], (n_landmarks, 2))
    f.update(z, np.arange(n_landmarks))
    for _ in range(5):
        f.predict([2.0, 0.1], 0.1)
    return f, lms


def test_ekf_update_equals_textbook_dense_kalman_update():
    f, lms = mapped_filter(EKFSLAM)
    x0, P0 = f.x.copy(), f.P.copy()
    ids = np.array([0, 2, 5])
    rng = np.random.default_rng(1)
    z = observe(x0[:3], lms[ids]) + rng.normal(0, 0.05, (3, 2))
    # textbook: dense H over the full state, K = P H^T S^-1, P' = (I - K H) P
    n = len(x0)
    H = np.zeros((6, n))
    zhat = np.zeros(6)
    for row, j in enumerate(ids):
        mj = x0[3 + 2 * j: 5 + 2 * j]
        hv, hm = observe_jacobians(x0[:3], mj)
        H[2 * row: 2 * row + 2, :3] = hv
        H[2 * row: 2 * row + 2, 3 + 2 * j: 5 + 2 * j] = hm
        zhat[2 * row: 2 * row + 2] = observe(x0[:3], mj)
    S = H @ P0 @ H.T + np.kron(np.eye(3), R)
    K = P0 @ H.T @ np.linalg.inv(S)
    nu = z.ravel() - zhat
    nu[1::2] = uhs_gym.wrap_angle(nu[1::2])
    x_ref = x0 + K @ nu
    P_ref = (np.eye(n) - K @ H) @ P0
    f.update(z, ids)
    np.testing.assert_allclose(f.x, x_ref, atol=1e-10)
    np.testing.assert_allclose(f.P, P_ref, atol=1e-10)


def test_ekf_predict_equals_textbook_full_jacobian():
    f, _ = mapped_filter(EKFSLAM)
    x0, P0 = f.x.copy(), f.P.copy()
    u, dt = np.array([3.0, -0.2]), 0.2
    fx, fu = motion_jacobians(x0[:3], u, dt, VehicleParams())
    F = np.eye(len(x0))
    F[:3, :3] = fx
    G = np.zeros((len(x0), 2))
    G[:3] = fu
    f.predict(u, dt)
    np.testing.assert_allclose(f.P, F @ P0 @ F.T + G @ Q @ G.T, atol=1e-12)
    np.testing.assert_allclose(f.x[:3], motion(x0[:3], u, dt, VehicleParams()))


def test_ekf_and_ukf_agree_on_a_near_linear_case():
    # tiny noise, short run: linearisation errors vanish and both filters coincide
    q, r = Q * 1e-6, R * 1e-4
    env = gym.make("CarLikeSLAM-v0", scenario="loop",
                   motion_noise=uhs_gym.Gaussian(np.sqrt(np.diag(q))),
                   sensor_noise=uhs_gym.Gaussian(np.sqrt(np.diag(r))))
    beliefs = []
    for cls in (EKFSLAM, UKFSLAM):
        w = SLAMBelief(env, cls(motion_noise_cov=q, sensor_noise_cov=r))
        ctrl = WaypointController.from_env(w)
        obs, info = w.reset(seed=3)
        for _ in range(400):
            obs, *_, info = w.step(ctrl.predict(obs)[0])
        beliefs.append(info["belief"])
    e, u = beliefs
    np.testing.assert_array_equal(e.landmark_ids, u.landmark_ids)
    np.testing.assert_allclose(e.pose_mean, u.pose_mean, atol=1e-5)
    np.testing.assert_allclose(e.landmark_means, u.landmark_means, atol=1e-4)
    np.testing.assert_allclose(e.joint_cov, u.joint_cov, rtol=0.02, atol=1e-9)


@pytest.mark.parametrize("sigma_points", ["merwe", "cdkf"])
def test_ukf_landmark_initialisation_beats_ekf_against_monte_carlo(sigma_points):
    # the "banana" (thesis §5.3.1): a far landmark seen from a pose with large heading
    # uncertainty; the UKF's moments of h^-1 match a 100k-sample Monte Carlo better
    pose0 = np.array([0.0, 0.0, 0.0])
    cov0 = np.diag([0.05, 0.05, math.radians(12) ** 2])
    z = np.array([[40.0, 0.3]])
    rng = np.random.default_rng(0)
    n = 100_000
    poses = rng.multivariate_normal(pose0, cov0, n)
    zs = z + rng.multivariate_normal(np.zeros(2), R, n)
    pts = inverse_observe(poses, zs)
    mc_mean, mc_cov = pts.mean(axis=0), np.cov(pts.T)
    errs = {}
    for name, f in (("ekf", EKFSLAM(sensor_noise_cov=R)),
                    ("ukf", UKFSLAM(sensor_noise_cov=R, sigma_points=sigma_points))):
        f.reset(pose0, cov0)
        f.update(z, ids=[0])
        b = f.belief()
        errs[name] = (np.linalg.norm(b.landmark_means[0] - mc_mean),
                      np.linalg.norm(b.landmark_covs[0] - mc_cov) / np.linalg.norm(mc_cov))
    assert errs["ukf"][0] < 0.5 * errs["ekf"][0]  # the EKF misses the banana's mean shift
    assert errs["ukf"][1] < errs["ekf"][1]
    assert errs["ukf"][1] < 0.1


@pytest.mark.parametrize("rule", [MerweScaled(), MerweScaled(alpha=0.5, kappa=1.0),
                                  CentralDifference()])
def test_unscented_transform_exact_for_linear_maps_and_close_to_monte_carlo(rule):
    rng = np.random.default_rng(2)
    mean = np.array([1.0, -2.0, 0.5])
    a = rng.normal(size=(3, 3))
    cov = a @ a.T + 0.1 * np.eye(3)
    lin = rng.normal(size=(2, 3))
    y, pyy, pxy = rule.transform(mean, cov, lambda x: x @ lin.T)
    np.testing.assert_allclose(y, lin @ mean, atol=1e-12)
    np.testing.assert_allclose(pyy, lin @ cov @ lin.T, atol=1e-10)
    np.testing.assert_allclose(pxy, cov @ lin.T, atol=1e-10)
    # a smooth nonlinear map: second-order accurate vs Monte Carlo

    def fn(x):
        return np.stack([np.sin(x[:, 0]) * x[:, 1], np.exp(0.2 * x[:, 2])], axis=1)

    small = cov * 0.01
    y, pyy, _ = rule.transform(mean, small, fn)
    s = fn(rng.multivariate_normal(mean, small, 400_000))
    np.testing.assert_allclose(y, s.mean(axis=0), atol=3e-3)
    np.testing.assert_allclose(pyy, np.cov(s.T), rtol=0.05, atol=1e-4)


def test_unscented_transform_angle_output_is_averaged_as_an_angle():
    rule = MerweScaled()
    # headings straddling +-pi: a naive mean would land near 0
    y, pyy, _ = rule.transform(np.array([math.pi - 0.01]), np.array([[0.05**2]]),
                               lambda x: x.copy(), in_angles=(0,), out_angles=(0,))
    assert abs(uhs_gym.wrap_angle(y[0] - (math.pi - 0.01))) < 1e-9
    assert pyy[0, 0] == pytest.approx(0.05**2, rel=1e-6)


def _nees_runs(filter_name, n_runs, steps):
    recs = monte_carlo(filter_name, range(n_runs), steps)
    nees = np.array([r.steps["nees"] for r in recs])
    nis = np.array([r.steps["nis"] for r in recs])
    dof = np.array([r.steps["nis_dof"] for r in recs])
    return nees, nis, dof


def _check_consistency(nees, nis, dof, n_runs, min_inside):
    avg = nees[:, 8:].mean(axis=0)  # from the first scan on (P is singular before)
    lo, hi = chi2_band(3, n_runs)
    assert np.mean((avg >= lo) & (avg <= hi)) >= min_inside
    # the time average over the whole run is a much tighter test
    lo_t, hi_t = chi2_band(3, n_runs * avg.size)
    assert avg.mean() < hi_t * 1.35 and avg.mean() > lo_t * 0.8
    has = dof[0] > 0
    nis_avg = nis[:, has].sum(axis=0) / n_runs  # average NIS per scan, dof[0] per scan
    per_dof = nis_avg / dof[0, has]
    assert 0.9 < per_dof.mean() < 1.1
    assert np.mean((per_dof * dof[0, has] >= [chi2_band(d, n_runs)[0] for d in dof[0, has]])
                   & (per_dof * dof[0, has] <= [chi2_band(d, n_runs)[1] for d in dof[0, has]])
                   ) >= min_inside


@pytest.mark.integration
@pytest.mark.parametrize("filter_name", ["ukf", "ekf"])
def test_consistency_small_monte_carlo(filter_name):
    nees, nis, dof = _nees_runs(filter_name, 10, 1600)
    _check_consistency(nees, nis, dof, 10, min_inside=0.85)


@pytest.mark.slow
@pytest.mark.parametrize("filter_name", ["ukf", "ekf"])
def test_consistency_full_lap_30_runs(filter_name):
    nees, nis, dof = _nees_runs(filter_name, 30, 5444)
    _check_consistency(nees, nis, dof, 30, min_inside=0.9)


def _psd_soak(cls, steps, min_landmarks):
    env = gym.make("CarLikeSLAM-v0", scenario="loop", expose_ids=False, max_steps=25_000)
    f = filters.make("ekf" if cls is EKFSLAM else "ukf", env, association="nn")
    w = SLAMBelief(env, f)
    ctrl = WaypointController.from_env(w, n_loops=4)
    obs, _ = w.reset(seed=0)
    worst = 0.0
    for k in range(steps):
        obs, _, term, trunc, info = w.step(ctrl.predict(obs)[0])
        assert not (term or trunc)
        if k % 500 == 499:
            P = f.P
            assert np.all(np.isfinite(P)) and np.all(np.isfinite(f.x))
            assert np.max(np.abs(P - P.T)) <= 1e-12 * np.trace(P)
            worst = min(worst, np.linalg.eigvalsh(P).min() / np.trace(P))
    assert worst >= -1e-9
    assert f.n_landmarks >= min_landmarks


@pytest.mark.parametrize("cls", [EKFSLAM, UKFSLAM])
def test_covariance_stays_symmetric_psd_over_a_lap_unknown_association(cls):
    _psd_soak(cls, 5500, min_landmarks=70)


@pytest.mark.integration
@pytest.mark.parametrize("cls", [EKFSLAM, UKFSLAM])
def test_covariance_stays_symmetric_psd_for_20000_steps_unknown_association(cls):
    _psd_soak(cls, 20_000, min_landmarks=70)


@pytest.mark.parametrize("filter_name, association", [("ekf", "nn"), ("ukf", "nn"),
                                                      ("ekf", "jcbb")])
def test_unknown_association_maps_uniform_with_few_spurious(filter_name, association):
    env = make_slam_env("uniform", filter=filter_name, expose_ids=False,
                                filter_options=dict(association=association))
    rec = run_episode(env, seed=0)
    b = env.belief
    mm = map_metrics(b, env.unwrapped.landmarks, by="nearest", max_distance=2.0)
    seen = rec.summary["landmarks_true"]
    assert mm["spurious"] < 0.02 * seen
    assert mm["matched"] >= 0.9 * np.sum(env.unwrapped.seen)


def _wrong_associations(association, steps=800):
    env = gym.make("CarLikeSLAM-v0", scenario="dense_road",
                   scenario_kwargs=dict(noise="zero_sensor"))
    f = filters.make("ekf", env, association=association)
    w = SLAMBelief(env, f)
    ctrl = WaypointController.from_env(w)
    obs, info = w.reset(seed=0)
    creator, wrong, total = {}, 0, 0
    for _ in range(steps):
        before = f.counters["updates"]
        obs, *_, info = w.step(ctrl.predict(obs)[0])
        if f.counters["updates"] == before:
            continue
        n = info["n_detected"]
        for tid, label in zip(info["detected_ids"][:n].tolist(),
                              f.last_association.tolist(), strict=True):
            if label < 0:
                continue
            if label not in creator:
                creator[label] = tid  # the true landmark that created this label
            else:
                total += 1
                wrong += creator[label] != tid
    return wrong, total


def test_jcbb_beats_nearest_neighbour_on_dense_road():
    nn_wrong, nn_total = _wrong_associations("nn")
    jc_wrong, jc_total = _wrong_associations("jcbb")
    assert jc_total >= nn_total  # it does not win by associating less
    assert jc_wrong < 0.5 * nn_wrong


def test_known_association_ignores_clutter_and_counts():
    f = EKFSLAM()
    f.reset(np.zeros(3))
    f.update(np.array([[10.0, 0.1], [5.0, -0.2], [7.0, 1.0]]), ids=[3, -1, 8])
    b = f.belief()
    assert b.landmark_ids.tolist() == [3, 8]
    assert b.counters["new_landmarks"] == 2 and b.counters["rejected"] == 1
    f.update(np.array([[10.0, 0.1]]), ids=[3])
    assert f.belief().counters["associated"] == 1


@pytest.mark.parametrize("cls", [EKFSLAM, UKFSLAM])
def test_bad_input_raises_and_leaves_state_untouched(cls):
    f, _ = mapped_filter(cls)
    x0, P0, c0 = f.x.copy(), f.P.copy(), dict(f.counters)
    bad_calls = [
        (lambda: f.update(np.zeros((3, 3)), ids=[0, 1, 2]), "z"),
        (lambda: f.update(np.array([[np.nan, 0.1]]), ids=[0]), "z"),
        (lambda: f.update(np.array([[1.0, 0.1]]), ids=[0, 1]), "ids"),
        (lambda: f.update(np.array([[-1.0, 0.1]]), ids=[0]), "z"),
        (lambda: f.update(np.array([[1.0, 0.1]])), "ids"),
        (lambda: f.predict([np.nan, 0.0], 0.1), "u"),
        (lambda: f.predict([1.0, 0.0, 3.0], 0.1), "u"),
        (lambda: f.predict([1.0, 0.0], -0.1), "dt"),
        (lambda: f.predict([1.0, 0.0], float("inf")), "dt"),
    ]
    for call, name in bad_calls:
        with pytest.raises(ValueError, match=name):
            call()
        np.testing.assert_array_equal(f.x, x0)
        np.testing.assert_array_equal(f.P, P0)
        assert f.counters == c0


def test_constructor_validation():
    with pytest.raises(ValueError, match="sensor_noise_cov"):
        EKFSLAM(sensor_noise_cov=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="motion_noise_cov"):
        EKFSLAM(motion_noise_cov=[[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="association"):
        EKFSLAM(association="ml")
    with pytest.raises(ValueError, match="gate_new"):
        EKFSLAM(gate_accept=9.0, gate_new=4.0)
    with pytest.raises(ValueError, match="sigma_points"):
        UKFSLAM(sigma_points="julier")
    with pytest.raises(ValueError, match="vehicle"):
        UKFSLAM(vehicle="car")
    with pytest.raises(RuntimeError, match="reset"):
        EKFSLAM().predict([1.0, 0.0], 0.1)
