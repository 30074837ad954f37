"""Input checks shared by every layer: bad input becomes a ``ValueError`` naming the
parameter, the value and what is allowed."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def _number(name: str, value) -> float:
    """``value`` as a float when it is a real number (not a string, bool or complex)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                      np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    return float(value)


def check_finite(name: str, value: float) -> float:
    value = _number(name, value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def check_positive(name: str, value: float, *, allow_zero: bool = False,
                   maximum: float = math.inf) -> float:
    value = check_finite(name, value)
    if value < 0 or (value == 0 and not allow_zero) or value > maximum:
        bound = ("[0, " if allow_zero else "(0, ") + (f"{maximum:g}]" if math.isfinite(maximum)
                                                      else "inf)")
        raise ValueError(f"{name} must be in {bound}, got {value!r}")
    return value


def check_range(name: str, value: float, low: float, high: float, *,
                low_open: bool = False, high_open: bool = False) -> float:
    value = check_finite(name, value)
    bad_low = value <= low if low_open else value < low
    bad_high = value >= high if high_open else value > high
    if bad_low or bad_high:
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        raise ValueError(f"{name} must be in {lb}{low}, {high}{hb}, got {value!r}")
    return value


def check_int(name: str, value, minimum: int | None = None,
              maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        lo = "-inf" if minimum is None else minimum
        hi = "inf" if maximum is None else maximum
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def check_choice(name: str, value, choices: Sequence) -> object:
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def as_float_array(name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
    """Convert to a finite float64 array of the given shape (``None`` = any length);
    strings, booleans and complex numbers are refused, not converted."""
    kind = np.asarray(value).dtype.kind  # an ndarray comes back as is
    if kind not in "iuf" and not (kind == "O" and np.size(value) == 0):
        raise ValueError(f"{name} must be a real numeric array of shape {shape}, got {value!r}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {shape}, got {value!r}") from exc
    if arr.ndim != len(shape) or any(
            s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)):
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf), got {arr!r}")
    return arr
