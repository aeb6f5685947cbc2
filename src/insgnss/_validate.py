"""Input validation shared by the public entry points.

Each helper names the argument, says what was expected and what came, and
raises ``ValueError`` (never ``assert``), so that bad input never turns into a
silent NaN further down.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray


class InsGnssWarning(UserWarning):
    """Base class of the warnings this library issues (numerical trouble, gating)."""


class NumericalWarning(InsGnssWarning):
    """A covariance lost positive definiteness, or a result is numerically doubtful."""


def warn(message: str, category: type[Warning] = NumericalWarning) -> None:
    warnings.warn(message, category, stacklevel=3)


def as_array(
    value: ArrayLike,
    name: str,
    shape: tuple[int | None, ...] | None = None,
    *,
    finite: bool = True,
) -> NDArray[np.float64]:
    """Convert to a float64 array and check its shape and finiteness.

    ``shape`` may hold ``None`` for a free dimension and may start with
    ``...`` semantics via a leading ``-1`` meaning "any leading dimensions".
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"Expected `{name}` to be numeric, got {type(value).__name__}") from exc
    if shape is not None:
        if shape and shape[0] == -1:
            tail = shape[1:]
            ok = arr.ndim >= len(tail) and all(
                s is None or s == d
                for s, d in zip(tail, arr.shape[arr.ndim - len(tail):], strict=True)
            )
            want = "(..., " + ", ".join("n" if s is None else str(s) for s in tail) + ")"
        else:
            ok = arr.ndim == len(shape) and all(
                s is None or s == d for s, d in zip(shape, arr.shape, strict=False)
            )
            want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + (
                ",)" if len(shape) == 1 else ")"
            )
        if not ok:
            raise ValueError(f"Expected `{name}` to have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))
        raise ValueError(
            f"Expected `{name}` to be finite, got {len(bad)} non-finite value(s), "
            f"first at index {tuple(int(i) for i in bad[0])}"
        )
    return arr


def positive(value: ArrayLike, name: str, *, allow_zero: bool = False) -> NDArray[np.float64]:
    """Check that every element is finite and > 0 (or >= 0)."""
    arr = as_array(value, name)
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        word = "non-negative" if allow_zero else "positive"
        raise ValueError(f"Expected `{name}` to be {word}, got {arr[bad].ravel()[0]!r}")
    return arr


def increasing_times(t: ArrayLike, name: str = "t") -> NDArray[np.float64]:
    """Check a 1-D time series that increases strictly."""
    arr = as_array(t, name, (None,))
    if arr.size > 1:
        d = np.diff(arr)
        if np.any(d <= 0):
            k = int(np.argmax(d <= 0))
            raise ValueError(
                f"Expected `{name}` to increase strictly, got {name}[{k + 1}] = {arr[k + 1]!r} "
                f"after {name}[{k}] = {arr[k]!r}"
            )
    return arr


def readonly(a: NDArray) -> NDArray:
    """Mark an array read-only and return it (for arrays held by frozen results)."""
    a.setflags(write=False)
    return a


def interp_rows(t: NDArray, tq: NDArray, y: NDArray) -> NDArray:
    """Linear interpolation of every column of ``y`` (n, k) from times ``t`` to ``tq``."""
    return np.stack([np.interp(tq, t, y[:, i]) for i in range(y.shape[1])], axis=1)
