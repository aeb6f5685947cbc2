"""GNSS solutions as plain CSV: the library's format, read and written.

One epoch a row, comma-separated, a header row of column names first; lines
starting with ``#`` are comments. The unit of each column is in its name.
An empty cell is a missing value (NaN): the position may be missing only
where ``q`` is 0, empty standard deviations are an unknown accuracy (NaN
covariance), an empty correlation is 0.

========================  ===========  ==============================================
column                    required     meaning
========================  ===========  ==============================================
``t_gps_s``               yes          GPS time [s since 1980-01-06, no leap seconds]
``lat_deg``               yes          WGS84 latitude [deg]
``lon_deg``               yes          WGS84 longitude [deg]
``h_m``                   yes          height above the WGS84 ellipsoid [m]
``q``                     yes          quality flag 0..7 (:mod:`insgnss.io.solution`)
``sd_n_m``, ``sd_e_m``,   yes          position standard deviations, north, east,
``sd_d_m``                             down [m]
``corr_ne``,              no (all      position correlation coefficients [-1, 1]
``corr_ed``,              three)
``corr_dn``
``ns``                    no           satellites used
``vn_mps``, ``ve_mps``    no (both)    north and east velocity [m/s]
``vd_mps``                no           down velocity [m/s]; without it the velocity
                                       is horizontal only (``velocity_dims`` 2)
``sd_vn_mps``,            no (with     velocity standard deviations [m/s]
``sd_ve_mps``,            the
``sd_vd_mps``             velocity)
``corr_vne``,             no           velocity correlation coefficients
``corr_ved``,
``corr_vdn``
``course_deg``            no           course over ground, from true north [deg]
``sd_course_deg``         no           its standard deviation [deg]
``age_s``                 no           age of differential corrections [s]
``ratio``                 no           ambiguity ratio test
========================  ===========  ==============================================

Any other column is an error (a misspelt unit would otherwise be ignored).
The velocity standard deviations and correlations follow the velocity's
dimensions: ``sd_vd_mps``, ``corr_ved`` and ``corr_vdn`` only with ``vd_mps``.
:func:`write_solution_csv` writes every column the solution has, with the
shortest decimals that read back to the same float.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._text import PathLike, is_float, line_error, read_lines, to_float
from .._validate import num
from .solution import QUALITY_NAMES, GnssSolution

__all__ = ["SOLUTION_CSV_COLUMNS", "read_solution_csv", "write_solution_csv"]


#: Every column of the format, in the order :func:`write_solution_csv` writes them.
SOLUTION_CSV_COLUMNS: tuple[str, ...] = (
    "t_gps_s", "lat_deg", "lon_deg", "h_m", "q", "ns",
    "sd_n_m", "sd_e_m", "sd_d_m", "corr_ne", "corr_ed", "corr_dn",
    "vn_mps", "ve_mps", "vd_mps", "sd_vn_mps", "sd_ve_mps", "sd_vd_mps",
    "corr_vne", "corr_ved", "corr_vdn",
    "course_deg", "sd_course_deg", "age_s", "ratio",
)

_REQUIRED = ("t_gps_s", "lat_deg", "lon_deg", "h_m", "q", "sd_n_m", "sd_e_m", "sd_d_m")
# (columns that come together or not at all, columns they need)
_GROUPS: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = (
    (("corr_ne", "corr_ed", "corr_dn"), ()),
    (("vn_mps", "ve_mps"), ()),
    (("vd_mps",), ("vn_mps",)),
    (("sd_vn_mps", "sd_ve_mps"), ("vn_mps",)),
    (("sd_vd_mps",), ("vd_mps", "sd_vn_mps")),
    (("corr_vne",), ("sd_vn_mps",)),
    (("corr_ved", "corr_vdn"), ("sd_vd_mps",)),
    (("sd_course_deg",), ("course_deg",)),
)
_SD_MAX = 1.0e7


def _sd_corr(cov: NDArray, dims: int) -> tuple[NDArray, NDArray]:
    """Standard deviations (n, 3) and correlations (n, 3) [ne, ed, dn] of covariances."""
    sd = np.sqrt(np.einsum("nii->ni", cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.column_stack([cov[:, 0, 1] / (sd[:, 0] * sd[:, 1]),
                             cov[:, 1, 2] / (sd[:, 1] * sd[:, 2]),
                             cov[:, 2, 0] / (sd[:, 2] * sd[:, 0])])
    r = np.where(np.isfinite(r) | np.isnan(sd).any(axis=1, keepdims=True), r, 0.0)
    if dims == 2:
        sd[:, 2] = np.nan
        r[:, 1:] = np.nan
    return sd, r


def _cell(x: float) -> str:
    return "" if math.isnan(x) else repr(float(x))


def write_solution_csv(path: PathLike, solution: GnssSolution) -> None:
    """Write a solution in the CSV format of this module.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (overwritten).
    solution : GnssSolution
        Any solution (it must be on the geodetic variant's quantities, which
        every solution has: ``lat``, ``lon``, ``h``, ``cov_r_n``).

    Notes
    -----
    The columns are those the solution has: velocity columns only with a
    velocity (``vd_mps`` only for a 3-D one), their standard deviations only
    with ``cov_v_n``, course columns only where some course is finite,
    ``age_s`` and ``ratio`` only where some value is. A comment line names
    the source and format. Numbers are written as ``repr(float)``; reading
    the file back gives the same degrees, metres and seconds, and the same
    covariances to float rounding (``sd * corr * sd``).

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> sol = GnssSolution.from_geodetic(
    ...     [1e9, 1e9 + 1], np.radians([45.0, 45.0]), np.radians([7.0, 7.0]),
    ...     [300.0, 300.5], [1, 2], np.tile(np.diag([1e-4, 1e-4, 4e-4]), (2, 1, 1)))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = os.path.join(d, "sol.csv")
    ...     write_solution_csv(p, sol)
    ...     header = open(p).read().splitlines()[1]
    ...     back = read_solution_csv(p)
    >>> header
    't_gps_s,lat_deg,lon_deg,h_m,q,ns,sd_n_m,sd_e_m,sd_d_m,corr_ne,corr_ed,corr_dn'
    >>> back.quality_counts, float(back.h[1]), float(np.sqrt(back.cov_r_n[0, 2, 2]))
    ({1: 1, 2: 1}, 300.5, 0.02)
    """
    if not isinstance(solution, GnssSolution):
        raise TypeError(f"Expected `solution` to be a GnssSolution, got "
                        f"{type(solution).__name__}")
    s = solution
    n = s.n_epochs
    cols: dict[str, NDArray] = {
        "t_gps_s": s.t_gps, "lat_deg": np.degrees(s.lat), "lon_deg": np.degrees(s.lon),
        "h_m": s.h, "q": s.q.astype(float), "ns": s.ns.astype(float),
    }
    sd, r = _sd_corr(np.asarray(s.cov_r_n), 3)
    cols.update(sd_n_m=sd[:, 0], sd_e_m=sd[:, 1], sd_d_m=sd[:, 2],
                corr_ne=r[:, 0], corr_ed=r[:, 1], corr_dn=r[:, 2])
    if s.v_n is not None:
        cols.update(vn_mps=s.v_n[:, 0], ve_mps=s.v_n[:, 1])
        if s.velocity_dims == 3:
            cols["vd_mps"] = s.v_n[:, 2]
        if s.cov_v_n is not None:
            sv, rv = _sd_corr(np.asarray(s.cov_v_n), s.velocity_dims)
            cols.update(sd_vn_mps=sv[:, 0], sd_ve_mps=sv[:, 1], corr_vne=rv[:, 0])
            if s.velocity_dims == 3:
                cols.update(sd_vd_mps=sv[:, 2], corr_ved=rv[:, 1], corr_vdn=rv[:, 2])
    if np.any(np.isfinite(s.course)):
        cols["course_deg"] = np.degrees(s.course)
        if np.any(np.isfinite(s.course_sigma)):
            cols["sd_course_deg"] = np.degrees(s.course_sigma)
    for key, a in (("age_s", s.age), ("ratio", s.ratio)):
        if np.any(np.isfinite(a)):
            cols[key] = a
    names = [c for c in SOLUTION_CSV_COLUMNS if c in cols]
    ints = {"q", "ns"}
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(f"# insgnss GNSS solution; source: {s.source}; format: {s.format}\n")
        fh.write(",".join(names) + "\n")
        for k in range(n):
            fh.write(",".join(str(int(cols[c][k])) if c in ints else _cell(cols[c][k])
                              for c in names) + "\n")


def read_solution_csv(path: PathLike) -> GnssSolution:
    """Read a solution in the CSV format of this module (plain or ``.gz``).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    GnssSolution
        ``format`` "csv", ellipsoidal heights; ``velocity_dims`` 3 with
        ``vd_mps``, 2 with only ``vn_mps`` and ``ve_mps``, 0 without.

    Raises
    ------
    ValueError
        Naming the file and line: an unknown, repeated or missing column (or
        a column without the ones it needs), a row with too few or too many
        cells, a cell that is not a number, a missing required value, a flag
        that is not an integer in 0..7, a latitude beyond +-90 deg or a
        longitude beyond +-360 deg, a negative or huge standard deviation, a
        correlation outside [-1, 1], a covariance that is not positive
        semidefinite, a time that does not increase. Naming the file: an empty
        file, a header without rows.

    Examples
    --------
    See :func:`write_solution_csv`.
    """
    name, lines = read_lines(path)
    header: list[str] | None = None
    header_line = 0
    rows: list[list[float]] = []
    linenos: list[int] = []
    for lineno, line in enumerate(lines, start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        cells = [c.strip() for c in s.split(",")]
        if header is None:
            header, header_line = cells, lineno
            _check_header(name, lineno, header)
            continue
        if len(cells) != len(header):
            raise line_error(name, lineno, f"expected {len(header)} cells (one per column), got "
                             f"{len(cells)}: the line is truncated or malformed")
        row = []
        for c, column in zip(cells, header, strict=True):
            if c == "":
                row.append(math.nan)
            elif is_float(c):
                row.append(to_float(c))
            else:
                raise line_error(name, lineno, f"{column} = {c!r} is not a number")
            if not math.isnan(row[-1]) and not math.isfinite(row[-1]):
                raise line_error(name, lineno, f"{column} = {c!r} is not finite")
        rows.append(row)
        linenos.append(lineno)
    if header is None:
        raise ValueError(f"{name}: the file is empty (no header row, no epochs)")
    if not rows:
        raise line_error(name, header_line, "a header without epochs")
    data = np.array(rows)
    col = {k: data[:, i] for i, k in enumerate(header)}
    n = len(rows)

    def bad(mask: NDArray, text: str) -> ValueError:
        k = int(np.argmax(mask))
        return line_error(name, linenos[k], text.format(k=k))

    for key in ("t_gps_s", "q"):
        if np.any(np.isnan(col[key])):
            raise bad(np.isnan(col[key]), f"{key} is empty")
    q = col["q"]
    wrong = (q != np.round(q)) | ~np.isin(q, list(QUALITY_NAMES))
    if np.any(wrong):
        k = int(np.argmax(wrong))
        raise line_error(name, linenos[k], f"q = {num(q[k])} is not an integer flag in 0..7")
    missing = np.isnan(col["lat_deg"]) | np.isnan(col["lon_deg"]) | np.isnan(col["h_m"])
    if np.any(missing & (q != 0)):
        raise bad(missing & (q != 0), "a position is missing at an epoch of quality other "
                  "than 0")
    for key, lim in (("lat_deg", 90.0), ("lon_deg", 360.0)):
        if np.any(np.abs(col[key]) > lim):
            raise bad(np.abs(col[key]) > lim, f"{key} is beyond +-{lim:g} deg")
    t = col["t_gps_s"]
    d = np.diff(t)
    if np.any(d <= 0):
        k = int(np.argmax(d <= 0)) + 1
        word = "repeats" if d[k - 1] == 0 else "goes backwards from"
        raise line_error(name, linenos[k], f"time {num(t[k])} s {word} the previous row's "
                         f"{num(t[k - 1])} s (line {linenos[k - 1]})")
    if t[0] < 0:
        raise line_error(name, linenos[0], "t_gps_s is before the GPS epoch (negative)")
    for key in header:
        if key.startswith("sd_"):
            a = col[key]
            if np.any(a < 0) or np.any(a > _SD_MAX):
                raise bad((a < 0) | (a > _SD_MAX), f"{key} is negative or beyond {_SD_MAX:g}")
        if key.startswith("corr_"):
            a = col[key]
            if np.any(np.abs(a) > 1.0):
                raise bad(np.abs(a) > 1.0, f"{key} is outside [-1, 1]")

    def cov(prefix: str, unit: str, rp: str, dims: int) -> NDArray:
        sd = np.column_stack([col[f"sd_{prefix}{a}_{unit}"] if f"sd_{prefix}{a}_{unit}" in col
                              else np.full(n, np.nan) for a in "ned"])
        r = [np.nan_to_num(col.get(f"corr_{rp}{p}", np.zeros(n))) for p in ("ne", "ed", "dn")]
        c = np.zeros((n, 3, 3))
        for i in range(3):
            c[:, i, i] = sd[:, i] ** 2
        for (i, j), rij in zip(((0, 1), (1, 2), (2, 0)), r, strict=True):
            c[:, i, j] = c[:, j, i] = rij * sd[:, i] * sd[:, j]
        if dims == 3:
            eig = np.linalg.eigvalsh(np.nan_to_num(c))
            wrong = eig[:, 0] < -1e-9 * np.maximum(eig[:, -1], 0.0)
            if np.any(wrong):
                raise bad(wrong, f"the {'position' if prefix == '' else 'velocity'} "
                          "correlations do not form a covariance (not positive semidefinite)")
        return c

    cov_r = cov("", "m", "", 3)
    v = cov_v = None
    dims = 0
    if "vn_mps" in col:
        dims = 3 if "vd_mps" in col else 2
        v = np.column_stack([col["vn_mps"], col["ve_mps"],
                             col["vd_mps"] if dims == 3 else np.full(n, np.nan)])
        if "sd_vn_mps" in col:
            cov_v = cov("v", "mps", "v", dims)
    rad = np.pi / 180.0
    return GnssSolution.from_geodetic(
        t, col["lat_deg"] * rad, col["lon_deg"] * rad, col["h_m"], q.astype(np.int64), cov_r,
        ns=np.nan_to_num(col["ns"]).astype(np.int64) if "ns" in col else None,
        v_n=v, cov_v_n=cov_v, velocity_dims=dims,
        course=col["course_deg"] * rad if "course_deg" in col else None,
        course_sigma=col["sd_course_deg"] * rad if "sd_course_deg" in col else None,
        age=col.get("age_s"), ratio=col.get("ratio"),
        source=name, format="csv", records_used={"row": n},
    )


def _check_header(name: str, lineno: int, header: list[str]) -> None:
    known = set(SOLUTION_CSV_COLUMNS)
    for c in header:
        if c not in known:
            raise line_error(name, lineno, f"unknown column {c!r} (the columns are "
                             f"{', '.join(SOLUTION_CSV_COLUMNS)}; units are in the names)")
    seen: set[str] = set()
    for c in header:
        if c in seen:
            raise line_error(name, lineno, f"column {c!r} appears twice")
        seen.add(c)
    for c in _REQUIRED:
        if c not in seen:
            raise line_error(name, lineno, f"the header lacks the required column {c!r}")
    for group, needs in _GROUPS:
        have = [c for c in group if c in seen]
        if have and len(have) != len(group):
            raise line_error(name, lineno, f"columns {', '.join(group)} come together; the "
                             f"header has only {', '.join(have)}")
        if have:
            for c in needs:
                if c not in seen:
                    raise line_error(name, lineno, f"column {have[0]!r} needs column {c!r}")
