"""Reading a results folder's runs: their trace files, the traces of a configuration,
and the world a run drives through (the NEES-in-band shares: :mod:`.compact`)."""

from __future__ import annotations

import re
import zipfile
from collections import defaultdict
from pathlib import Path

import numpy as np


def trace_file(out: Path, row: dict) -> Path:
    """The ``.npz`` of a row (named by its store entry; older folders: by its key)."""
    return out / "runs" / f"{row.get('entry') or row['key']}.npz"


def natural(label: str):
    """Sort key: numbers inside labels compare as numbers (fastslam2/30 < /100)."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(label))]


def traces(out: Path, rows, key: str) -> dict[str, list[np.ndarray]]:
    by_label: dict[str, list[np.ndarray]] = defaultdict(list)
    for r in rows:
        f = trace_file(out, r)
        if r.get("status") == "ok" and f.exists():
            with np.load(f, allow_pickle=False) as d:
                if key in d.files:
                    by_label[r["label"]].append(d[key])
    return by_label


def scrub_traces(out: Path, rows) -> list[str]:
    """Check the trace file of every row that has one (each member read and its CRC
    checked); an unreadable one is set aside with its store entry, so the report treats
    the run as one without traces and the next ``experiment`` call computes it again.
    Returns the entries set aside."""
    from uhs_lab.experiments.store import ResultsStore

    bad = []
    for r in rows:
        f = trace_file(out, r)
        if not f.exists():
            continue
        try:
            with zipfile.ZipFile(f) as z:
                broken = z.testzip()
            if broken is not None:
                raise ValueError(f"member {broken!r} fails its CRC")
            with np.load(f, allow_pickle=False) as d:
                d.files  # noqa: B018  (the archive's index is readable)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            entry = r.get("entry") or r["key"]
            ResultsStore(out).discard(entry, f"unreadable traces ({type(exc).__name__}: "
                                             f"{exc})")
            bad.append(entry)
    return bad


def without_traces(out: Path, rows) -> list[dict]:
    """The usable runs whose traces are not in ``out/runs/`` (restored from the table)."""
    return [r for r in rows if r.get("status") == "ok" and not trace_file(out, r).exists()]


#: the table columns beside the scenario that name the world a run drives through (its
#: swept settings), where an experiment does not name its own
WORLD_KEYS = ("side", "area", "field", "noise", "variant", "association")


def world_key(row: dict, columns: tuple[str, ...] = WORLD_KEYS) -> tuple:
    """The scenario and the ``columns`` of a run: runs with the same key drive through the
    same world (and, with an experiment's ``reference_columns``, share a smoother
    reference)."""
    return tuple(str(row.get(k)) for k in ("scenario", *columns))
