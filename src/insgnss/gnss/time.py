"""GPS time: the week, the epoch, and conversions between calendar, week/TOW and seconds.

Every continuous time of the library's readers is **GPS seconds since the GPS
epoch, 1980-01-06 00:00:00 GPST, without leap seconds**:
``t = week * SECONDS_PER_WEEK + tow`` (:func:`gps_time`). Around 2025 that is
about 1.44e9 s, which float64 resolves to 2.4e-7 s. The one home of the GPS time
constants and conversions of the library.
"""

from __future__ import annotations

import datetime as _dt

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array, num, whole_number

__all__ = [
    "SECONDS_PER_WEEK",
    "GPS_EPOCH",
    "gps_week_tow",
    "gps_time",
    "week_difference",
]


#: Seconds in a GPS week [s]; a float, as every time it is combined with.
SECONDS_PER_WEEK = 604800.0


#: Day 0 of GPS time (00:00:00 GPST, the start of week 0).
GPS_EPOCH = _dt.date(1980, 1, 6)


def gps_week_tow(
    year: int, month: int, day: int, hour: int = 0, minute: int = 0, second: float = 0.0
) -> tuple[int, float]:
    """GPS week and seconds of week of a calendar date-time given in GPS time.

    Parameters
    ----------
    year, month, day : int
        A date on or after the GPS epoch, 1980-01-06 (four-digit year).
    hour, minute : int
        In 0..23 and 0..59.
    second : float
        In [0, 61) (60.x only in a leap second of a UTC time stamp).

    Raises
    ------
    ValueError
        A field out of range or not a whole number (naming it), a date that does
        not exist, or one before the GPS epoch.
    TypeError
        Text or arrays.

    Examples
    --------
    >>> gps_week_tow(2024, 3, 7, 2, 0, 0.0)
    (2304, 352800.0)
    """
    y = whole_number(year, "year", 1)
    mo = whole_number(month, "month", 1, 12)
    d = whole_number(day, "day", 1, 31)
    hh = whole_number(hour, "hour", 0, 23)
    mi = whole_number(minute, "minute", 0, 59)
    sec = second if type(second) is float else float(as_array(second, "second", ()))
    if not 0.0 <= sec < 61.0:
        raise ValueError(f"Expected `second` in [0, 61), got {num(sec)}")
    try:
        date = _dt.date(y, mo, d)
    except ValueError:
        raise ValueError(
            f"Expected a calendar date, got {y:04d}-{mo:02d}-{d:02d} (`day` = {d} does not "
            "exist in that month)"
        ) from None
    days = (date - GPS_EPOCH).days
    if days < 0:
        raise ValueError(
            f"Expected a date on or after the GPS epoch 1980-01-06, got {date.isoformat()} "
            f"(`year` = {y}: a two-digit year, or a date in another time scale?)"
        )
    week, dow = divmod(days, 7)
    return int(week), dow * 86400.0 + hh * 3600.0 + mi * 60.0 + sec


def gps_time(week: ArrayLike, tow: ArrayLike) -> NDArray[np.float64]:
    """Continuous GPS time [s since 1980-01-06 00:00:00 GPST] from week and time of week.

    Parameters
    ----------
    week : array_like
        GPS week number (full, not modulo 1024): whole numbers >= 0.
    tow : array_like
        Time of week [s], in [0, 604800).

    Returns
    -------
    ndarray
        ``week * SECONDS_PER_WEEK + tow`` [s].

    Raises
    ------
    ValueError
        A negative or fractional week, a time of week outside [0, 604800) s
        (carry whole weeks into ``week``), non-finite values.

    Examples
    --------
    >>> float(gps_time(2374, 243258.499))
    1436038458.499
    """
    w = as_array(week, "week")
    bad = (w < 0) | (w != np.round(w))
    if np.any(bad):
        raise ValueError(
            f"Expected `week` to hold whole GPS week numbers >= 0, got {num(w[bad].ravel()[0])}"
        )
    s = as_array(tow, "tow")
    bad = (s < 0.0) | (s >= SECONDS_PER_WEEK)
    if np.any(bad):
        raise ValueError(
            f"Expected `tow` in [0, {SECONDS_PER_WEEK:.0f}) s (a time of week), got "
            f"{num(s[bad].ravel()[0])} (carry whole weeks into `week`)"
        )
    return w * SECONDS_PER_WEEK + s


def week_difference(dt: NDArray[np.float64]) -> NDArray[np.float64]:
    """A difference of times of week reduced to half a week either side [s].

    ``dt - SECONDS_PER_WEEK * round(dt / SECONDS_PER_WEEK)``, in
    [-302400, 302400] s: the week-crossover rule of IS-GPS-200 20.3.3.3.3.1 for
    ``t - toe`` and ``t - toc``. No input checks (the ephemeris hot path).

    Examples
    --------
    >>> week_difference(np.array([3600.0 - 603000.0]))  # 1 h into the week, toe 1.5 h before
    array([5400.])
    """
    return dt - SECONDS_PER_WEEK * np.round(dt / SECONDS_PER_WEEK)
