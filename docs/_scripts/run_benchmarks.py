"""Run the benchmarks the docs show and write their output to ``docs/benchmarks/``.

    python docs/_scripts/run_benchmarks.py            # every benchmark (about 10 minutes)
    python docs/_scripts/run_benchmarks.py env rl     # some of them

Each file holds the command, the date, the machine and the output, as printed; the
benchmarks page includes them. Rerun after a change that moves a figure, on an idle
machine, and commit the files: the figures are measurements, never edited by hand.
"""

from __future__ import annotations

import datetime as dt
import os
import platform
import subprocess
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "benchmarks"
ROOT = OUT.parents[1]
#: name -> arguments of ``python -m uhs_lab bench``
BENCHMARKS = {
    "env": ["env"],
    "filters": ["filters"],
    "particles": ["particles"],
    "rl": ["rl"],
    "vector": ["vector"],
    "association": ["association"],
}


def run(name: str) -> Path:
    args = [sys.executable, "-m", "uhs_lab", "bench", *BENCHMARKS[name]]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, env=env, check=True)
    OUT.mkdir(exist_ok=True)
    path = OUT / f"{name}.txt"
    head = (f"$ python -m uhs_lab bench {' '.join(BENCHMARKS[name])}\n"
            f"# {dt.date.today().isoformat()}, {platform.platform()}, {os.cpu_count()} CPUs, "
            f"{platform.processor() or platform.machine()}\n")
    path.write_text(head + out.stdout)
    return path


if __name__ == "__main__":
    for name in sys.argv[1:] or BENCHMARKS:
        print(run(name))
