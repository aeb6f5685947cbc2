"""IMU logs: this library's CSV format and the shipped drive's logger format.

IMU CSV format
--------------
A comma-separated text file; lines starting with ``#`` are comments (allowed
before the header only); the first other line is the header, whose column
names carry their units. Either rates::

    t_s,fx_mps2,fy_mps2,fz_mps2,wx_radps,wy_radps,wz_radps

(``t_s`` time of the sample [s], ``f*`` specific force [m/s^2], ``w*`` angular
rate [rad/s], sensor axes) or increments::

    t_s,dvx_mps,dvy_mps,dvz_mps,dthx_rad,dthy_rad,dthz_rad

(``dv*`` velocity increment [m/s] and ``dth*`` angle increment [rad], each
integrated over the interval that *ends* at ``t_s``). Columns may come in any
order; every other name is refused. Times must increase strictly. Use GPS
time (:mod:`insgnss.gnss.time`) for ``t_s`` when the file is to be combined
with GNSS data. :func:`write_imu_csv` writes 17 significant digits, so a round
trip is exact.

Checks
------
Both readers refuse, naming the file and line: values that do not look like SI
units (``check_units=True``: the mean ``|f|`` over the first 2 s, or
``|dv|/dt`` for increments, outside [0.2 g, 5 g] unless it is 0; an angular
rate, or ``|dtheta|/dt``, beyond 30 rad/s) and gaps longer than ``max_gap_s``
(default ``max(1 s, 50 x the median interval)``; ``np.inf`` accepts and only
counts them in ``hygiene.n_gaps``). A file that is not text, broken gzip
content, or a header without rows is refused naming the file; a UTF-8
byte-order mark is accepted.

Frames: ``s`` are the raw sensor axes of an IMU; :class:`insgnss.mounting.Mounting`
turns them into the body axes ``b`` (= the ``p`` frame of the rest of the library).
"""

from __future__ import annotations

import gzip
import os
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._text import PathLike, is_float, line_error, read_lines
from .._validate import as_array, increasing_times
from ..gnss.time import SECONDS_PER_WEEK, gps_time
from ..imu_data import ImuData
from ..strapdown import GAP_MEDIANS, MIN_GAP_S, gap_limit

__all__ = [
    "ImuHygiene",
    "read_imu_csv",
    "write_imu_csv",
    "read_rtklibexplorer_imu",
]


@dataclass(frozen=True)
class ImuHygiene:
    """What an IMU reader found wrong with a log, and what it did about it.

    Timing counts (``n_irregular``, ``n_gaps``, ``dt_*``) refer to the rows as
    logged, after cut lines and duplicate time stamps were removed but *before*
    repeated samples were dropped (dropping a repeat merges two intervals into
    one of about twice the nominal, which is not a gap in the logging).

    Attributes
    ----------
    n_rows : int
        Data rows in the file.
    n_cut_lines : int
        First or last lines dropped because they were cut short (a cut line
        elsewhere raises ``ValueError``).
    n_duplicate_times : int
        Rows with the same time stamp as the previous row (dropped; the first
        is kept).
    n_repeated : int
        Rows whose six values all equal the previous row's, with a new time
        stamp (a stale read of the sensor).
    n_dropped : int
        All rows removed: cut lines, duplicate times, and repeated samples when
        the policy is "drop".
    n_irregular : int
        Intervals with ``|dt - dt_median| > dt_tolerance * dt_median`` (gaps
        included).
    n_gaps : int
        Intervals longer than ``gap_factor * dt_median``.
    dt_median_s, dt_min_s, dt_max_s : float
        Median, smallest and largest interval [s] (NaN for fewer than 2 rows).
    dt_tolerance, gap_factor : float
        The thresholds used.
    repeated_policy : {"drop", "keep"}
        What was done with repeated samples.
    n_out_of_order : int
        Rows whose time stamp is earlier than one before them in the file
        (put in time order when the reader was asked to: ``out_of_order="sort"``).
    """

    n_rows: int
    n_cut_lines: int
    n_duplicate_times: int
    n_repeated: int
    n_dropped: int
    n_irregular: int
    n_gaps: int
    dt_median_s: float
    dt_min_s: float
    dt_max_s: float
    dt_tolerance: float
    gap_factor: float
    repeated_policy: str
    n_out_of_order: int = 0

    @property
    def rate_hz(self) -> float:
        """Nominal sample rate [Hz], ``1 / dt_median_s``."""
        return 1.0 / self.dt_median_s


def _clean_imu(
    name: str,
    t: NDArray[np.float64],
    values: NDArray[np.float64],
    linenos: NDArray[np.int64],
    *,
    n_rows: int,
    n_cut: int,
    repeated: str,
    dt_tolerance: float,
    gap_factor: float,
    allow_duplicate_times: bool,
    max_gap_s: float | None,
    n_out_of_order: int = 0,
) -> tuple[NDArray[np.bool_], ImuHygiene]:
    """Check the times, count the hygiene figures, choose the rows to keep."""
    if t.size == 0:
        cut = f" ({n_cut} cut line{'s' if n_cut != 1 else ''} dropped)" if n_cut else ""
        raise ValueError(f"{name}: the file has a header but no data rows{cut}")
    d = np.diff(t)
    if np.any(d < 0):
        k = int(np.argmax(d < 0)) + 1
        raise line_error(
            name, int(linenos[k]),
            f"time {t[k]:.6f} s goes backwards from {t[k - 1]:.6f} s on line {int(linenos[k - 1])}",
        )
    dup = np.r_[False, d == 0]
    if np.any(dup) and not allow_duplicate_times:
        k = int(np.argmax(dup))
        raise line_error(
            name, int(linenos[k]),
            f"time {t[k]:.6f} s repeats the time of line {int(linenos[k - 1])}",
        )
    keep = ~dup
    tk, vk = t[keep], values[keep]
    rep_k = np.r_[False, np.all(vk[1:] == vk[:-1], axis=1)] if tk.size else np.zeros(0, bool)
    dk = np.diff(tk)
    if dk.size:
        med = float(np.median(dk))
        n_irr = int(np.count_nonzero(np.abs(dk - med) > dt_tolerance * med))
        n_gap = int(np.count_nonzero(dk > gap_factor * med))
        dmin, dmax = float(dk.min()), float(dk.max())
        limit = gap_limit(dk, max_gap_s)
        if dmax > limit:
            j = int(np.argmax(dk > limit))
            lk = linenos[keep]
            how = (
                f"the default max({MIN_GAP_S:g} s, {GAP_MEDIANS:g} x the median interval "
                f"{med:.6g} s)"
                if max_gap_s is None else "`max_gap_s`"
            )
            raise line_error(
                name, int(lk[j + 1]),
                f"a gap of {float(dk[j]):.6g} s in the samples, from t = {float(tk[j]):.6f} s "
                f"(line {int(lk[j])}) to t = {float(tk[j + 1]):.6f} s, longer than {limit:.6g} s "
                f"({how}); integrating across it would treat it as one interval. Split the "
                "log there, or pass max_gap_s=np.inf to accept gaps (they are counted in "
                "hygiene.n_gaps)",
            )
    else:
        med = dmin = dmax = float("nan")
        n_irr = n_gap = 0
    if repeated == "drop":
        idx = np.flatnonzero(keep)
        keep[idx[rep_k]] = False
    n_dup = int(np.count_nonzero(dup))
    n_rep = int(np.count_nonzero(rep_k))
    hyg = ImuHygiene(
        n_rows=n_rows,
        n_cut_lines=n_cut,
        n_duplicate_times=n_dup,
        n_repeated=n_rep,
        n_dropped=n_cut + n_dup + (n_rep if repeated == "drop" else 0),
        n_irregular=n_irr,
        n_gaps=n_gap,
        dt_median_s=med,
        dt_min_s=dmin,
        dt_max_s=dmax,
        dt_tolerance=dt_tolerance,
        gap_factor=gap_factor,
        repeated_policy=repeated,
        n_out_of_order=n_out_of_order,
    )
    return keep, hyg


def _check_policy(
    repeated: str,
    dt_tolerance: float,
    gap_factor: float,
    max_gap_s: float | None,
    check_units: bool,
) -> tuple[float, float, float | None]:
    if not isinstance(repeated, str) or repeated not in ("drop", "keep"):
        raise ValueError(f"Expected `repeated` to be 'drop' or 'keep', got {repeated!r}")
    tol = float(as_array(dt_tolerance, "dt_tolerance", ()))
    gap = float(as_array(gap_factor, "gap_factor", ()))
    if not tol > 0:
        raise ValueError(f"Expected `dt_tolerance` to be positive, got {tol!r}")
    if not gap > 1:
        raise ValueError(f"Expected `gap_factor` to be greater than 1, got {gap!r}")
    limit: float | None = None
    if max_gap_s is not None:
        if isinstance(max_gap_s, bool):
            raise TypeError(f"Expected `max_gap_s` to be a number or None, got {max_gap_s!r}")
        limit = float(as_array(max_gap_s, "max_gap_s", (), finite=False))
        if not limit > 0:  # NaN included; np.inf accepted
            raise ValueError(
                f"Expected `max_gap_s` to be a positive number of seconds, np.inf or None, "
                f"got {max_gap_s!r}"
            )
    if not isinstance(check_units, (bool, np.bool_)):
        raise TypeError(f"Expected `check_units` to be True or False, got {check_units!r}")
    return tol, gap, limit


# Times of the IMU CSV format [s]: beyond this magnitude (3000 years), not seconds.
_T_MAX = 1.0e11




# Units: the mean |f| over the first _UNITS_WINDOW_S must lie in [_F_MIN_G, _F_MAX_G] g
# (unless it is 0), and no angular rate may exceed _W_MAX.
_G0 = 9.80665
_UNITS_WINDOW_S = 2.0
_F_MIN_G, _F_MAX_G = 0.2, 5.0
_W_MAX = 30.0


def _check_units(
    name: str,
    kind: str,
    t: NDArray[np.float64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    linenos: NDArray[np.int64],
    cols: tuple[str, ...],
) -> None:
    """Refuse specific forces far from g at the start and angular rates beyond 30 rad/s.

    ``a, b`` are the specific force [m/s^2] and the angular rate [rad/s], or the
    velocity [m/s] and angle [rad] increments (``kind == "increment"``), whose
    rates are taken over each row's interval (the first row's interval is
    unknown and not used).
    """
    override = "pass check_units=False if the data really are like this"
    fcols, wcols = ", ".join(cols[:3]), ", ".join(cols[3:])
    with np.errstate(over="ignore"):
        if kind == "increment":
            if t.size < 2:
                return
            dt = np.diff(t)
            f, w, rows = a[1:] / dt[:, None], b[1:] / dt[:, None], np.arange(1, t.size)
            quantity = "mean |dv|/dt"
        else:
            f, w, rows = a, b, np.arange(t.size)
            quantity = "mean |f|"
        window = t[rows] - t[rows[0]] <= _UNITS_WINDOW_S
        f_norm = np.linalg.norm(f[window], axis=1)
        w_norm = np.linalg.norm(w, axis=1)
    mean_f = float(np.mean(f_norm))
    lo, hi = _F_MIN_G * _G0, _F_MAX_G * _G0
    if mean_f > 0 and not lo <= mean_f <= hi:
        first, last = int(linenos[rows[0]]), int(linenos[rows[window][-1]])
        if kind == "increment":
            hint = (
                "velocity increments in g, or over another interval than the row's?"
                if mean_f < lo else
                "rates (m/s^2) written as increments, or increments in cm/s?"
            )
        else:
            hint = (
                "accelerations in g?" if mean_f < lo else
                "accelerations in cm/s^2 or mg?"
            )
        raise ValueError(
            f"{name}, lines {first}-{last}: the specific force columns {fcols} give a "
            f"{quantity} = {mean_f:.4g} m/s^2 over the first {_UNITS_WINDOW_S:g} s, outside "
            f"[{_F_MIN_G:g} g, {_F_MAX_G:g} g] = [{lo:.3g}, {hi:.3g}] m/s^2 (about 9.8 m/s^2 "
            f"is expected: {hint}); {override}"
        )
    if w_norm.size and not np.all(w_norm <= _W_MAX):
        k = int(np.argmax(~(w_norm <= _W_MAX)))
        c = int(np.argmax(np.abs(b[rows[k]])))
        rate = f"|dtheta|/dt = {float(w_norm[k]):.4g}" if kind == "increment" else (
            f"|omega| = {float(w_norm[k]):.4g}")
        hint = (
            "angle increments in degrees, or rates (rad/s) written as increments?"
            if kind == "increment" else "deg/s?"
        )
        raise line_error(
            name, int(linenos[rows[k]]),
            f"the angular rate columns {wcols} give {rate} rad/s ({cols[3 + c]} = "
            f"{float(b[rows[k], c])!r}), beyond {_W_MAX:g} rad/s ({hint}); {override}",
        )


def _parse_csv_rows(
    name: str, lines: list[str], first: int, ncol: int, *, cut_ends: bool
) -> tuple[NDArray[np.float64], NDArray[np.int64], int]:
    """Parse the comma-separated data lines ``lines[first:]`` into an (m, ncol) array.

    With ``cut_ends`` a malformed first or last data line is dropped and counted;
    any other malformed line raises ``ValueError`` with its line number.
    """
    idx = [i for i in range(first, len(lines)) if lines[i].strip()]
    bad = [i for i in idx if lines[i].count(",") != ncol - 1]
    n_cut = 0
    if cut_ends:
        for pos in (0, -1):
            if idx and not _parses(lines[idx[pos]], ncol):
                end = idx.pop(pos)
                if end in bad:
                    bad.remove(end)
                n_cut += 1
    if bad:
        i = bad[0]
        raise line_error(
            name, i + 1,
            f"expected {ncol} comma-separated fields, got {lines[i].count(',') + 1}: "
            "the line is truncated or malformed",
        )
    linenos = np.array([i + 1 for i in idx], dtype=np.int64)
    if not idx:
        return np.zeros((0, ncol)), linenos, n_cut
    try:
        data = _loadtxt([lines[i] for i in idx])
    except ValueError:
        # the first line that does not parse, by the strict rule, else by loadtxt's own
        i = next((i for i in idx if not _parses(lines[i], ncol)), -1)
        if i < 0:
            i = next(i for i in idx if not _loads(lines[i]))
        raise line_error(name, i + 1, f"a field of {lines[i].strip()!r} is not a number") from None
    if not np.all(np.isfinite(data)):
        r = int(np.argwhere(~np.isfinite(data))[0, 0])
        raise line_error(name, int(linenos[r]), "a field is not finite (nan or inf)")
    return data, linenos, n_cut


def _loadtxt(rows: list[str]) -> NDArray[np.float64]:
    return np.loadtxt(rows, delimiter=",", dtype=float, ndmin=2, comments=None)


def _loads(line: str) -> bool:
    try:
        _loadtxt([line])
    except ValueError:
        return False
    return True


def _parses(line: str, ncol: int) -> bool:
    parts = line.split(",")
    return len(parts) == ncol and all(is_float(p) for p in parts)


def _header(name: str, lines: list[str], *, comments: bool) -> tuple[int, list[str]]:
    """Index of the header line and its stripped column names."""
    i = 0
    while i < len(lines) and (
        not lines[i].strip() or (comments and lines[i].lstrip().startswith("#"))
    ):
        i += 1
    if i == len(lines):
        raise line_error(name, max(i, 1), "the file has no header line")
    return i, [c.strip() for c in lines[i].split(",")]


_RATE_COLS = ("fx_mps2", "fy_mps2", "fz_mps2", "wx_radps", "wy_radps", "wz_radps")


_INC_COLS = ("dvx_mps", "dvy_mps", "dvz_mps", "dthx_rad", "dthy_rad", "dthz_rad")


def _order_rows(
    name: str, t: NDArray, vals: NDArray, linenos: NDArray, out_of_order: str, duplicates: str
) -> tuple[NDArray, NDArray, NDArray, int]:
    """The rows in time order if asked ("sort"), and a check of repeated times."""
    if out_of_order not in ("raise", "sort"):
        raise ValueError(f"Expected `out_of_order` to be 'raise' or 'sort', got {out_of_order!r}")
    if duplicates not in ("raise", "drop"):
        raise ValueError(f"Expected `duplicates` to be 'raise' or 'drop', got {duplicates!r}")
    late = t < np.maximum.accumulate(t)
    n_late = int(np.count_nonzero(late))
    if n_late and out_of_order == "raise":
        k = int(np.argmax(late))
        raise line_error(
            name, int(linenos[k]),
            f"time {t[k]:.6f} s goes backwards from {t[k - 1]:.6f} s on line "
            f"{int(linenos[k - 1])} ({n_late} row{'s' if n_late > 1 else ''} out of order "
            "in the file; out_of_order='sort' puts them in time order)",
        )
    if n_late and out_of_order == "sort":
        order = np.argsort(t, kind="stable")
        t, vals, linenos = t[order], vals[order], linenos[order]
    same = np.flatnonzero(np.diff(t) == 0) + 1
    differ = same[np.any(vals[same] != vals[same - 1], axis=1)]
    if same.size and not differ.size and duplicates == "raise":
        k = int(same[0])
        raise line_error(
            name, int(linenos[k]),
            f"line repeats line {int(linenos[k - 1])} exactly, time and values ({same.size} "
            "such rows; duplicates='drop' drops them)",
        )
    if differ.size:
        k = int(differ[0])
        raise line_error(
            name, int(linenos[k]),
            f"time {t[k]:.6f} s repeats the time of line {int(linenos[k - 1])} with other "
            "values: which of the two is the sample cannot be known; repair the log",
        )
    return t, vals, linenos, n_late


def read_imu_csv(
    path: PathLike,
    *,
    repeated: Literal["keep", "drop"] = "keep",
    dt_tolerance: float = 0.25,
    gap_factor: float = 1.5,
    max_gap_s: float | None = None,
    check_units: bool = True,
    out_of_order: Literal["raise", "sort"] = "raise",
    duplicates: Literal["raise", "drop"] = "raise",
    rates: Literal["point", "mean"] = "point",
) -> ImuData:
    """Read an IMU file in this library's CSV format (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The file, plain or gzip-compressed.
    repeated : {"keep", "drop"}
        Policy for rows repeating all six values of the previous row: "keep"
        (default: a file in this format is taken as written; they are only
        counted) or "drop". Dropping is refused for increments, where it would
        lose part of the integral.
    dt_tolerance : float
        An interval is irregular when it differs from the median interval by
        more than this fraction of it.
    gap_factor : float
        An interval longer than this multiple of the median is a gap, counted
        in ``hygiene.n_gaps``.
    max_gap_s : float or None
        The longest interval accepted [s]; a longer one raises. None (default):
        ``max(1 s, 50 * median interval)``; ``np.inf``: accept every gap (they
        are only counted).
    check_units : bool
        Check that the values look like SI units (default True): the mean
        ``|f|`` over the first 2 s (increments: ``|dv|/dt``) must lie in
        [0.2 g, 5 g] unless it is 0, and no angular rate (increments:
        ``|dtheta|/dt``) may exceed 30 rad/s. False skips both checks, for
        exotic data (free fall, a centrifuge, a spinning projectile).
    out_of_order : {"raise", "sort"}
        Rows whose time goes back: "raise" (default, naming the line) or "sort"
        them into time order (a logger that writes buffered samples late), the
        count in ``hygiene.n_out_of_order``.
    rates : {"point", "mean"}
        What the rates of a rate file are: "point" samples of the instantaneous
        rate (integrated by the trapezoidal rule,
        :meth:`insgnss.imu_data.ImuData.from_point_rates`), or "mean" rates over
        the interval that ends at each stamp (most MEMS IMUs' filtered output:
        :meth:`~insgnss.imu_data.ImuData.from_mean_rates`, exact for them).
    duplicates : {"raise", "drop"}
        Rows that repeat the previous row exactly, time and values (a sample
        logged twice): "raise" (default, naming the line) or "drop" them, the
        count in ``hygiene.n_duplicate_times``. A repeated time with other
        values always raises: which row is the sample is not knowable.

    Returns
    -------
    ImuData
        Sensor axes (``frame "s"``), the file's name as ``source``, the counts in
        ``hygiene``. A rate file's ``n`` rows give ``n - 1`` intervals between
        them (``rates="point"``) or ``n`` intervals ending at them, the first as
        long as the median (``rates="mean"``); an increment file's rows are its
        intervals, the first starting one median interval before its ``t_s``.

    Raises
    ------
    ValueError
        Naming the file and line: an unknown, missing or repeated column, a
        truncated line, a value that is not a finite number, a time beyond
        1e11 s in magnitude (not seconds), a time that does not increase
        strictly, a gap longer than ``max_gap_s``, values that
        fail the unit check. Naming the file: a file that is not text (a NUL
        byte, bytes that are not UTF-8), broken gzip content, a header with no
        data rows.
    FileNotFoundError
        The file does not exist; the exception is also a ``ValueError``.

    Notes
    -----
    A UTF-8 byte-order mark at the start of the file is ignored.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "imu.csv"
    >>> write_imu_csv(p, [0.0, 0.01], f_s=[[0, 0, -9.8]] * 2, omega_s=[[0, 0, 0]] * 2)
    >>> imu = read_imu_csv(p)
    >>> imu.n, float(imu.f[0, 2]), imu.origin
    (1, -9.8, 'point rates')
    """
    tol, gap, limit = _check_policy(repeated, dt_tolerance, gap_factor, max_gap_s, check_units)
    name, lines = read_lines(path)
    h, cols = _header(name, lines, comments=True)
    for c in cols:
        if c not in ("t_s",) + _RATE_COLS + _INC_COLS:
            raise line_error(
                name, h + 1,
                f"unknown column {c!r}; expected t_s with either {', '.join(_RATE_COLS)} "
                f"or {', '.join(_INC_COLS)}",
            )
    if len(set(cols)) != len(cols):
        raise line_error(name, h + 1, "a column appears twice in the header")
    if set(cols) == {"t_s", *_RATE_COLS}:
        want, kind = _RATE_COLS, "rate"
    elif set(cols) == {"t_s", *_INC_COLS}:
        want, kind = _INC_COLS, "increment"
    else:
        raise line_error(
            name, h + 1,
            f"columns {cols} are neither t_s + {', '.join(_RATE_COLS)} "
            f"nor t_s + {', '.join(_INC_COLS)}",
        )
    if kind == "increment" and repeated == "drop":
        raise ValueError(
            "Expected `repeated` to be 'keep' for an increment file, got 'drop' "
            "(dropping an increment would lose part of the integral)"
        )
    for i in range(h + 1, len(lines)):
        if lines[i].lstrip().startswith("#"):
            raise line_error(name, i + 1, "comment lines are allowed only before the header")
    data, linenos, _ = _parse_csv_rows(name, lines, h + 1, len(cols), cut_ends=False)
    t = data[:, cols.index("t_s")]
    if np.any(np.abs(t) > _T_MAX):
        r = int(np.argmax(np.abs(t) > _T_MAX))
        raise line_error(
            name, int(linenos[r]),
            f"t_s = {float(t[r])!r} is beyond {_T_MAX:g} s in magnitude (3000 years; "
            "times in ms, us or ns?)",
        )
    vals = np.column_stack([data[:, cols.index(c)] for c in want]).reshape(-1, 6)
    t, vals, linenos, n_late = _order_rows(name, t, vals, linenos, out_of_order, duplicates)
    keep, hyg = _clean_imu(
        name, t, vals, linenos, n_rows=len(t), n_cut=0, repeated=repeated,
        dt_tolerance=tol, gap_factor=gap, allow_duplicate_times=duplicates == "drop",
        max_gap_s=limit, n_out_of_order=n_late,
    )
    t, vals = t[keep], vals[keep]
    if check_units:
        _check_units(name, kind, t, vals[:, :3], vals[:, 3:], linenos[keep], want)
    if rates not in ("point", "mean"):
        raise ValueError(f"Expected `rates` to be 'point' or 'mean', got {rates!r}")
    return _imu_data(name, kind if kind == "increment" else rates, t, vals[:, 3:], vals[:, :3],
                     hyg)


def write_imu_csv(
    path: PathLike,
    t: ArrayLike,
    *,
    f_s: ArrayLike | None = None,
    omega_s: ArrayLike | None = None,
    dv_s: ArrayLike | None = None,
    dtheta_s: ArrayLike | None = None,
    comments: tuple[str, ...] | list[str] = (),
) -> None:
    """Write IMU samples in this library's CSV format (see the module docstring).

    Give either rates (``f_s`` and ``omega_s``) or increments (``dv_s`` and
    ``dtheta_s``). Values are written with 17 significant digits, so
    :func:`read_imu_csv` gives back exactly the same floats. A path ending in
    ``.gz`` is written gzip-compressed.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (overwritten).
    t : array_like, shape (n,)
        Sample times [s], strictly increasing (GPS time recommended).
    f_s : array_like, shape (n, 3), optional
        Specific force, sensor axes [m/s^2].
    omega_s : array_like, shape (n, 3), optional
        Angular rate, sensor axes [rad/s].
    dv_s : array_like, shape (n, 3), optional
        Velocity increments over the interval ending at ``t`` [m/s].
    dtheta_s : array_like, shape (n, 3), optional
        Angle increments over the interval ending at ``t`` [rad].
    comments : sequence of str
        Lines written before the header, each prefixed by ``#`` and a space.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "inc.csv"
    >>> write_imu_csv(p, [0.01], dv_s=[[0, 0, -0.098]], dtheta_s=[[0, 0, 1e-4]])
    >>> p.read_text().splitlines()[0]
    't_s,dvx_mps,dvy_mps,dvz_mps,dthx_rad,dthy_rad,dthz_rad'
    """
    t = increasing_times(t, "t")
    rates = f_s is not None or omega_s is not None
    incs = dv_s is not None or dtheta_s is not None
    if rates == incs:
        raise ValueError(
            "Expected either `f_s` and `omega_s` (rates) or `dv_s` and `dtheta_s` "
            "(increments), got " + ("both kinds" if rates else "neither")
        )
    if rates:
        if f_s is None or omega_s is None:
            raise ValueError("Expected both `f_s` and `omega_s`, got only one")
        cols = _RATE_COLS
        a = as_array(f_s, "f_s", (t.size, 3))
        b = as_array(omega_s, "omega_s", (t.size, 3))
    else:
        if dv_s is None or dtheta_s is None:
            raise ValueError("Expected both `dv_s` and `dtheta_s`, got only one")
        cols = _INC_COLS
        a = as_array(dv_s, "dv_s", (t.size, 3))
        b = as_array(dtheta_s, "dtheta_s", (t.size, 3))
    out = [f"# {c}" for c in comments]
    out.append(",".join(("t_s",) + cols))
    table = np.column_stack([t, a, b])
    out.extend(",".join(repr(float(x)) for x in row) for row in table)
    text = ("\n".join(out) + "\n").encode("utf-8")
    if os.fspath(path).endswith(".gz"):
        text = gzip.compress(text, compresslevel=9, mtime=0)
    with open(path, "wb") as fh:
        fh.write(text)


_WEEK_MAX = 1.0e5  # a GPS week number (year 3900): beyond it, a corrupted field


_DRIVE_IMU_COLS = (
    "gps_week",
    "gps_tow_s",
    "acc_x_mps2",
    "acc_y_mps2",
    "acc_z_mps2",
    "gyro_x_radps",
    "gyro_y_radps",
    "gyro_z_radps",
)


def read_rtklibexplorer_imu(
    path: PathLike,
    *,
    repeated: Literal["drop", "keep"] = "drop",
    dt_tolerance: float = 0.25,
    gap_factor: float = 1.5,
    max_gap_s: float | None = None,
    check_units: bool = True,
    rates: Literal["point", "mean"] = "point",
) -> ImuData:
    """Read the rtklibexplorer GNSS_IMU drive's IMU CSV (GPS-stamped, SI units).

    The header is ``gps_week,gps_tow_s,acc_x_mps2,acc_y_mps2,acc_z_mps2,
    gyro_x_radps,gyro_y_radps,gyro_z_radps`` and optionally ``imu_counter_ms``
    (read and ignored). Values are in the raw sensor axes; rotate them into the
    body with :meth:`Mounting.apply`.

    Policies:

    - a cut (malformed) *first or last* data line is dropped and counted in
      ``hygiene.n_cut_lines``; a malformed line elsewhere raises;
    - a row with the same time stamp as the previous row is dropped (the first
      is kept) and counted; a time going backwards raises;
    - repeated samples (all six values equal to the previous row's, new time)
      look like stale reads of the sensor (a logger that polled before the
      sensor had a new sample; ``docs/real_data.md`` on the shipped drive).
      ``repeated="drop"`` (default) removes them,
      so each kept row is a distinct measurement and its value holds until the
      next kept row; ``"keep"`` leaves them, as upstream does. Both count them.

    Parameters
    ----------
    path : str or os.PathLike
        The file, plain or gzip-compressed (the shipped copy:
        ``insgnss.io.datasets.data_path("drive_0708_imu_gpst.csv.gz")``).
    repeated : {"drop", "keep"}
        Policy for repeated samples, see above.
    dt_tolerance : float
        An interval is irregular when it differs from the median by more than
        this fraction of it (default 0.25: the 8-11 ms spacing at 10 ms nominal
        counts as regular).
    gap_factor : float
        An interval longer than this multiple of the median is a gap, counted
        in ``hygiene.n_gaps``.
    max_gap_s : float or None
        The longest interval accepted [s], as for :func:`read_imu_csv`.
    check_units : bool
        The unit check of :func:`read_imu_csv` (specific force near g at the
        start, angular rates within 30 rad/s); False skips it.
    rates : {"point", "mean"}
        As for :func:`read_imu_csv`: "point" (default, as the drive's filter
        runs are tuned) integrates the rows by the trapezoidal rule; "mean"
        takes each row as the mean over the interval ending at it, so that
        ``ImuData.f`` and ``.omega`` are the rows as logged (for an Allan
        deviation of the samples).

    Returns
    -------
    ImuData
        Sensor axes, GPS time [s since 1980-01-06].

    Raises
    ------
    ValueError
        Naming the file and line: an unknown or missing column, a malformed line
        inside the file, a value that is not a finite number, a week that is not
        a week number, a time of week outside [0, 604800) s, a time going
        backwards, a gap longer than ``max_gap_s``, values that fail the unit
        check. Naming the file: a file that is not text, broken gzip content,
        a header with no data rows.
    FileNotFoundError
        The file does not exist; the exception is also a ``ValueError``.

    Examples
    --------
    >>> from insgnss.io.datasets import data_path
    >>> log = read_rtklibexplorer_imu(data_path("drive_0708_imu_gpst.csv.gz"))
    >>> log.hygiene.n_rows, log.hygiene.n_repeated, log.n
    (54858, 1138, 53719)
    """
    tol, gap, limit = _check_policy(repeated, dt_tolerance, gap_factor, max_gap_s, check_units)
    name, lines = read_lines(path)
    h, cols = _header(name, lines, comments=False)
    for c in cols:
        if c not in _DRIVE_IMU_COLS + ("imu_counter_ms",):
            raise line_error(
                name, h + 1,
                f"unknown column {c!r}; expected {','.join(_DRIVE_IMU_COLS)}[,imu_counter_ms]",
            )
    missing = [c for c in _DRIVE_IMU_COLS if c not in cols]
    if missing or len(set(cols)) != len(cols):
        what = f"lacks {missing}" if missing else "repeats a column"
        raise line_error(name, h + 1, f"the header {what}")
    data, linenos, n_cut = _parse_csv_rows(name, lines, h + 1, len(cols), cut_ends=True)
    week = data[:, cols.index("gps_week")]
    wrong = (week != np.round(week)) | ~((week >= 0) & (week <= _WEEK_MAX))
    if np.any(wrong):
        r = int(np.argmax(wrong))
        raise line_error(name, int(linenos[r]), f"gps_week {float(week[r])!r} is not a week number")
    tow = data[:, cols.index("gps_tow_s")]
    wrong = ~((tow >= 0.0) & (tow < SECONDS_PER_WEEK))
    if np.any(wrong):
        r = int(np.argmax(wrong))
        raise line_error(
            name, int(linenos[r]),
            f"gps_tow_s {float(tow[r])!r} is outside [0, {SECONDS_PER_WEEK:g}) s",
        )
    t = gps_time(week, tow)
    vals = np.column_stack([data[:, cols.index(c)] for c in _DRIVE_IMU_COLS[2:]])
    keep, hyg = _clean_imu(
        name, t, vals, linenos, n_rows=len(t) + n_cut, n_cut=n_cut, repeated=repeated,
        dt_tolerance=tol, gap_factor=gap, allow_duplicate_times=True, max_gap_s=limit,
    )
    if check_units:
        _check_units(name, "rate", t[keep], vals[keep, :3], vals[keep, 3:], linenos[keep],
                     _DRIVE_IMU_COLS[2:])
    if rates not in ("point", "mean"):
        raise ValueError(f"Expected `rates` to be 'point' or 'mean', got {rates!r}")
    return _imu_data(name, rates, t[keep], vals[keep, 3:], vals[keep, :3], hyg)


def _imu_data(name: str, kind: str, t: NDArray, w: NDArray, f: NDArray,
              hyg: ImuHygiene) -> ImuData:
    """The checked rows of a file as ImuData: ``kind`` "point", "mean" or "increment"."""
    if len(t) < 2:
        raise ValueError(f"{name}: one data row; IMU data need at least two (an interval "
                         "between them, or the interval of the first row)")
    # the file's rows were checked above, with its lines in the messages
    kw: dict[str, Any] = dict(frame="s", source=name, check_units=False, max_gap_s=np.inf)
    if kind == "point":
        imu = ImuData.from_point_rates(t, w, f, **kw)
    elif kind == "mean":
        imu = ImuData.from_mean_rates(t, w, f, **kw)
    else:
        imu = ImuData.from_increments(t, w, f, **kw)
    return replace(imu, hygiene=hyg)
