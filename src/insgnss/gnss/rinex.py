"""RINEX 3.0x GPS navigation and observation files (small self-contained readers).

Navigation records become :class:`insgnss.gnss.satellites.Ephemeris`; RINEX files
already store radians and rad/s. Observation epochs are GPS time.
"""

from __future__ import annotations

import gzip
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .satellites import Ephemeris
from .time import gps_week_tow

__all__ = [
    "read_rinex_nav",
    "ObsEpochs",
    "read_rinex_obs",
]


def _open_text(path: str | Path) -> list[str]:
    path = Path(path)
    raw = path.read_bytes()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    return raw.decode("ascii", errors="replace").splitlines()


def _header(lines: list[str], path: str | Path, kind: str) -> tuple[int, float, str]:
    """Check the RINEX VERSION / TYPE line; return (index after header, version, system)."""
    if not lines or "RINEX VERSION / TYPE" not in lines[0]:
        raise ValueError(f"{path}: expected a RINEX file starting with 'RINEX VERSION / TYPE'")
    first = lines[0]
    try:
        version = float(first[:9])
    except ValueError:
        raise ValueError(f"{path}: cannot read the RINEX version from {first[:9]!r}") from None
    if not 3.0 <= version < 4.0:
        raise ValueError(f"{path}: expected RINEX version 3.0x, got {version}")
    if first[20:21] != kind:
        raise ValueError(f"{path}: expected RINEX file type {kind!r}, got {first[20:21]!r}")
    system = first[40:41] or "G"
    for k, line in enumerate(lines):
        if "END OF HEADER" in line[60:]:
            return k + 1, version, system
    raise ValueError(f"{path}: no 'END OF HEADER' line")


# (start, width) of year, month, day, hour, minute (, second) in epoch lines
_NAV_EPOCH_COLUMNS = ((4, 4), (9, 2), (12, 2), (15, 2), (18, 2), (21, 2))


_OBS_EPOCH_COLUMNS = ((2, 4), (7, 2), (10, 2), (13, 2), (16, 2))


def _ints(line: str, columns: tuple[tuple[int, int], ...]) -> list[int]:
    return [int(line[c : c + w]) for c, w in columns]


def _num(text: str, path: str | Path, lineno: int) -> float:
    text = text.strip()
    if not text:
        return float("nan")
    try:
        return float(text.replace("D", "E").replace("d", "e"))
    except ValueError:
        raise ValueError(f"{path}:{lineno}: cannot read a number from {text!r}") from None


def read_rinex_nav(path: str | Path) -> list[Ephemeris]:
    """Read the GPS LNAV records of a RINEX 3.0x navigation file.

    A self-contained fixed-column reader (RINEX 3.04/3.05 section 6 and
    table A4); mixed-constellation files are accepted and their non-GPS
    records skipped, ``D`` exponents and gzip compression are handled. Angles
    are stored by RINEX in radians already, so no conversion is applied. The
    GPS week is the continuous week of the file ("to go with TOE"). Records
    with blank orbit fields are rejected.

    Parameters
    ----------
    path : str or Path
        The navigation file (``*.rnx``, ``*.YYn``, optionally gzipped).

    Returns
    -------
    list of Ephemeris
        In file order.

    Raises
    ------
    ValueError
        Not RINEX 3.0x navigation data, or a malformed record (the message
        gives the line number).
    """
    lines = _open_text(path)
    start, _, _ = _header(lines, path, "N")
    out: list[Ephemeris] = []
    k = start
    while k < len(lines):
        line = lines[k]
        if not line.strip():
            k += 1
            continue
        if line[0] == " ":
            raise ValueError(f"{path}:{k + 1}: expected the start of a navigation record")
        # a record is its first line plus the continuation lines that start with blanks
        end = k + 1
        while end < len(lines) and lines[end][:1] == " ":
            end += 1
        if line[0] == "G":
            out.append(_nav_record(lines[k:end], path, k + 1))
        k = end
    return out


def _nav_record(rec: list[str], path: str | Path, lineno: int) -> Ephemeris:
    if len(rec) < 8:
        raise ValueError(f"{path}:{lineno}: GPS navigation record has {len(rec)} lines, need 8")
    head = rec[0]
    try:
        prn = int(head[1:3])
        y, mo, d, hh, mi, ss = _ints(head, _NAV_EPOCH_COLUMNS)
    except ValueError:
        raise ValueError(f"{path}:{lineno}: cannot read PRN and epoch from {head[:23]!r}") from None
    vals = [_num(head[c : c + 19], path, lineno) for c in (23, 42, 61)]
    for m, line in enumerate(rec[1:8]):
        line = line.ljust(80)
        vals += [_num(line[c : c + 19], path, lineno + 1 + m) for c in (4, 23, 42, 61)]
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
        raise ValueError(f"{path}:{lineno}: GPS navigation record G{prn:02d} has blank fields")
    _, toc = gps_week_tow(y, mo, d, hh, mi, ss)
    return Ephemeris(
        prn=prn, toe=toe, toc=toc, week=int(week), sqrtA=sqrtA, e=e, M0=M0, delta_n=dn,
        omega0=omega0, i0=i0, omega=omega, omega_dot=omega_dot, idot=idot, cuc=cuc, cus=cus,
        crc=crc, crs=crs, cic=cic, cis=cis, af0=af0, af1=af1, af2=af2,
        tgd=0.0 if np.isnan(tgd) else tgd,
        health=0 if np.isnan(health) else int(health),
        iode=0 if np.isnan(iode) else int(iode),
    )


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
    path: str | Path,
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
    path : str or Path
        The observation file (optionally gzipped; not Hatanaka-compressed).
    pseudorange_code, doppler_code, cn0_code : str
        RINEX 3 observation codes to read. A code absent from the header gives
        an all-NaN array, except ``pseudorange_code``, which must be present.

    Returns
    -------
    ObsEpochs

    Raises
    ------
    ValueError
        Not RINEX 3.0x observation data, no GPS observation types, the
        pseudorange code missing, a time system other than GPS, or a
        malformed record (the message gives the line number).
    """
    lines = _open_text(path)
    start, _, _ = _header(lines, path, "O")
    types: list[str] = []
    approx = np.full(3, np.nan)
    sys_cur = ""
    for k in range(1, start):
        line = lines[k]
        label = line[60:].strip()
        if label == "SYS / # / OBS TYPES":
            if line[0] != " ":
                sys_cur = line[0]
                if sys_cur == "G":
                    types = []
            if sys_cur == "G":
                types += line[7:60].split()
        elif label == "APPROX POSITION XYZ":
            approx = np.array([_num(line[c : c + 14], path, k + 1) for c in (0, 14, 28)])
        elif label == "TIME OF FIRST OBS":
            ts = line[48:51].strip()
            if ts not in ("", "GPS"):
                raise ValueError(f"{path}:{k + 1}: expected GPS time system, got {ts!r}")
    if not types:
        raise ValueError(f"{path}: no GPS observation types ('G' SYS / # / OBS TYPES) in header")
    if pseudorange_code not in types:
        raise ValueError(
            f"{path}: `pseudorange_code` {pseudorange_code!r} not among the GPS observation "
            f"types {types}"
        )
    cols = [types.index(c) if c in types else -1 for c in (pseudorange_code, doppler_code,
                                                           cn0_code)]
    weeks: list[int] = []
    tows: list[float] = []
    rows: list[dict[int, tuple[float, float, float]]] = []
    k = start
    while k < len(lines):
        line = lines[k]
        if not line.strip():
            k += 1
            continue
        if line[0] != ">":
            raise ValueError(f"{path}:{k + 1}: expected an epoch record starting with '>'")
        try:
            flag = int(line[31:32] or "0")
            nsat = int(line[32:35])
        except ValueError:
            raise ValueError(f"{path}:{k + 1}: cannot read epoch flag / satellite count") from None
        if flag > 1:
            k += 1 + nsat
            continue
        try:
            y, mo, d, hh, mi = _ints(line, _OBS_EPOCH_COLUMNS)
            sec = float(line[18:29])
        except ValueError:
            raise ValueError(f"{path}:{k + 1}: cannot read the epoch {line[2:29]!r}") from None
        week, tow = gps_week_tow(y, mo, d, hh, mi, sec)
        row: dict[int, tuple[float, float, float]] = {}
        for m in range(1, nsat + 1):
            if k + m >= len(lines):
                raise ValueError(f"{path}:{k + 1}: epoch announces {nsat} satellites, file ends")
            sl = lines[k + m]
            if sl[:1] != "G":
                continue
            prn = int(sl[1:3])
            v = [
                _num(sl[3 + 16 * c : 3 + 16 * c + 14], path, k + m + 1) if c >= 0
                else float("nan")
                for c in cols
            ]
            row[prn] = (v[0], v[1], v[2])
        weeks.append(week)
        tows.append(tow)
        rows.append(row)
        k += 1 + nsat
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
