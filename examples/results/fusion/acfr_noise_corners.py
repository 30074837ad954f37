"""ACFR car park, the recorded (raw) odometry, one hand-set noise setting shared by every
filter; each filter with option overrides, mean position RMSE ± 95 % over the first
SEEDS seeds of the real_acfr specs (deterministic filters: one run). From the root:

    PYTHONPATH=. python examples/results/fusion/acfr_noise_corners.py known 0.3 2 0.1 1 5 \
        ekf ukf uhs 'uhs:{"gate_failure":"drop"}' 'uhs:{"_assoc":"jcbb"}'

Arguments: ids (known|unknown), sigma_v [m/s], sigma_steer [deg], sigma_r [m],
sigma_b [deg], seeds, then filter[:JSON options] ("_assoc" sets the association).
``acfr_noise_corners.sh`` runs the centre and the 16 corners of the issue's box.
"""
import dataclasses
import json
import math
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from uhs_lab.experiments import execute, experiment_specs

DETERMINISTIC = ("ekf", "ukf", "isam2")


def main(argv: list[str]) -> None:
    ids, (sv, ss, sr, sb), nseeds = argv[0], map(float, argv[1:5]), int(argv[5])
    q = [[sv**2, 0.0], [0.0, math.radians(ss) ** 2]]
    r = [[sr**2, 0.0], [0.0, math.radians(sb) ** 2]]
    specs = experiment_specs("real_acfr", scale="full")
    for arg in argv[6:]:
        f, _, extra = arg.partition(":")
        extra = json.loads(extra) if extra else {}
        assoc = extra.pop("_assoc", None)
        base = [s for s in specs if s.filter == f and s.label.startswith(f"{f}/{ids}/raw")]
        t0, rmse = time.time(), []
        for s in base[:1] if f in DETERMINISTIC else base[:nseeds]:
            opts = dict(s.filter_options, motion_noise_cov=q, sensor_noise_cov=r)
            if assoc:
                opts["association"] = assoc
            for k, v in extra.items():
                both = isinstance(v, dict) and isinstance(opts.get(k), dict)
                opts[k] = {**opts[k], **v} if both else v
            with threadpool_limits(1):
                row, _ = execute(dataclasses.replace(s, filter_options=opts))
            if row["status"] != "ok":
                raise RuntimeError(f"{arg}: {row.get('error')}")
            rmse.append(row["position_rmse"])
        a = np.array(rmse)
        half = 1.96 * a.std(ddof=1) / math.sqrt(len(a)) if len(a) > 1 else 0.0
        print(f"{ids} Q=({sv:g},{ss:g}) R=({sr:g},{sb:g}) {arg:60s} n={len(a)} rmse "
              f"{a.mean():.3f} ± {half:.3f} max {a.max():.3f} ({time.time() - t0:.0f} s)",
              flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
