"""The results store of the experiment runner: one entry per run, crash-safe and shared.

Layout of a results folder ``OUT``::

    OUT/runs/SPEC-CODE.json   the run's table row (written last: its presence commits the run)
    OUT/runs/SPEC-CODE.npz    its per-step traces
    OUT/locks/SPEC.lock       claim of a run being computed (an OS file lock)
    OUT/journal.log           one line per computation started: key, host, pid, time

``SPEC`` hashes the :class:`~uhs_lab.experiments.runner.RunSpec` (every field of the
experiment definition's run: scenario, filter, options, seed, ...); ``CODE`` is
:func:`~uhs_lab.experiments.versions.code_version`, which names the code that determines a
result (a hand-bumped results version and a hash of that code's syntax), so results of
other code are never reused silently (``reuse_stale=True`` takes them deliberately).

Guarantees:

* **Atomic entries**: a file is written to a temporary name in the same folder, flushed,
  fsync'ed and renamed over the target (``os.replace``), so a reader sees the old entry or
  the complete new one, never a truncated one — a run killed mid-write leaves no entry.
* **Each run computed once** across concurrent runners on one folder: a runner computes a
  run only while holding its lock (``fcntl``/``flock`` through :mod:`filelock`, released by
  the operating system when the process dies, so a killed runner leaves no stale claim) and
  looks the entry up again after acquiring it. Runs locked by another runner are deferred
  and read from the store once that runner finishes them (or computed, if it died).
  ``flock`` is reliable on local file systems; on network file systems use one driver per
  folder.
* **Corrupt entries** (unparsable JSON, a row without its key) are reported with their path,
  moved aside to ``*.corrupt`` and recomputed; they never stop a study.
"""

from __future__ import annotations

import io
import json
import os
import socket
import tempfile
import time
import warnings
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock, Timeout

from uhs_lab.experiments.versions import code_version

#: row fields that record the environment of a run, not its result
TIMING_FIELDS = ("run_seconds", "wall_seconds", "ms_per_step", "resumes", "resumed_seconds")


def package_version() -> str:
    try:
        return metadata.version("uhs-gym")
    except metadata.PackageNotFoundError:  # a source tree that is not installed
        return "0+unknown"


def set_aside(path: Path, why: str, then: str) -> Path:
    """Move an unreadable file aside to ``NAME.corrupt`` (kept for inspection), with a
    warning naming it, ``why`` and what happens ``then``; returns the new path."""
    bad = path.with_name(path.name + ".corrupt")
    warnings.warn(f"{path}: {why}; moved to {bad.name}, {then}", stacklevel=3)
    try:
        os.replace(path, bad)
    except FileNotFoundError:  # another process moved it first
        pass
    return bad


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably (temp file, fsync, rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:  # make the rename itself durable
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


class ResultsStore:
    """Entries of one results folder (see the module docstring).

    ``retry_failed``: a stored failed run counts as missing (recomputed); ``reuse_stale``:
    an entry of the same spec made by other code is used when none of this code exists.
    """

    def __init__(self, root: str | Path, *, retry_failed: bool = True,
                 reuse_stale: bool = False, code: str | None = None) -> None:
        self.root = Path(root)
        self.runs = self.root / "runs"
        self.locks = self.root / "locks"
        for folder in (self.root, self.runs, self.locks):
            if folder.exists() and not folder.is_dir():
                raise ValueError(f"results folder {str(self.root)!r}: {str(folder)!r} is a "
                                 "file, not a folder")
        self.runs.mkdir(parents=True, exist_ok=True)
        self.locks.mkdir(parents=True, exist_ok=True)
        self.code = code or code_version()
        self.retry_failed = bool(retry_failed)
        self.reuse_stale = bool(reuse_stale)

    # ------------------------------------------------------------------ entries

    def entry(self, key: str, code: str | None = None) -> Path:
        """Path of the JSON entry of spec ``key`` made by ``code`` (default: this code)."""
        return self.runs / f"{key}-{code or self.code}.json"

    def checkpoint(self, key: str) -> Path:
        """Path of the mid-run checkpoint of spec ``key`` by this code (see
        :func:`uhs_lab.episode.run_episode`); :meth:`save` removes those of every code."""
        return self.runs / f"{key}-{self.code}.ckpt"

    def _read(self, path: Path) -> dict[str, Any] | None:
        try:
            row = json.loads(path.read_text())
            if not isinstance(row, dict) or "key" not in row or "status" not in row:
                raise ValueError("not a run row (no 'key' or 'status')")
        except FileNotFoundError:
            return None
        except (ValueError, UnicodeDecodeError) as exc:
            set_aside(path, f"a corrupt results entry ({type(exc).__name__}: {exc})",
                      "the run is recomputed")
            return None
        return row

    def load(self, key: str) -> dict[str, Any] | None:
        """The stored row of spec ``key``, or ``None`` when it must be computed (absent,
        corrupt, a failed run with ``retry_failed``, or only stale without
        ``reuse_stale``)."""
        row = self._read(self.entry(key))
        if row is None and self.reuse_stale:
            for path in sorted(self.runs.glob(f"{key}-*.json")):
                row = self._read(path)
                if row is not None:
                    break
        if row is not None and row["status"] == "error" and self.retry_failed:
            return None
        return row

    def save(self, key: str, row: dict[str, Any],
             arrays: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
        """Store a run: the traces first, then the row (which commits the entry)."""
        path = self.entry(key)
        row = dict(row, entry=path.stem, code_version=self.code,
                   package_version=package_version())
        if arrays:
            buf = io.BytesIO()
            np.savez_compressed(buf, **arrays)
            atomic_write(path.with_suffix(".npz"), buf.getvalue())
        atomic_write(path, json.dumps(row, default=float).encode())
        for ckpt in self.runs.glob(f"{key}-*.ckpt"):  # the run is done: by any code
            ckpt.unlink(missing_ok=True)
        return row

    def rows(self, extra: tuple[str, ...] = ()) -> list[dict[str, Any]]:
        """Every readable row of this code (plus the entries named in ``extra``)."""
        names = {f"{e}.json" for e in extra}
        out = []
        for path in sorted(self.runs.glob("*.json")):
            if path.name.endswith(f"-{self.code}.json") or path.name in names:
                row = self._read(path)
                if row is not None:
                    out.append(row)
        return out

    def all_rows(self) -> list[dict[str, Any]]:
        """Every readable entry of any code version (what rebuilds an unreadable table)."""
        return [row for path in sorted(self.runs.glob("*.json"))
                if (row := self._read(path)) is not None]

    def restore(self, rows: list[dict[str, Any]]) -> int:
        """Write the entry of every row (of a committed ``results.csv``) whose entry is
        absent here — a fresh clone has the table but not ``runs/`` — so that the runs are
        neither recomputed nor dropped from the next table. The rows come back without
        their traces (``.npz``); returns how many were restored."""
        n = 0
        for row in rows:
            name = row.get("entry")
            if not name or "key" not in row or "status" not in row:
                continue
            path = self.runs / f"{name}.json"
            if path.exists() or path.with_name(path.name + ".corrupt").exists():
                continue
            atomic_write(path, json.dumps(row, default=float).encode())
            n += 1
        return n

    def discard(self, entry: str, why: str) -> None:
        """Set a stored run aside (its entry and traces, ``*.corrupt``) so that the next
        call computes it again: e.g. its traces are unreadable."""
        for path in (self.runs / f"{entry}.npz", self.runs / f"{entry}.json"):
            if path.exists():
                set_aside(path, why, "the run is recomputed by the next 'experiment'")

    def has_traces(self, row: dict[str, Any]) -> bool:
        """Whether the traces of a stored ``row`` are here (a restored row has none)."""
        return bool(row.get("entry")) and (self.runs / f"{row['entry']}.npz").exists()

    def n_stale(self) -> int:
        """Entries made by other code (kept, not used)."""
        return sum(not p.name.endswith(f"-{self.code}.json") for p in self.runs.glob("*.json"))

    # ------------------------------------------------------------------ claims

    def claim(self, key: str) -> FileLock | None:
        """The lock of spec ``key`` if no other runner holds it (release it after
        :meth:`save`), else ``None``."""
        lock = FileLock(self.locks / f"{key}.lock", is_singleton=False, thread_local=False)
        try:
            lock.acquire(timeout=0)
        except Timeout:
            return None
        return lock

    def journal(self, key: str) -> None:
        """Record that this process starts computing ``key`` (one appended line)."""
        line = json.dumps({"key": key, "code": self.code, "host": socket.gethostname(),
                           "pid": os.getpid(), "time": time.time()}) + "\n"
        with open(self.root / "journal.log", "a") as fh:
            fh.write(line)

    def journal_entries(self) -> list[dict[str, Any]]:
        path = self.root / "journal.log"
        if not path.exists():
            return []
        out = []
        for line in path.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except ValueError:  # a line cut by a kill: not an entry
                continue
        return out
