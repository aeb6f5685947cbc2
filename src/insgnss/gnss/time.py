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

from .._validate import as_array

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

    Examples
    --------
    >>> gps_week_tow(2024, 3, 7, 2, 0, 0.0)
    (2304, 352800.0)
    """
    days = (_dt.date(int(year), int(month), int(day)) - GPS_EPOCH).days
    week, dow = divmod(days, 7)
    return int(week), dow * 86400.0 + hour * 3600.0 + minute * 60.0 + float(second)


def gps_time(week: ArrayLike, tow: ArrayLike) -> NDArray[np.float64]:
    """Continuous GPS time [s since 1980-01-06 00:00:00 GPST] from week and time of week.

    Parameters
    ----------
    week : array_like
        GPS week number (full, not modulo 1024).
    tow : array_like
        Time of week [s].

    Returns
    -------
    ndarray
        ``week * SECONDS_PER_WEEK + tow`` [s].

    Examples
    --------
    >>> float(gps_time(2374, 243258.499))
    1436038458.499
    """
    return as_array(week, "week") * SECONDS_PER_WEEK + as_array(tow, "tow")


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
