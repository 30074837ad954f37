"""07 — Where the double loop's consistency goes (thesis §5.4.2.2)
===============================================================

Replays the report's ``double_loop`` configurations (exactly its run specs: the same
options and seeds) and measures, against the simulator's truth:

* the pose NEES by lap (3 dof; position 2 dof and heading 1 dof apart), the position
  RMSE and the filter's own position sigma by lap;
* for the hybrids, every submap at its fusion: the local Gaussian (moment-matched from
  the particles) against the true pose and landmarks relative to the submap's true
  origin (NEES per dof), and the global map just before the fusion;
* the global map every 80 steps (the hybrids: before each fusion): its joint NEES per
  dof, the share of landmarks inside their own 2-sigma ellipse (the marginals), and the
  NEES (2 dof) of the map's mean offset — the direction along which the whole map and
  the robot are shifted together, which re-observation cannot correct.

``--as-filter hybrid`` runs HybridSLAM with UHS's specification (the experiment has no
HybridSLAM run). A UHS run costs about 10 CPU-seconds. Run from the project root::

    python examples/07_double_loop_consistency.py --label uhs/500 --seeds 0-9
    python examples/07_double_loop_consistency.py --label uhs/500 --as-filter hybrid
    python examples/07_double_loop_consistency.py --label ekf --seeds 0-9
    python examples/07_double_loop_consistency.py --seeds 0-29 --jobs 2 \
        --option submap_steps=240 --option min_ess=0      # a schedule of the sweep
    python examples/07_double_loop_consistency.py --seeds 0-29 --jobs 2 --oracle

With a hybrid it also prints, per lap, each submap's rigid-offset NEES at export (3 dof:
:func:`uhs_lab.fusion_diagnostics.rigid_offset_nees`) and the jump of the global pose
NEES at each fusion.

.. image:: ../../examples/results/thesis_ch5/double_loop_time.png
   :alt: double_loop_time.png
"""

# sphinx_gallery_thumbnail_path = "../examples/results/thesis_ch5/double_loop_time.png"

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2
from threadpoolctl import threadpool_limits

from uhs_gym import make_scenario
from uhs_gym.geometry import compose_point, compose_pose, inverse_pose, wrap_angle
from uhs_lab import run_episode
from uhs_lab.experiments import EXPERIMENTS
from uhs_lab.experiments.runner import build_env
from uhs_lab.fusion_diagnostics import record_fusions

SNAPSHOT_STEPS = 80  #: the Gaussian filters' map is looked at every this many steps
LAPS = 2


@dataclass(frozen=True)
class MapCheck:
    """The global map at one time: ``t`` [s], joint NEES and its dof, the share of
    landmarks inside their 2-sigma ellipse, the mean offset's NEES (2 dof)."""

    t: float
    nees: float
    dof: int
    inside_2sigma: float
    offset_nees: float


@dataclass(frozen=True)
class RunCheck:
    """One run: per-step pose errors and covariances, the map checks, and (hybrids)
    each submap's local NEES and dof at its fusion, with the fusion times [s]."""

    label: str
    seed: int
    time: np.ndarray
    error: np.ndarray  # (T, 3) estimate - truth, heading wrapped [m, m, rad]
    pose_cov: np.ndarray  # (T, 3, 3)
    maps: list[MapCheck]
    local_time: np.ndarray
    local_nees: np.ndarray
    local_dof: np.ndarray
    local_pose_nees: np.ndarray
    fusions: list = dataclasses.field(default_factory=list)  # FusionRecord per fusion


def map_check(t: float, x: np.ndarray, cov: np.ndarray, ids: np.ndarray,
              truth: np.ndarray) -> MapCheck | None:
    """:class:`MapCheck` of landmark means ``x (2M,)`` with covariance ``cov (2M, 2M)``
    and ids ``ids (M,)`` (rows of ``truth (L, 2)``); ``None`` for an empty map."""
    m = len(ids)
    if m == 0:
        return None
    err = x - truth[np.asarray(ids, dtype=int)].ravel()
    d = err.reshape(m, 2)
    blocks = cov.reshape(m, 2, m, 2)[np.arange(m), :, np.arange(m), :]
    per = np.einsum("mi,mij,mj->m", d, np.linalg.inv(blocks), d)
    avg = np.kron(np.full((1, m), 1.0 / m), np.eye(2))
    off, off_cov = avg @ err, avg @ cov @ avg.T
    return MapCheck(t, float(err @ np.linalg.solve(cov, err)), 2 * m,
                    float(np.mean(per <= chi2.ppf(0.95, 2))),
                    float(off @ np.linalg.solve(off_cov, off)))


def double_loop_run(label: str, seed: int, as_filter: str | None = None,
                    max_steps: int | None = None, options: dict | None = None,
                    oracle: bool = False) -> RunCheck:
    """Replay the ``double_loop`` configuration ``label`` at ``seed`` (with
    ``as_filter``: that filter in its place; ``options`` added to its filter options;
    ``oracle``: the hybrids fuse at the true state), recording what :class:`RunCheck`
    holds."""
    exp = EXPERIMENTS["double_loop"]
    all_specs = exp.specs(exp.runs, "full")
    specs = [s for s in all_specs if s.label == label and s.seed == seed]
    if not specs:
        labels = sorted({s.label for s in all_specs if s.filter != "isam2"})
        raise ValueError(f"label and seed must name a filter run of double_loop (labels "
                         f"{labels}, seeds 0-{exp.runs - 1}), got {label!r}, {seed}")
    spec = specs[0]
    if as_filter is not None:
        if as_filter not in ("hybrid", "uhs") or spec.filter not in ("hybrid", "uhs"):
            raise ValueError(f"as_filter must be 'hybrid' or 'uhs', in place of a hybrid "
                             f"run; got {as_filter!r} for {label!r}")
        spec = dataclasses.replace(spec, filter=as_filter)
    if max_steps is not None:
        spec = dataclasses.replace(spec, max_steps=max_steps)
    truth = make_scenario(spec.scenario, seed=0).landmarks
    env = build_env(spec, filter_options=options)
    filt = env.filter
    records = record_fusions(env, oracle=oracle) if hasattr(filt, "fuse") else []
    maps: list[MapCheck] = []
    local: list[tuple] = []  # (time, local state, covariance, labels)
    hybrid = hasattr(filt, "fuse")
    if hybrid:
        fuse = filt.fuse

        def recording_fuse():
            x_l, p_l, labels = filt.local.posterior_gaussian()
            g = filt.global_
            local.append((filt.time, x_l, p_l, labels))
            check = map_check(filt.time, g.x[3:], g.P[3:, 3:], g.ids, truth)
            if check is not None:
                maps.append(check)
            return fuse()

        filt.fuse = recording_fuse
    else:
        predict, count = filt.predict, [0]

        def recording_predict(u, dt):
            count[0] += 1
            if count[0] % SNAPSHOT_STEPS == 0:  # the map after count - 1 steps
                check = map_check((count[0] - 1) * dt, filt.x[3:], filt.P[3:, 3:],
                                  filt.ids, truth)
                if check is not None:
                    maps.append(check)
            return predict(u, dt)

        filt.predict = recording_predict
    with threadpool_limits(1):
        rec = run_episode(env, seed=spec.seed, max_steps=spec.max_steps)
    env.close()
    arr = rec.arrays(("time", "true_pose", "est_pose", "pose_cov"))
    t, true = arr["time"], arr["true_pose"]
    err = arr["est_pose"] - true
    err[:, 2] = wrap_angle(err[:, 2])
    # each submap against the truth relative to its true origin (the local filter
    # starts certain at its origin, so its estimate is of the relative quantities)
    lt, ln, ld, lp = [], [], [], []
    start = 0.0
    for end, x_l, p_l, labels in local:
        o = true[int(np.argmin(np.abs(t - start)))]
        e = true[int(np.argmin(np.abs(t - end)))]
        inv = inverse_pose(o)
        rel = [compose_pose(inv, e)]
        if len(labels):
            rel.append(compose_point(inv[None], truth[labels.astype(int)]).ravel())
        d = x_l - np.concatenate(rel)
        d[2] = wrap_angle(d[2])
        lt.append(end)
        ln.append(float(d @ np.linalg.solve(p_l, d)))
        ld.append(len(d))
        lp.append(float(d[:3] @ np.linalg.solve(p_l[:3, :3], d[:3])))
        start = end
    return RunCheck(label if as_filter is None else f"{as_filter} ({label}'s spec)", seed,
                    t, err, arr["pose_cov"], maps, np.array(lt), np.array(ln),
                    np.array(ld, dtype=int), np.array(lp), records)


def summarise(runs: list[RunCheck]) -> list[str]:
    """The table lines the command prints: by lap, over the runs."""
    n = len(runs)
    steps = min(len(r.time) for r in runs)
    lap = steps // LAPS
    first = 20  # the first steps' covariance is (near) zero
    e = np.stack([r.error[:steps] for r in runs])
    p = np.stack([r.pose_cov[:steps] for r in runs])
    e, p = e[:, first:], p[:, first:]
    lines = [f"{runs[0].label}: {n} seeds, {steps} steps, lap {LAPS} from step {lap}"]
    parts = {"pose (3 dof)": (slice(0, 3), 3), "position (2 dof)": (slice(0, 2), 2),
             "heading (1 dof)": (slice(2, 3), 1)}
    halves = {"lap 1": slice(0, lap - first), "lap 2": slice(lap - first, None)}
    for name, (sl, dof) in parts.items():
        ee, pp = e[..., sl], p[..., sl, sl]
        nees = np.einsum("sti,stij,stj->st", ee, np.linalg.inv(pp), ee).mean(axis=0)
        lo, hi = chi2.ppf(0.025, n * dof) / n, chi2.ppf(0.975, n * dof) / n
        cells = []
        for half, hs in halves.items():
            v = nees[hs]
            cells.append(f"{half} mean {v.mean():.2f}, in its {n}-run band "
                         f"{np.mean((v >= lo) & (v <= hi)) * 100:.0f} % (above "
                         f"{np.mean(v > hi) * 100:.0f} %)")
        lines.append(f"  average NEES, {name}: " + "; ".join(cells))
    pos = np.sum(e[..., :2] ** 2, axis=-1)
    var = p[..., 0, 0] + p[..., 1, 1]
    lines.append("  position RMSE / filter's sigma: " + "; ".join(
        f"{half} {np.sqrt(pos[:, hs].mean()):.3f} / {np.sqrt(var[:, hs].mean()):.3f} m"
        for half, hs in halves.items()))
    if any(len(r.local_time) for r in runs):
        t_half = runs[0].time[lap]
        for half, sel in (("lap 1", lambda x: x <= t_half), ("lap 2", lambda x: x > t_half)):
            m = [sel(r.local_time) for r in runs]
            nees = np.concatenate([r.local_nees[k] for r, k in zip(runs, m, strict=True)])
            dof = np.concatenate([r.local_dof[k] for r, k in zip(runs, m, strict=True)])
            pose = np.concatenate([r.local_pose_nees[k] for r, k in zip(runs, m, strict=True)])
            lines.append(f"  submaps at fusion, {half}: {len(nees)}, local NEES per dof "
                         f"{nees.sum() / dof.sum():.2f}, local pose NEES mean {pose.mean():.2f}"
                         f" (3 dof)")
    if any(r.fusions for r in runs):
        t_half = runs[0].time[lap]
        bound = chi2.ppf(0.999, 3)
        for half, sel in (("lap 1", lambda x: x <= t_half), ("lap 2", lambda x: x > t_half)):
            recs = [f for r in runs for f in r.fusions if sel(f.time)]
            off = np.array([f.offset_nees for f in recs])
            jump = np.array([f.jump for f in recs])
            lines.append(f"  fusions, {half}: {len(recs)}, submap rigid-offset NEES mean "
                         f"{off.mean():.2f} (3 dof), above chi2_3(0.999) "
                         f"{np.mean(off > bound) * 100:.1f} %; global pose NEES jump at "
                         f"fusion mean {jump.mean():+.2f}, median {np.median(jump):+.2f}")
    t_end = max(r.time[-1] for r in runs)
    rows = []
    for k in range(10):
        sel = [m for r in runs for m in r.maps if k * t_end / 10 < m.t <= (k + 1) * t_end / 10]
        if sel:
            per_dof = sum(m.nees for m in sel) / sum(m.dof for m in sel)
            rows.append(f"{(k + 1) * 10:3d} %: NEES/dof {per_dof:.2f}, "
                        f"inside 2 sigma {np.mean([m.inside_2sigma for m in sel]) * 100:.0f} %, "
                        f"mean-offset NEES {np.mean([m.offset_nees for m in sel]):.2f}")
    lines.append("  global map by tenth of the run (mean-offset NEES: 2 dof):")
    lines += [f"    {row}" for row in rows]
    return lines


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def main(argv=None) -> list[str]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--label", default="uhs/500", help="a configuration of double_loop")
    ap.add_argument("--seeds", default="0-9", help="seeds, e.g. 0-9 or 0,3,5")
    ap.add_argument("--as-filter", default=None, choices=("hybrid", "uhs"),
                    help="run this hybrid with the label's specification")
    ap.add_argument("--max-steps", type=int, default=None, help="cut each run short")
    ap.add_argument("--option", action="append", default=[], metavar="KEY=JSON",
                    help='a filter option added to the spec\'s, e.g. submap_steps=240 or '
                         'gate_failure=\'"fuse"\' (repeatable)')
    ap.add_argument("--oracle", action="store_true",
                    help="hybrids: fuse with Jacobians / sigma points at the true state")
    ap.add_argument("--jobs", type=int, default=1, help="processes, one seed each")
    args = ap.parse_args(argv)
    try:
        seeds = _seeds(args.seeds)
    except ValueError:
        ap.error(f"--seeds must be integers and ranges like 0-9, got {args.seeds!r}")
    options = {}
    for text in args.option:
        key, sep, value = text.partition("=")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            sep = ""
        if not sep or not key:
            ap.error(f"--option must be KEY=JSON, e.g. submap_steps=240, got {text!r}")
    job = functools.partial(double_loop_run, args.label, as_filter=args.as_filter,
                            max_steps=args.max_steps, options=options or None,
                            oracle=args.oracle)
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            runs = list(pool.map(job, seeds))
    else:
        runs = [job(s) for s in seeds]
    lines = summarise(runs)
    print("\n".join(lines), flush=True)
    return lines


if __name__ == "__main__":
    main()
