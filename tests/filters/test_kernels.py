"""The compiled particle kernels (:mod:`filters.kernels`) against the numpy reference:
each kernel against the numpy expressions it replaces on random inputs, the exactness of
its pruning, independence of the particle blocking (so of the thread count), and whole
seeded episodes of every particle-filter configuration run on both backends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from filters import FastSLAM1, FastSLAM2, kernels
from filters.association import max_likelihood
from filters.existence import Existence
from filters.landmark_ekf import RangeBearingEKF
from filters.landmark_store import DenseStore, TreeStore
from filters.slot_bounds import SlotBounds
from uhs_gym.models.sensor import inverse_observe
from uhs_lab import make_slam_env, run_episode

R = np.diag([0.1**2, math.radians(2.0) ** 2])
LOG_DET_R = math.log(np.linalg.det(R))
LOG_P0 = -0.5 * (9.21 + math.log(np.linalg.det(2 * R))) - math.log(2 * math.pi)


def _scene(rng, n=300, k=40, pose_cov=False, z=(20.0, 0.4)):
    """Particles around the origin and ``k`` candidate landmarks per particle, a few
    near the point the observation ``z`` points at (so some are chosen), the rest spread
    over 60 m; some inactive or used."""
    poses = np.column_stack([rng.normal(0, 0.5, n), rng.normal(0, 0.5, n),
                             rng.normal(0, 0.05, n)])
    target = inverse_observe(np.zeros(3), np.array(z))
    # a slot holds one landmark, spread over the particles
    means = rng.uniform(-60, 60, (k, 1, 2)) + rng.normal(0, 0.5, (k, n, 2))
    near = rng.choice(k, 6, replace=False)
    means[near] = target + rng.normal(0, 1.0, (6, 1, 2)) + rng.normal(0, 1.5, (6, n, 2))
    a = rng.normal(0, 0.3, (k, n, 2, 2))
    covs = a @ np.swapaxes(a, -1, -2) + 0.01 * np.eye(2)
    active = rng.random((k, n)) > 0.1
    used = np.zeros((k + 3, n), dtype=bool)
    used[:k] = rng.random((k, n)) < 0.05
    pc = None
    if pose_cov:
        b = rng.normal(0, 0.05, (n, 3, 3))
        pc = b @ np.swapaxes(b, -1, -2)
    return poses, pc, means, covs, active, used, np.array(z)


def _numpy_choice(poses, pc, means, covs, active, used, z, gate, nis=9.21):
    """The numpy reference (:meth:`FastSLAM._associate_numpy`): EKF likelihoods
    ``(N, K)``, closed candidates out, the rule, :func:`max_likelihood`."""
    m, s = np.swapaxes(means, 0, 1), np.swapaxes(covs, 0, 1)  # (N, K, ...)
    ekf = RangeBearingEKF(poses[:, None, :], m, s, z, R,
                          pose_cov=None if pc is None else pc[:, None])
    ll = ekf.loglik()
    if gate:
        ll[~(ekf.mahalanobis2() <= nis)] = -np.inf
    k = means.shape[0]
    ll[~active.T | used[:k].T | ~np.isfinite(ll)] = -np.inf
    if gate:
        choice, logw = max_likelihood(ll, -np.inf)
        none = ~np.isfinite(ll).any(axis=1)
        choice[none], logw[none] = k, LOG_P0
    else:
        choice, logw = max_likelihood(ll, LOG_P0)
    return np.where(choice == k, -1, choice), logw


def _slot_traces(covs, active):
    """Each slot's largest active covariance trace (``-inf`` where none is active)."""
    return np.where(active, covs[..., 0, 0] + covs[..., 1, 1], -np.inf).max(axis=1)


def _kernel_choice(poses, pc, means, covs, active, used, z, gate, js=None, prune=True,
                   ring=True):
    k = means.shape[0]
    js = np.arange(k) if js is None else js
    limit = kernels.prune_limit(LOG_P0, 9.21, gate, LOG_DET_R)
    return kernels.ml_choose(z, poses, pc, means, covs, active, used, np.arange(k), js, R,
                             math.inf, LOG_P0, 9.21, gate, limit, prune,
                             slot_trace=_slot_traces(covs, active) if ring else None)


@pytest.mark.parametrize("pose_cov", [False, True], ids=["fastslam1", "fastslam2"])
@pytest.mark.parametrize("gate", [False, True], ids=["likelihood", "gate"])
def test_ml_choose_is_the_ekf_maximum_likelihood(gate, pose_cov):
    """The kernel's choice is numpy's argmax over the EKF log-likelihoods (with the
    pose covariance for FastSLAM 2.0, the rule, closed candidates): the same choice for
    every particle, the same log-likelihood to rounding (numpy's SIMD log and atan2
    differ from the C library's in the last bit) — with and without its pruning."""
    rng = np.random.default_rng(3)
    scene = _scene(rng, pose_cov=pose_cov)
    ref_choice, ref_logw = _numpy_choice(*scene, gate)
    assert (ref_choice >= 0).sum() > 50 and (ref_choice < 0).sum() > 5  # both outcomes
    unpruned = _kernel_choice(*scene, gate, prune=False)
    for prune, ring in ((True, True), (True, False), (False, False)):
        choice, logw = _kernel_choice(*scene, gate, prune=prune, ring=ring)
        np.testing.assert_array_equal(choice, ref_choice)
        np.testing.assert_allclose(logw, ref_logw, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(logw, unpruned[1])  # the pruning: bit for bit


def test_the_range_ring_prunes_only_certain_losers():
    """The ring of ranges (a slot's largest trace bounds every particle's ``S_rr``):
    the choice with it is the unpruned one bit for bit, and a ring from traces too
    small (a wrong bound) changes it — so the ring does prune, and the test can fail."""
    rng = np.random.default_rng(9)
    poses, pc, means, covs, active, used, z = _scene(rng, pose_cov=True)
    full = _kernel_choice(poses, pc, means, covs, active, used, z, False, prune=False)
    ringed = _kernel_choice(poses, pc, means, covs, active, used, z, False)
    for a, b in zip(ringed, full, strict=True):
        np.testing.assert_array_equal(a, b)
    limit = kernels.prune_limit(LOG_P0, 9.21, False, LOG_DET_R)
    wrong = kernels.ml_choose(z, poses, pc, means, covs, active, used,
                              np.arange(means.shape[0]), np.arange(means.shape[0]), R,
                              math.inf, LOG_P0, 9.21, False, limit, True,
                              slot_trace=np.full(means.shape[0], -0.9 * R[0, 0]))
    assert not np.array_equal(wrong[0], full[0])  # the test can fail


@pytest.mark.parametrize("pose_cov", [False, True], ids=["fastslam1", "fastslam2"])
@pytest.mark.parametrize("gate", [False, True], ids=["likelihood", "gate"])
def test_slot_bounds_drop_only_certain_losers(gate, pose_cov):
    """The slots' bounds (boxes and largest traces over the particles) drop slots —
    many of the far ones — and never one that changes any particle's choice."""
    rng = np.random.default_rng(4)
    scene = _scene(rng, k=120, pose_cov=pose_cov)
    poses, pc, means, covs, active, used, z = scene
    store = DenseStore(poses.shape[0], capacity=means.shape[0])
    k = means.shape[0]
    store.set_slots(np.arange(k), means=means, covs=covs, active=active)
    bounds = SlotBounds()
    bounds.refresh(store, np.arange(k))
    js = kernels.slot_candidates(z, poses, pc, bounds.lo, bounds.hi, bounds.trace, R,
                                 kernels.prune_limit(LOG_P0, 9.21, gate, LOG_DET_R))
    assert 0 < js.size < k // 2
    full = _kernel_choice(*scene, gate)
    few = _kernel_choice(*scene, gate, js=js)
    np.testing.assert_array_equal(few[0], full[0])
    np.testing.assert_array_equal(few[1], full[1])


def test_ml_choose_does_not_depend_on_the_particle_blocks():
    """The parallel build splits particles into blocks, one per thread: any blocking
    gives the same result bit for bit, so the thread count does not matter."""
    rng = np.random.default_rng(5)
    poses, pc, means, covs, active, used, z = _scene(rng, n=1000, pose_cov=True)
    limit = kernels.prune_limit(LOG_P0, 9.21, False, LOG_DET_R)
    out = []
    for fn, block in ((kernels.ml_choose_serial, 1000), (kernels.ml_choose_parallel, 256),
                      (kernels.ml_choose_parallel, 77)):
        choice, logw = np.empty(1000, dtype=np.int64), np.empty(1000)
        fn(z[0], z[1], poses, pc, True, means, covs, active, used,
           np.arange(means.shape[0]), np.arange(means.shape[0]),
           _slot_traces(covs, active), R[0, 0], R[0, 1],
           R[1, 1], math.inf, LOG_P0, 9.21, False, limit, True, block, choice, logw)
        out.append((choice, logw))
    assert (out[0][0] >= 0).any()
    for got in out[1:]:
        for a, b in zip(got, out[0], strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("store_cls", [DenseStore, TreeStore])
def test_merge_is_the_numpy_merge(store_cls):
    """The compiled duplicate merge removes the same landmarks as the numpy one on a
    map with duplicates planted (a second copy of a landmark near the first, younger)."""
    rng = np.random.default_rng(6)
    n, c, k = 200, 60, 12
    poses = np.column_stack([rng.normal(0, 0.3, (n, 2)), rng.normal(0, 0.05, n)])
    means = rng.uniform(-40, 40, (c, n, 2))
    twins = rng.choice(c, 15, replace=False)
    means[twins[5:]] = means[twins[:10]] + rng.normal(0, 0.3, (10, n, 2))
    a = rng.normal(0, 0.2, (c, n, 2, 2))
    covs = a @ np.swapaxes(a, -1, -2) + 0.01 * np.eye(2)
    active = rng.random((c, n)) > 0.1
    labels = np.broadcast_to(np.arange(c)[:, None], (c, n)).copy()
    touched = np.column_stack([rng.permutation(np.r_[twins, np.arange(c)])[:k]
                               for _ in range(n)]).T  # (N, k), distinct per particle
    touched[:, :5] = twins[:5]
    removed = []
    for compiled in (False, True):
        store = store_cls(n)
        store.ensure(c - 1)
        store.set_slots(np.arange(c), means=means, covs=covs, active=active, labels=labels)
        bounds = SlotBounds()
        bounds.refresh(store, np.arange(c))
        Existence(merge_nis=4.0).merge_duplicates(store, c, poses, touched, R,
                                                  bounds=bounds, compiled=compiled)
        removed.append(active & ~store.get_slots(np.arange(c)).active)
    assert removed[0].sum() > 100  # the planted duplicates go
    np.testing.assert_array_equal(removed[1], removed[0])


@pytest.mark.parametrize("model,steer", [("carlike", 0.2), ("carlike", 1.5),
                                          ("unicycle", 0.3)])
def test_proposal_prediction_is_the_numpy_one(model, steer):
    """``motion`` and ``sym(F_x P F_x^T + F_u Q F_u^T)`` from
    :func:`~uhs_gym.models.vehicle.motion_jacobians`, steering inside and beyond the
    limit."""
    from dataclasses import replace

    from uhs_gym.models.vehicle import VehicleParams, motion, motion_jacobians
    vehicle = replace(VehicleParams(), model=model)
    rng = np.random.default_rng(4)
    n = 257
    poses = np.column_stack([rng.normal(0, 5, n), rng.normal(0, 5, n),
                             rng.uniform(-np.pi, np.pi, n)])
    b = rng.normal(0, 0.1, (n, 3, 3))
    pc = b @ np.swapaxes(b, -1, -2)
    q = np.array([[0.09, 0.002], [0.002, 0.0012]])
    u = np.array([2.5, steer])
    got_p, got_c = kernels.predict_proposal(poses, pc, u, 0.025, vehicle, q)
    fx, fu = motion_jacobians(poses, u, 0.025, vehicle)
    ref_c = fx @ pc @ np.swapaxes(fx, -1, -2) + fu @ q @ np.swapaxes(fu, -1, -2)
    ref_c = 0.5 * (ref_c + np.swapaxes(ref_c, -1, -2))
    np.testing.assert_allclose(got_p, motion(poses, u, 0.025, vehicle), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_c, ref_c, rtol=1e-12, atol=1e-15)
    assert np.array_equal(got_c, np.swapaxes(got_c, -1, -2))


def test_proposal_scan_is_the_sequential_ekf():
    """FastSLAM 2.0's known-id scan: per observation ``log N(nu; 0, S)`` with the pose
    term, then :meth:`RangeBearingEKF.condition_pose`, the next observation seeing the
    conditioned proposal; ``log_p0`` for new landmarks."""
    rng = np.random.default_rng(5)
    poses, pc, means, covs, active, _, _ = _scene(rng, n=200, k=6, pose_cov=True)
    store = DenseStore(200, capacity=6)
    store.set_slots(np.arange(6), means=means, covs=covs, active=active)
    z = np.array([[20.0, 0.4], [35.0, -1.0], [12.0, 2.5]])
    slots = np.array([4, 0, 2])
    is_new = ~active[slots]
    kp, kc = poses.copy(), pc.copy()
    add, innov = kernels.weigh_propose(z, slots, is_new, store.data, kp, kc, R, LOG_P0)
    rp, rc, total = poses.copy(), pc.copy(), np.zeros(200)
    for k, s in enumerate(slots):
        old = ~is_new[k]
        ekf = RangeBearingEKF(rp[old], means[s, old], covs[s, old], z[k], R,
                              pose_cov=rc[old])
        total[old] += ekf.loglik()
        total[~old] += LOG_P0
        np.testing.assert_allclose(innov[:, k, old].T, np.column_stack(
            [ekf.nu0, ekf.nu1, ekf.s00, ekf.s01, ekf.s11]), rtol=1e-12, atol=1e-12)
        rp[old], rc[old] = ekf.condition_pose(rp[old])
    np.testing.assert_allclose(add, total, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(kp, rp, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kc, rc, rtol=0, atol=1e-15)
    # and the ML association's one-observation step, on a particle-major block
    rows = np.flatnonzero(active[1])
    cp, cc = poses.copy(), pc.copy()
    lm = store.get_all(6)
    kernels.condition_rows(z[0], rows, np.full(200, 1), lm.means, lm.covs, cp, cc, R)
    ekf = RangeBearingEKF(poses[rows], means[1, rows], covs[1, rows], z[0], R,
                          pose_cov=pc[rows])
    ref_p, ref_c = ekf.condition_pose(poses[rows].copy())
    np.testing.assert_allclose(cp[rows], ref_p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cc[rows], ref_c, rtol=0, atol=1e-15)
    others = np.setdiff1d(np.arange(200), rows)
    assert np.array_equal(cp[others], poses[others])


def test_proposal_draw_is_the_numpy_draw():
    from filters.pose_draw import draw_poses
    rng = np.random.default_rng(6)
    poses, pc, *_ = _scene(rng, n=300, k=6, pose_cov=True)
    pc[:50, 2, :] = pc[:50, :, 2] = 0.0  # singular ones
    eps = rng.standard_normal((300, 3))
    ref = draw_poses(poses, pc, eps)
    got, gc = poses.copy(), pc.copy()
    kernels.draw_poses(got, gc, eps)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
    assert not gc.any()


@pytest.mark.parametrize("store", ["dense", "tree"])
@pytest.mark.parametrize("cls", [FastSLAM1, FastSLAM2])
def test_scans_without_known_observations_on_both_backends(cls, store):
    """An empty scan, a scan of rejected ids and a real one give the same filter on
    both backends and stores (the compiled tree once failed on an empty scan)."""
    out = []
    for backend in ("numba", "numpy"):
        f = cls(n_particles=20, store=store, backend=backend)
        f.reset(np.zeros(3), np.zeros((3, 3)), seed=3)
        for z, ids in ((np.zeros((0, 2)), np.zeros(0, dtype=int)),
                       (np.array([[5.0, 0.1]]), np.array([-1])),
                       (np.array([[5.0, 0.1], [7.0, -0.4]]), np.array([3, 8]))):
            f.predict(np.array([1.0, 0.05]), 0.1)
            f.update(z, ids)
        b = f.belief()
        out.append((b.pose_mean, b.landmark_means))
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=0, atol=1e-12)


def test_backend_is_checked():
    with pytest.raises(ValueError, match="backend must be one of"):
        FastSLAM1(backend="cuda")
    assert FastSLAM2(backend="numpy").backend == "numpy"


def _episode(name, backend, steps=160, **options):
    """A seeded corridor episode (200 landmarks, 30 particles) on one backend: its
    estimates, final belief and counters."""
    known = options.pop("known", False)
    fo = dict(options)
    if name in ("hybrid", "uhs"):
        fo["local_options"] = {"backend": backend}
    else:
        fo["backend"] = backend
    env = make_slam_env("corridor", filter=name, n_particles=30, expose_ids=known,
                        scenario_kwargs={"n_landmarks": 200}, filter_options=fo)
    res = run_episode(env, seed=11, max_steps=steps)
    filt = env.filter
    env.close()
    return res, env.belief, dict(getattr(filt, "counters", {}))


CONFIGS = [
    *[(name, dict(association="ml", store=store, new_landmark=rule))
      for name in ("fastslam1", "fastslam2") for store in ("dense", "tree")
      for rule in ("likelihood", "gate")],
    *[(name, dict(known=True, store=store))
      for name in ("fastslam1", "fastslam2") for store in ("dense", "tree")],
    ("hybrid", dict(association="nn")),
    ("uhs", dict(association="nn")),
]


@pytest.mark.parametrize("name,options", CONFIGS,
                         ids=[f"{n}-" + "-".join(f"{v}" for v in o.values())
                              for n, o in CONFIGS])
def test_backends_give_the_same_episode(name, options):
    """Every particle-filter configuration (FastSLAM 1.0/2.0 x known/ML x dense/tree x
    both new-landmark rules, HybridSLAM, Unscented HybridSLAM) runs the same seeded
    episode on both backends: the same associations and map sizes, estimates and
    weights equal to 1e-9 (the kernels' log and atan2 are the C library's, numpy's are
    SIMD: the last bit differs)."""
    ref, ref_belief, ref_counts = _episode(name, "numpy", **dict(options))
    got, got_belief, got_counts = _episode(name, "numba", **dict(options))
    assert got_counts.keys() == ref_counts.keys()
    for key, value in ref_counts.items():  # counts equal, sums (fusion NIS) to rounding
        assert got_counts[key] == pytest.approx(value, rel=1e-9, abs=0), key
        if isinstance(value, (int, np.integer)):
            assert got_counts[key] == value, key
    np.testing.assert_array_equal(got.steps["n_landmarks"], ref.steps["n_landmarks"])
    np.testing.assert_allclose(got.steps["est_pose"], ref.steps["est_pose"], atol=1e-9,
                               rtol=0)
    np.testing.assert_allclose(got_belief.landmark_means, ref_belief.landmark_means,
                               atol=1e-9, rtol=0)
    if ref_belief.particle_weights is not None:
        np.testing.assert_allclose(got_belief.particle_weights, ref_belief.particle_weights,
                                   atol=1e-9, rtol=1e-9)
