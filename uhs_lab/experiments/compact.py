"""Compact traces: what a results folder's NEES-in-band shares and error curves are
computed from, small enough to commit (#47).

A run's full traces (``runs/*.npz``, every control step, float64, about 1 MB for a loop)
are not committed. Its compact trace keeps the pose NEES (float32: the consistency
verdicts read it) at every step at which the laser fired (every :data:`SCAN_PERIOD` s of
simulated time), and the position / heading error and sigma (float16: for curves, not
verdicts) at every :data:`CURVE_EVERY`-th scan. One compressed ``.npz`` per experiment
under ``OUT/traces/``, each run's arrays named by its store entry (``ENTRY.nees``, ...).

The report computes every NEES-in-band share from the compact traces (built from the full
traces when those are present, read from ``OUT/traces/`` otherwise), so a fresh clone
recomputes the committed shares exactly (``tests/uhs_lab/test_compact.py``).
"""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

import numpy as np

from uhs_gym.metrics import chi2_band

#: the laser period [s] of every simulated study (the env's default ``sensor_period``)
SCAN_PERIOD = 0.2
#: the folder of the compact traces inside a results folder
COMPACT_DIR = "traces"
#: the committed compact traces' budget for the whole study [MB]
BUDGET_MB = 40.0
#: the curves' fields are kept at every this many scans (1 s)
CURVE_EVERY = 5
#: the compact fields and their storage types
FIELDS = {"nees": np.float32, "position_error": np.float16, "orientation_error": np.float16,
          "position_sigma": np.float16, "heading_sigma": np.float16}


def scan_steps(time: np.ndarray, period: float = SCAN_PERIOD) -> np.ndarray:
    """Indices of the steps whose time [s] is a multiple of ``period`` (the scans)."""
    t = np.asarray(time, dtype=float) / period
    return np.flatnonzero(np.abs(t - np.round(t)) < 1e-6)


def compact_run(arrays: dict[str, np.ndarray], period: float = SCAN_PERIOD
                ) -> dict[str, np.ndarray] | None:
    """A run's compact trace from its full one (``None`` without a NEES trace: a replay
    of recorded data has no true pose)."""
    if "nees" not in arrays or "time" not in arrays:
        return None
    k = scan_steps(arrays["time"], period)
    c = k[::CURVE_EVERY]
    out = {"nees": arrays["nees"][k],
           "position_error": arrays["position_error"][c],
           "orientation_error": arrays["orientation_error"][c]}
    if "pose_cov" in arrays:
        cov = arrays["pose_cov"][c]
        out["position_sigma"] = np.sqrt(cov[:, 0, 0] + cov[:, 1, 1])
        out["heading_sigma"] = np.sqrt(cov[:, 2, 2])
    return {name: np.asarray(v).astype(FIELDS[name]) for name, v in out.items()}


def compact_path(out: Path, experiment: str) -> Path:
    return Path(out) / COMPACT_DIR / f"{experiment}.npz"


def _entry(row: dict) -> str:
    return str(row.get("entry") or row["key"])


def build_compact(out: Path, rows: list[dict]) -> dict[str, dict[str, np.ndarray]]:
    """The compact traces of the usable ``rows`` whose full traces are in ``out/runs/``."""
    from uhs_lab.experiments.traces import trace_file

    got = {}
    for r in rows:
        f = trace_file(Path(out), r)
        if r.get("status") != "ok" or not f.exists():
            continue
        with np.load(f, allow_pickle=False) as d:
            c = compact_run({k: d[k] for k in ("time", "nees", "position_error",
                                               "orientation_error", "pose_cov")
                             if k in d.files})
        if c is not None:
            got[_entry(r)] = c
    return got


def write_compact(out: Path, experiment: str, runs: dict[str, dict[str, np.ndarray]]
                  ) -> Path:
    """Write an experiment's compact traces (atomically) and return the file."""
    path = compact_path(out, experiment)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    np.savez_compressed(tmp, **{f"{e}.{name}": v for e, c in sorted(runs.items())
                                for name, v in c.items()})
    os.replace(tmp, path)
    return path


def read_compact(out: Path, experiment: str) -> dict[str, dict[str, np.ndarray]]:
    """An experiment's committed compact traces (``{}`` when there are none)."""
    path = compact_path(out, experiment)
    if not path.exists():
        return {}
    runs: dict[str, dict[str, np.ndarray]] = defaultdict(dict)
    with np.load(path, allow_pickle=False) as d:
        for member in d.files:
            entry, _, name = member.rpartition(".")
            if name not in FIELDS:
                raise ValueError(f"{path}: member {member!r} is not ENTRY.FIELD with FIELD "
                                 f"among {list(FIELDS)}")
            runs[entry][name] = d[member]
    return dict(runs)


def nees_in_band(rows: list[dict], runs: dict[str, dict[str, np.ndarray]]
                 ) -> dict[str, float]:
    """Per label whose usable runs all have a compact trace: the share of scan steps at
    which the runs' average pose NEES (over the steps every run has) lies inside its
    two-sided 95 % chi-square band (3 dof, N runs); a non-finite NEES is outside."""
    by_label: dict[str, list[np.ndarray]] = defaultdict(list)
    missing = set()
    for r in rows:
        if r.get("status") != "ok":
            continue
        c = runs.get(_entry(r))
        if c is None:
            missing.add(r["label"])
        else:
            by_label[r["label"]].append(c["nees"])
    share = {}
    for lab, series in by_label.items():
        if lab in missing or not series:
            continue
        n = min(len(s) for s in series)
        if n < 1:
            continue
        m = np.mean([s[:n].astype(np.float64) for s in series], axis=0)
        lo, hi = chi2_band(3, len(series))
        share[lab] = float(np.mean((m >= lo) & (m <= hi)))
    return share


def scan_correlation(series: list[np.ndarray]) -> float:
    """The coefficient rho of the AR(1) error, scan to scan, with the runs' correlation
    time: the NEES autocorrelation averaged over the runs, summed over its lags while
    positive (the integrated time ``tau = 1 + 2 sum acf``, at most a quarter of the run),
    and matched to a Gaussian AR(1) error's, whose NEES autocorrelation is rho^(2k):
    ``rho^2 = (tau - 1) / (tau + 1)``. (A fit to the first lag alone misses the slow part
    of a filter's error, which dominates how often a band rule fails.)"""
    clean = [np.asarray(s, dtype=float) for s in series]
    clean = [v[np.isfinite(v)] for v in clean]
    clean = [v - v.mean() for v in clean if v.size > 8 and v.std() > 0]
    if not clean:
        return float("nan")
    n = min(v.size for v in clean)
    tau = 1.0
    for k in range(1, n // 4):
        acf = float(np.mean([np.dot(v[:-k], v[k:]) / np.dot(v, v) * v.size / (v.size - k)
                             for v in clean]))
        if acf <= 0:
            break
        tau += 2.0 * acf
    return float(np.sqrt(min((tau - 1.0) / (tau + 1.0), 0.9999)))


def size_mb(out: Path) -> float:
    """The compact traces' size in ``out`` [MB]."""
    folder = Path(out) / COMPACT_DIR
    return sum(f.stat().st_size for f in folder.glob("*.npz")) / 1e6 if folder.is_dir() \
        else 0.0


__all__ = ["BUDGET_MB", "COMPACT_DIR", "CURVE_EVERY", "FIELDS", "SCAN_PERIOD", "build_compact",
           "compact_path", "compact_run", "nees_in_band", "read_compact", "scan_correlation",
           "scan_steps", "size_mb", "write_compact"]
