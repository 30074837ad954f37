"""Run many :class:`~uhs_lab.experiments.runner.RunSpec` on a backend, into a results store.

Backends (``backend=``):

* ``"local"`` — this process (``jobs=1``) or a pool of ``jobs`` worker processes;
* ``"ray"`` — one Ray task per run (``num_cpus=1`` each): ``address=None`` starts a local
  Ray instance with ``jobs`` CPUs, ``"auto"`` or ``"ray://host:port"`` joins a cluster
  (``pip install -c constraints.txt -e ".[ray]"``).

Every backend runs :func:`~uhs_lab.experiments.runner.execute` with one BLAS/OpenMP thread
per worker, so seeds alone decide the results and they are bit-identical across backends.
Results stream back to this driver as they finish and are written to the
:class:`~uhs_lab.experiments.store.ResultsStore` at once: an interrupted sweep resumes
where it stopped, and runners sharing a folder never compute a run twice.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import io
import json
import os
import sys
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits
from tqdm import tqdm

from filters import kernels
from uhs_lab.experiments.labels import label_matches
from uhs_lab.experiments.runner import Result, RunSpec, execute
from uhs_lab.experiments.store import ResultsStore, set_aside

BACKENDS = ("local", "ray")
#: variables that make OpenMP/BLAS libraries start with one thread in a new worker
ONE_THREAD_ENV = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                         "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
                                         "NUMBA_NUM_THREADS")}


def execute_pinned(spec: RunSpec, data_dir: str | None = None,
                   checkpoint: str | None = None) -> Result:
    """:func:`execute` with BLAS/OpenMP pools and the compiled kernels limited to one
    thread."""
    kernels.set_threads(1)
    with threadpool_limits(limits=1):
        return execute(spec, data_dir, checkpoint)


def _pin_worker() -> None:
    os.environ.update(ONE_THREAD_ENV)
    threadpool_limits(limits=1)
    kernels.set_threads(1)


class _Serial:
    """This process as a backend: ``submit`` runs at once and returns a done future."""

    capacity = 1

    def submit(self, spec: RunSpec, data_dir: str | None, checkpoint: str) -> cf.Future:
        fut: cf.Future = cf.Future()
        fut.set_result(execute_pinned(spec, data_dir, checkpoint))
        return fut

    def wait(self, handles: list, timeout: float | None):
        return [(h, h.result()) for h in handles if h.done()]


class _Pool:
    def __init__(self, jobs: int) -> None:
        self.pool = cf.ProcessPoolExecutor(max_workers=jobs, initializer=_pin_worker)
        self.capacity = 2 * jobs  # keep every worker busy while results are stored

    def submit(self, spec: RunSpec, data_dir: str | None, checkpoint: str) -> cf.Future:
        return self.pool.submit(execute_pinned, spec, data_dir, checkpoint)

    def wait(self, handles: list, timeout: float | None):
        done, _ = cf.wait(handles, timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return [(h, _future_result(h)) for h in done]

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


def _lost(exc: Exception) -> Result:
    """The result of a run its backend lost (a dead worker, an unpicklable result)."""
    return {"status": "error", "error": f"{type(exc).__name__}: {exc}"}, {}


def _future_result(fut: cf.Future) -> Result:
    try:
        return fut.result()
    except Exception as exc:  # the worker died (BrokenProcessPool, ...): a failed run
        return _lost(exc)


class _Ray:
    def __init__(self, jobs: int, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise ImportError("backend='ray' needs Ray: pip install -c constraints.txt -e "
                              '".[ray]"') from None
        self.ray = ray
        self.started = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "runtime_env": {"env_vars": dict(ONE_THREAD_ENV)}}
            if address is None:
                kwargs["num_cpus"] = jobs
            ray.init(address=address, **kwargs)
            self.started = True
        cpus = int(ray.cluster_resources().get("CPU", jobs))
        self.capacity = 2 * max(cpus, 1)
        self.task = ray.remote(num_cpus=1, max_retries=0)(execute_pinned)

    def submit(self, spec: RunSpec, data_dir: str | None, checkpoint: str):
        return self.task.remote(spec, data_dir, checkpoint)

    def wait(self, handles: list, timeout: float | None):
        done, _ = self.ray.wait(handles, num_returns=1, timeout=timeout)
        out = []
        for h in done:
            try:
                out.append((h, self.ray.get(h)))
            except Exception as exc:  # a worker crash, an unpicklable result, ...
                out.append((h, _lost(exc)))
        return out

    def close(self) -> None:
        if self.started:
            self.ray.shutdown()


@contextmanager
def open_backend(backend: str, jobs: int, address: str | None = None) -> Iterator[Any]:
    """A backend object with ``capacity``, ``submit(spec, data_dir, checkpoint)`` and
    ``wait(handles, timeout) -> [(handle, (row, arrays))]``."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    if address is not None and backend != "ray":
        raise ValueError(f"address is for backend='ray' only, got backend={backend!r}")
    if backend == "ray":
        b: Any = _Ray(jobs, address)
    else:
        b = _Serial() if jobs == 1 else _Pool(jobs)
    try:
        yield b
    finally:
        if hasattr(b, "close"):
            b.close()


def run_specs(specs: list[RunSpec], out: str | Path, jobs: int = 1, progress: bool = True,
              *, backend: str = "local", address: str | None = None, retry: bool = True,
              reuse_stale: bool = False, data_dir: str | Path | None = None,
              compute: bool = True, only: tuple[str, ...] | None = None
              ) -> list[dict[str, Any]]:
    """Run every spec not already in the store ``out`` and return the rows of those
    stored in the end (all of them unless ``compute=False`` or ``only``), in spec order;
    rewrites ``out/results.csv`` with every run of this code stored in ``out``, and
    records in ``out/coverage.json`` how many of each experiment's planned runs are stored.
    A committed ``results.csv`` whose runs the store lacks (a fresh clone) is restored
    into the store first (:func:`restore_table`).

    ``retry``: recompute stored failed runs (``False`` keeps them); ``reuse_stale``: use
    entries made by other code versions; ``data_dir``: where recorded datasets are;
    ``compute=False``: run nothing, return the stored rows only (the report marks an
    experiment with missing runs *interim* and judges none of its claims); ``only``:
    compute only the runs whose label starts with one of these prefixes (the others as
    with ``compute=False``; the coverage still counts every spec as planned).
    """
    chosen = selected(specs, only) if compute else []
    keys = [s.key() for s in specs]
    rows: dict[int, dict[str, Any]] = {}
    restore_table(out)
    # the runs not computed by this call are tabled as stored: failed runs are results
    # here, not runs to redo
    keep = ResultsStore(out, retry_failed=False, reuse_stale=reuse_stale)
    for i in sorted(set(range(len(specs))) - set(chosen)):
        if (row := keep.load(keys[i])) is not None:
            rows[i] = row
    if not chosen:
        _write_results(keep, specs, rows, out, reuse_stale)
        return [rows[i] for i in sorted(rows)]
    store = ResultsStore(out, retry_failed=retry, reuse_stale=reuse_stale)
    data = None if data_dir is None else str(Path(data_dir).expanduser().resolve())
    pending = deque(chosen)
    deferred: list[int] = []
    inflight: dict[Any, tuple[int, Any]] = {}
    counts = {"computed": 0, "stored": 0, "failed": 0}
    bar = tqdm(total=len(chosen), disable=not progress, unit="run", dynamic_ncols=True)

    def finish(i: int, row: dict[str, Any]) -> None:
        rows[i] = row
        counts["failed"] += row.get("status") == "error"
        bar.update(1)
        bar.set_postfix(counts, refresh=False)

    with open_backend(backend, jobs, address) as pool, bar:
        while pending or deferred or inflight:
            busy = {keys[i] for i, _ in inflight.values()}
            while pending and len(inflight) < pool.capacity:
                i = pending.popleft()
                row = store.load(keys[i])
                if row is not None:
                    counts["stored"] += 1
                    finish(i, row)
                    continue
                lock = None if keys[i] in busy else store.claim(keys[i])
                if lock is None:  # another runner (or this one) is computing it
                    deferred.append(i)
                    continue
                row = store.load(keys[i])  # it may have finished before we locked
                if row is not None:
                    lock.release()
                    counts["stored"] += 1
                    finish(i, row)
                    continue
                store.journal(keys[i])
                inflight[pool.submit(specs[i], data, str(store.checkpoint(keys[i])))] = (i, lock)
                busy.add(keys[i])
            if inflight:
                for handle, (row, arrays) in pool.wait(list(inflight),
                                                       0.2 if deferred else None):
                    i, lock = inflight.pop(handle)
                    if "key" not in row:  # the backend lost the run: say which
                        row = {**specs[i].identity(), **row}
                    try:
                        row = store.save(keys[i], row, arrays)
                    finally:
                        lock.release()
                    counts["computed"] += 1
                    finish(i, row)
            elif deferred:
                time.sleep(0.2)
            if not pending and deferred:
                pending.extend(deferred)
                deferred.clear()
    _write_results(store, specs, rows, out, reuse_stale)
    return [rows[i] for i in sorted(rows)]


def selected(specs: list[RunSpec], only: tuple[str, ...] | None) -> list[int]:
    """Indices of the specs to compute: all, or those whose label starts with the whole
    parts named by a prefix of ``only`` (:func:`label_matches`; each prefix must match
    some label)."""
    if only is None:
        return list(range(len(specs)))
    only = tuple(only)
    labels = {s.label for s in specs}
    unmatched = [p for p in only if not any(label_matches(lab, p) for lab in labels)]
    if not only or unmatched:
        raise ValueError(f"only must name label prefixes of these runs, whole parts "
                         f"between '/' (labels: {sorted(labels)}), got {list(only)}")
    return [i for i, s in enumerate(specs) if any(label_matches(s.label, p) for p in only)]


def _write_results(store: ResultsStore, specs: list[RunSpec], rows: dict[int, dict],
                   out: str | Path, reuse_stale: bool) -> None:
    """``results.csv`` and ``coverage.json`` after a call of :func:`run_specs`."""
    # the table covers every run of this code stored in ``out`` (all experiments so far);
    # with reuse_stale also the other-code entries taken deliberately, by this call or
    # by earlier ones (their rows are in the previous table)
    order = {r["key"]: i for i, r in rows.items()}
    extra = {r["entry"] for r in rows.values() if "entry" in r}
    if reuse_stale and (Path(out) / "results.csv").exists():
        extra |= {r["entry"] for r in read_table(Path(out)) if r.get("entry")}
    table = _one_entry_per_key(store.rows(extra=tuple(sorted(extra))), rows, store.code)
    # a run of this call replaces any other stored run of the same experiment, label and
    # seed (its definition changed: the old row describes a configuration no longer run)
    current = {(r.get("experiment"), r.get("label"), r.get("seed")): r["key"]
               for r in rows.values()}
    table = [r for r in table if current.get((r.get("experiment"), r.get("label"),
                                              r.get("seed")), r["key"]) == r["key"]]
    table.sort(key=lambda r: (r["key"] not in order, order.get(r["key"], 0),
                              r.get("experiment", ""), r.get("label", ""), r.get("seed", 0)))
    write_table(table, Path(out))
    write_coverage(specs, set(rows), Path(out))


def _one_entry_per_key(table: list[dict], rows: dict[int, dict], code: str) -> list[dict]:
    """One row per spec key: a key stored by several code versions (reused with
    ``reuse_stale`` by this call and by an earlier one) keeps this code's entry, else the
    entry this call used, else the first."""
    used = {r["key"]: r.get("entry") for r in rows.values()}

    def rank(r: dict) -> int:
        return 0 if r.get("code_version") == code else 1 if r.get("entry") == used.get(
            r["key"]) else 2

    best: dict[str, dict] = {}
    for r in table:
        if r["key"] not in best or rank(r) < rank(best[r["key"]]):
            best[r["key"]] = r
    return [r for r in table if best[r["key"]] is r]


def write_coverage(specs: list[RunSpec], stored: set[int], out: Path) -> Path:
    """Record, per experiment of ``specs``, its planned and stored runs and the labels
    with runs missing (``stored``: indices into ``specs``) in ``out/coverage.json``;
    other experiments' entries are kept. Replaced atomically."""
    by_exp: dict[str, dict[str, list[int]]] = {}
    for i, s in enumerate(specs):
        counts = by_exp.setdefault(s.experiment, {}).setdefault(s.label, [0, 0])
        counts[0] += 1
        counts[1] += i in stored
    coverage = read_coverage(out)
    for name, labels in by_exp.items():
        coverage[name] = {
            "planned": sum(p for p, _ in labels.values()),
            "stored": sum(k for _, k in labels.values()),
            "incomplete": {lab: {"stored": k, "planned": p}
                           for lab, (p, k) in labels.items() if k < p}}
    path = out / "coverage.json"
    tmp = out / f".coverage.json.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(coverage, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


def read_coverage(out: str | Path) -> dict[str, dict]:
    """``out/coverage.json`` (see :func:`write_coverage`); ``{}`` when there is none
    (a folder made before coverage was recorded: every experiment counts as complete).
    An unreadable file is set aside (the next ``experiment`` call writes it anew)."""
    path = Path(out) / "coverage.json"
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(data, dict) or not all(
                isinstance(v, dict) and isinstance(v.get("incomplete", {}), dict)
                for v in data.values()):
            raise ValueError("not a coverage record (a JSON object of experiments)")
    except ValueError as exc:  # JSON and UTF-8 errors are ValueErrors
        set_aside(path, f"unreadable ({type(exc).__name__}: {exc})",
                  "every experiment counts as complete until the next 'experiment' call "
                  "records its coverage again")
        return {}
    return data


#: ``results.csv`` columns that are text even when they read as a number (hex hashes)
TEXT_COLUMNS = ("key", "entry", "code_version", "package_version", "experiment", "label")


def _cell(column: str, v: str) -> Any:
    """A ``results.csv`` cell as the value it was written from (int, float or text)."""
    if column in TEXT_COLUMNS:
        return v
    for kind in (int, float):
        try:
            return kind(v)
        except ValueError:
            pass
    return v


def restore_table(out: str | Path) -> int:
    """Restore the store entries of ``out/results.csv``'s rows that ``out/runs/`` lacks
    (see :meth:`ResultsStore.restore`; their traces stay absent) and say how many on
    stderr; returns the number."""
    path = Path(out) / "results.csv"
    if not path.exists():
        return 0
    try:
        # an empty cell stays as None: the row's columns and their order are the table's
        table = [{k: None if v in ("", None) else _cell(k, v) for k, v in r.items()}
                 for r in _csv_records(path)]
    except ValueError as exc:
        set_aside(path, str(exc).removeprefix(f"{path}: "),
                  "the table is rebuilt from the store's entries")
        return 0
    n = ResultsStore(out).restore(table)
    if n:
        print(f"{out}: {n} runs of results.csv restored to the store (without their "
              "traces: the report keeps what it drew from them, see digest.json)",
              file=sys.stderr)
    return n


def write_table(rows: list[dict[str, Any]], out: Path) -> Path:
    """``results.csv`` (all columns that any row has), plus Parquet with pyarrow; both
    replaced atomically."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols and k != "traceback":
                cols.append(k)
    path = out / "results.csv"
    tmp = out / f".results.csv.{os.getpid()}.tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return path
    tmp = out / f".results.parquet.{os.getpid()}.tmp"
    pq.write_table(pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows]), tmp)
    os.replace(tmp, out / "results.parquet")
    return path


#: the columns every row of ``results.csv`` has
REQUIRED_COLUMNS = ("key", "status")


def _csv_records(path: Path) -> list[dict[str, str]]:
    """The records of a ``results.csv``, checked: UTF-8 text, the required columns, every
    row with the header's number of fields; errors name the file and the line."""
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a results table (not UTF-8 text: {exc.reason} at byte "
                         f"{exc.start})") from None
    reader = csv.DictReader(io.StringIO(text, newline=""))
    missing = [c for c in REQUIRED_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise ValueError(f"{path}: not a results table (no column {missing})")
    records = []
    for r in reader:
        if None in r or None in r.values():
            raise ValueError(f"{path}:{reader.line_num}: a row with "
                             f"{'more' if None in r else 'fewer'} fields than the header")
        if not r["key"]:
            raise ValueError(f"{path}:{reader.line_num}: a row without its key")
        records.append(r)
    return records


def read_table(out: str | Path) -> list[dict[str, Any]]:
    """Rows of ``results.csv`` with numbers parsed (``ValueError`` naming the file and
    line when it is not a results table)."""
    return [{k: None if v in ("", "None") else v if k in TEXT_COLUMNS else _number(v)
             for k, v in r.items()} for r in _csv_records(Path(out) / "results.csv")]


def _number(v: str) -> float | str:
    try:
        return float(v)
    except ValueError:
        return v


def run_one(spec: RunSpec, out: str | Path | None = None,
            data_dir: str | Path | None = None) -> dict[str, Any]:
    """One spec: its row, read from the store ``out`` when there, else computed (and
    stored when ``out`` is given)."""
    if out is None:
        return execute_pinned(spec, None if data_dir is None else str(data_dir))[0]
    return run_specs([spec], out, progress=False, data_dir=data_dir)[0]
