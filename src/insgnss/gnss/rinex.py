"""RINEX 3.0x GPS navigation and observation files (small self-contained readers).

Navigation records become :class:`insgnss.gnss.satellites.Ephemeris`; RINEX files
already store radians and rad/s. Observation epochs are GPS time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._text import PathLike, line_error, read_lines, to_float, to_int
from .satellites import Ephemeris
from .time import SECONDS_PER_WEEK, gps_week_tow

__all__ = [
    "read_rinex_nav",
    "ObsEpochs",
    "read_rinex_obs",
]


def _header(lines: list[str], name: str, kind: str) -> tuple[int, float, str]:
    """Check the RINEX VERSION / TYPE line; return (index after header, version, system)."""
    if not lines or "RINEX VERSION / TYPE" not in lines[0]:
        raise ValueError(f"{name}: expected a RINEX file starting with 'RINEX VERSION / TYPE'")
    first = lines[0]
    try:
        version = to_float(first[:9])
    except ValueError:
        raise line_error(name, 1, f"cannot read the RINEX version from {first[:9]!r}") from None
    if not 3.0 <= version < 4.0:
        raise line_error(name, 1, f"expected RINEX version 3.0x, got {version}")
    if first[20:21] != kind:
        raise line_error(name, 1, f"expected RINEX file type {kind!r}, got {first[20:21]!r}")
    system = first[40:41] or "G"
    for k, line in enumerate(lines):
        if "END OF HEADER" in line[60:]:
            return k + 1, version, system
    raise ValueError(f"{name}: no 'END OF HEADER' line")


# (start, width) of year, month, day, hour, minute (, second) in epoch lines
_NAV_EPOCH_COLUMNS = ((4, 4), (9, 2), (12, 2), (15, 2), (18, 2), (21, 2))


_OBS_EPOCH_COLUMNS = ((2, 4), (7, 2), (10, 2), (13, 2), (16, 2))


def _ints(line: str, columns: tuple[tuple[int, int], ...]) -> list[int]:
    return [to_int(line[c : c + w]) for c, w in columns]


def _week_tow(
    name: str, lineno: int, y: int, mo: int, d: int, hh: int, mi: int, sec: float
) -> tuple[int, float]:
    """GPS week and time of week of an epoch, refusing dates and clock times that are none."""
    stamp = f"{y:04d}-{mo:02d}-{d:02d} {hh:02d}:{mi:02d}:{sec:010.7f}"
    if not (0 <= hh < 24 and 0 <= mi < 60 and 0.0 <= sec < 61.0):
        raise line_error(name, lineno, f"epoch {stamp} is not a time of day")
    try:
        week, tow = gps_week_tow(y, mo, d, hh, mi, sec)
    except (ValueError, OverflowError) as exc:
        raise line_error(name, lineno, f"epoch {stamp} is not a date ({exc})") from None
    if week < 0:
        raise line_error(name, lineno, f"epoch {stamp} is before the GPS epoch 1980-01-06")
    return week, tow


def _num(text: str, name: str, lineno: int) -> float:
    """A RINEX number (``D`` exponents allowed); NaN for a blank field."""
    text = text.strip()
    if not text:
        return float("nan")
    try:
        value = to_float(text.replace("D", "E").replace("d", "e"))
    except ValueError:
        raise line_error(name, lineno, f"cannot read a number from {text!r}") from None
    if not math.isfinite(value):
        raise line_error(name, lineno, f"the number {text!r} is not finite")
    return value


def read_rinex_nav(path: PathLike) -> list[Ephemeris]:
    """Read the GPS LNAV records of a RINEX 3.0x navigation file.

    A self-contained fixed-column reader (RINEX 3.04/3.05 section 6 and
    table A4); mixed-constellation files are accepted and their non-GPS
    records skipped, ``D`` exponents and gzip compression are handled. Angles
    are stored by RINEX in radians already, so no conversion is applied. The
    GPS week is the continuous week of the file ("to go with TOE"). Records
    with blank orbit fields are rejected, and so are values no GPS ephemeris
    has (see Raises).

    Parameters
    ----------
    path : str or os.PathLike
        The navigation file (``*.rnx``, ``*.YYn``, optionally gzipped).

    Returns
    -------
    list of Ephemeris
        In file order.

    Raises
    ------
    ValueError
        Naming the file and line: not RINEX 3.0x navigation data, a record
        that is not 8 lines long, a field that is not a number (or not finite),
        a PRN that is not 01-99, an epoch that is not a date and time after
        1980-01-06, blank orbit fields, or an implausible value: an
        eccentricity outside [0, 1), ``sqrtA`` outside [1000, 10000] m^1/2, an
        inclination outside [0, pi] rad or an angle beyond 2 pi rad (degrees?),
        ``toe`` outside [0, 604800) s, a week, health or IODE that is not a
        non-negative integer. Naming the file: a file that is not text,
        broken gzip content.
    FileNotFoundError
        The file does not exist; the exception is also a ``ValueError``.
    """
    name, lines = read_lines(path, encoding="latin-1")
    start, _, _ = _header(lines, name, "N")
    out: list[Ephemeris] = []
    n_other = 0
    k = start
    while k < len(lines):
        line = lines[k]
        if not line.strip():
            k += 1
            continue
        if not (line[0].isascii() and line[0].isupper()):
            raise line_error(
                name, k + 1,
                "expected the start of a navigation record (a system letter such as 'G')",
            )
        # a record is its first line plus the continuation lines that start with blanks
        end = k + 1
        while end < len(lines) and lines[end][:1] == " " and lines[end].strip():
            end += 1
        if line[0] == "G":
            out.append(_nav_record(lines[k:end], name, k + 1))
        else:
            n_other += 1
        k = end
    if not out:
        raise ValueError(
            f"{name}: no GPS navigation records ({n_other} records of other systems skipped)"
        )
    return out


_TWO_PI = 2.0 * math.pi


def _nav_record(rec: list[str], name: str, lineno: int) -> Ephemeris:
    if len(rec) != 8:
        raise line_error(
            name, lineno, f"GPS navigation record has {len(rec)} lines, expected 8"
        )
    head = rec[0]
    try:
        prn = to_int(head[1:3])
        y, mo, d, hh, mi, ss = _ints(head, _NAV_EPOCH_COLUMNS)
    except ValueError:
        raise line_error(name, lineno, f"cannot read PRN and epoch from {head[:23]!r}") from None
    if not 1 <= prn <= 99:
        raise line_error(name, lineno, f"PRN {head[:3]!r} is not G01-G99")
    vals = [_num(head[c : c + 19], name, lineno) for c in (23, 42, 61)]
    for m, line in enumerate(rec[1:8]):
        line = line.ljust(80)
        vals += [_num(line[c : c + 19], name, lineno + 1 + m) for c in (4, 23, 42, 61)]
    # RINEX 3.04 table A4: SV/epoch/clock line, then broadcast orbits 1..7
    (af0, af1, af2,
     iode, crs, dn, M0,
     cuc, e, cus, sqrtA,
     toe, cic, omega0, cis,
     i0, crc, omega, omega_dot,
     idot, _l2_codes, week, _l2p_flag,
     _ura, health, tgd, _iodc) = vals[:27]  # fmt: skip
    needed = (af0, af1, af2, crs, dn, M0, cuc, e, cus, sqrtA, toe, cic, omega0, cis, i0, crc,
              omega, omega_dot, idot, week)
    if not np.all(np.isfinite(needed)):
        raise line_error(name, lineno, f"GPS navigation record G{prn:02d} has blank fields")
    # the line of each field: orbit line m holds vals[3 + 4 (m - 1) : 3 + 4 m]
    checks = (
        (8, "eccentricity", 0.0 <= e < 1.0, "outside [0, 1)"),
        (10, "sqrtA", 1.0e3 <= sqrtA <= 1.0e4, "outside [1000, 10000] m^1/2: not a GPS orbit"),
        (11, "toe", 0.0 <= toe < SECONDS_PER_WEEK, "outside [0, 604800) s"),
        (15, "inclination i0", 0.0 <= i0 <= math.pi, "outside [0, pi] rad (in degrees?)"),
        (6, "M0", abs(M0) <= _TWO_PI, "beyond 2 pi rad (in degrees?)"),
        (13, "OMEGA0", abs(omega0) <= _TWO_PI, "beyond 2 pi rad (in degrees?)"),
        (17, "omega", abs(omega) <= _TWO_PI, "beyond 2 pi rad (in degrees?)"),
        (21, "week", week == round(week) and 0 <= week <= 1.0e5, "is not a GPS week number"),
        (24, "health", _count(health), "is not a non-negative integer"),
        (3, "IODE", _count(iode), "is not a non-negative integer"),
    )
    for index, what, ok, why in checks:
        if not ok:
            raise line_error(
                name, lineno + (index + 1) // 4,
                f"G{prn:02d}: {what} = {vals[index]!r} {why}",
            )
    _, toc = _week_tow(name, lineno, y, mo, d, hh, mi, ss)
    try:
        return Ephemeris(
            prn=prn, toe=toe, toc=toc, week=int(week), sqrtA=sqrtA, e=e, M0=M0, delta_n=dn,
            omega0=omega0, i0=i0, omega=omega, omega_dot=omega_dot, idot=idot, cuc=cuc, cus=cus,
            crc=crc, crs=crs, cic=cic, cis=cis, af0=af0, af1=af1, af2=af2,
            tgd=0.0 if np.isnan(tgd) else tgd,
            health=0 if np.isnan(health) else int(health),
            iode=0 if np.isnan(iode) else int(iode),
        )
    except (ValueError, TypeError) as exc:  # a check of Ephemeris the ones above let through
        raise line_error(name, lineno, f"G{prn:02d}: {exc}") from None


def _count(x: float) -> bool:
    """Blank (NaN), or a non-negative integer below 2**31."""
    return bool(np.isnan(x) or (x == round(x) and 0 <= x < 2.0**31))


@dataclass(frozen=True)
class ObsEpochs:
    """GPS observations of a RINEX 3 file, one row per epoch, one column per PRN.

    Missing observations are NaN.

    Attributes
    ----------
    week : ndarray of int, shape (n,)
        GPS week of each epoch.
    tow : ndarray, shape (n,)
        Receiver time tag of each epoch, GPS seconds of week [s] (receiver
        time: it includes the receiver clock error).
    prn : ndarray of int, shape (m,)
        PRNs of the columns, ascending.
    pseudorange_m : ndarray, shape (n, m)
        Code pseudorange [m] (``C1C`` unless chosen otherwise).
    doppler_hz : ndarray, shape (n, m)
        Doppler [Hz] (``D1C``); range rate = ``-L1_WAVELENGTH * doppler_hz``.
    cn0_dbhz : ndarray, shape (n, m)
        Carrier-to-noise density [dB-Hz] (``S1C``).
    approx_r_e : ndarray, shape (3,)
        ``APPROX POSITION XYZ`` of the header [m] (NaN if absent).
    codes : tuple of str
        The observation codes read, (pseudorange, doppler, cn0).
    """

    week: NDArray[np.int64]
    tow: NDArray[np.float64]
    prn: NDArray[np.int64]
    pseudorange_m: NDArray[np.float64]
    doppler_hz: NDArray[np.float64]
    cn0_dbhz: NDArray[np.float64]
    approx_r_e: NDArray[np.float64]
    codes: tuple[str, str, str]


def read_rinex_obs(
    path: PathLike,
    *,
    pseudorange_code: str = "C1C",
    doppler_code: str = "D1C",
    cn0_code: str = "S1C",
) -> ObsEpochs:
    """Read the GPS pseudoranges, Dopplers and C/N0 of a RINEX 3.0x observation file.

    A self-contained fixed-column reader (RINEX 3.04/3.05 section 5): the GPS
    ``SYS / # / OBS TYPES`` list gives the column of each code, epoch records
    with flag 0 or 1 are read, event records (flags 2-6) are skipped with their
    lines. Other constellations are ignored. The time system must be GPS.

    Parameters
    ----------
    path : str or os.PathLike
        The observation file (optionally gzipped; not Hatanaka-compressed).
    pseudorange_code, doppler_code, cn0_code : str
        RINEX 3 observation codes to read. A code absent from the header gives
        an all-NaN array, except ``pseudorange_code``, which must be present.

    Returns
    -------
    ObsEpochs
        Epochs in file order, their times strictly increasing.

    Raises
    ------
    ValueError
        Naming the file: not RINEX 3.0x observation data, no GPS observation
        types, the pseudorange code missing, no observation epoch, a file that
        is not text, broken gzip content. Naming the file and line: a time
        system other than GPS, a list of observation types whose count is
        wrong, a malformed epoch line (flag, satellite count, date and time),
        an epoch that repeats or goes back in time, an epoch with fewer
        satellite lines than it announces, a satellite field that is not a
        system letter and a PRN 01-99, a satellite twice in an epoch, an
        observation that is not a finite number.
    FileNotFoundError
        The file does not exist; the exception is also a ``ValueError``.
    TypeError
        An observation code that is not a str.
    """
    for arg, code in (("pseudorange_code", pseudorange_code), ("doppler_code", doppler_code),
                      ("cn0_code", cn0_code)):
        if not isinstance(code, str):
            raise TypeError(f"Expected `{arg}` to be a RINEX observation code such as 'C1C', "
                            f"got {type(code).__name__}")
    name, lines = read_lines(path, encoding="latin-1")
    start, _, _ = _header(lines, name, "O")
    types: list[str] = []
    announced, announced_line = 0, 0
    approx = np.full(3, np.nan)
    sys_cur = ""
    for k in range(1, start):
        line = lines[k]
        label = line[60:].strip()
        if label == "SYS / # / OBS TYPES":
            if line[0] != " ":
                sys_cur = line[0]
                if sys_cur == "G":
                    try:
                        announced, announced_line = to_int(line[3:6]), k + 1
                    except ValueError:
                        raise line_error(
                            name, k + 1, f"cannot read the number of types from {line[3:6]!r}"
                        ) from None
                    types = []
            if sys_cur == "G":
                types += line[7:60].split()
        elif label == "APPROX POSITION XYZ":
            approx = np.array([_num(line[c : c + 14], name, k + 1) for c in (0, 14, 28)])
        elif label == "TIME OF FIRST OBS":
            ts = line[48:51].strip()
            if ts not in ("", "GPS"):
                raise line_error(name, k + 1, f"expected GPS time system, got {ts!r}")
    if not types:
        raise ValueError(f"{name}: no GPS observation types ('G' SYS / # / OBS TYPES) in header")
    if len(types) != announced:
        raise line_error(
            name, announced_line,
            f"the GPS observation types announce {announced} types, the lines list "
            f"{len(types)}: {types}",
        )
    if pseudorange_code not in types:
        raise ValueError(
            f"{name}: `pseudorange_code` {pseudorange_code!r} not among the GPS observation "
            f"types {types}"
        )
    cols = [types.index(c) if c in types else -1 for c in (pseudorange_code, doppler_code,
                                                           cn0_code)]
    weeks: list[int] = []
    tows: list[float] = []
    rows: list[dict[int, tuple[float, float, float]]] = []
    t_prev, line_prev = -math.inf, 0
    k = start
    while k < len(lines):
        line = lines[k]
        if not line.strip():
            k += 1
            continue
        if line[0] != ">":
            raise line_error(name, k + 1, "expected an epoch record starting with '>'")
        try:
            flag = to_int(line[31:32] or "0")
            nsat = to_int(line[32:35])
        except ValueError:
            raise line_error(name, k + 1, "cannot read epoch flag / satellite count") from None
        if not (0 <= flag <= 6 and nsat >= 0):
            raise line_error(
                name, k + 1,
                f"epoch flag {flag} (expected 0-6) or satellite count {nsat} is not valid",
            )
        if k + nsat >= len(lines):
            raise line_error(
                name, k + 1,
                f"the epoch announces {nsat} following lines, the file ends after "
                f"{len(lines) - k - 1}",
            )
        if flag > 1:
            k += 1 + nsat
            continue
        try:
            y, mo, d, hh, mi = _ints(line, _OBS_EPOCH_COLUMNS)
            sec = to_float(line[18:29])
        except ValueError:
            raise line_error(name, k + 1, f"cannot read the epoch {line[2:29]!r}") from None
        week, tow = _week_tow(name, k + 1, y, mo, d, hh, mi, sec)
        t = week * SECONDS_PER_WEEK + tow
        if not t > t_prev:
            word = "repeats" if t == t_prev else "goes back from"
            raise line_error(
                name, k + 1,
                f"epoch {line[2:29].strip()!r} {word} the previous epoch (line {line_prev})",
            )
        t_prev, line_prev = t, k + 1
        row: dict[int, tuple[float, float, float]] = {}
        for m in range(1, nsat + 1):
            sl = lines[k + m]
            if sl[:1] == ">":
                raise line_error(
                    name, k + m + 1,
                    f"a new epoch, but the epoch of line {k + 1} announced {nsat} satellites "
                    f"and has {m - 1}",
                )
            if not (sl[:1].isascii() and sl[:1].isalpha() and sl[:1].isupper()):
                raise line_error(
                    name, k + m + 1,
                    f"expected a satellite (system letter and PRN, e.g. 'G05'), got {sl[:3]!r}",
                )
            if sl[:1] != "G":
                continue
            try:
                prn = to_int(sl[1:3])
            except ValueError:
                prn = -1
            if not 1 <= prn <= 99:
                raise line_error(name, k + m + 1, f"satellite {sl[:3]!r} is not G01-G99")
            if prn in row:
                raise line_error(
                    name, k + m + 1, f"satellite G{prn:02d} appears twice in the epoch"
                )
            v = [
                _num(sl[3 + 16 * c : 3 + 16 * c + 14], name, k + m + 1) if c >= 0
                else float("nan")
                for c in cols
            ]
            row[prn] = (v[0], v[1], v[2])
        weeks.append(week)
        tows.append(tow)
        rows.append(row)
        k += 1 + nsat
    if not rows:
        raise ValueError(f"{name}: the file has a header but no observation epochs")
    prns = np.array(sorted({p for r in rows for p in r}), dtype=np.int64)
    col = {int(p): i for i, p in enumerate(prns)}
    data = np.full((3, len(rows), prns.size), np.nan)
    for i, r in enumerate(rows):
        for p, vals in r.items():
            data[:, i, col[p]] = vals
    return ObsEpochs(
        week=np.array(weeks, dtype=np.int64),
        tow=np.array(tows, dtype=np.float64),
        prn=prns,
        pseudorange_m=data[0],
        doppler_hz=data[1],
        cn0_dbhz=data[2],
        approx_r_e=approx,
        codes=(pseudorange_code, doppler_code, cn0_code),
    )
