"""A landmark map as a plain ``.npz`` file (no pickle): ids, means and covariances.

Arrays in the file:

* ``ids (K,)`` int64 — landmark ids (a dataset's ids under known association, the
  filter's labels otherwise);
* ``means (K, 2)`` float64 [m] — positions in the map frame;
* ``covs (K, 2, 2)`` float64 [m^2] — marginal covariances (symmetric, positive
  semi-definite);
* ``format`` — the string ``"uhs-gym-map/1"``;
* ``meta`` — a JSON string (free-form: filter, dataset, time, ...).

Readable from any language with an npz reader (``numpy.load(path)``).

Example:
    >>> import numpy as np, tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "map.npz"
    >>> _ = save_map(path, [3, 7], [[1.0, 2.0], [4.0, -1.0]], np.tile(np.eye(2), (2, 1, 1)),
    ...              meta={"filter": "ekf"})
    >>> m = load_map(path)
    >>> m.ids.tolist(), m.meta["filter"]
    ([3, 7], 'ekf')
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "uhs-gym-map/1"


@dataclass(frozen=True)
class LandmarkMap:
    """``ids (K,)``, ``means (K, 2)`` [m], ``covs (K, 2, 2)`` [m^2], ``meta``."""

    ids: np.ndarray
    means: np.ndarray
    covs: np.ndarray
    meta: dict = field(default_factory=dict)


#: the largest landmark id a map holds: ids are stored as int64
MAX_ID = np.iinfo(np.int64).max


def _ids(ids, where: str) -> np.ndarray:
    """Landmark ids as int64: integers (no bools, floats, complex or strings) within the
    int64 range — a uint64 id beyond it is refused, never wrapped."""
    raw = np.asarray(ids)
    if raw.size and (raw.dtype == bool or not np.issubdtype(raw.dtype, np.integer)):
        raise ValueError(f"{where}: ids must be integers, got dtype {raw.dtype}")
    if raw.size and np.issubdtype(raw.dtype, np.unsignedinteger) and int(raw.max()) > MAX_ID:
        raise ValueError(f"{where}: ids must fit in int64 (at most {MAX_ID}), got "
                         f"{int(raw.max())}")
    return raw.astype(np.int64)


def _floats(name: str, value, where: str) -> np.ndarray:
    """A real float array: complex, boolean, string and object arrays are refused."""
    raw = np.asarray(value)
    if raw.size and raw.dtype.kind not in "iuf":
        raise ValueError(f"{where}: {name} must be real numbers, got dtype {raw.dtype}")
    return raw.astype(float)


def _check(ids, means, covs, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ids = _ids(ids, where)
    means = _floats("means", means, where)
    covs = _floats("covs", covs, where)
    k = ids.shape[0] if ids.ndim == 1 else -1
    if k < 0 or means.shape != (k, 2) or covs.shape != (k, 2, 2):
        raise ValueError(f"{where}: need ids (K,), means (K, 2), covs (K, 2, 2); got "
                         f"{ids.shape}, {means.shape}, {covs.shape}")
    if len(np.unique(ids)) != k:
        raise ValueError(f"{where}: ids must be unique")
    if not (np.all(np.isfinite(means)) and np.all(np.isfinite(covs))):
        raise ValueError(f"{where}: means and covs must be finite")
    if k:
        asym = np.abs(covs - np.swapaxes(covs, 1, 2)).max()
        if asym > 1e-9 * max(1.0, float(np.abs(covs).max())):
            raise ValueError(f"{where}: covs must be symmetric (asymmetry {asym:.3g})")
        low = float(np.linalg.eigvalsh(covs).min())
        if low < -1e-9 * max(1.0, float(np.abs(covs).max())):
            raise ValueError(f"{where}: covs must be positive semi-definite (eigenvalue "
                             f"{low:.3g})")
    return ids, means, covs


def _meta_text(meta, where: str) -> str:
    if meta is None:
        meta = {}
    if not isinstance(meta, dict):
        raise ValueError(f"{where}: meta must be a dict, got {type(meta).__name__}")
    try:
        return json.dumps(meta, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: meta must be JSON data (dicts, lists, strings, finite "
                         f"numbers): {exc}") from None


def save_map(path: str | Path, ids, means, covs, meta: dict | None = None) -> Path:
    """Write a map (validated first — the same checks :func:`load_map` makes; nothing is
    written when it is invalid)."""
    ids, means, covs = _check(ids, means, covs, "save_map")
    text = _meta_text(meta, "save_map")
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path must end in .npz, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, ids=ids, means=means, covs=covs, format=np.array(FORMAT),
             meta=np.array(text))
    return path


def save_belief_map(path: str | Path, belief, meta: dict | None = None) -> Path:
    """:func:`save_map` of a filter belief's landmarks (``landmark_ids``, ``_means``,
    ``_covs``)."""
    return save_map(path, belief.landmark_ids, belief.landmark_means, belief.landmark_covs,
                    meta)


def _read_meta(data, where: str) -> dict:
    if "meta" not in data.files:
        return {}
    raw = data["meta"]
    if raw.shape != () or raw.dtype.kind != "U":
        raise ValueError(f"{where}: meta must be one JSON string, got an array of dtype "
                         f"{raw.dtype} and shape {raw.shape}")
    try:
        meta = json.loads(str(raw))
    except ValueError as exc:
        raise ValueError(f"{where}: meta is not JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{where}: meta must be a JSON object, got {type(meta).__name__}")
    return meta


def load_map(path: str | Path) -> LandmarkMap:
    """Read a map written by :func:`save_map` (checked: the file is an ``.npz`` without
    pickled data, its format tag, shapes and values, a JSON-object ``meta``); every error
    names the file."""
    path = Path(path)
    where = str(path)
    with open(path, "rb") as fh:  # FileNotFoundError / IsADirectoryError name the path
        magic = fh.read(4)
    if magic not in (b"PK\x03\x04", b"PK\x05\x06"):
        raise ValueError(f"{where}: not a uhs-gym map: an .npz (zip) file starts with 'PK', "
                         f"this one with {magic!r}")
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{where}: a damaged map file ({type(exc).__name__}: {exc})") from None
    with data:
        try:
            missing = {"ids", "means", "covs", "format"} - set(data.files)
            if missing:
                raise ValueError(f"{where}: not a uhs-gym map (missing {sorted(missing)})")
            fmt = data["format"]
            if fmt.shape != () or fmt.dtype.kind != "U" or str(fmt) != FORMAT:
                raise ValueError(f"{where}: format {fmt!r}, this version reads {FORMAT!r}")
            ids, means, covs = _check(data["ids"], data["means"], data["covs"], where)
            meta = _read_meta(data, where)
        except (OSError, EOFError, zipfile.BadZipFile) as exc:  # a member cut short
            raise ValueError(f"{where}: a damaged map file ({type(exc).__name__}: "
                             f"{exc})") from None
        except ValueError as exc:
            if str(exc).startswith(where):
                raise
            raise ValueError(f"{where}: {exc}") from None  # numpy's own (e.g. pickled data)
    return LandmarkMap(ids=ids, means=means, covs=covs, meta=meta)
