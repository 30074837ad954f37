"""08 — What the §5.1.1 mixture does on the corridor (thesis §5.1.2)
=================================================================

Replays a ``nearby_landmarks`` configuration (its run spec: the same filter, options,
route and seeds; every filter told the true noise) over the first ``--steps`` steps
under five worlds (and, on request, a sixth):

* ``mixture``: the study's first edition's — its one-sided exponential + Gaussian
  mixture (``ONE_SIDED``) on the odometry and on the laser (the second edition's
  corridor runs the zero-mean mixture on the odometry only: ``mixture_symmetric``'s
  motion noise and a Gaussian laser);
* ``mixture_motion`` / ``mixture_laser``: the mixture on one of them, the env's default
  Gaussian on the other;
* ``same_covariance``: zero-mean Gaussian noise with the mixture's covariance on both
  (what separates ``mixture`` from it is the mixture's shape, not its size);
* ``default``: the env's default Gaussian noise;
* ``mixture_symmetric`` (not run unless named in ``--worlds``): the mixture on both with
  its exponential term given a random sign (zero mean; a wider covariance than the
  one-sided mixture's).

For each: the position and heading error at the last step against the truth, the
filter's own heading sigma and its pose NEES (3 dof) there, for the hybrids the share of
the submaps' landmark pairs that the fusion's gate refused over the run and their mean
steps per submap (a submap ends early when its local filter's effective sample size
falls below ``min_ess``), for the particle filters their median effective sample size,
and how often the mixture's odometry reports a steering angle more than 30° from the
true one (the car steers within 30°). A run of 2,500 steps of EKF-SLAM costs a few
CPU-seconds.

``--prior-heading-offset DEG`` starts the filter's prior that many degrees off the true
start heading (the truth is unchanged): whether the estimate can return to the truth,
i.e. whether the map's rotation about the start is observable at all.
``--stored-runs FOLDER`` instead reads the experiment's stored runs with traces there
(``examples/results/thesis_ch5``): per configuration and seed, the heading error at
step 10,000 (the first lanes), its median and 95th-percentile change after it, and the
particle filters' median effective sample size (held between scans).
``--filter-options JSON`` overrides the configuration's filter options (e.g. UHS's
``{"submap_steps": 1000000, "min_ess": 0}``: one submap, never fused — its local
FastSLAM 2.0 alone); ``--particles N`` overrides its particle count. Run from the
project root::

    python examples/08_corridor_noise.py --label known/ekf --seeds 0-9
    python examples/08_corridor_noise.py --label known/uhs/100 --seeds 0-4
    python examples/08_corridor_noise.py --label known/fastslam2/100 --seeds 0-4 \
        --worlds mixture --steps 4000 --prior-heading-offset 3
    python examples/08_corridor_noise.py --label known/uhs/100 --seeds 0-4 \
        --worlds mixture --steps 4000 --filter-options '{"submap_steps": 1000000, "min_ess": 0}'
    python examples/08_corridor_noise.py --label known/hybrid/100 --seeds 0-4 \
        --worlds mixture --steps 4000 --filter-options '{"local": "fastslam2"}'
    python examples/08_corridor_noise.py --stored-runs examples/results/thesis_ch5

.. image:: ../../examples/results/thesis_ch5/nearby_landmarks_time_known.png
   :alt: nearby_landmarks_time_known.png
"""

# sphinx_gallery_thumbnail_path = "../examples/results/thesis_ch5/nearby_landmarks_time_known.png"

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from uhs_gym.models.noise import Gaussian
from uhs_lab import run_episode
from uhs_lab.experiments import EXPERIMENTS
from uhs_lab.experiments.runner import build_env
from uhs_lab.experiments.store import ResultsStore
from uhs_lab.experiments.studies.options import ONE_SIDED, ONE_SIDED_R

WORLDS = ("mixture", "mixture_motion", "mixture_laser", "same_covariance", "default",
          "mixture_symmetric")
DEFAULT_WORLDS = WORLDS[:5]
STEER_LIMIT = math.radians(30.0)  #: the car's steering limit (VehicleParams.max_steer)


def world_noise(world: str) -> dict:
    """The env's noise keyword arguments of ``world`` (one of :data:`WORLDS`)."""
    motion, laser = ONE_SIDED.build(), ONE_SIDED_R.build()
    same = {"motion_noise": Gaussian(sigma=np.sqrt(np.diag(motion.cov))),
            "sensor_noise": Gaussian(sigma=np.sqrt(np.diag(laser.cov)))}
    table = {"mixture": {"motion_noise": motion, "sensor_noise": laser},
             "mixture_motion": {"motion_noise": motion},
             "mixture_laser": {"sensor_noise": laser},
             "same_covariance": same, "default": {},
             "mixture_symmetric": {"motion_noise": dataclasses.replace(motion, symmetric=True),
                                   "sensor_noise": dataclasses.replace(laser, symmetric=True)}}
    if world not in table:
        raise ValueError(f"world must be one of {list(WORLDS)}, got {world!r}")
    return table[world]


def steering_outlier_share(n: int = 1_000_000, seed: int = 0) -> float:
    """Share of odometry readings whose steering error (about its mean, which the
    filters are told) exceeds the car's 30° steering limit, under the one-sided mixture."""
    m = ONE_SIDED.build()
    err = m.sample(np.random.default_rng(seed), n)[:, 1] - m.mean[1]
    return float(np.mean(np.abs(err) > STEER_LIMIT))


@dataclasses.dataclass(frozen=True)
class Run:
    world: str
    seed: int
    position_error: float  # [m] at the last step
    heading_error: float  # [rad] at the last step, wrapped, signed (estimate - truth)
    heading_sigma: float  # [rad] the filter's own, at the last step
    steps: int
    pose_nees: float = math.nan  # the pose NEES (3 dof) at the last step
    fusion_rejected: float = math.nan  # hybrids: share of the submap pairs the fusion gate refused
    median_ess: float = math.nan  # particle filters: median ESS over the steps
    submap_steps: float = math.nan  # hybrids: mean steps per submap (a low ESS ends one early)


def corridor_run(label: str, seed: int, world: str, steps: int,
                 prior_heading_offset: float = 0.0, filter_options: dict | None = None,
                 n_particles: int | None = None) -> Run:
    """Replay ``nearby_landmarks``' configuration ``label`` at ``seed`` for ``steps``
    steps in ``world``, the filter's prior ``prior_heading_offset`` [rad] off the true
    start heading, ``filter_options`` overriding the configuration's and ``n_particles``
    its particle count (particle filters and hybrids)."""
    exp = EXPERIMENTS["nearby_landmarks"]
    specs = [s for s in exp.specs(exp.runs, "full") if s.label == label and s.seed == seed]
    if not specs:
        labels = sorted({s.label for s in exp.specs(exp.runs, "full")})
        raise ValueError(f"label and seed must name a run of nearby_landmarks (labels "
                         f"{labels}, seeds 0-{exp.runs - 1}), got {label!r}, {seed}")
    if not (isinstance(steps, int) and steps >= 2):
        raise ValueError(f"steps must be an integer >= 2, got {steps!r}")
    if not math.isfinite(prior_heading_offset):
        raise ValueError(f"prior_heading_offset must be finite, got {prior_heading_offset!r}")
    spec = specs[0]
    if n_particles is not None:
        if spec.n_particles is None:
            raise ValueError(f"n_particles applies to particle filters, not {label!r}")
        if isinstance(n_particles, bool) or not (isinstance(n_particles, int)
                                                 and n_particles >= 1):
            raise ValueError(f"n_particles must be an integer >= 1, got {n_particles!r}")
        spec = dataclasses.replace(spec, n_particles=n_particles)
    # the world's noise in place of the spec's (a world may leave one at the default)
    spec = dataclasses.replace(spec, motion_noise=None, sensor_noise=None)
    env = build_env(spec, filter_options=filter_options, **world_noise(world))
    if prior_heading_offset:
        _offset_prior(env.get_wrapper_attr("filter"), prior_heading_offset)
    try:
        rec = run_episode(env, seed=spec.seed, max_steps=steps)
    finally:
        env.close()
    st = rec.steps
    err = st["est_pose"][-1] - st["true_pose"][-1]
    s = rec.summary
    pairs = s.get("counter_fused", 0) + s.get("counter_fusion_rejected", 0)
    rejected = s["counter_fusion_rejected"] / pairs if pairs else math.nan
    # a hybrid's recorded ESS is its local filter's after a fusion's restart (N), so
    # its ESS shows in how soon its submaps end instead
    fusions = s.get("counter_fusions", 0)
    ess = st["ess"][np.isfinite(st["ess"])] if not fusions else np.empty(0)
    return Run(world, seed, float(np.hypot(err[0], err[1])),
               float(math.remainder(err[2], 2 * math.pi)),
               float(st["pose_std"][-1, 2]), len(st["time"]), float(st["nees"][-1]),
               float(rejected), float(np.median(ess)) if ess.size else math.nan,
               len(st["time"]) / fusions if fusions else math.nan)


def _offset_prior(slam_filter, offset: float) -> None:
    """Make ``slam_filter``'s resets start ``offset`` [rad] off the given heading (the
    wrapper resets it at the true start pose)."""
    reset = slam_filter.reset

    def offset_reset(pose0, cov0=None, seed=None):
        pose0 = np.array(pose0, dtype=float)
        pose0[2] += offset
        reset(pose0, cov0, seed=seed)

    slam_filter.reset = offset_reset


def summarise(label: str, runs: list[Run], prior_heading_offset: float = 0.0,
              filter_options: dict | None = None, n_particles: int | None = None) -> list[str]:
    steps = runs[0].steps
    hybrid = any(math.isfinite(r.fusion_rejected) for r in runs)
    particles = any(math.isfinite(r.median_ess) for r in runs)
    lines = [f"{label}: {len({r.seed for r in runs})} seeds, first {steps} steps "
             f"({steps * 0.025 * 3.0:.0f} m at 3 m/s), every filter told the true noise"
             + (f", {n_particles} particles" if n_particles is not None else "")
             + (f", the prior {math.degrees(prior_heading_offset):+.1f}° off the true heading"
                if prior_heading_offset else "")
             + (f", filter options {json.dumps(filter_options)}" if filter_options else ""),
             f"odometry steering errors beyond the car's 30° limit under the mixture: "
             f"{100 * steering_outlier_share():.2f} % of the 40-Hz readings",
             f"{'world':16s} {'position error [m]':>28s} {'|heading error| [rad]':>26s} "
             f"{'signed, mean':>13s} {'own sigma [rad]':>16s} {'pose NEES':>11s}"
             + (f" {'fusion rejected':>16s} {'steps/submap':>13s}" if hybrid else "")
             + (f" {'median ESS':>11s}" if particles else "")]
    for world in dict.fromkeys(r.world for r in runs):
        rs = [r for r in runs if r.world == world]
        p = np.array([r.position_error for r in rs])
        signed = np.array([r.heading_error for r in rs])
        h = np.abs(signed)
        s = np.array([r.heading_sigma for r in rs])
        nees = np.median([r.pose_nees for r in rs])
        lines.append(f"{world:16s} median {np.median(p):7.2f} ({p.min():.2f}-{p.max():.2f})"
                     f"   median {np.median(h):.3f} (max {h.max():.3f})   {signed.mean():+.3f}   "
                     f"median {np.median(s):.4f} median {nees:.3g}"
                     + (f"   median {100 * np.median([r.fusion_rejected for r in rs]):.1f} %"
                        f"   {np.median([r.submap_steps for r in rs]):.1f}" if hybrid else "")
                     + (f"   {np.median([r.median_ess for r in rs]):.1f}" if particles else ""))
    return lines


LOCK_STEP = 10_000  #: the first lanes: where the stored runs' rotation is acquired


def stored_rotation(folder: str) -> list[str]:
    """Per stored ``nearby_landmarks`` run with traces in ``folder`` (this code's): the
    heading error [deg] at :data:`LOCK_STEP`, its median after, the 95th percentile of
    its change after, and the median effective sample size (particle filters)."""
    if not (Path(folder) / "runs").is_dir():
        raise ValueError(f"folder must be a results folder (with runs/), got {folder!r}")
    store = ResultsStore(folder)
    rows = [r for r in store.rows() if r.get("experiment") == "nearby_landmarks"
            and r.get("status") == "ok" and store.has_traces(r)]
    lines = [f"stored nearby_landmarks runs with traces in {folder} (code {store.code}): "
             f"{len(rows)}",
             f"{'configuration':22s} {'seed':>4s} {'at 10k [deg]':>12s} {'median after':>12s} "
             f"{'95% change':>10s} {'median ESS':>12s} {'RMSE [m]':>9s}"]
    for r in sorted(rows, key=lambda r: (r["label"], r["seed"])):
        with np.load(store.runs / f"{r['entry']}.npz") as d:
            err = np.degrees(d["orientation_error"])
            ess = d["ess"][np.isfinite(d["ess"])]  # held between scans: the median is theirs
            ess = float(np.median(ess)) if ess.size else math.nan
        if len(err) <= LOCK_STEP:
            continue
        after = err[LOCK_STEP:]
        change = np.percentile(np.abs(after - err[LOCK_STEP]), 95)
        lines.append(f"{r['label']:22s} {r['seed']:4d} {err[LOCK_STEP]:+12.2f} "
                     f"{np.median(after):+12.2f} {change:10.2f} {ess:12.1f} "
                     f"{r['position_rmse']:9.2f}")
    return lines


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def main(argv=None) -> list[str]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--label", default="known/ekf", help="a configuration of nearby_landmarks")
    ap.add_argument("--seeds", default="0-9", help="seeds, e.g. 0-9 or 0,3,5")
    ap.add_argument("--steps", type=int, default=2500, help="steps from the start")
    ap.add_argument("--worlds", nargs="+", default=list(DEFAULT_WORLDS), choices=WORLDS)
    ap.add_argument("--prior-heading-offset", type=float, default=0.0, metavar="DEG",
                    help="start the filter's prior DEG degrees off the true heading")
    ap.add_argument("--stored-runs", metavar="FOLDER",
                    help="summarise the stored runs' traces in FOLDER instead of replaying")
    ap.add_argument("--filter-options", default="{}", metavar="JSON",
                    help="a JSON object overriding the configuration's filter options")
    ap.add_argument("--particles", type=int, metavar="N",
                    help="override the configuration's particle count")
    args = ap.parse_args(argv)
    if args.stored_runs:
        lines = stored_rotation(args.stored_runs)
        print("\n".join(lines), flush=True)
        return lines
    try:
        seeds = _seeds(args.seeds)
    except ValueError:
        ap.error(f"--seeds must be integers and ranges like 0-9, got {args.seeds!r}")
    try:
        options = json.loads(args.filter_options)
    except json.JSONDecodeError:
        options = None
    if not isinstance(options, dict):
        ap.error(f"--filter-options must be a JSON object, got {args.filter_options!r}")
    offset = math.radians(args.prior_heading_offset)
    with threadpool_limits(1):
        runs = [corridor_run(args.label, s, w, args.steps, offset, options, args.particles)
                for w in args.worlds for s in seeds]
    lines = summarise(args.label, runs, offset, options, args.particles)
    print("\n".join(lines), flush=True)
    return lines


if __name__ == "__main__":
    main()
