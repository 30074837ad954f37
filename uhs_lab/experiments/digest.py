"""What the report drew from per-run traces, kept beside ``results.csv``.

The traces (``runs/*.npz``) are not committed, so a fresh clone can table its runs but not
recompute the NEES-band shares or redraw the figures over time. ``OUT/digest.json`` records,
per experiment, each configuration's share of steps with the average NEES in its band
together with the runs it was computed from, and the figures drawn from traces. The report
reuses a share only while the configuration's usable runs are exactly those runs, and keeps
a figure only while the file is there; anything else is recomputed or shown as missing.

Layout::

    {"EXPERIMENT": {"nees_in_band": {"LABEL": {"share": 0.93, "runs": "HASH", "n": 30}},
                    "trace_figures": ["EXPERIMENT_time.png", ...],
                    "source": "how the entries were made"}}
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from uhs_lab.experiments.store import set_aside

DIGEST = "digest.json"


def runs_id(rows: list[dict[str, Any]]) -> str:
    """Hash (16 hex digits) of the store entries of the usable (``status == ok``) rows."""
    entries = sorted(str(r.get("entry") or r.get("key")) for r in rows
                     if r.get("status") == "ok")
    return hashlib.sha256("\n".join(entries).encode()).hexdigest()[:16]


def read_digest(out: str | Path) -> dict[str, dict]:
    """``OUT/digest.json`` (``{}`` when there is none). An unreadable file is set aside:
    the report then draws what it can from the traces that are there, and writes it anew."""
    path = Path(out) / DIGEST
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
            raise ValueError("not a digest (a JSON object of experiments)")
    except ValueError as exc:
        set_aside(path, f"unreadable ({type(exc).__name__}: {exc})",
                  "the report draws from the traces that are here and writes it anew")
        return {}
    return data


def write_digest(out: str | Path, digest: dict[str, dict]) -> Path:
    """Replace ``OUT/digest.json`` atomically."""
    path = Path(out) / DIGEST
    tmp = path.with_name(f".{DIGEST}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(digest, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


def recorded_share(entry: dict, label: str, rows: list[dict[str, Any]]) -> float | None:
    """The NEES-band share recorded for ``label`` in an experiment's digest ``entry``,
    if it was computed from exactly the usable runs among ``rows`` (else ``None``)."""
    rec = entry.get("nees_in_band", {}).get(label)
    mine = [r for r in rows if r.get("label") == label]
    if rec is None or rec.get("runs") != runs_id(mine):
        return None
    return float(rec["share"])


def share_record(share: float, label: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """A digest record of ``label``'s share over its usable runs among ``rows``."""
    mine = [r for r in rows if r.get("label") == label]
    return {"share": float(share), "runs": runs_id(mine),
            "n": sum(r.get("status") == "ok" for r in mine)}
