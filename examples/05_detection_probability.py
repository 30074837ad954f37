"""05 — How often the real datasets' detectors report a landmark in view
=====================================================================

For ACFR and Victoria Park: EKF-SLAM (the report's settings, unknown association) maps
the run; then, from its track, every scan's landmarks of that map inside the 180°, 30-m
footprint are checked for a detection within 1 m (:func:`uhs_gym.detection.
detection_probability`). FastSLAM's default existence model assumes about 0.45 (a miss
costs 0.6 log-odds); the measured figures are why the real-data set-ups run the particle
filters without landmark deletion. Run from the project root (needs the datasets, see
the README's Datasets section)::

    python examples/05_detection_probability.py [--dataset NAME] [--data-dir DIR]
"""

from __future__ import annotations

import argparse
import math

import filters
from uhs_gym import datasets
from uhs_gym.detection import detection_probability
from uhs_lab.experiments.studies.options import GATE_99, NO_TRACK_MANAGEMENT
from uhs_lab.experiments.studies.real_acfr import ACFR_Q, ACFR_R
from uhs_lab.experiments.studies.real_victoria_park import VP_MAX_RANGE, VP_Q, VP_R

SETUPS = {  # dataset: loader, Q, R, EKF association options
    "acfr_car_park": ("load_acfr_car_park", ACFR_Q, ACFR_R, {"association": "jcbb"}),
    "victoria_park": ("load_victoria_park", VP_Q, VP_R,
                      {"association": "nn", "gate_accept": GATE_99}),
}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=[*SETUPS, "all"], default="all")
    ap.add_argument("--data-dir", default=None, help="where the datasets are")
    args = ap.parse_args(argv)
    out = {}
    for name, (loader, q, r, assoc) in SETUPS.items():
        if args.dataset not in ("all", name):
            continue
        run = getattr(datasets, loader)(datasets.data_root(name, args.data_dir))
        ekf = filters.make("ekf", vehicle=run.vehicle, motion_noise_cov=q, sensor_noise_cov=r,
                           max_range=VP_MAX_RANGE, **assoc, **NO_TRACK_MANAGEMENT)
        res = datasets.replay(run, ekf, association="unknown", max_range=VP_MAX_RANGE)
        est = detection_probability(run, res.est_track, ekf.belief().landmark_means,
                                    max_range=VP_MAX_RANGE, fov_deg=180.0, match_radius=1.0)
        print(f"{name}: EKF-SLAM map of {ekf.belief().n_landmarks} landmarks, "
              f"RMSE {res.position_rmse:.2f} m")
        for lo, hi, n, p in zip(est.edges[:-1], est.edges[1:], est.visible, est.p,
                                strict=True):
            print(f"  {lo:4.0f}-{hi:2.0f} m: p_D {p:.3f} ({n} landmark-scans)")
        print(f"  all: p_D {est.overall:.3f}; a miss is worth {est.miss_logodds:.3f} "
              f"log-odds (FastSLAM's default 0.6 assumes p_D "
              f"{1 - math.exp(-0.6):.2f})")
        out[name] = est
    return out


if __name__ == "__main__":
    main()
