"""GPS satellite geometry for tightly coupled GNSS/INS.

Broadcast-ephemeris satellite positions, velocities and clock corrections
(IS-GPS-200, section 20.3.3.3.3 and table 20-IV), the light-time and
Earth-rotation (Sagnac) corrected receiver-satellite geometry, and the
pseudorange and range-rate measurement models a tightly coupled filter
linearises. The nominal constellation of the simulator is
:func:`insgnss.sim.gnss.nominal_constellation`; RINEX files are read by
:mod:`insgnss.gnss.rinex`.

Conventions
-----------
* Times are GPS system time in seconds of the GPS week ("tow", [0,
  :data:`~insgnss.gnss.time.SECONDS_PER_WEEK`)). Every difference to ``toe`` /
  ``toc`` is reduced to half a week either side
  (:func:`insgnss.gnss.time.week_difference`, the week-crossover rule of
  IS-GPS-200 20.3.3.3.3.1); continuous GPS seconds
  (:func:`insgnss.gnss.time.gps_time`) work too, but cost precision (a float64
  near 1.4e9 s resolves 2.4e-7 s, i.e. ~1 mm of satellite motion), so prefer the tow.
* The orbit is computed with the GPS control-segment constants of IS-GPS-200,
  ``MU_GPS = 3.986005e14 m^3/s^2`` and ``OMEGA_E_DOT_GPS = 7.2921151467e-5
  rad/s``, not WGS84's ``earth.GM`` (3.986004418e14) and ``earth.OMEGA_IE``:
  the broadcast parameters are fitted with these values, and using others moves
  the satellite by metres.
* Frames: e = ECEF (WGS84), n = local NED. ``r_sat_e`` in a :class:`Geometry`
  is the satellite position at transmission time expressed in the ECEF frame of
  the *reception* time (Sagnac-corrected).
* Angles are radians inside. RINEX navigation files already store radians and
  rad/s; raw LNAV subframe values in semicircles must be multiplied by pi
  before they go into :class:`Ephemeris`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array, num
from ..attitude import FrameRotationZ, cross
from ..earth import C_ne, ecef_to_geodetic
from .time import SECONDS_PER_WEEK, week_difference

__all__ = [
    "C_LIGHT",
    "MU_GPS",
    "OMEGA_E_DOT_GPS",
    "F_REL",
    "L1_HZ",
    "L1_WAVELENGTH",
    "L2_HZ",
    "L2_WAVELENGTH",
    "L5_HZ",
    "Ephemeris",
    "EphemerisTable",
    "EphemerisLike",
    "as_ephemeris_table",
    "SatelliteStates",
    "satellite_states",
    "elevation_azimuth",
    "Geometry",
    "signal_geometry",
    "StateSource",
    "as_satellite_source",
    "pseudorange_model",
    "range_rate_model",
]


C_LIGHT = 299792458.0  #: speed of light in vacuum [m/s] (IS-GPS-200)


MU_GPS = 3.986005e14  #: Earth's gravitational constant of IS-GPS-200 [m^3/s^2]


OMEGA_E_DOT_GPS = 7.2921151467e-5  #: Earth rotation rate of IS-GPS-200 [rad/s]


F_REL = -4.442807633e-10  #: relativistic clock constant -2 sqrt(mu)/c^2 [s/m^(1/2)]


L1_HZ = 1575.42e6  #: GPS L1 carrier frequency [Hz]


L1_WAVELENGTH = C_LIGHT / L1_HZ  #: GPS L1 wavelength [m]


L2_HZ = 1227.60e6  #: GPS L2 carrier frequency [Hz]


L2_WAVELENGTH = C_LIGHT / L2_HZ  #: GPS L2 wavelength [m]


L5_HZ = 1176.45e6  #: GPS L5 carrier frequency [Hz] (IS-GPS-705)


_OMEGA_E_GPS_E = np.array([0.0, 0.0, OMEGA_E_DOT_GPS])  # the Earth rotation vector of IS-GPS-200


@dataclass(frozen=True)
class Ephemeris:
    """One GPS LNAV broadcast ephemeris record, in SI units and radians.

    Attributes
    ----------
    prn : int
        Satellite PRN number (>= 1).
    toe : float
        Reference time of ephemeris, GPS seconds of week [s].
    toc : float
        Reference time of the clock polynomial, GPS seconds of week [s].
    week : int
        GPS week of ``toe`` (full week number, not modulo 1024).
    sqrtA : float
        Square root of the semi-major axis [m^(1/2)].
    e : float
        Eccentricity [-], in [0, 1).
    M0 : float
        Mean anomaly at ``toe`` [rad].
    delta_n : float
        Mean motion difference from the computed value [rad/s].
    omega0 : float
        Longitude of the ascending node at the weekly epoch (OMEGA0) [rad].
    i0 : float
        Inclination at ``toe`` [rad].
    omega : float
        Argument of perigee [rad].
    omega_dot : float
        Rate of right ascension (OMEGADOT) [rad/s].
    idot : float
        Rate of inclination [rad/s].
    cuc, cus : float
        Cosine / sine harmonic corrections to the argument of latitude [rad].
    crc, crs : float
        Cosine / sine harmonic corrections to the orbit radius [m].
    cic, cis : float
        Cosine / sine harmonic corrections to the inclination [rad].
    af0 : float
        Satellite clock bias [s].
    af1 : float
        Satellite clock drift [s/s].
    af2 : float
        Satellite clock drift rate [s/s^2].
    tgd : float
        L1-L2 group delay differential T_GD [s].
    health : int
        SV health word (0 = healthy).
    iode : int
        Issue of data, ephemeris.
    """

    prn: int
    toe: float
    toc: float
    week: int
    sqrtA: float
    e: float
    M0: float
    delta_n: float
    omega0: float
    i0: float
    omega: float
    omega_dot: float
    idot: float
    cuc: float = 0.0
    cus: float = 0.0
    crc: float = 0.0
    crs: float = 0.0
    cic: float = 0.0
    cis: float = 0.0
    af0: float = 0.0
    af1: float = 0.0
    af2: float = 0.0
    tgd: float = 0.0
    health: int = 0
    iode: int = 0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not np.isfinite(v):
                raise ValueError(f"Expected Ephemeris `{f.name}` to be finite, got {v!r}")
        if int(self.prn) != self.prn or self.prn < 1:
            raise ValueError(f"Expected Ephemeris `prn` to be an integer >= 1, got {self.prn!r}")
        if int(self.week) != self.week or self.week < 0:
            raise ValueError(
                f"Expected Ephemeris `week` to be a non-negative integer, got {self.week!r}"
            )
        for name in ("toe", "toc"):
            v = getattr(self, name)
            if not 0.0 <= v < SECONDS_PER_WEEK:
                raise ValueError(
                    f"Expected Ephemeris `{name}` in [0, {SECONDS_PER_WEEK:.0f}) s of week, "
                    f"got {v!r}"
                )
        if self.sqrtA <= 0.0:
            raise ValueError(f"Expected Ephemeris `sqrtA` to be positive, got {self.sqrtA!r}")
        if not 0.0 <= self.e < 1.0:
            raise ValueError(f"Expected Ephemeris `e` in [0, 1), got {self.e!r}")
        if abs(self.i0) > np.pi:
            raise ValueError(
                f"Expected Ephemeris `i0` in radians, got {self.i0!r} "
                "(degrees passed where radians are expected?)"
            )


_FLOAT_FIELDS = tuple(
    f.name for f in dataclasses.fields(Ephemeris) if f.name not in ("prn", "week", "health", "iode")
)


@dataclass(frozen=True)
class EphemerisTable:
    """Ephemeris records stacked field by field into arrays of shape (N,).

    Build it once with :meth:`from_records` when the same ephemerides serve many
    calls; every function that takes ephemerides also accepts a plain sequence
    of :class:`Ephemeris` (stacked on each call).
    """

    prn: NDArray[np.int64]
    week: NDArray[np.int64]
    health: NDArray[np.int64]
    fields: dict[str, NDArray[np.float64]]

    @classmethod
    def from_records(cls, records: Ephemeris | Sequence[Ephemeris]) -> EphemerisTable:
        """Stack a sequence of :class:`Ephemeris` records."""
        if isinstance(records, Ephemeris):
            records = [records]
        records = list(records)
        if not records:
            raise ValueError("Expected `ephemerides` to hold at least one Ephemeris, got none")
        for k, r in enumerate(records):
            if not isinstance(r, Ephemeris):
                raise TypeError(
                    f"Expected `ephemerides[{k}]` to be an Ephemeris, got {type(r).__name__}"
                )
        return cls(
            prn=np.array([r.prn for r in records], dtype=np.int64),
            week=np.array([r.week for r in records], dtype=np.int64),
            health=np.array([r.health for r in records], dtype=np.int64),
            fields={
                name: np.array([getattr(r, name) for r in records], dtype=np.float64)
                for name in _FLOAT_FIELDS
            },
        )

    def __len__(self) -> int:
        return int(self.prn.size)


EphemerisLike = Ephemeris | Sequence[Ephemeris] | EphemerisTable


def as_ephemeris_table(ephemerides: EphemerisLike) -> EphemerisTable:
    """The broadcast ephemerides as an :class:`EphemerisTable` (a table is returned as is).

    Parameters
    ----------
    ephemerides : EphemerisTable or sequence of Ephemeris
        Broadcast records, e.g. from :func:`insgnss.gnss.rinex.read_rinex_nav`.

    Returns
    -------
    EphemerisTable
    """
    if isinstance(ephemerides, EphemerisTable):
        return ephemerides
    return EphemerisTable.from_records(ephemerides)


def as_satellite_source(
    ephemerides: EphemerisLike | StateSource,
) -> EphemerisTable | StateSource:
    """Broadcast records as an :class:`EphemerisTable`; a :data:`StateSource` as itself."""
    if callable(ephemerides):
        return ephemerides
    return as_ephemeris_table(ephemerides)


def _as_prn(prn: ArrayLike, name: str = "prn") -> NDArray[np.int64]:
    arr = np.asarray(prn)
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"Expected `{name}` to hold integer PRN numbers, got {prn!r}")
    bad = ~(np.isfinite(arr) & (arr == np.round(arr))) if arr.dtype.kind == "f" else None
    if bad is not None and np.any(bad):
        raise ValueError(
            f"Expected `{name}` to hold integer PRN numbers, got {num(arr[bad].ravel()[0])}"
        )
    out = arr.astype(np.int64)
    if np.any(out < 1):
        raise ValueError(
            f"Expected `{name}` to hold PRN numbers >= 1 (G01 is PRN 1), got "
            f"{int(out[out < 1].ravel()[0])} (0-based satellite indices?)"
        )
    return out


def _select(
    table: EphemerisTable,
    prn: NDArray[np.int64],
    t: NDArray[np.float64],
    max_age_s: float | None,
) -> NDArray[np.intp]:
    """Index of the record of each PRN whose toe is nearest to t (same shapes)."""
    idx = np.empty(prn.shape, dtype=np.intp)
    for p in np.unique(prn):
        cand = np.flatnonzero(table.prn == p)
        if cand.size == 0:
            raise ValueError(f"No ephemeris for PRN {int(p)} (G{int(p):02d}) in `ephemerides`")
        mask = prn == p
        age = np.abs(week_difference(t[mask][:, None] - table.fields["toe"][cand][None, :]))
        best = np.argmin(age, axis=1)
        if max_age_s is not None:
            worst = age[np.arange(best.size), best].max()
            if worst > max_age_s:
                raise ValueError(
                    f"Nearest ephemeris of PRN {int(p)} is {worst:.0f} s from the requested "
                    f"time, more than `max_age_s` = {max_age_s:.0f} s"
                )
        idx[mask] = cand[best]
    return idx


class SatelliteStates(NamedTuple):
    """Satellite states from the broadcast ephemeris at GPS times ``t``.

    Attributes
    ----------
    r_e : ndarray, shape (..., 3)
        Satellite antenna-phase-centre position in the ECEF frame *of time t* [m].
    v_e : ndarray, shape (..., 3)
        Satellite velocity relative to the rotating ECEF frame [m/s].
    clock_bias_s : ndarray, shape (...)
        Satellite clock correction dt_sv [s], relativistic term included (and
        T_GD subtracted when requested); GPS time = SV time - dt_sv.
    clock_drift_s_per_s : ndarray, shape (...)
        Time derivative of ``clock_bias_s`` [s/s].
    relativistic_s : ndarray, shape (...)
        The relativistic part F e sqrtA sin(E) of ``clock_bias_s`` [s].
    """

    r_e: NDArray[np.float64]
    v_e: NDArray[np.float64]
    clock_bias_s: NDArray[np.float64]
    clock_drift_s_per_s: NDArray[np.float64]
    relativistic_s: NDArray[np.float64]


def _kepler(M: NDArray[np.float64], e: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eccentric anomaly from M = E - e sin E by Newton's method (quadratic convergence)."""
    E = M.copy()
    for _ in range(20):
        dE = (E - e * np.sin(E) - M) / (1.0 - e * np.cos(E))
        E = E - dE
        if np.all(np.abs(dE) < 1e-15):
            break
    return E


def _states(
    f: dict[str, NDArray[np.float64]], t: NDArray[np.float64], apply_tgd: bool
) -> SatelliteStates:
    """IS-GPS-200 table 20-IV and its analytic time derivative; ``f`` fields match ``t``."""
    sqrtA, e = f["sqrtA"], f["e"]
    A = sqrtA * sqrtA
    n = np.sqrt(MU_GPS / A**3) + f["delta_n"]
    tk = week_difference(t - f["toe"])
    E = _kepler(f["M0"] + n * tk, e)
    sE, cE = np.sin(E), np.cos(E)
    den = 1.0 - e * cE
    Edot = n / den
    q = np.sqrt(1.0 - e * e)
    nu = np.arctan2(q * sE, cE - e)
    nudot = q * Edot / den
    phi = nu + f["omega"]
    s2, c2 = np.sin(2.0 * phi), np.cos(2.0 * phi)
    cus, cuc, crs, crc, cis, cic = (f[k] for k in ("cus", "cuc", "crs", "crc", "cis", "cic"))
    u = phi + cus * s2 + cuc * c2
    r = A * den + crs * s2 + crc * c2
    inc = f["i0"] + cis * s2 + cic * c2 + f["idot"] * tk
    udot = nudot * (1.0 + 2.0 * (cus * c2 - cuc * s2))
    rdot = A * e * sE * Edot + 2.0 * (crs * c2 - crc * s2) * nudot
    incdot = f["idot"] + 2.0 * (cis * c2 - cic * s2) * nudot
    su, cu = np.sin(u), np.cos(u)
    xp, yp = r * cu, r * su
    xpdot = rdot * cu - r * su * udot
    ypdot = rdot * su + r * cu * udot
    Om_dot = f["omega_dot"] - OMEGA_E_DOT_GPS
    Om = f["omega0"] + Om_dot * tk - OMEGA_E_DOT_GPS * f["toe"]
    sO, cO = np.sin(Om), np.cos(Om)
    si, ci = np.sin(inc), np.cos(inc)
    x = xp * cO - yp * ci * sO
    y = xp * sO + yp * ci * cO
    z = yp * si
    w = ypdot * ci - yp * si * incdot  # d/dt (yp cos i)
    vx = xpdot * cO - w * sO - y * Om_dot
    vy = xpdot * sO + w * cO + x * Om_dot
    vz = ypdot * si + yp * ci * incdot
    dtc = week_difference(t - f["toc"])
    rel = F_REL * e * sqrtA * sE
    bias = f["af0"] + f["af1"] * dtc + f["af2"] * dtc * dtc + rel
    if apply_tgd:
        bias = bias - f["tgd"]
    drift = f["af1"] + 2.0 * f["af2"] * dtc + F_REL * e * sqrtA * cE * Edot
    return SatelliteStates(
        np.stack([x, y, z], axis=-1), np.stack([vx, vy, vz], axis=-1), bias, drift, rel
    )


def satellite_states(
    ephemerides: EphemerisLike,
    prn: ArrayLike,
    t_tx_gps: ArrayLike,
    *,
    apply_tgd: bool = True,
    max_age_s: float | None = None,
) -> SatelliteStates:
    """Satellite position, velocity and clock correction from broadcast ephemerides.

    Implements the user algorithm of IS-GPS-200 (table 20-IV, 20.3.3.3.3.1) with
    its constants ``MU_GPS`` and ``OMEGA_E_DOT_GPS``; the velocity is the exact
    analytic time derivative of the same formulas (harmonic, inclination-rate
    and node-rate terms included), the clock drift that of the clock polynomial
    plus the relativistic term. Kepler's equation is solved by Newton's method
    to 1e-15 rad.

    For each (prn, t) the record of that PRN whose ``toe`` is nearest to t is
    used.

    Parameters
    ----------
    ephemerides : Ephemeris, sequence of Ephemeris, or EphemerisTable
        Broadcast records; several per PRN are allowed.
    prn : array_like of int, shape (...)
        PRN numbers, broadcast against ``t_tx_gps``.
    t_tx_gps : array_like, shape (...)
        GPS system time of signal transmission, seconds of week [s].
    apply_tgd : bool, default True
        Subtract T_GD from the clock correction, as single-frequency L1 C/A
        users must (IS-GPS-200 20.3.3.3.3.2). Use False for the L1/L2
        ionosphere-free combination.
    max_age_s : float, optional
        If given, raise ``ValueError`` when the nearest record's ``toe`` is
        further than this from ``t_tx_gps`` (e.g. 7200 s for the 4-hour fit).

    Returns
    -------
    SatelliteStates
        ``r_e``, ``v_e`` of shape (..., 3) in the ECEF frame of time t [m, m/s];
        ``clock_bias_s``, ``clock_drift_s_per_s``, ``relativistic_s`` of shape (...).

    Raises
    ------
    ValueError
        A PRN with no record (the message names it), non-finite times.

    Examples
    --------
    >>> from insgnss.sim.gnss import nominal_constellation
    >>> ephs = nominal_constellation(week=2300, toe=345600.0)
    >>> s = satellite_states(ephs, [1, 2], 345600.0)
    >>> s.r_e.shape
    (2, 3)
    >>> bool(abs(np.linalg.norm(s.r_e[0]) - 5153.7**2) < 0.011 * 5153.7**2)
    True
    """
    table = as_ephemeris_table(ephemerides)
    prn_arr = _as_prn(prn)
    t = as_array(t_tx_gps, "t_tx_gps")
    prn_b, t_b = np.broadcast_arrays(prn_arr, t)
    idx = _select(table, prn_b, t_b, max_age_s)
    f = {k: v[idx] for k, v in table.fields.items()}
    return _states(f, t_b, apply_tgd)


def _check_receiver(r_rx_e: ArrayLike) -> NDArray[np.float64]:
    r = as_array(r_rx_e, "r_rx_e", (-1, 3))
    norm = np.linalg.norm(r, axis=-1)
    if np.any(norm < 6.0e6):
        bad = float(norm[norm < 6.0e6].ravel()[0])
        raise ValueError(
            "Expected `r_rx_e` to be an ECEF position on or above the Earth's surface "
            f"(|r| >= 6.0e6 m), got |r| = {bad!r} m (geodetic coordinates passed?)"
        )
    return r


def elevation_azimuth(
    r_rx_e: ArrayLike, r_sat_e: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Elevation and azimuth of satellites seen from a receiver, in its local NED frame.

    Parameters
    ----------
    r_rx_e : array_like, shape (..., 3)
        Receiver ECEF position [m].
    r_sat_e : array_like, shape (..., 3)
        Satellite ECEF position [m], broadcast against ``r_rx_e``.

    Returns
    -------
    elevation : ndarray, shape (...)
        Angle above the local horizontal (plane normal to the geodetic vertical)
        [rad], in [-pi/2, pi/2].
    azimuth : ndarray, shape (...)
        Angle from geodetic north, clockwise toward east [rad], in [0, 2 pi).

    Examples
    --------
    >>> from insgnss.earth import geodetic_to_ecef
    >>> r = geodetic_to_ecef(0.0, 0.0, 0.0)
    >>> el, az = elevation_azimuth(r, r + [1e7, 1e7, 0.0])  # up = +x, east = +y here
    >>> round(float(np.degrees(el)), 6), round(float(np.degrees(az)), 6)
    (45.0, 90.0)
    """
    r_rx = _check_receiver(r_rx_e)
    r_sat = as_array(r_sat_e, "r_sat_e", (-1, 3))
    try:
        r_rx, r_sat = np.broadcast_arrays(r_rx, r_sat)
    except ValueError:
        raise ValueError(
            f"Expected `r_rx_e` and `r_sat_e` to broadcast, got {r_rx.shape} and {r_sat.shape}"
        ) from None
    geo = ecef_to_geodetic(r_rx)
    C = C_ne(geo.lat, geo.lon)  # (..., 3, 3)
    d_n = np.einsum("...ji,...j->...i", C, r_sat - r_rx)  # C_ne^T d_e
    el = np.arctan2(-d_n[..., 2], np.hypot(d_n[..., 0], d_n[..., 1]))
    az = np.mod(np.arctan2(d_n[..., 1], d_n[..., 0]), 2.0 * np.pi)
    az = np.where(az >= 2.0 * np.pi, 0.0, az)  # mod of a tiny negative angle rounds to 2 pi
    return el, az


@dataclass(frozen=True)
class Geometry:
    """Receiver-satellite geometry at one or more reception epochs.

    Shapes are (..., m) for m satellites, (..., m, 3) for vectors; ``...`` is the
    shape of the reception times.

    Attributes
    ----------
    prn : ndarray of int, shape (m,)
        PRN of each column.
    t_rx : ndarray, shape (...)
        GPS time of reception, seconds of week [s].
    t_tx : ndarray, shape (..., m)
        GPS time of transmission, seconds of week [s] (``t_rx - tau``).
    tau_s : ndarray, shape (..., m)
        Light time of the geometric path [s].
    range_m : ndarray, shape (..., m)
        Geometric range ``|r_sat_e - r_rx_e|`` [m], Sagnac effect included.
    los_e : ndarray, shape (..., m, 3)
        Unit line-of-sight vector from receiver to satellite, ECEF at t_rx.
    r_sat_e : ndarray, shape (..., m, 3)
        Satellite position at t_tx, rotated into the ECEF frame of t_rx [m].
    v_sat_e : ndarray, shape (..., m, 3)
        Satellite velocity relative to ECEF at t_tx, rotated the same way [m/s].
    clock_bias_s : ndarray, shape (..., m)
        Satellite clock correction dt_sv at t_tx [s].
    clock_drift_s_per_s : ndarray, shape (..., m)
        Satellite clock drift at t_tx [s/s].
    elevation, azimuth : ndarray, shape (..., m)
        Satellite direction in the receiver's local NED frame [rad].
    visible : ndarray of bool, shape (..., m)
        ``elevation >= elevation_mask``.
    elevation_mask : float
        The mask used for ``visible`` [rad].
    """

    prn: NDArray[np.int64]
    t_rx: NDArray[np.float64]
    t_tx: NDArray[np.float64]
    tau_s: NDArray[np.float64]
    range_m: NDArray[np.float64]
    los_e: NDArray[np.float64]
    r_sat_e: NDArray[np.float64]
    v_sat_e: NDArray[np.float64]
    clock_bias_s: NDArray[np.float64]
    clock_drift_s_per_s: NDArray[np.float64]
    elevation: NDArray[np.float64]
    azimuth: NDArray[np.float64]
    visible: NDArray[np.bool_]
    elevation_mask: float

    @property
    def v_sat_inertial_e(self) -> NDArray[np.float64]:
        """Satellite velocity relative to inertial space, ECEF axes of t_rx [m/s].

        ``v_sat_e + OMEGA_E x r_sat_e`` with the Earth rotation of IS-GPS-200,
        shape (..., m, 3): the velocity that sets the rate of the light time.
        """
        return self.v_sat_e + cross(_OMEGA_E_GPS_E, self.r_sat_e, axis=-1)


#: Satellite states from elsewhere (precise orbits, another library, a user's own
#: computation): ``source(prn, t_tx) -> SatelliteStates`` for arrays ``prn`` (int)
#: and ``t_tx`` (float) of one shape, the transmission times on the caller's time
#: axis (that of ``t_rx``), the states in the ECEF frame *of the transmission
#: time*, the clock correction ``clock_bias_s`` complete (relativistic term and any
#: group delay included: the source decides). E.g. ``lambda prn, t:
#: orbits.states(prn, week * 604800 + t)`` for :class:`insgnss.gnss.sp3.Sp3Orbits`
#: and seconds of week.
StateSource = Callable[[NDArray[np.int64], NDArray[np.float64]], "SatelliteStates"]


def _source_states(source: StateSource, prn: NDArray, t: NDArray) -> SatelliteStates:
    """A source's states, checked: a SatelliteStates of the right shapes, finite or NaN."""
    st = source(prn, t)
    if not isinstance(st, SatelliteStates):
        raise TypeError(f"Expected the satellite-state source to return SatelliteStates, got "
                        f"{type(st).__name__}")
    for name, shape in (("r_e", t.shape + (3,)), ("v_e", t.shape + (3,)),
                        ("clock_bias_s", t.shape), ("clock_drift_s_per_s", t.shape)):
        a = np.asarray(getattr(st, name))
        if a.shape != shape or np.any(np.isinf(a)):
            raise ValueError(f"Expected the satellite-state source's {name} of shape {shape}, "
                             f"finite or NaN, got shape {a.shape}")
    return st


def signal_geometry(
    r_rx_e: ArrayLike,
    t_rx: ArrayLike,
    ephemerides: EphemerisLike | StateSource,
    prns: ArrayLike,
    *,
    elevation_mask_deg: float = 5.0,
    apply_tgd: bool = True,
    max_age_s: float | None = None,
) -> Geometry:
    """Light-time and Sagnac-corrected geometry from a receiver to GPS satellites.

    The transmission time solves ``tau = |R3(OMEGA_E_DOT tau) r_sat(t_rx - tau)
    - r_rx| / c`` by fixed-point iteration (contraction factor ``|v_sat| / c`` ~ 1e-5,
    iterated to ``|d tau|`` < 1e-14 s). ``R3(OMEGA_E_DOT tau)`` rotates the
    satellite position from the ECEF frame of the transmission time into that
    of the reception time, which is the Earth-rotation (Sagnac) correction; to
    first order it changes the range by ``OMEGA_E_DOT (x_s y_r - y_s x_r) / c``
    (up to ~40 m).

    Parameters
    ----------
    r_rx_e : array_like, shape (..., 3)
        Receiver antenna ECEF position at reception [m].
    t_rx : array_like, shape (...)
        GPS system time of reception, seconds of week [s] (the receiver time tag
        corrected for the receiver clock error).
    ephemerides : Ephemeris, sequence of Ephemeris, EphemerisTable, or StateSource
        Broadcast records, or a function giving the satellite states from
        elsewhere (:data:`StateSource`: e.g. precise orbits); the light time and
        the Sagnac rotation are this function's either way, ``apply_tgd`` and
        ``max_age_s`` apply to broadcast records only.
    prns : array_like of int, shape (m,)
        Satellites to compute.
    elevation_mask_deg : float, default 5.0
        Elevation mask for ``visible`` [deg].
    apply_tgd : bool, default True
        Subtract T_GD from the clock correction (L1 C/A users).
    max_age_s : float, optional
        Maximum ``|t - toe|`` accepted, see :func:`satellite_states`.

    Returns
    -------
    Geometry

    Examples
    --------
    >>> from insgnss.earth import geodetic_to_ecef
    >>> from insgnss.sim.gnss import nominal_constellation
    >>> ephs = nominal_constellation(week=2300, toe=345600.0)
    >>> r_rx = geodetic_to_ecef(np.radians(48.0), np.radians(11.0), 500.0)
    >>> g = signal_geometry(r_rx, 346000.0, ephs, range(1, 25))
    >>> g.range_m.shape, bool(np.all(g.range_m[g.visible] < 2.6e7))
    ((24,), True)
    """
    r_rx = _check_receiver(r_rx_e)
    t = as_array(t_rx, "t_rx")
    if r_rx.shape[:-1] != t.shape:
        try:
            shape = np.broadcast_shapes(r_rx.shape[:-1], t.shape)
        except ValueError:
            raise ValueError(
                f"Expected `r_rx_e` of shape (..., 3) and `t_rx` of shape (...) to "
                f"broadcast, got {r_rx.shape} and {t.shape}"
            ) from None
        r_rx = np.broadcast_to(r_rx, shape + (3,))
        t = np.broadcast_to(t, shape)
    prn = _as_prn(prns, "prns")
    if prn.ndim != 1:
        raise ValueError(f"Expected `prns` to have shape (m,), got {prn.shape}")
    mask = float(elevation_mask_deg)
    if not np.isfinite(mask) or abs(mask) > 90.0:
        raise ValueError(f"Expected `elevation_mask_deg` in [-90, 90] deg, got {mask!r}")
    shape = t.shape + prn.shape
    t_m = np.broadcast_to(t[..., None], shape)
    prn_m = np.broadcast_to(prn, shape)
    r_rx_m = r_rx[..., None, :]
    state_at: Callable[[NDArray], SatelliteStates]
    source = as_satellite_source(ephemerides)
    if callable(source):
        def state_at(tt: NDArray) -> SatelliteStates:
            return _source_states(source, np.array(prn_m), np.array(tt))
    else:
        table = source
        idx = _select(table, prn_m, t_m - 0.075, max_age_s)
        f = {k: v[idx] for k, v in table.fields.items()}

        def state_at(tt: NDArray) -> SatelliteStates:
            return _states(f, tt, apply_tgd)

    tau = np.full(shape, 0.075)
    for _ in range(10):
        st = state_at(t_m - tau)
        r_rot = FrameRotationZ(OMEGA_E_DOT_GPS * tau).apply(st.r_e, axis=-1)
        tau_new = np.linalg.norm(r_rot - r_rx_m, axis=-1) / C_LIGHT
        done = np.all(np.abs(tau_new - tau) < 1e-14)
        tau = tau_new
        if done:
            break
    st = state_at(t_m - tau)
    C_rx_tx = FrameRotationZ(OMEGA_E_DOT_GPS * tau)  # ECEF at transmission -> at reception
    r_sat = C_rx_tx.apply(st.r_e, axis=-1)
    v_sat = C_rx_tx.apply(st.v_e, axis=-1)
    d = r_sat - r_rx_m
    rng = np.linalg.norm(d, axis=-1)
    el, az = elevation_azimuth(r_rx_m, r_sat)
    mask_rad = float(np.radians(mask))
    return Geometry(
        prn=prn,
        t_rx=t,
        t_tx=t_m - tau,
        tau_s=tau,
        range_m=rng,
        los_e=d / rng[..., None],
        r_sat_e=r_sat,
        v_sat_e=v_sat,
        clock_bias_s=st.clock_bias_s,
        clock_drift_s_per_s=st.clock_drift_s_per_s,
        elevation=el,
        azimuth=az,
        visible=el >= mask_rad,
        elevation_mask=mask_rad,
    )


def pseudorange_model(
    r_rx_e: ArrayLike, clock_bias_m: ArrayLike, geometry: Geometry
) -> NDArray[np.float64]:
    """Predicted pseudorange ``|r_sat_e - r_rx_e| + c dt_rx - c dt_sv``.

    The satellite side (``r_sat_e`` rotated for the Sagnac effect, ``dt_sv``)
    is frozen in ``geometry``, so this is a pure function of the receiver
    position and clock, fit for finite-difference checks of H. Its gradient
    with respect to ``r_rx_e`` is ``-los_e``; it neglects the change of the
    light time with ``r_rx_e`` (a relative effect of ``|v_sat . los| / c`` < 1.3e-5).
    Atmospheric delays are not modelled here.

    Parameters
    ----------
    r_rx_e : array_like, shape (..., 3)
        Receiver ECEF position [m] (typically near the one used for ``geometry``).
    clock_bias_m : array_like, shape (...)
        Receiver clock bias times c [m].
    geometry : Geometry
        From :func:`signal_geometry`.

    Returns
    -------
    ndarray, shape (..., m)
        Predicted pseudoranges [m].
    """
    r_rx = as_array(r_rx_e, "r_rx_e", (-1, 3))
    b = as_array(clock_bias_m, "clock_bias_m")
    rho = np.linalg.norm(geometry.r_sat_e - r_rx[..., None, :], axis=-1)
    return rho + b[..., None] - C_LIGHT * geometry.clock_bias_s


def range_rate_model(
    r_rx_e: ArrayLike, v_rx_e: ArrayLike, clock_drift_mps: ArrayLike, geometry: Geometry
) -> NDArray[np.float64]:
    """Predicted range rate (pseudorange rate) ``d rho / d t_rx``.

    The exact time derivative of the light-time-and-Sagnac-corrected
    pseudorange of :func:`signal_geometry` for a receiver moving with ``v_rx_e``::

        g      = u . (v_sat - v_rx) / (1 + u . (v_sat + OMEGA_E x r_sat) / c)
        rhodot = g + c dt_rx_dot - c dt_sv_dot (1 - g / c)

    with ``u`` the unit line of sight from ``r_rx_e`` to the (frozen)
    ``r_sat_e`` and ``v_sat = v_sat_e`` of ``geometry``. The denominator is
    the rate of the light time (the satellite moves while the signal travels;
    with the Earth-rotation term ``OMEGA_E x r_sat`` it is the satellite's
    inertial velocity that counts): a relative correction below 1.3e-5, i.e.
    < 1 cm/s at 800 m/s. The gradient with respect to ``v_rx_e`` is
    ``-u / (1 + ...)``, i.e. ``-los_e`` to that accuracy. Observed Doppler
    relates to it by ``rhodot = -L1_WAVELENGTH * doppler_hz``.

    Parameters
    ----------
    r_rx_e : array_like, shape (..., 3)
        Receiver ECEF position [m].
    v_rx_e : array_like, shape (..., 3)
        Receiver velocity relative to ECEF, in e [m/s].
    clock_drift_mps : array_like, shape (...)
        Receiver clock drift times c [m/s].
    geometry : Geometry
        From :func:`signal_geometry`.

    Returns
    -------
    ndarray, shape (..., m)
        Predicted range rates [m/s].
    """
    r_rx = as_array(r_rx_e, "r_rx_e", (-1, 3))
    v_rx = as_array(v_rx_e, "v_rx_e", (-1, 3))
    d = as_array(clock_drift_mps, "clock_drift_mps")
    los = geometry.r_sat_e - r_rx[..., None, :]
    u = los / np.linalg.norm(los, axis=-1, keepdims=True)
    num = np.sum(u * (geometry.v_sat_e - v_rx[..., None, :]), axis=-1)
    g = num / (1.0 + np.sum(u * geometry.v_sat_inertial_e, axis=-1) / C_LIGHT)
    return g + d[..., None] - C_LIGHT * geometry.clock_drift_s_per_s * (1.0 - g / C_LIGHT)
