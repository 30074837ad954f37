"""HybridSLAM / Unscented HybridSLAM: fusion against exact Gaussian conditioning, against
a single EKF run, gating, consistency and bookkeeping."""

import math

import gymnasium as gym
import numpy as np
import pytest

import uhs_gym
from filters import EKFSLAM, UKFSLAM, HybridSLAM, SLAMBelief, UnscentedHybridSLAM
from filters.fusion import fuse_submap
from filters.sigma_points import MerweScaled
from tests.support import mean_nees, monte_carlo
from uhs_gym.metrics import chi2_band
from uhs_lab import make_slam_env, run_episode


def _random_gaussian(rng, n, scale):
    a = rng.normal(size=(n, n)) * scale
    return a @ a.T + 0.01 * scale**2 * np.eye(n)


def _linear_case(rng):
    """Global (x_o, m_0, m_1) with an exactly known origin heading, local (x_v, l_0, l_1,
    l_2) where l_0 <-> m_0 and l_1 <-> m_1 (by id) and l_2 is new."""
    x_g = np.array([5.0, -2.0, 0.7, 9.0, 4.0, 1.0, 12.0])
    P_g = _random_gaussian(rng, 7, 0.3)
    P_g[2, :] = P_g[:, 2] = 0.0  # heading of x_o known exactly: composition is linear
    x_l = np.array([3.0, 1.0, 0.2, 5.5, 3.8, 6.0, 11.0, -2.0, 4.0])
    P_l = _random_gaussian(rng, 9, 0.2)
    return x_g, P_g, np.array([10, 20]), x_l, P_l, np.array([10, 20, 30])


def _exact_reference(x_g, P_g, x_l, P_l):
    """Condition the stacked Gaussian on A z = b exactly, then map linearly."""
    phi = x_g[2]
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    mu = np.concatenate([x_g, x_l])
    P = np.zeros((16, 16))
    P[:7, :7], P[7:, 7:] = P_g, P_l
    # constraints m_i - (x_o[:2] + R l_j) = 0 for (m_0, l_0) and (m_1, l_1)
    A = np.zeros((4, 16))
    for k, (mc, lc) in enumerate(((3, 10), (5, 12))):
        A[2 * k: 2 * k + 2, mc: mc + 2] = np.eye(2)
        A[2 * k: 2 * k + 2, 0:2] = -np.eye(2)
        A[2 * k: 2 * k + 2, lc: lc + 2] = -rot
    # A z = 0 exactly (the heading is fixed, so x_o ⊕ l is affine in z)
    gain = P @ A.T @ np.linalg.inv(A @ P @ A.T)
    mu_c = mu - gain @ (A @ mu)
    P_c = P - gain @ A @ P
    # output: pose' = x_o ⊕ x_v, m_0, m_1, new = x_o ⊕ l_2
    T = np.zeros((9, 16))
    T[0:2, 0:2] = np.eye(2)
    T[0:2, 7:9] = rot
    T[2, 2] = T[2, 9] = 1.0
    T[3:7, 3:7] = np.eye(4)
    T[7:9, 0:2] = np.eye(2)
    T[7:9, 14:16] = rot
    return T @ mu_c, T @ P_c @ T.T


@pytest.mark.parametrize("form", ["linear", "unscented", "linear-consistent",
                                  "unscented-consistent"])
def test_fusion_is_the_exact_kalman_solution_in_the_linear_gaussian_case(form):
    rng = np.random.default_rng(0)
    x_g, P_g, ids_g, x_l, P_l, ids_l = _linear_case(rng)
    # make the constraint consistent-ish so the gate accepts it
    x_l[3:5] = np.linalg.solve(np.array([[math.cos(0.7), -math.sin(0.7)],
                                         [math.sin(0.7), math.cos(0.7)]]), x_g[3:5] - x_g[:2])
    x_l[5:7] = np.linalg.solve(np.array([[math.cos(0.7), -math.sin(0.7)],
                                         [math.sin(0.7), math.cos(0.7)]]), x_g[5:7] - x_g[:2])
    x_l[3:7] += 0.05
    if form.endswith("-consistent"):  # linearised where the constraints hold
        from filters.fusion import LinearFusion, UnscentedFusion

        form = (LinearFusion("consistent") if form.startswith("linear")
                else UnscentedFusion(MerweScaled(), "consistent"))
    res = fuse_submap(x_g, P_g, ids_g, x_l, P_l, ids_l, form=form, rule=MerweScaled())
    ref_mean, ref_cov = _exact_reference(x_g, P_g, x_l, P_l)
    assert res.fused == 2 and res.new == 1 and res.rejected == 0
    assert res.ids.tolist() == [10, 20, 30]
    np.testing.assert_allclose(res.x, ref_mean, atol=1e-8)
    np.testing.assert_allclose(res.P, ref_cov, atol=1e-8)


def test_grossly_wrong_local_landmark_is_rejected_and_leaves_the_map_alone():
    rng = np.random.default_rng(1)
    x_g, P_g, ids_g, x_l, P_l, ids_l = _linear_case(rng)
    P_g[3:, 3:] = np.eye(4) * 0.01  # well-mapped global landmarks, uncorrelated
    P_g[:3, 3:] = P_g[3:, :3] = 0.0
    x_l[3:5] += 25.0  # l_0 (id 10) is 25 m off
    res = fuse_submap(x_g, P_g, ids_g, x_l, P_l, ids_l, form="linear")
    assert res.rejected >= 1 and 0 in res.rejected_local.tolist()
    assert 10 not in res.matched_ids.tolist()
    np.testing.assert_allclose(res.x[3:5], x_g[3:5])  # m_0 unchanged
    np.testing.assert_allclose(res.P[3:5, 3:5], P_g[3:5, 3:5], atol=1e-12)


def _straight_run(filt, steps=800):
    scen = uhs_gym.Scenario(
        landmarks=np.array([[x, s * 6.0] for x in range(5, 80, 7) for s in (-1, 1)]),
        waypoints=[[100.0, 0.0]], start_pose=[0.0, 0.0, 0.0],
        sensor=uhs_gym.SensorParams(max_range=25.0))
    tiny_q = np.diag([1e-4, 1e-8])
    env = gym.make("CarLikeSLAM-v0", scenario=scen,
                   motion_noise=uhs_gym.Gaussian(np.sqrt(np.diag(tiny_q))))
    w = SLAMBelief(env, filt)
    obs, info = w.reset(seed=0)
    for _ in range(steps):
        obs, *_, info = w.step(np.array([-0.2, 0.0], np.float32))
    return info["belief"]


@pytest.mark.parametrize("hybrid_cls, single_cls", [(HybridSLAM, EKFSLAM),
                                                    (UnscentedHybridSLAM, UKFSLAM)])
def test_hybrid_equals_single_filter_on_near_linear_data(hybrid_cls, single_cls):
    q = np.diag([1e-4, 1e-8])
    b_h = _straight_run(hybrid_cls(motion_noise_cov=q, n_particles=50, submap_steps=40))
    b_s = _straight_run(single_cls(motion_noise_cov=q))
    assert b_h.counters["fusions"] >= 15
    common, ih, is_ = np.intersect1d(b_h.landmark_ids, b_s.landmark_ids, return_indices=True)
    assert len(common) >= 18
    np.testing.assert_allclose(b_h.landmark_means[ih], b_s.landmark_means[is_], atol=0.02)
    np.testing.assert_allclose(b_h.landmark_covs[ih], b_s.landmark_covs[is_], rtol=0.25,
                               atol=2e-5)
    np.testing.assert_allclose(b_h.pose_mean, b_s.pose_mean, atol=0.02)


@pytest.mark.integration
def test_fusion_keeps_covariance_psd_and_maps_every_seen_landmark():
    env = make_slam_env("loop", filter="uhs", n_particles=40)
    rec = run_episode(env, seed=1)
    g = env.filter.global_
    P = g.P
    assert np.max(np.abs(P - P.T)) < 1e-12
    assert np.linalg.eigvalsh(P).min() >= -1e-9 * np.trace(P)
    seen = set(np.flatnonzero(env.unwrapped.seen).tolist())
    assert set(g.ids.tolist()) == seen and len(g.ids) == len(seen)
    c = rec.summary
    assert c["counter_fusions"] > 50 and c["counter_loop_closures"] > 0
    assert c["position_rmse"] < 1.0


def test_wrapper_reports_fusion_events():
    env = make_slam_env("loop", filter="hybrid", n_particles=20,
                                submap={"submap_steps": 16})
    obs, _ = env.reset(seed=0)
    events = []
    for _ in range(100):
        obs, *_, info = env.step(np.array([0.0, 0.0], np.float32))
        if "fusion" in info:
            events.append(info["fusion"])
    assert len(events) == 6  # every 16 steps, at scans (every 8)
    assert all(e["fused"] + e["new"] > 0 for e in events[1:])
    assert info["belief"].counters["fusions"] == 6


def _mc(name, seeds, steps=None, **kw):
    recs = monte_carlo(name, seeds, steps, **kw)
    return np.mean([r.summary["position_rmse"] for r in recs]), mean_nees(recs)


def _check_ranking_and_consistency(seeds, steps, min_inside, hs_min_inside):
    uhs, uhs_nees = _mc("uhs", seeds, steps, n_particles=100)
    hs, hs_nees = _mc("hybrid", seeds, steps, n_particles=100)
    fs2, _ = _mc("fastslam2", seeds, steps, n_particles=100)
    fs1, _ = _mc("fastslam1", seeds, steps, n_particles=100)
    assert uhs <= fs2
    assert uhs < fs1 and hs < fs1
    lo, hi = chi2_band(3, len(seeds))
    assert np.mean((uhs_nees >= lo) & (uhs_nees <= hi)) >= min_inside
    assert np.mean((hs_nees >= lo) & (hs_nees <= hi)) >= hs_min_inside


@pytest.mark.integration
def test_ranking_and_nees_small_monte_carlo():
    _check_ranking_and_consistency(range(3), 2400, min_inside=0.9, hs_min_inside=0.9)


@pytest.mark.slow
def test_ranking_and_nees_20_seeds_full_loop():
    """Measured (20 seeds, 2026-12-24): the ranking holds (position RMSE UHS 0.217, HS
    0.248, FS1 0.332, FS2 0.370 m); UHS N=100's average NEES is inside the 95 % band on
    97.4 % of the steps (mean 3.11), HybridSLAM's on 84.6 % (mean 3.69). Without the
    small-sample pose-spread factor (before #43): 87.5 % (mean 3.5) and 2.9 % (mean 5.3)."""
    _check_ranking_and_consistency(range(20), None, min_inside=0.95, hs_min_inside=0.75)


@pytest.mark.slow
def test_without_spread_correction_the_submaps_are_overconfident():
    # the correction is what makes the difference (measured 87.5 % -> 98.7 % for UHS)
    _, raw = _mc("uhs", range(20), None, n_particles=100,
                 filter_options=dict(spread_correction=False))
    lo, hi = chi2_band(3, 20)
    assert np.mean(raw > hi) > 0.08 and raw.mean() > 3.3


@pytest.mark.slow
def test_uhs_nees_inside_band_with_500_particles():
    """With 500 local particles UHS is consistent (10 seeds)."""
    _, nees = _mc("uhs", range(10), None, n_particles=500)
    lo, hi = chi2_band(3, 10)
    assert np.mean((nees >= lo) & (nees <= hi)) >= 0.95


def test_determinism_and_bad_input():
    a = run_episode(make_slam_env("clusters", filter="uhs", n_particles=20), seed=3)
    b = run_episode(make_slam_env("clusters", filter="uhs", n_particles=20), seed=3)
    np.testing.assert_array_equal(a.steps["est_pose"], b.steps["est_pose"])
    f = UnscentedHybridSLAM(n_particles=10)
    f.reset(np.zeros(3), seed=0)
    f.update(np.array([[5.0, 0.1]]), ids=[0])
    before = f.belief()
    for call, name in ((lambda: f.predict([np.nan, 0], 0.1), "u"),
                       (lambda: f.predict([1, 0], -1.0), "dt"),
                       (lambda: f.update(np.zeros((2, 3)), ids=[0, 1]), "z")):
        with pytest.raises(ValueError, match=name):
            call()
        assert f.belief() == before
    for bad, name in ((dict(n_particles=0), "n_particles"), (dict(submap_steps=0), "submap_steps"),
                      (dict(local="ekf"), "local"), (dict(min_ess=2.0), "min_ess"),
                      (dict(association="ml"), "association"),
                      (dict(spread_correction="yes"), "spread_correction")):
        with pytest.raises(ValueError, match=name):
            HybridSLAM(**bad)
    with pytest.raises(ValueError, match="submap"):
        make_slam_env("loop", filter="ekf", submap={"submap_steps": 10})


def test_fusion_nis_is_the_constraints_joint_innovation():
    """One accepted identity constraint: the fusion's joint NIS is that constraint's
    gate chi-square (two code paths: the gate's per-pair terms and the batch update's)."""
    from filters.fusion import fuse_submap

    rng = np.random.default_rng(4)
    x_g = np.array([1.0, 2.0, 0.3, 6.0, 4.0])
    a = rng.normal(size=(5, 5))
    P_g = 0.01 * a @ a.T + 1e-3 * np.eye(5)
    x_l = np.array([0.5, 0.1, 0.05, 4.1, 1.0])
    b = rng.normal(size=(5, 5))
    P_l = 0.01 * b @ b.T + 1e-3 * np.eye(5)
    for form in ("linear", "unscented"):
        res = fuse_submap(x_g, P_g, np.array([7]), x_l, P_l, np.array([7]), form=form,
                          rule=MerweScaled(), gate=1e6)
        assert res.fused == 1 and res.constraint_chi2.shape == (1,)
        assert res.nis == pytest.approx(res.constraint_chi2[0], rel=1e-6)
        none = fuse_submap(x_g, P_g, np.array([7]), x_l, P_l, np.array([7]), form=form,
                           rule=MerweScaled(), gate=1e-9)
        assert none.fused == 0 and none.nis == 0.0 and none.constraint_chi2[0] > 1e-9


@pytest.mark.parametrize("name", ["hybrid", "uhs"])
def test_hybrid_local_and_fusion_nis_are_consistent_on_the_loop(name):
    """Thesis Figs 5.18-5.19: the local filter's NIS and the fusion's NIS per degree of
    freedom lie inside their two-sided 99 % chi-square bands over a loop with closure."""
    from scipy.stats import chi2

    from uhs_lab.episode import run_episode
    from uhs_lab.slam_env import make_slam_env

    rec = run_episode(make_slam_env("loop", filter=name, n_particles=100), seed=0,
                      max_steps=1500)
    s, steps = rec.summary, rec.steps
    dof = int(np.sum(steps["nis_dof"]))
    lo, hi = chi2.ppf([0.005, 0.995], dof) / dof
    assert lo < s["mean_nis_per_dof"] < hi
    fdof = int(s["counter_fusion_nis_dof"])
    lo, hi = chi2.ppf([0.005, 0.995], fdof) / fdof
    assert fdof > 200 and lo < s["mean_fusion_nis_per_dof"] < hi


def test_individual_fusion_nis_with_cross_terms_is_the_exact_linearised_pair_nis():
    """``individual_nis(cross=True)`` for every (local, global) pair equals the chi-square
    of that pair's identity constraint built on the stacked Gaussian (LinearFusion's
    Jacobians of the whole stack), the ``x_o``-``m_i`` correlation included; without the
    cross term it differs when that correlation is not zero."""
    from filters.fusion import LinearFusion, _Stack, individual_nis

    rng = np.random.default_rng(5)
    x_g = np.array([1.0, -2.0, 0.4, 6.0, 3.0, -4.0, 5.0, 2.0, 9.0])
    P_g = _random_gaussian(rng, 9, 0.3)
    x_l = np.array([2.0, 0.5, 0.1, 4.0, 1.0, -3.0, 8.0])
    P_l = _random_gaussian(rng, 7, 0.2)
    d2 = individual_nis(x_g, P_g, x_l, P_l, cross=True)
    ng = len(x_g)
    P = np.zeros((ng + len(x_l),) * 2)
    P[:ng, :ng], P[ng:, ng:] = P_g, P_l
    st = _Stack(np.concatenate([x_g, x_l]), P, ng)
    form = LinearFusion()
    for j in range(2):
        for i in range(3):
            c, s = form.gate_terms(st.z, st.P, st.o, [(st.mcols(i), st.lcols(j))])
            assert d2[j, i] == pytest.approx(float(c @ np.linalg.solve(s, c)), rel=1e-9)
    assert not np.allclose(individual_nis(x_g, P_g, x_l, P_l, cross=False), d2, rtol=1e-3)


@pytest.mark.parametrize("form", ["linear", "unscented"])
def test_jcbb_fusion_refuses_a_pairing_that_is_only_individually_compatible(form):
    """Two submap landmarks each within the gate of their global twin (NIS 4 < 9.21: the
    origin x_o is uncertain by 1 m) but implying opposite origin shifts of 2 m, while the
    landmarks themselves are known to 5 cm: nearest neighbour fuses both and bends the
    map; JCBB pairs one (the joint NIS of both is far outside its 99 % band) and leaves
    the other unpaired (rejected: its NIS is below the new-landmark gate)."""
    x_g = np.array([0.0, 0.0, 0.0, 10.0, 0.0, -10.0, 0.0])
    P_g = np.diag([1.0, 1.0, 1e-8, 0.05**2, 0.05**2, 0.05**2, 0.05**2])
    x_l = np.array([1.0, 0.0, 0.0, 12.0, 0.0, -12.0, 0.0])  # l_0 says +2 m, l_1 -2 m
    P_l = np.diag([0.01, 0.01, 1e-6] + [0.05**2] * 4)
    ids = np.array([0, 1])
    kw = dict(form=form, rule=MerweScaled(), gate_accept=9.21, gate_new=25.0, next_id=2)
    nn = fuse_submap(x_g, P_g, ids, x_l, P_l, ids, association="nn", **kw)
    jc = fuse_submap(x_g, P_g, ids, x_l, P_l, ids, association="jcbb", **kw)
    assert nn.fused == 2 and nn.new == 0
    assert jc.fused == 1 and jc.new == 0 and len(jc.ids) == 2
    # a consistent submap: both pair, as with nearest neighbour
    x_ok = np.array([1.0, 0.0, 0.0, 11.9, 0.1, -8.1, -0.05])
    ok = fuse_submap(x_g, P_g, ids, x_ok, P_l, ids, association="jcbb", **kw)
    assert ok.fused == 2
    with pytest.raises(ValueError, match="association"):
        fuse_submap(x_g, P_g, ids, x_l, P_l, ids, association="jc", **kw)


@pytest.mark.parametrize("name", ["hybrid", "uhs"])
def test_hybrids_with_jcbb_fusion_map_an_unlabelled_field_like_nearest_neighbour(name):
    """``association="jcbb"`` (local ML, joint compatibility at the fusion) on the uniform
    field without ids: the route is estimated as well as with NN fusion (measured on 10
    seeds of both fields: differences -0.007 to +0.002 m, inside their intervals), and
    no submap landmark enters the map twice."""
    out = {}
    for assoc in ("nn", "jcbb"):
        env = make_slam_env("uniform", filter=name, n_particles=20, expose_ids=False,
                            filter_options={"association": assoc})
        rec = run_episode(env, seed=1, max_steps=300)
        out[assoc] = rec.summary
    assert out["jcbb"]["position_rmse"] < 0.5
    assert out["jcbb"]["position_rmse"] <= 1.25 * out["nn"]["position_rmse"] + 0.02
    assert out["jcbb"]["spurious"] <= out["nn"]["spurious"]


def test_linear_gate_terms_from_the_touched_block_equal_the_whole_stack_constraint():
    """The gate's ``(c, S)`` read from the block of ``x_o`` and the paired landmarks
    equal the update's, built with the Jacobian of the whole stack (``H P H^T``), for
    one pair and for several (their cross terms included)."""
    from filters.fusion import LinearFusion, _Stack

    rng = np.random.default_rng(11)
    ng, nl = 3 + 2 * 12, 3 + 2 * 7
    P = np.zeros((ng + nl,) * 2)
    P[:ng, :ng], P[ng:, ng:] = _random_gaussian(rng, ng, 0.3), _random_gaussian(rng, nl, 0.2)
    st = _Stack(rng.normal(0.0, 5.0, ng + nl), P, ng)
    form = LinearFusion()
    for pairs in ([(4, 2)], [(0, 0), (7, 3), (11, 6)]):
        cols = [(st.mcols(i), st.lcols(j)) for i, j in pairs]
        c, s = form.gate_terms(st.z, st.P, st.o, cols)
        c_u, s_u, _ = form.update_terms(st.z, st.P, st.o, cols)
        np.testing.assert_allclose(c, c_u, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s, s_u, rtol=1e-10, atol=1e-12)
