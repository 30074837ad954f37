"""04 — Why the hybrids lose to their parts on the ACFR car park (known ids)
=========================================================================

For every submap fusion it records, against the ground truth, the consistency of each
identity constraint (its chi-square value), of the submap's landmarks and pose, and of
the global map; then it calibrates the odometry noise over windows of 1-8 s
(``uhs_gym.calibration``). ``--calibrated``: the same with the odometry model of
``calibrate_odometry`` (the fix; Q from it). Run from the project root (needs the ACFR
data, see the README's Datasets section)::

    python examples/04_diagnose_hybrids_acfr.py [--sigma-v 0.3 --sigma-steer-deg 2.0]
    python examples/04_diagnose_hybrids_acfr.py --calibrated

.. image:: ../../examples/results/real_data/real_acfr_time_known_raw.png
   :alt: real_acfr_time_known_raw.png
"""

# sphinx_gallery_thumbnail_path = "../examples/results/real_data/real_acfr_time_known_raw.png"

from __future__ import annotations

import argparse
import math

import numpy as np

from filters import HybridSLAM, UnscentedHybridSLAM
from uhs_gym import datasets
from uhs_gym.calibration import calibrate_motion_noise, calibrate_odometry
from uhs_gym.geometry import (
    compose_point,
    compose_point_jacobians,
    compose_pose,
    inverse_pose,
    wrap_angle,
)

GATE = 13.82  # the hybrids' default fusion gate (chi-square, 2 dof, 99.9 %)


def recording(cls, run, records):
    """``cls`` with a ``fuse`` that records each constraint's consistency first."""
    gt = run.extras["gt_pose"]
    truth = dict(zip(run.landmark_ids.tolist(), run.landmarks, strict=True))
    t_start = [run.extras["start_time"]]

    def gt_pose(t):
        return np.array([np.interp(t, gt[:, 0], gt[:, 1]), np.interp(t, gt[:, 0], gt[:, 2]),
                         wrap_angle(np.interp(t, gt[:, 0], np.unwrap(gt[:, 3])))])

    class Recording(cls):
        def fuse(self):
            t_f = run.extras["start_time"] + self.time
            x_l, p_l, labels = self.local.posterior_gaussian()
            g = self.global_
            xo, poo = g.x[:3], g.P[:3, :3]
            origin = gt_pose(t_start[0])
            rel = compose_pose(inverse_pose(origin), gt_pose(t_f))
            e_v = x_l[:2] - rel[:2]
            index = {int(i): k for k, i in enumerate(g.ids.tolist())}
            for j, lab in enumerate(labels.tolist()):
                if lab not in index:
                    continue
                i = index[lab]
                sl = slice(3 + 2 * j, 5 + 2 * j)
                sg = slice(3 + 2 * i, 5 + 2 * i)
                pa, pp = compose_point_jacobians(xo, x_l[sl])
                d = g.x[sg] - compose_point(xo, x_l[sl])
                pmo = g.P[sg, :3]
                s = (g.P[sg, sg] - pmo @ pa.T - pa @ pmo.T + pa @ poo @ pa.T
                     + pp @ p_l[sl, sl] @ pp.T)
                e_l = x_l[sl] - compose_point(inverse_pose(origin), truth[lab])
                records.append(dict(
                    t=t_f - run.extras["start_time"], d2=float(d @ np.linalg.solve(s, d)),
                    local_nees=float(e_l @ np.linalg.solve(p_l[sl, sl], e_l)),
                    pose_nees=float(e_v @ np.linalg.solve(p_l[:2, :2], e_v)),
                    heading_err=math.degrees(wrap_angle(xo[2] - origin[2])),
                    heading_sd=math.degrees(math.sqrt(poo[2, 2]))))
            t_start[0] = t_f
            return super().fuse()

    return Recording


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sigma-v", type=float, default=0.3, help="speed noise [m/s]")
    ap.add_argument("--sigma-steer-deg", type=float, default=2.0, help="steering noise [deg]")
    ap.add_argument("--data-dir", default=None, help="folder holding acfr_car_park/")
    ap.add_argument("--calibrated", action="store_true",
                    help="correct the odometry and take Q from calibrate_odometry")
    args = ap.parse_args()
    run = datasets.load_acfr_car_park(datasets.data_root("acfr_car_park", args.data_dir))
    q = [[args.sigma_v**2, 0.0], [0.0, math.radians(args.sigma_steer_deg) ** 2]]
    if args.calibrated:
        cal = calibrate_odometry(run)
        run, q = cal.apply(run), cal.motion_noise_cov
        args.sigma_v, args.sigma_steer_deg = cal.sigma_v, math.degrees(cal.sigma_steer)
        print(f"calibrated odometry: speed x {cal.speed_scale:.4f}, steering x "
              f"{cal.steer_scale:.4f} + {math.degrees(cal.steer_offset):.3f} deg; window NEES "
              + ", ".join(f"{w:g} s {n:.1f}" for w, n in zip(cal.windows, cal.mean_nees,
                                                            strict=True)))
    r = [[0.1**2, 0.0], [0.0, math.radians(1.0) ** 2]]
    print(f"Q: sigma_v {args.sigma_v:.3f} m/s, sigma_steer {args.sigma_steer_deg:.2f} deg; "
          "R: 0.1 m, 1 deg; known ids; 100 particles, 180 deg field of view")
    for cls in (HybridSLAM, UnscentedHybridSLAM):
        records: list[dict] = []
        f = recording(cls, run, records)(vehicle=run.vehicle, motion_noise_cov=q,
                                         sensor_noise_cov=r, fov_deg=180.0)
        res = datasets.replay(run, f)
        early = [x for x in records if x["t"] < 90.0]
        late = [x for x in records if x["t"] >= 90.0]
        print(f"\n{cls.__name__}: RMSE {res.position_rmse:.3f} m; constraints over the gate "
              f"before t = 90 s: {sum(x['d2'] > GATE for x in early)}/{len(early)}, after: "
              f"{sum(x['d2'] > GATE for x in late)}/{len(late)}")
        print(f"  median constraint chi-square {np.median([x['d2'] for x in records]):.2f} "
              f"(2 dof: 1.39); submap landmark NEES vs truth median "
              f"{np.median([x['local_nees'] for x in records]):.2f}; submap position NEES "
              f"median {np.median([x['pose_nees'] for x in records]):.2f}")
        print(f"  global heading error at fusions: mean |err| "
              f"{np.mean([abs(x['heading_err']) for x in records]):.2f} deg vs its model "
              f"sigma {np.mean([x['heading_sd'] for x in records]):.2f} deg")
    print("\nDead reckoning over windows against the reference (3 dof NEES, expect 3):")
    for window in (1.0, 2.0, 4.0, 8.0):
        c = calibrate_motion_noise(run, window, q_prior=np.array(q))
        print(f"  {window:3.0f} s ({c.n_windows:3d} windows): NEES under Q "
              f"{c.mean_nees_prior:5.1f}; maximum likelihood sigma_v {c.sigma_v:.3f} m/s, "
              f"sigma_steer {math.degrees(c.sigma_steer):5.2f} deg (NEES {c.mean_nees:.1f})")


if __name__ == "__main__":
    main()
