"""Planar trajectories in the TUM text format, the one ``evo_ape`` / ``evo_traj`` read.

One pose per line: ``timestamp x y z qx qy qz qw`` (seconds, metres, unit quaternion).
A planar pose ``(x, y, phi)`` is written with ``z = 0`` and the rotation ``phi`` about
the z axis; a position-only track (a GPS reference, ``(T, 2)``) with the identity
rotation. Lines starting with ``#`` are comments.

Example:
    >>> import numpy as np, tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "est.tum"
    >>> _ = write_tum(path, [0.0, 0.1], [[0.0, 0.0, 0.0], [1.0, 0.5, 0.3]])
    >>> t, poses = read_tum(path)
    >>> np.round(poses[1], 6).tolist()
    [1.0, 0.5, 0.3]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uhs_gym.geometry import wrap_angle


def write_tum(path: str | Path, times, poses, comment: str | None = None) -> Path:
    """Write ``times (T,)`` [s] and ``poses (T, 3)`` (x, y [m], phi [rad]) or positions
    ``(T, 2)`` to ``path``; times must increase strictly and every value be finite."""
    t = np.asarray(times, dtype=float)
    p = np.asarray(poses, dtype=float)
    if t.ndim != 1 or p.ndim != 2 or p.shape[0] != t.shape[0] or p.shape[1] not in (2, 3):
        raise ValueError(f"times must be (T,) and poses (T, 3) or (T, 2), got times "
                         f"{t.shape} and poses {p.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise ValueError("times and poses must be finite (no NaN or inf)")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ValueError(f"times must increase strictly: times[{k + 1}] = {t[k + 1]!r} after "
                         f"{t[k]!r}")
    phi = p[:, 2] if p.shape[1] == 3 else np.zeros(len(p))
    rows = np.column_stack([t, p[:, 0], p[:, 1], np.zeros(len(p)), np.zeros(len(p)),
                            np.zeros(len(p)), np.sin(phi / 2.0), np.cos(phi / 2.0)])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = "timestamp x y z qx qy qz qw" + (f"\n{comment}" if comment else "")
    np.savetxt(path, rows, fmt="%.9f", header=header)
    return path


def _rows(path: Path) -> tuple[np.ndarray, list[int]]:
    """The file's pose rows (8 finite numbers each) and their line numbers; every error
    names the file and the line."""
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a TUM text file (not UTF-8: {exc.reason} at byte "
                         f"{exc.start})") from None
    rows, lines = [], []
    for n, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) != 8:
            raise ValueError(f"{path}:{n}: a TUM pose has 8 fields (timestamp x y z qx qy "
                             f"qz qw), this line has {len(fields)}")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise ValueError(f"{path}:{n}: non-numeric field in {line.strip()!r}") from None
        if not all(np.isfinite(values)):
            raise ValueError(f"{path}:{n}: non-finite value (NaN or inf) in {line.strip()!r}")
        rows.append(values)
        lines.append(n)
    if not rows:
        raise ValueError(f"{path}: no poses (a TUM file has one 'timestamp x y z qx qy qz qw' "
                         "line per pose)")
    return np.array(rows), lines


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(times (T,), poses (T, 3))`` of a TUM file of planar poses (the heading is the
    rotation about z). The file must hold what :func:`write_tum` writes: at least one
    pose, finite numbers, strictly increasing times, a non-zero quaternion (normalised)
    for a rotation about z only; each error names the file and the line."""
    path = Path(path)
    data, lines = _rows(path)
    t = data[:, 0]
    if t.size > 1 and np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise ValueError(f"{path}:{lines[k]}: times must increase strictly, {t[k]!r} after "
                         f"{t[k - 1]!r}")
    qx, qy, qz, qw = data[:, 4], data[:, 5], data[:, 6], data[:, 7]
    norm = np.sqrt(qx**2 + qy**2 + qz**2 + qw**2)
    if np.any(norm < 1e-9):
        k = int(np.flatnonzero(norm < 1e-9)[0])
        raise ValueError(f"{path}:{lines[k]}: a zero quaternion is no rotation")
    tilt = (np.abs(qx) + np.abs(qy)) / norm
    if np.any(tilt > 1e-9) or np.any(np.abs(data[:, 3]) > 1e-9):
        k = int(np.flatnonzero((tilt > 1e-9) | (np.abs(data[:, 3]) > 1e-9))[0])
        raise ValueError(f"{path}:{lines[k]}: pose {k} is not planar (z = {data[k, 3]!r}, "
                         f"qx = {qx[k]!r}, qy = {qy[k]!r})")
    phi = wrap_angle(2.0 * np.arctan2(qz, qw))
    return t, np.column_stack([data[:, 1], data[:, 2], phi])


__all__ = ["write_tum", "read_tum"]
