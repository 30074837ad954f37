"""06 — Per-fusion consistency of the hybrids on Victoria Park
===========================================================

Replays the report's ``real_victoria_park`` configurations (exactly its run specs: the
same options and seeds) and records every submap fusion: the accepted constraints' joint
NIS against its 99 % chi-square bound (2 dof per fused tree), the submap's end-pose
position sigma and length, and the global map's position sigma. It is how the UHS
divergence on some seeds was compared between FastSLAM 2.0 and FastSLAM 1.0 submaps
(``docs/real_data_diagnosis.md``). Each run costs about a CPU-minute. Run from the
project root (needs the Victoria Park data, see the README's Datasets section)::

    python examples/06_fusion_consistency_vp.py --label uhs/nn/100 --seeds 0,2,19
    python examples/06_fusion_consistency_vp.py --label uhs/nn/100/fastslam1-local

.. image:: ../../examples/results/real_data/real_victoria_park_paths.png
   :alt: real_victoria_park_paths.png
"""

# sphinx_gallery_thumbnail_path = "../examples/results/real_data/real_victoria_park_paths.png"

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2
from threadpoolctl import threadpool_limits

import filters
from uhs_gym import datasets
from uhs_lab.experiments import EXPERIMENTS

HYBRIDS = ("hybrid", "uhs")


@dataclass(frozen=True)
class FusionSummary:
    """One run's fusions: ``times`` [s], ``nis`` (joint NIS of the accepted constraints),
    ``dof`` (2 per fused tree), ``local_sigma`` / ``global_sigma`` (position sigma of the
    submap's end pose and of the fused global pose, metres), ``length`` (submap end-pose
    distance from its origin, metres); ``rmse`` of the run against GPS, metres."""

    label: str
    seed: int
    rmse: float
    times: np.ndarray
    nis: np.ndarray
    dof: np.ndarray
    new: np.ndarray
    local_sigma: np.ndarray
    global_sigma: np.ndarray
    length: np.ndarray

    @property
    def inconsistent(self) -> np.ndarray:
        """Fusions whose joint NIS exceeds its 99 % chi-square bound."""
        return (self.dof > 0) & (self.nis > chi2.ppf(0.99, np.maximum(self.dof, 1)))


def fusion_consistency(label: str, seed: int, data_dir: str | None = None) -> FusionSummary:
    """Replay the ``real_victoria_park`` configuration ``label`` at ``seed``, recording
    every fusion (``label`` must name a hybrid configuration of that experiment)."""
    exp = EXPERIMENTS["real_victoria_park"]
    hybrid_specs = [s for s in exp.specs(exp.runs, "full") if s.filter in HYBRIDS]
    specs = [s for s in hybrid_specs if s.label == label and s.seed == seed]
    if not specs:
        labels = sorted({s.label for s in hybrid_specs})
        seeds = sorted({s.seed for s in hybrid_specs})
        raise ValueError(f"label and seed must name a hybrid run of real_victoria_park "
                         f"(labels {labels}, seeds {seeds[0]}-{seeds[-1]}), got {label!r}, "
                         f"{seed}")
    spec = specs[0]
    run = datasets.load_victoria_park(datasets.data_root("victoria_park", data_dir))
    filt = filters.make(spec.filter, vehicle=run.vehicle, n_particles=spec.n_particles,
                        **spec.filter_options)
    log: list[tuple] = []
    fuse = filt.fuse

    def recording_fuse():
        x_l, p_l, _ = filt.local.posterior_gaussian()
        res = fuse()
        log.append((filt.time, res.nis, 2 * res.fused, res.new,
                    float(np.sqrt(np.trace(p_l[:2, :2]))),
                    float(np.sqrt(np.trace(filt.global_.P[:2, :2]))),
                    float(np.hypot(*x_l[:2]))))
        return res

    filt.fuse = recording_fuse
    ranges = {k: getattr(spec.replay, k) for k in ("max_range", "min_range")
              if getattr(spec.replay, k) is not None}
    with threadpool_limits(1):
        res = datasets.replay(run, filt, association=spec.replay.ids, seed=spec.seed, **ranges)
    cols = [np.array(c) for c in zip(*log, strict=True)]
    return FusionSummary(label, seed, res.position_rmse, cols[0], cols[1], cols[2].astype(int),
                         cols[3].astype(int), cols[4], cols[5], cols[6])


def main(argv=None) -> list[FusionSummary]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--label", default="uhs/nn/100",
                    help="a hybrid configuration of real_victoria_park")
    ap.add_argument("--seeds", default="0,2,19", help="comma-separated seeds")
    ap.add_argument("--data-dir", default=None, help="folder holding the dataset folders")
    args = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        ap.error(f"--seeds must be comma-separated integers, got {args.seeds!r}")
    out = []
    for seed in seeds:
        s = fusion_consistency(args.label, seed, args.data_dir)
        bad = s.inconsistent
        print(f"{s.label} seed {seed}: RMSE {s.rmse:.2f} m; {len(s.times)} fusions, "
              f"NIS/dof {s.nis.sum() / max(s.dof.sum(), 1):.2f}, {bad.sum()} above the 99 % "
              f"bound (t = {', '.join(f'{t:.0f}' for t in s.times[bad][-8:])} s, last 8); "
              f"{s.new.sum()} trees started; submap end-pose sigma median "
              f"{np.median(s.local_sigma):.3f} m over {np.median(s.length):.1f} m; global "
              f"pose sigma median {np.median(s.global_sigma):.3f} m", flush=True)
        out.append(s)
    return out


if __name__ == "__main__":
    main()
