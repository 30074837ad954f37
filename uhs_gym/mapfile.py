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


def _check(ids, means, covs, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ids = np.asarray(ids)
    means = np.asarray(means, dtype=float)
    covs = np.asarray(covs, dtype=float)
    k = ids.shape[0] if ids.ndim == 1 else -1
    if k < 0 or means.shape != (k, 2) or covs.shape != (k, 2, 2):
        raise ValueError(f"{where}: need ids (K,), means (K, 2), covs (K, 2, 2); got "
                         f"{ids.shape}, {means.shape}, {covs.shape}")
    if k and not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"{where}: ids must be integers, got dtype {ids.dtype}")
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
    return ids.astype(np.int64), means, covs


def save_map(path: str | Path, ids, means, covs, meta: dict | None = None) -> Path:
    """Write a map (validated first; nothing is written when it is invalid)."""
    ids, means, covs = _check(ids, means, covs, "save_map")
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path must end in .npz, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, ids=ids, means=means, covs=covs, format=np.array(FORMAT),
             meta=np.array(json.dumps(meta or {})))
    return path


def save_belief_map(path: str | Path, belief, meta: dict | None = None) -> Path:
    """:func:`save_map` of a filter belief's landmarks (``landmark_ids``, ``_means``,
    ``_covs``)."""
    return save_map(path, belief.landmark_ids, belief.landmark_means, belief.landmark_covs,
                    meta)


def load_map(path: str | Path) -> LandmarkMap:
    """Read a map written by :func:`save_map` (checked: format tag, shapes, values)."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as data:
        missing = {"ids", "means", "covs", "format"} - set(data.files)
        if missing:
            raise ValueError(f"{path}: not a uhs-gym map (missing {sorted(missing)})")
        fmt = str(data["format"])
        if fmt != FORMAT:
            raise ValueError(f"{path}: format {fmt!r}, this version reads {FORMAT!r}")
        ids, means, covs = _check(data["ids"], data["means"], data["covs"], str(path))
        meta = json.loads(str(data["meta"])) if "meta" in data.files else {}
    return LandmarkMap(ids=ids, means=means, covs=covs, meta=meta)
