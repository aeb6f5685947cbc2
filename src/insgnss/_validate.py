"""Input validation shared by the public entry points.

Each helper names the argument, says what was expected and what came, and
raises ``ValueError`` (never ``assert``), so that bad input never turns into a
silent NaN further down.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


class InsGnssWarning(UserWarning):
    """Base class of the warnings this library issues (numerical trouble, gating)."""


class NumericalWarning(InsGnssWarning):
    """A covariance lost positive definiteness, or a result is numerically doubtful."""


def warn(message: str, category: type[Warning] = NumericalWarning) -> None:
    warnings.warn(message, category, stacklevel=3)


def num(x: object) -> str:
    """A number as users write it (``0.5``, ``1e+300``, ``1436038458.5``), not a numpy repr."""
    try:
        return f"{float(x):.12g}"  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return repr(x)


def _is_text(value: object) -> bool:
    """Whether ``value`` is, or holds, a str or bytes (which numpy would parse silently)."""
    if isinstance(value, (str, bytes)):
        return True
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "US":
            return True
        return value.dtype.kind == "O" and any(_is_text(v) for v in value.flat)
    if isinstance(value, (list, tuple)):
        return any(_is_text(v) for v in value)
    return False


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
    Text (``"0.8"``, ``["1", "2"]``) is refused with a ``TypeError``, even where
    numpy would parse it: a number that arrives as a string was read wrongly.
    """
    if _is_text(value):
        raise TypeError(
            f"Expected `{name}` to be numeric, got {type(value).__name__} {value!r}"
            if isinstance(value, (str, bytes))
            else f"Expected `{name}` to be numeric, got a {type(value).__name__} holding text"
        )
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
            if shape == ():
                raise ValueError(f"Expected `{name}` to be a single number, got shape {arr.shape}")
            raise ValueError(f"Expected `{name}` to have shape {want}, got {arr.shape}")
    if finite and not np.isfinite(arr).all():
        if arr.ndim == 0:
            raise ValueError(f"Expected `{name}` to be finite, got {num(arr)}")
        bad = np.argwhere(~np.isfinite(arr))
        raise ValueError(
            f"Expected `{name}` to be finite, got {len(bad)} non-finite value(s), "
            f"first at index {tuple(int(i) for i in bad[0])}"
        )
    return arr


def scalar(value: ArrayLike, name: str) -> float:
    """One finite number (a 0-d array or a Python number), as a float."""
    if type(value) is float and math.isfinite(value):  # the hot path of the step API
        return value
    return float(as_array(value, name, ()))


def positive(value: ArrayLike, name: str, *, allow_zero: bool = False) -> NDArray[np.float64]:
    """Check that every element is finite and > 0 (or >= 0)."""
    arr = as_array(value, name)
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        word = "non-negative" if allow_zero else "positive"
        raise ValueError(f"Expected `{name}` to be {word}, got {num(arr[bad].ravel()[0])}")
    return arr


def increasing_times(t: ArrayLike, name: str = "t") -> NDArray[np.float64]:
    """Check a 1-D time series that increases strictly."""
    arr = as_array(t, name, (None,))
    if arr.size > 1:
        d = np.diff(arr)
        if np.any(d <= 0):
            k = int(np.argmax(d <= 0))
            raise ValueError(
                f"Expected `{name}` to increase strictly, got {name}[{k + 1}] = "
                f"{num(arr[k + 1])} after {name}[{k}] = {num(arr[k])}"
            )
    return arr


def whole_number(value: ArrayLike, name: str, lo: int, hi: int | None = None) -> int:
    """One whole number in [lo, hi] (an int, or a float with no fraction)."""
    if type(value) is int and value >= lo and (hi is None or value <= hi):  # the readers' path
        return value
    if isinstance(value, (bool, str, bytes)) or np.ndim(value) != 0:
        raise TypeError(f"Expected `{name}` to be one whole number, got {value!r}")
    x = scalar(value, name)
    if x != round(x) or x < lo or (hi is not None and x > hi):
        rng = f"in {lo}..{hi}" if hi is not None else f">= {lo}"
        raise ValueError(f"Expected `{name}` to be a whole number {rng}, got {num(x)}")
    return int(x)


#: Positions closer than this to the Earth's centre [m] are refused (``ecef_position``):
#: 357 km below the polar surface, 378 km below the equator; a position in km (6378)
#: or the origin (a zero default, a local origin) is far below it.
R_MIN_M = 6.0e6
TWO_PI = 2.0 * np.pi
#: Largest plausible speed relative to the Earth [m/s]: above a low orbit's 7.9 km/s.
V_MAX_MPS = 1.0e4
#: Longest plausible lever arm on a vehicle [m] (IMU to antenna, body origin to sensor).
LEVER_ARM_MAX_M = 100.0


def ecef_position(
    value: ArrayLike, name: str = "r_e", shape: tuple[int | None, ...] = (-1, 3)
) -> NDArray[np.float64]:
    """An ECEF position [m] (or a stack): finite, and at least ``R_MIN_M`` from the centre."""
    r = as_array(value, name, shape)
    rr = np.einsum("...i,...i->...", r, r) if r.ndim > 1 else float(r @ r)
    if np.any(rr < R_MIN_M * R_MIN_M):
        bad = float(np.sqrt(np.min(rr)))
        hint = (
            "positions in km?" if 5.0e3 <= bad < 5.0e4
            else "at the Earth's centre: a zero default or a local origin?" if bad < 1.0
            else "inside the Earth: geodetic coordinates or a local offset passed?"
        )
        raise ValueError(
            f"Expected `{name}` to be an ECEF position in metres, at least {R_MIN_M:.4g} m "
            f"from the Earth's centre, got |{name}| = {bad:.4g} m ({hint})"
        )
    return r


def angle(value: ArrayLike, name: str, *, limit: float = TWO_PI) -> NDArray[np.float64]:
    """Angles [rad] within +-``limit`` (default 2 pi): beyond it they were degrees."""
    a = as_array(value, name)
    big = np.abs(a) > limit + 1e-9
    if np.any(big):
        lim = "2 pi" if limit == TWO_PI else f"{limit:.4g}"
        raise ValueError(
            f"Expected `{name}` in radians, |{name}| <= {lim} rad, got {num(a[big].ravel()[0])} "
            "(degrees passed where radians are expected?)"
        )
    return a


def norm_at_most(
    value: NDArray[np.float64], name: str, limit: float, unit: str, hint: str
) -> NDArray[np.float64]:
    """Check ``|value| <= limit`` (a (3,) vector, or the last axis of a stack)."""
    n = np.sqrt(np.einsum("...i,...i->...", value, value))
    if np.any(n > limit):
        raise ValueError(
            f"Expected |`{name}`| <= {limit:.4g} {unit}, got {float(np.max(n)):.4g} {unit} ({hint})"
        )
    return value


def at_most(value: ArrayLike, name: str, limit: float, unit: str, hint: str) -> NDArray[np.float64]:
    """Check that every element is finite and at most ``limit`` in magnitude."""
    a = as_array(value, name)
    if np.any(np.abs(a) > limit):
        raise ValueError(
            f"Expected |`{name}`| <= {limit:.4g} {unit}, got {num(a.flat[np.argmax(np.abs(a))])} "
            f"{unit} ({hint})"
        )
    return a


def lever_arm(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """A lever arm (3,) [m], finite, at most ``LEVER_ARM_MAX_M`` long."""
    arm = as_array(value, name, (3,))
    return norm_at_most(arm, name, LEVER_ARM_MAX_M, "m", "a lever arm on a vehicle: "
                        "millimetres or centimetres passed as metres?")


def rotation_matrix(
    value: ArrayLike, name: str, shape: tuple[int | None, ...] = (3, 3), *, tol: float = 1e-6
) -> NDArray[np.float64]:
    """A rotation matrix (or a stack): ``|C C^T - I| <= tol`` and ``det C = +1``."""
    C = as_array(value, name, shape)
    err = np.abs(C @ np.swapaxes(C, -1, -2) - np.eye(3)).max() if C.size else 0.0
    if err > tol:
        raise ValueError(
            f"Expected `{name}` to be a rotation matrix, got |C C^T - I| = {float(err):.3g} "
            f"(tolerance {tol:.3g}; attitude.orthonormalize gives the nearest rotation)"
        )
    det = np.linalg.det(C) if C.size else np.ones(0)
    if np.any(det < 0):
        raise ValueError(
            f"Expected `{name}` to be a rotation matrix (det +1), got a reflection "
            f"(det = {float(np.min(det)):.4g}): one axis flipped, a left-handed frame?"
        )
    return C


def time_windows(value: object, name: str = "outages") -> list[tuple[float, float]]:
    """A sequence of time windows ``(t0, t1)`` [s], each finite with ``t1 > t0``.

    One bare window (``(20.0, 40.0)`` instead of ``[(20.0, 40.0)]``) is refused with
    a message that says so, rather than read as two malformed windows.
    """
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(
            f"Expected `{name}` to be a list of (t0, t1) windows [s], got "
            f"{type(value).__name__} {value!r}"
        )
    items = list(value)  # type: ignore[call-overload]
    if len(items) == 2 and all(np.ndim(w) == 0 and not isinstance(w, (str, bytes))
                               for w in items):
        raise TypeError(
            f"Expected `{name}` to be a list of (t0, t1) windows [s], got one window "
            f"({num(items[0])}, {num(items[1])}): pass [({num(items[0])}, {num(items[1])})]"
        )
    out = []
    for j, window in enumerate(items):
        w = as_array(window, f"{name}[{j}]", (2,))
        if not w[1] > w[0]:
            raise ValueError(
                f"Expected `{name}[{j}]` = (t0, t1) with t1 > t0, got ({num(w[0])}, "
                f"{num(w[1])}) (reversed?)"
            )
        out.append((float(w[0]), float(w[1])))
    return out


def readonly(a: NDArray) -> NDArray:
    """Mark an array read-only and return it (for arrays held by frozen results)."""
    a.setflags(write=False)
    return a


def interp_rows(t: NDArray, tq: NDArray, y: NDArray) -> NDArray:
    """Linear interpolation of every column of ``y`` (n, k) from times ``t`` to ``tq``."""
    return np.stack([np.interp(tq, t, y[:, i]) for i in range(y.shape[1])], axis=1)


def row_index(key: object, n: int, name: str) -> NDArray[np.intp] | slice:
    """Validate a slice, an index array or a boolean mask of ``n`` rows (not one int)."""
    if isinstance(key, slice):
        return key
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        raise TypeError(f"Expected `{name}` to be a slice, an index array or a boolean mask "
                        f"(one sample is `nav[k]`), got the int {key}")
    arr = np.asarray(key)
    if arr.dtype == bool:
        if arr.shape != (n,):
            raise ValueError(f"Expected the boolean mask `{name}` to have shape ({n},), "
                             f"got {arr.shape}")
        return np.flatnonzero(arr)
    if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
        raise TypeError(f"Expected `{name}` to be a slice, a 1-D integer index array or a "
                        f"boolean mask of shape ({n},), got {arr.dtype} of shape {arr.shape}")
    return arr.astype(np.intp)


def time_span(t0_s: object, t1_s: object) -> tuple[float, float]:
    """Validate a time window ``t0_s <= t1_s`` [s] given as two numbers."""
    for name, v in (("t0_s", t0_s), ("t1_s", t1_s)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise TypeError(f"Expected `{name}` to be a number [s], got {type(v).__name__}")
    a, b = float(t0_s), float(t1_s)  # type: ignore[arg-type]
    if np.isnan(a) or np.isnan(b) or b < a:
        raise ValueError(f"Expected `t0_s` <= `t1_s`, got {a} and {b}")
    return a, b


def import_pandas() -> Any:
    """pandas, imported only when a table is asked for (it is an optional dependency)."""
    import importlib

    try:
        return importlib.import_module("pandas")
    except ImportError as exc:  # pragma: no cover - pandas is in the test extra
        raise ImportError("to_frame needs pandas: pip install pandas "
                          "(or insgnss[pandas])") from exc
