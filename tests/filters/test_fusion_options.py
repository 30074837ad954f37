"""The fusion remedies of #43 against mathematics: gate failures fused or inflated
(never new landmarks), the consistent linearisation point annihilating a global
rotation, the whole-spread export correction, and heading-bounded submaps."""

from __future__ import annotations

import numpy as np
import pytest

from filters import UnscentedHybridSLAM, make
from filters.fusion import (
    LinearFusion,
    UnscentedFusion,
    consistent_point,
    fuse_submap,
    select_submap,
)
from filters.moments import moment_match
from filters.sigma_points import MerweScaled
from tests.filters.test_hybrid import _linear_case
from uhs_gym.geometry import compose_point, inverse_pose


def _off_by(rng, metres):
    """The linear case with l_0 (id 10) ``metres`` off its global landmark."""
    x_g, P_g, ids_g, x_l, P_l, ids_l = _linear_case(rng)
    P_g[3:, 3:] = np.eye(4) * 0.01
    P_g[:3, 3:] = P_g[3:, :3] = 0.0
    x_l[3:5] += metres
    return x_g, P_g, ids_g, x_l, P_l, ids_l


@pytest.mark.parametrize("form", ["linear", "unscented"])
def test_a_pair_over_the_gate_is_dropped_fused_or_inflated_never_new(form):
    rng = np.random.default_rng(1)
    case = _off_by(rng, 25.0)
    kw = dict(form=form, rule=MerweScaled(), gate=13.82)
    drop = fuse_submap(*case, **kw)
    fused = fuse_submap(*case, **kw, gate_failure="fuse")
    inflated = fuse_submap(*case, **kw, gate_failure="inflate")
    open_gate = fuse_submap(*case, **{**kw, "gate": 1e6})
    chi2 = drop.constraint_chi2[0]
    assert chi2 > 13.82 and drop.rejected == 1 and 10 not in drop.matched_ids.tolist()
    for res in (fused, inflated):
        assert res.rejected == 0 and res.forced_ids.tolist() == [10]
        assert 10 in res.matched_ids.tolist() and res.new == drop.new == 1
        assert res.ids.tolist() == [10, 20, 30]  # the pair keeps its landmark
    # "fuse" is the open gate's fusion, exactly
    np.testing.assert_allclose(fused.x, open_gate.x, atol=1e-12)
    np.testing.assert_allclose(fused.P, open_gate.P, atol=1e-12)
    # "inflate": the forced pair reads at the gate, so its move lies between none and
    # the full one, and the map keeps more uncertainty than under "fuse"
    move_full = np.linalg.norm(fused.x[3:5] - case[0][3:5])
    move_infl = np.linalg.norm(inflated.x[3:5] - case[0][3:5])
    assert 0.0 < move_infl < move_full
    assert np.trace(inflated.P[3:5, 3:5]) > np.trace(fused.P[3:5, 3:5])


def test_an_inflated_pair_alone_reads_exactly_at_the_gate():
    rng = np.random.default_rng(2)
    x_g, P_g, ids_g, x_l, P_l, ids_l = _off_by(rng, 25.0)
    keep = [0, 1, 2, 3, 4]  # only l_0 (id 10)
    x_l, P_l, ids_l = x_l[keep], P_l[np.ix_(keep, keep)], ids_l[:1]
    for gate in (5.0, 13.82, 40.0):
        res = fuse_submap(x_g, P_g, ids_g, x_l, P_l, ids_l, gate=gate,
                          gate_failure="inflate")
        assert res.constraint_chi2[0] > gate
        assert res.nis == pytest.approx(gate, rel=1e-9)
        # "fuse": the pair's own chi-square
        res = fuse_submap(x_g, P_g, ids_g, x_l, P_l, ids_l, gate=gate, gate_failure="fuse")
        assert res.nis == pytest.approx(res.constraint_chi2[0], rel=1e-9)


def test_bad_gate_failure_and_linearisation_are_refused():
    case = _off_by(np.random.default_rng(0), 0.0)
    with pytest.raises(ValueError, match="gate_failure must be one of"):
        fuse_submap(*case, gate_failure="ignore")
    with pytest.raises(ValueError, match="linearisation must be one of"):
        LinearFusion("truth")
    with pytest.raises(ValueError, match="gate_failure must be one of"):
        UnscentedHybridSLAM(gate_failure="never")
    with pytest.raises(ValueError, match="linearisation must be one of"):
        UnscentedHybridSLAM(linearisation="first")
    with pytest.raises(ValueError, match="max_heading_std"):
        UnscentedHybridSLAM(max_heading_std=-0.1)
    with pytest.raises(ValueError, match="spread_correction must be"):
        UnscentedHybridSLAM(spread_correction="landmarks")


def _rotation_direction(z, ng):
    """The stack's tangent of a rotation of the whole global estimate (x_o, m...)
    about the world origin: positions turn by 90°, the heading by 1; the local part
    (in x_o's frame) does not move."""
    v = np.zeros_like(z)
    v[0], v[1], v[2] = -z[1], z[0], 1.0
    for c in range(3, ng, 2):
        v[c], v[c + 1] = -z[c + 1], z[c]
    return v


def test_the_consistent_point_annihilates_a_global_rotation_the_estimate_does_not():
    rng = np.random.default_rng(3)
    x_g, P_g, ids_g, x_l, P_l, ids_l = _linear_case(rng)
    x_l[3:7] += 0.4  # innovations far from zero
    z = np.concatenate([x_g, x_l])
    ng, o = len(x_g), np.arange(3)
    pairs = [(3 + np.arange(2), ng + 3 + np.arange(2)), (5 + np.arange(2), ng + 5 + np.arange(2))]
    v = _rotation_direction(z, ng)
    # numerical derivative of the constraints along v at a point: what a Jacobian there
    # must reproduce
    def constraints(zz):
        return np.concatenate([zz[mc] - compose_point(zz[o], zz[lc]) for mc, lc in pairs])
    eps = 1e-6
    for name, point in (("estimate", z), ("consistent", consistent_point(z, o, pairs))):
        _, h = LinearFusion._constraint(z, o, pairs, point)
        fd = (constraints(point + eps * v) - constraints(point - eps * v)) / (2 * eps)
        np.testing.assert_allclose(h @ v, fd, atol=1e-6)  # the Jacobian is right there
        if name == "estimate":
            assert np.linalg.norm(h @ v) > 0.1  # spurious information on the rotation
        else:
            assert np.linalg.norm(h @ v) < 1e-9
            np.testing.assert_allclose(constraints(point), 0.0, atol=1e-12)
    # translations are annihilated at both points
    t = np.zeros_like(z)
    t[[0] + list(range(3, ng, 2))] = 1.0
    _, h = LinearFusion._constraint(z, o, pairs)
    np.testing.assert_allclose(h @ t, 0.0, atol=1e-12)


def test_the_consistent_linearisation_equals_the_estimate_when_the_constraints_hold():
    rng = np.random.default_rng(4)
    x_g, P_g, ids_g, x_l, P_l, ids_l = _linear_case(rng)
    P_g[2, 2] = 0.01  # an uncertain heading: the linearisation matters
    inv = inverse_pose(x_g[:3])
    x_l[3:5], x_l[5:7] = compose_point(inv, x_g[3:5]), compose_point(inv, x_g[5:7])
    rule = MerweScaled()
    for est, cons in ((LinearFusion(), LinearFusion("consistent")),
                      (UnscentedFusion(rule), UnscentedFusion(rule, "consistent"))):
        a = fuse_submap(x_g, P_g, ids_g, x_l, P_l, ids_l, form=est)
        b = fuse_submap(x_g, P_g, ids_g, x_l, P_l, ids_l, form=cons)
        np.testing.assert_allclose(a.x, b.x, atol=1e-9)
        np.testing.assert_allclose(a.P, b.P, atol=1e-9)
    # off the constraints they differ: the point is used
    x_l[3:5] += 0.5
    a = fuse_submap(x_g, P_g, ids_g, x_l, P_l, ids_l, form=LinearFusion())
    b = fuse_submap(x_g, P_g, ids_g, x_l, P_l, ids_l, form=LinearFusion("consistent"))
    assert np.abs(a.P - b.P).max() > 1e-6


def test_the_full_spread_correction_scales_the_whole_particle_spread():
    rng = np.random.default_rng(5)
    n, k = 40, 3
    poses = rng.normal(size=(n, 3)) * [1.0, 1.0, 0.1]
    w = rng.random(n)
    w /= w.sum()
    mu = rng.normal(size=(n, k, 2))
    sig = np.broadcast_to(np.eye(2) * 0.05, (n, k, 2, 2)).copy()
    pose_covs = np.zeros((n, 3, 3))
    mean_p = w @ poses
    args = (poses, pose_covs, w, mean_p, (mu, sig))
    _, c1 = moment_match(*args, factor=1.0)
    _, cp = moment_match(*args, factor=1.7, block="pose")
    _, cf = moment_match(*args, factor=1.7, block="full")
    # the spread, written out: sum_n w_n d_n d_n^T over (pose, landmarks)
    s = np.concatenate([poses, mu.reshape(n, 2 * k)], axis=1)
    d = s - w @ s
    spread = (d * w[:, None]).T @ d
    np.testing.assert_allclose(cf - c1, 0.7 * spread, atol=1e-12)
    np.testing.assert_allclose((cp - c1)[:3, :3], 0.7 * spread[:3, :3], atol=1e-12)
    np.testing.assert_allclose((cp - c1)[3:], 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="block must be"):
        moment_match(*args, block="landmarks")


def _run_hybrid(n_steps=400, **options):
    import gymnasium as gym

    import uhs_gym
    from filters import SLAMBelief

    env = gym.make("CarLikeSLAM-v0", scenario="loop")  # registered by importing uhs_gym
    w = SLAMBelief(env, make("uhs", n_particles=30, **options))
    w.reset(seed=0)
    infos = []
    for _ in range(n_steps):
        *_, info = w.step(np.zeros(2, np.float32))
        infos.append(info)
    assert uhs_gym.__name__
    return w, infos


def test_heading_bounded_submaps_end_sooner_than_the_schedule():
    w_fixed, _ = _run_hybrid()
    w_bound, _ = _run_hybrid(max_heading_std=1e-4)
    fixed = w_fixed.filter.counters["fusions"]
    bound = w_bound.filter.counters["fusions"]
    scans = w_bound.filter.counters["updates"]
    assert fixed < bound <= scans  # a bound this tight ends nearly every scan's submap


def test_forced_pairs_are_counted_and_listed_in_info():
    # a gate no pair passes: every revisited landmark is forced
    w, infos = _run_hybrid(n_steps=600, fusion_gate=1e-9, gate_failure="fuse")
    c = w.filter.counters
    assert c["fusion_forced"] > 0 and c["fusion_rejected"] == 0
    listed = sum(len(i["fusion"]["forced_ids"]) for i in infos if "fusion" in i)
    assert listed == c["fusion_forced"]
    w, _ = _run_hybrid(n_steps=600, fusion_gate=1e-9, gate_failure="drop")
    assert w.filter.counters["fusion_rejected"] > 0 and w.filter.counters["fusion_forced"] == 0


def test_known_ids_fuse_over_the_gate_by_default_associations_drop():
    from filters import HybridSLAM

    assert HybridSLAM().gate_failure == "fuse"
    assert UnscentedHybridSLAM(association="nn").gate_failure == "drop"
    assert UnscentedHybridSLAM(association="jcbb").gate_failure == "drop"
    assert HybridSLAM(gate_failure="drop").gate_failure == "drop"


class _Coin:
    """A stand-in generator whose ``random()`` always returns ``value``."""

    def __init__(self, value: float) -> None:
        self.value, self.calls = value, 0

    def random(self) -> float:
        self.calls += 1
        return self.value


def _drop_global(case, slot):
    """The case without global landmark ``slot`` (and its rows/columns)."""
    x_g, P_g, ids_g, x_l, P_l, ids_l = case
    keep = np.array([c for c in range(len(x_g)) if c < 3 or (c - 3) // 2 != slot])
    return x_g[keep], P_g[np.ix_(keep, keep)], np.delete(ids_g, slot), x_l, P_l, ids_l


def _drop_local(case, j):
    x_g, P_g, ids_g, x_l, P_l, ids_l = case
    keep = np.array([c for c in range(len(x_l)) if c < 3 or (c - 3) // 2 != j])
    return x_g, P_g, ids_g, x_l[keep], P_l[np.ix_(keep, keep)], np.delete(ids_l, j)


@pytest.mark.parametrize("form", ["linear", "unscented"])
def test_selecting_the_submaps_estimate_is_dropping_the_global_one_and_adding_it(form):
    """Chosen submap estimates: exactly the join of a global map that never had those
    landmarks (the submap's become new ones), reordered into their slots."""
    rng = np.random.default_rng(5)
    case = _linear_case(rng)
    kw = dict(form=form, rule=MerweScaled(), gate=1e6)
    sel = select_submap(*case, _Coin(0.0), **kw)
    assert sel.selected_ids.tolist() == [10, 20] and sel.fused == 2 and sel.nis == 0.0
    # the reference: no global landmarks at all, every local one new (ids 10, 20, 30)
    ref = fuse_submap(*_drop_global(_drop_global(case, 1), 0), **kw)
    assert ref.ids.tolist() == sel.ids.tolist() == [10, 20, 30]
    np.testing.assert_allclose(sel.x, ref.x, atol=1e-12)
    np.testing.assert_allclose(sel.P, ref.P, atol=1e-12)


@pytest.mark.parametrize("form", ["linear", "unscented"])
def test_keeping_the_global_estimate_ignores_the_submaps(form):
    """Kept global estimates: the join of a submap that never saw those landmarks."""
    rng = np.random.default_rng(6)
    case = _linear_case(rng)
    kw = dict(form=form, rule=MerweScaled(), gate=1e6)
    sel = select_submap(*case, _Coin(0.9), **kw)
    assert sel.selected_ids.tolist() == [] and sel.fused == 2
    ref = fuse_submap(*_drop_local(_drop_local(case, 1), 0), **kw)
    np.testing.assert_allclose(sel.x, ref.x, atol=1e-12)
    np.testing.assert_allclose(sel.P, ref.P, atol=1e-12)
    np.testing.assert_allclose(sel.x[3:7], case[0][3:7])  # the global means, untouched


def test_a_pair_over_the_gate_keeps_the_global_estimate_without_a_draw():
    rng = np.random.default_rng(1)
    case = _off_by(rng, 25.0)
    coin = _Coin(0.0)
    sel = select_submap(*case, coin, gate=13.82)
    assert sel.rejected == 1 and 10 not in sel.selected_ids.tolist()
    assert coin.calls == 1  # only the pair inside the gate drew
    np.testing.assert_allclose(sel.x[3:5], case[0][3:5])
    assert np.all(np.linalg.eigvalsh(sel.P) > -1e-9)


def test_the_hybrids_select_on_request_and_deterministically():
    def run():
        f = make("uhs", n_particles=20, submap_steps=4, loop_closure="select")
        f.reset(np.zeros(3), seed=3)
        for _ in range(6):
            for _ in range(4):
                f.predict(np.array([2.0, 0.05]), 0.025)
            f.update(np.array([[10.0, 0.2], [12.0, -0.3]]), ids=np.array([5, 6]))
        return f.belief()

    a, b = run(), run()
    np.testing.assert_array_equal(a.landmark_means, b.landmark_means)
    assert a.counters["fusions"] == 6 and 0 < a.counters["fusion_selected"] <= 10
    assert a.counters["fusion_nis_dof"] == 0
    with pytest.raises(ValueError, match="loop_closure"):
        make("hybrid", loop_closure="pick")
