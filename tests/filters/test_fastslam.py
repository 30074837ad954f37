"""FastSLAM 1.0/2.0: proposal, weights, resampling, association, existence, tree store."""

import functools
import math

import gymnasium as gym
import numpy as np
import pytest

import filters
import uhs_gym
from agents import WaypointController
from filters import FastSLAM1, FastSLAM2, SLAMBelief
from filters.fastslam import gauss_loglik
from filters.landmark_store import DenseStore, TreeStore
from filters.resampling import effective_sample_size, resample_indices
from filters.slot_bounds import SlotBounds
from tests.support import monte_carlo
from uhs_gym.metrics import map_metrics
from uhs_gym.models import observe
from uhs_lab import make_slam_env, run_episode

R = np.diag([0.1**2, math.radians(1.0) ** 2])


@pytest.mark.parametrize("method", ["systematic", "stratified"])
def test_resampling_counts_follow_weights(method):
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.ones(50))
    counts = np.zeros(50)
    for _ in range(200):
        idx = resample_indices(w, rng, method)
        c = np.bincount(idx, minlength=50)
        # low-variance schemes: each count within 1 (systematic) / 2 (stratified) of N w
        assert np.all(np.abs(c - 50 * w) < (1.0 if method == "systematic" else 2.0) + 1e-9)
        counts += c
    np.testing.assert_allclose(counts / 200, 50 * w, atol=0.3)  # unbiased
    assert effective_sample_size(np.full(10, 0.1)) == pytest.approx(10)


def test_gaussian_loglik_matches_scipy():
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(1)
    a = rng.normal(size=(5, 2, 2))
    s = a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(2)
    nu = rng.normal(size=(5, 2))
    ref = [multivariate_normal(np.zeros(2), s[i]).logpdf(nu[i]) for i in range(5)]
    np.testing.assert_allclose(gauss_loglik(nu, s), ref)


def test_fastslam2_weight_is_the_predictive_density_of_z():
    # one particle, pose ~ N(x_hat, P_v), landmark ~ N(mu, Sigma): the weight factor is
    # the density of z under the linearised joint — compare with Monte Carlo
    f = FastSLAM2(n_particles=1, sensor_noise_cov=R)
    f.reset(np.zeros(3), np.diag([0.2**2, 0.2**2, math.radians(2) ** 2]))
    f.update(np.array([[20.0, 0.3]]), ids=[0])  # maps the landmark (pose gets sampled)
    mu = f.store.get(0).means[0]
    sig = f.store.get(0).covs[0]
    f.pose_covs[:] = np.diag([0.1**2, 0.1**2, math.radians(1.5) ** 2])
    x_hat = f.poses[0].copy()
    rng = np.random.default_rng(0)
    n = 400_000
    xs = rng.multivariate_normal(x_hat, f.pose_covs[0], n)
    ms = rng.multivariate_normal(mu, sig, n)
    zs = observe(xs, ms) + rng.multivariate_normal(np.zeros(2), R, n)
    nu, s, _ = f.proposal_innovation(np.zeros(2), x_hat[None], f.pose_covs[:1], mu[None],
                                  sig[None])
    zhat = -nu[0]
    np.testing.assert_allclose(zs.mean(axis=0), zhat, atol=5e-3)
    emp = np.cov(zs.T)
    sd = np.sqrt(np.diag(s[0]))
    np.testing.assert_allclose(emp, s[0], atol=0.03 * np.outer(sd, sd).max(), rtol=0.05)


def _impoverishment(cls, steps=1600):
    env = gym.make("CarLikeSLAM-v0", scenario="dense_road", max_detections=32,
                   scenario_kwargs=dict(noise="zero_sensor"))
    f = filters.make("fastslam1" if cls is FastSLAM1 else "fastslam2", env, n_particles=100)
    w = SLAMBelief(env, f)
    ctrl = WaypointController.from_env(w)
    obs, _ = w.reset(seed=0)
    ess, err = [], []
    for _ in range(steps):
        before = f.counters["updates"]
        obs, *_, info = w.step(ctrl.predict(obs)[0])
        if f.counters["updates"] > before:
            ess.append(f.last_ess)
        err.append(np.hypot(*(info["belief"].pose_mean[:2] - info["true_pose"][:2])))
    q = len(err) // 4
    return np.array(ess), np.mean(err[:q]), np.mean(err[-q:])


def test_sample_impoverishment_fastslam1_collapses_fastslam2_does_not():
    # large motion noise, (almost) noise-free laser: thesis §5.1.3
    ess1, early1, late1 = _impoverishment(FastSLAM1)
    ess2, early2, late2 = _impoverishment(FastSLAM2)
    assert np.median(ess1) < 5 and np.mean(ess1 < 10) > 0.9      # FS1: ESS collapses
    assert np.median(ess2) > 50 and np.mean(ess2 < 10) < 0.05    # FS2: stays healthy
    assert late1 > 2 * early1                                    # FS1's error grows
    assert late2 < late1 / 2


@pytest.mark.integration
@pytest.mark.parametrize("cls", [FastSLAM1, FastSLAM2])
def test_tracks_loop_with_known_association(cls):
    name = "fastslam1" if cls is FastSLAM1 else "fastslam2"
    rec = run_episode(make_slam_env("loop", filter=name, n_particles=50), seed=0)
    assert rec.summary["completed"] and rec.summary["mapped"] == 75
    assert rec.summary["position_rmse"] < 1.0 and rec.summary["map_rmse"] < 1.0


def _final_rmse(name, seeds, **kw):
    fin = [r.summary["final_position_error"] for r in monte_carlo(name, seeds, **kw)]
    return float(np.sqrt(np.mean(np.square(fin))))


@pytest.mark.slow
def test_fastslam2_final_error_monte_carlo():
    """12 seeds on ``loop``, known association, N = 100. Measured: FastSLAM2 0.072 m,
    FastSLAM1 0.115 m, EKF-SLAM 0.037 m final position RMSE — FastSLAM2 beats FastSLAM1
    but *not* EKF-SLAM here (the thesis' claim does not hold in this near-linear,
    matched-noise setting); this test asserts what holds."""
    seeds = range(12)
    fs2 = _final_rmse("fastslam2", seeds, n_particles=100)
    fs1 = _final_rmse("fastslam1", seeds, n_particles=100)
    assert fs2 < fs1


def _clutter_run(existence, seed, steps=None):
    env = make_slam_env("random", filter="fastslam2", n_particles=50,
                                expose_ids=False, clutter_rate=2.0,
                                filter_options=dict(association="ml", existence=existence))
    run_episode(env, seed=seed, max_steps=steps)
    return map_metrics(env.belief, env.unwrapped.landmarks, by="nearest", max_distance=2.0)


@pytest.mark.integration
def test_clutter_does_not_become_landmarks_with_negative_evidence():
    spurious = [_clutter_run(True, s)["spurious"] for s in range(2)]
    assert np.mean(spurious) < 0.03 * 64
    without = _clutter_run(False, 0, steps=500)["spurious"]
    with_ne = _clutter_run(True, 0, steps=500)["spurious"]
    assert without > 10 * max(with_ne, 1)


def _run_store(store, seed=3, steps=600, association="known", backend="numba"):
    env = make_slam_env("loop", filter="fastslam2", n_particles=30,
                        expose_ids=association == "known",
                        filter_options=dict(store=store, association=association,
                                            ml_sample=association == "ml", backend=backend))
    return run_episode(env, seed=seed, max_steps=steps), env.belief


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("association", ["known", "ml"])
def test_dense_and_tree_stores_give_identical_results(association, backend):
    """The stores hold the same numbers: bit for bit on the numpy backend; on the
    compiled one the dense store's landmark updates run in a kernel (the C library's
    atan2, numpy's is SIMD), the tree's in numpy, so to rounding."""
    rd, bd = _run_store("dense", association=association, backend=backend)
    rt, bt = _run_store("tree", association=association, backend=backend)
    check = np.testing.assert_array_equal if backend == "numpy" else \
        functools.partial(np.testing.assert_allclose, rtol=1e-9, atol=1e-11)
    np.testing.assert_array_equal(rd.steps["n_landmarks"], rt.steps["n_landmarks"])
    check(rd.steps["est_pose"], rt.steps["est_pose"])
    check(bd.landmark_means, bt.landmark_means)
    check(bd.landmark_covs, bt.landmark_covs)
    check(bd.particle_weights, bt.particle_weights)


def test_tree_store_memory_after_100_resamplings_with_5000_landmarks():
    sizes = {}
    for store in ("dense", "tree"):
        f = FastSLAM1(n_particles=100, store=store, resample_threshold=1.0)
        f.reset(np.zeros(3), seed=0)
        rng = np.random.default_rng(0)
        lms = rng.uniform(-500, 500, (5000, 2))
        z_all = observe(np.zeros(3), lms)
        for start in range(0, 5000, 250):
            f.update(z_all[start: start + 250], np.arange(start, start + 250))
        for _ in range(100):
            f.predict([1.0, 0.0], 0.05)
            ids = rng.choice(5000, 5, replace=False)
            f.update(observe(f.belief().pose_mean, lms[ids]), ids)
        assert f.resample_count >= 100
        if store == "tree":
            f.store.collect()  # what the particles still reference
        sizes[store] = f.store.nbytes()
    assert sizes["tree"] < 0.25 * sizes["dense"], sizes


@pytest.mark.parametrize("store", [DenseStore, TreeStore])
def test_resampled_particles_do_not_alias(store):
    s = store(4)
    s.ensure(40)
    s.set(np.arange(4), np.full(4, 7), means=np.arange(8.0).reshape(4, 2),
          active=np.ones(4, bool))
    s.resample(np.array([0, 0, 0, 1]))
    s.set(np.array([1]), np.array([7]), means=np.array([[99.0, 99.0]]))
    got = s.get(np.full(4, 7)).means
    np.testing.assert_array_equal(got, [[0, 1], [99, 99], [0, 1], [2, 3]])
    if store is DenseStore:
        d = s.data.means
        assert not np.shares_memory(d[0], d[1])


@pytest.mark.parametrize("compiled", [False, True])
def test_store_random_operations_agree(compiled):
    """The tree (numpy, or its compiled ``get_slots``/``set_slots``) against the dense
    store over random writes of pairs and of whole slots, resamplings and reads."""
    if compiled:
        pytest.importorskip("numba")
    rng = np.random.default_rng(0)
    n = 12
    d, t = DenseStore(n), TreeStore(n, block=4, fanout=4, compiled=compiled)
    for _ in range(400):
        op = rng.integers(5)
        if op == 0:
            rows = np.unique(rng.integers(0, n, rng.integers(1, n)))
            slots = rng.integers(0, 200, rows.size)
            vals = dict(means=rng.normal(size=(rows.size, 2)), logodds=rng.normal(size=rows.size),
                        active=rng.random(rows.size) < 0.8, labels=rng.integers(0, 50, rows.size))
            for s in (d, t):
                s.ensure(int(slots.max()))
                s.set(rows, slots, **vals)
        elif op == 1:
            idx = rng.integers(0, n, n)
            d.resample(idx)
            t.resample(idx)
        elif op == 2:  # a scan's K slots of every particle, every field
            k = int(rng.integers(1, 6))
            slots = rng.choice(300, k, replace=False)
            vals = dict(means=rng.normal(size=(k, n, 2)), covs=rng.normal(size=(k, n, 2, 2)),
                        logodds=rng.normal(size=(k, n)), active=rng.random((k, n)) < 0.8,
                        labels=rng.integers(0, 50, (k, n)))
            for s in (d, t):
                s.ensure(int(slots.max()))
                s.set_slots(slots, **vals)
        elif op == 3:
            slots = rng.choice(300, int(rng.integers(1, 8)), replace=False)
            for s in (d, t):
                s.ensure(int(slots.max()))
            a, b = d.get_slots(slots), t.get_slots(slots)
            for (k, x), (_, y) in zip(a.items(), b.items(), strict=True):
                np.testing.assert_array_equal(x, y, err_msg=k)
        else:
            slots = rng.integers(0, 200, n)
            for s in (d, t):
                s.ensure(199)
            a, b = d.get(slots), t.get(slots)
            for (k, x), (_, y) in zip(a.items(), b.items(), strict=True):
                np.testing.assert_array_equal(x, y, err_msg=k)
    t.ensure(d.capacity - 1)
    a, b = d.get_all(300), t.get_all(300)
    for (k, x), (_, y) in zip(a.items(), b.items(), strict=True):
        np.testing.assert_array_equal(x, y, err_msg=k)
    np.testing.assert_array_equal(d.get_particle(3, 150).means, t.get_particle(3, 150).means)
    t.collect()  # what the compiled writes left reachable survives a collection
    b = t.get_all(300)
    for (k, x), (_, y) in zip(a.items(), b.items(), strict=True):
        np.testing.assert_array_equal(x, y, err_msg=k)


@pytest.mark.parametrize("store_cls", [DenseStore, TreeStore])
def test_slot_bounds_keep_every_slot_a_particle_holds_in_range(store_cls):
    """Against brute force over random writes, deactivations and resamplings (each
    write refreshing its slots, as FastSLAM does): ``near`` returns every slot that some
    particle holds active within the radius of some point's box — and drops the others
    when the bounds are fresh; ``traces`` bounds every active covariance's trace."""
    rng = np.random.default_rng(1)
    n, c = 15, 60
    store, bounds = store_cls(n), SlotBounds()
    store.ensure(c - 1)
    dropped = 0
    for step in range(200):
        op = rng.integers(3)
        if op == 0:
            rows = np.unique(rng.integers(0, n, rng.integers(1, n)))
            slots = rng.integers(0, c, rows.size)
            a = rng.normal(size=(rows.size, 2, 2))
            store.set(rows, slots, means=rng.uniform(-100, 100, (rows.size, 2)),
                      covs=a @ np.swapaxes(a, 1, 2), active=rng.random(rows.size) < 0.9)
            bounds.refresh(store, np.unique(slots))
        elif op == 1:
            store.resample(rng.integers(0, n, n))  # the bounds stay valid, looser
        else:
            rows = rng.integers(0, n, 3)
            store.set(rows, rng.integers(0, c, 3), active=np.zeros(3, bool))
        pts = rng.uniform(-100, 100, (4, 3))
        radius = rng.uniform(1, 40)
        lm = store.get_all(c)
        d = np.hypot(lm.means[..., None, 0] - pts[:, 0], lm.means[..., None, 1] - pts[:, 1])
        box_lo, box_hi = pts[:, :2].min(0), pts[:, :2].max(0)
        inside_box = np.all((lm.means >= box_lo) & (lm.means <= box_hi), axis=-1)
        truth = np.flatnonzero((lm.active & ((d <= radius).any(-1) | inside_box)).any(0))
        got = bounds.near(c, pts, radius)
        assert set(truth) <= set(got), step
        dropped += c - len(got)
        tr = lm.covs[..., 0, 0] + lm.covs[..., 1, 1]
        assert np.all(np.where(lm.active, tr, -np.inf) <= bounds.traces(c)[None] + 1e-12)
    assert dropped > 0  # the bound does drop slots: a test that could not fail otherwise
    fresh = SlotBounds()
    fresh.refresh(store, np.arange(c))
    lm = store.get_all(c)
    box = fresh.near(c, np.array([[0.0, 0.0, 0.0]]), 0.0)  # the slots whose box holds 0
    for s in range(c):
        m = lm.means[lm.active[:, s], s]
        holds = m.size and np.all(m.min(0) <= 0) and np.all(m.max(0) >= 0)
        assert (s in box) == bool(holds)


@pytest.mark.integration
def test_slot_bounds_pruning_is_exact_on_a_longer_corridor(monkeypatch):
    """FastSLAM 1.0 with ML association and negative evidence over 1,600 steps, where the
    bounds drop slots behind the robot from the association, the negative evidence and
    the duplicate merge: the same run as without any pruning, bit for bit."""
    from filters.fastslam import FastSLAM

    dropped = []
    near = SlotBounds.near

    def counting(self, limit, points, radius):
        out = near(self, limit, points, radius)
        dropped.append(limit - out.size)
        return out

    monkeypatch.setattr(SlotBounds, "near", counting)
    fast, fast_belief = _ml_run("fastslam1", "likelihood", steps=1600)
    assert max(dropped) > 0
    monkeypatch.setattr(FastSLAM, "prune_association", False)
    slow, slow_belief = _ml_run("fastslam1", "likelihood", steps=1600)
    np.testing.assert_array_equal(fast.steps["est_pose"], slow.steps["est_pose"])
    np.testing.assert_array_equal(fast_belief.landmark_means, slow_belief.landmark_means)
    np.testing.assert_array_equal(fast_belief.particle_weights, slow_belief.particle_weights)


def test_posterior_gaussian_is_the_moment_match_of_the_particles():
    f = FastSLAM2(n_particles=20, sensor_noise_cov=R)
    f.reset(np.zeros(3), seed=4)
    lms = np.array([[10.0, 3.0], [5.0, -8.0]])
    for k in range(30):
        f.predict([2.0, 0.05], 0.1)
        f.update(observe(f.belief().pose_mean, lms) + np.random.default_rng(k).normal(
            0, [0.05, 0.005], (2, 2)), ids=[0, 1])
    f.logw = np.log(np.random.default_rng(9).dirichlet(np.ones(20)))  # uneven weights
    mean, cov, labels = f.posterior_gaussian()
    assert labels.tolist() == [0, 1] and mean.shape == (7,) and cov.shape == (7, 7)
    w = np.exp(f.logw)
    lm = f.store.get_all(2)
    s = np.concatenate([f.poses, lm.means.reshape(20, 4)], axis=1)
    ref_mean = w @ s
    ref_mean[2] = np.angle(np.sum(w * np.exp(1j * f.poses[:, 2])))
    d = s - ref_mean
    d[:, 2] = uhs_gym.wrap_angle(d[:, 2])
    blocks = np.zeros((20, 7, 7))
    blocks[:, :3, :3] = f.pose_covs
    blocks[:, 3:5, 3:5] = lm.covs[:, 0]
    blocks[:, 5:7, 5:7] = lm.covs[:, 1]
    ref_cov = np.einsum("n,nij->ij", w, blocks) + (d * w[:, None]).T @ d
    np.testing.assert_allclose(mean, ref_mean, atol=1e-6)
    np.testing.assert_allclose(cov, ref_cov, atol=1e-9)
    assert np.linalg.eigvalsh(cov).min() > -1e-12


def test_determinism_and_the_filters_own_generator():
    a = run_episode(make_slam_env("clusters", filter="fastslam1", n_particles=20), seed=2)
    b = run_episode(make_slam_env("clusters", filter="fastslam1", n_particles=20), seed=2)
    c = run_episode(make_slam_env("clusters", filter="ekf"), seed=2)
    np.testing.assert_array_equal(a.steps["est_pose"], b.steps["est_pose"])
    np.testing.assert_array_equal(a.steps["true_pose"], c.steps["true_pose"])


def test_wrapper_fills_particle_slots():
    env = make_slam_env("loop", filter="fastslam2", n_particles=30)
    obs, info = env.reset(seed=0)
    for _ in range(20):
        obs, *_, info = env.step(np.array([0.0, 0.0], np.float32))
    assert obs["has_particles"][0] == 1 and 0 < obs["ess"][0] <= 1
    assert np.all(obs["particle_spread"] > 0)
    assert info["belief"].particle_poses.shape == (30, 3)


@pytest.mark.parametrize("cls", [FastSLAM1, FastSLAM2])
def test_bad_input(cls):
    with pytest.raises(ValueError, match="n_particles"):
        cls(n_particles=0)
    with pytest.raises(ValueError, match="store"):
        cls(store="btree")
    with pytest.raises(ValueError, match="association"):
        cls(association="jcbb")
    f = cls(n_particles=10)
    f.reset(np.zeros(3), seed=0)
    f.update(np.array([[5.0, 0.1]]), ids=[0])
    before = f.belief()
    for call, name in ((lambda: f.predict([np.nan, 0], 0.1), "u"),
                       (lambda: f.predict([1, 0], -1.0), "dt"),
                       (lambda: f.update(np.zeros((2, 3)), ids=[0, 1]), "z"),
                       (lambda: f.update(np.array([[1.0, np.inf]]), ids=[0]), "z")):
        with pytest.raises(ValueError, match=name):
            call()
        assert f.belief() == before


def test_spread_factor_counts_independent_ancestors():
    f = FastSLAM2(n_particles=100, spread_correction=True)
    f.reset(np.zeros(3), seed=0)
    w = np.full(100, 0.01)
    assert f.spread_factor(w) == pytest.approx(100 / 96)  # 100 distinct ancestors
    f.resample(np.repeat(np.arange(20), 5))               # 20 ancestors, 5 copies each
    np.testing.assert_array_equal(f.eve, np.repeat(np.arange(20), 5))
    assert f.spread_factor(w) == pytest.approx(20 / 16)
    f.resample(np.zeros(100, dtype=np.int64))             # one ancestor: saturates at 5
    assert f.spread_factor(w) == 5.0
    # the factor scales exactly the pose block of the spread, nothing else
    pair = []
    for corr in (True, False):
        g = FastSLAM2(n_particles=100, spread_correction=corr)
        g.reset(np.zeros(3), np.diag([1.0, 4.0, 0.01]), seed=3)
        g.update(np.array([[10.0, 0.2], [12.0, -0.5]]), ids=[3, 4])
        g.resample(np.repeat(np.arange(50), 2))
        g.predict([2.0, 0.1], 0.1)
        g.update(np.array([[9.0, 0.25], [11.0, -0.5]]), ids=[3, 4])
        pair.append(g)
    f, raw = pair
    c = f.spread_factor(f.weights)
    assert 1.0 < c < 1.2
    spread = raw.belief().pose_cov - np.einsum("n,nij->ij", raw.weights, raw.pose_covs)
    np.testing.assert_allclose(f.belief().pose_cov - raw.belief().pose_cov, (c - 1) * spread,
                               atol=1e-12)
    (m1, p1, _), (m0, p0, _) = f.posterior_gaussian(), raw.posterior_gaussian()
    np.testing.assert_array_equal(m1, m0)
    np.testing.assert_allclose(p1[:3, :3] - p0[:3, :3], (c - 1) * spread, atol=1e-12)
    np.testing.assert_array_equal(p1[3:], p0[3:])
    np.testing.assert_array_equal(p1[:3, 3:], p0[:3, 3:])


@pytest.mark.parametrize("radius, survives", [(0.0, False), (0.5, True)])
def test_a_landmark_in_a_detections_shadow_gets_no_negative_evidence(radius, survives):
    """Two landmarks straight ahead, 10 m and 20 m away: once the near one hides the far
    one, the far one is removed by negative evidence unless the occlusion model knows
    that a laser beam stops at the first hit."""
    f = FastSLAM2(n_particles=20, motion_noise_cov=np.diag([1e-6, 1e-8]),
                  sensor_noise_cov=np.diag([0.01, 1e-4]), association="known",
                  existence=True, fov_deg=180.0, occlusion_radius=radius)
    f.reset(np.zeros(3), seed=0)
    both = np.array([[10.0, 0.0], [20.0, 0.0]])
    for _ in range(3):
        f.update(both, ids=[0, 1])
    for _ in range(6):  # only the near one is seen: the far one is behind it
        f.update(both[:1], ids=[0])
    assert (1 in f.belief().landmark_ids.tolist()) is survives
    # a landmark off the line of sight is not shadowed, whatever the radius
    f.reset(np.zeros(3), seed=0)
    apart = np.array([[10.0, 0.0], [20.0, 0.5]])
    for _ in range(3):
        f.update(apart, ids=[0, 1])
    for _ in range(6):
        f.update(apart[:1], ids=[0])
    assert 1 not in f.belief().landmark_ids.tolist()


@pytest.mark.parametrize("cls", [FastSLAM1, FastSLAM2])
@pytest.mark.parametrize("max_detections, survives", [(None, False), (3, False), (2, True)])
def test_a_landmark_beyond_a_full_scans_farthest_detection_gets_no_negative_evidence(
        cls, max_detections, survives):
    """A laser that keeps only its nearest ``max_detections`` detections says nothing of
    the landmarks beyond the farthest one it reported. Landmarks 10 m and 20 m away are
    seen together; then a third one 5 m away appears and the scan reports it and the
    10-m one. With ``max_detections=2`` that scan is full and the 20-m landmark, beyond
    its farthest detection, keeps its place; with no limit, or a limit of 3 the scan did
    not reach, the scan covered it and not seeing it removes it."""
    f = cls(n_particles=20, motion_noise_cov=np.diag([1e-6, 1e-8]),
            sensor_noise_cov=np.diag([0.01, 1e-4]), association="known",
            existence=True, fov_deg=180.0, max_range=50.0, max_detections=max_detections)
    f.reset(np.zeros(3), seed=0)
    mid, far, near = [10.0, 0.2], [20.0, -0.3], [5.0, 0.5]  # range [m], bearing [rad]
    for _ in range(3):
        f.update(np.array([mid, far]), ids=[0, 1])
    assert 1 in f.belief().landmark_ids.tolist()
    for _ in range(8):
        f.update(np.array([near, mid]), ids=[2, 0])
    assert (1 in f.belief().landmark_ids.tolist()) is survives


@pytest.mark.parametrize("cls", [FastSLAM1, FastSLAM2])
def test_mixture_nis_of_a_static_robot_is_chi_square(cls):
    """A robot that does not move (no motion noise) sees one landmark 300 times: every
    particle holds the same landmark EKF, so the mixture innovation is that EKF's and its
    NIS averages to 1 per dof inside the two-sided 99 % band."""
    from scipy.stats import chi2

    rng = np.random.default_rng(0)
    R = np.diag([0.1**2, math.radians(1.0) ** 2])
    f = cls(n_particles=10, motion_noise_cov=np.zeros((2, 2)), sensor_noise_cov=R,
            association="known")
    f.reset(np.zeros(3), seed=0)
    lm = np.array([8.0, 3.0])
    z0 = np.array([np.hypot(*lm), math.atan2(lm[1], lm[0])])
    total, dof = 0.0, 0
    for k in range(300):
        f.predict([0.0, 0.0], 0.025)
        f.update((z0 + rng.multivariate_normal(np.zeros(2), R))[None], ids=[3])
        if k == 0:
            assert f.last_innovation is None  # a new landmark: nothing predicted
            continue
        nu, s = f.last_innovation
        total += float(nu @ np.linalg.solve(s, nu))
        dof += len(nu)
    lo, hi = chi2.ppf([0.005, 0.995], dof) / dof
    assert lo < total / dof < hi


@pytest.mark.parametrize("rule, landmarks", [("likelihood", 2), ("gate", 1)])
def test_new_landmark_rule_under_a_wide_proposal(rule, landmarks):
    """A landmark re-observed where it was, after the pose has grown uncertain: its
    innovation is small against FastSLAM 2.0's S (which holds the pose covariance), but
    S is so wide that the likelihood falls below p0 (defined under S = 2R), so the
    likelihood rule maps the landmark a second time and the gate rule does not."""
    f = FastSLAM2(n_particles=5, motion_noise_cov=np.diag([25.0, math.radians(5.0) ** 2]),
                  sensor_noise_cov=np.diag([0.05**2, math.radians(0.5) ** 2]),
                  association="ml", existence=False, new_landmark=rule)
    f.reset(np.zeros(3), seed=0)
    z = np.array([[10.0, 0.3]])
    f.update(z)
    for _ in range(20):
        f.predict(np.array([0.0, 0.0]), 1.0)  # standing still, 20 s of speed noise
    f.update(z)
    assert f.belief().n_landmarks == landmarks
    with pytest.raises(ValueError, match="new_landmark"):
        FastSLAM2(new_landmark="nearest")


def _ml_run(name, rule, monkeypatch=None, steps=400, backend="numpy"):
    env = make_slam_env("corridor", filter=name, n_particles=40, expose_ids=False,
                        scenario_kwargs={"n_landmarks": 200},
                        filter_options=dict(association="ml", new_landmark=rule,
                                            backend=backend))
    return run_episode(env, seed=5, max_steps=steps), env.belief


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("name", ["fastslam1", "fastslam2"])
@pytest.mark.parametrize("rule", ["likelihood", "gate"])
def test_association_pruning_is_exact(name, rule, backend, monkeypatch):
    """The ML association evaluates only the scan's candidate columns and drops the
    candidates its bounds say cannot be chosen (numpy: the range bound per particle;
    compiled: also the slots' bounds over all particles and the bearing bound): the
    same run as with every active, reachable slot evaluated (the association before
    the pruning), bit for bit — and the bounds do prune (a bound that dropped a
    candidate that can win would change the run)."""
    from filters.fastslam import FastSLAM

    pruned = []
    if backend == "numpy":
        losers = FastSLAM._certain_losers

        def counting(self, zi, dist, covs):
            out = losers(self, zi, dist, covs)
            pruned.append(out.sum())
            return out

        monkeypatch.setattr(FastSLAM, "_certain_losers", counting)
    else:
        slot_candidates = FastSLAM._slot_candidates

        def counting(self, zi, cols, pose):
            out = slot_candidates(self, zi, cols, pose)
            pruned.append(cols.size - out.size)
            return out

        monkeypatch.setattr(FastSLAM, "_slot_candidates", counting)
    fast, fast_belief = _ml_run(name, rule, backend=backend)
    assert sum(pruned) > 0
    monkeypatch.setattr(FastSLAM, "prune_association", False)
    slow, slow_belief = _ml_run(name, rule, backend=backend)
    np.testing.assert_array_equal(fast.steps["est_pose"], slow.steps["est_pose"])
    np.testing.assert_array_equal(fast_belief.landmark_means, slow_belief.landmark_means)
    np.testing.assert_array_equal(fast_belief.particle_weights, slow_belief.particle_weights)
