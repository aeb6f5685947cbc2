"""Simulated GNSS: receiver fixes with a lever arm, a GPS-like constellation, raw observables.

- :func:`simulate_gnss` and :func:`antenna_kinematics`: antenna position and
  velocity fixes along a trajectory (:class:`GnssData`);
- :func:`nominal_constellation`: broadcast-style ephemerides of a 24-satellite
  Walker-like constellation;
- :func:`simulate_observables`: pseudoranges and range rates of that
  constellation along a trajectory, with a receiver clock and visibility windows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import earth
from .._validate import (
    as_array,
    increasing_times,
    num,
    positive,
    scalar,
    time_windows,
    whole_number,
)
from ..attitude import cross
from ..earth import J2 as _J2
from ..earth import A as _A_WGS84
from ..gnss.observables import GnssObservables, sigma_from_cn0, sigma_from_elevation
from ..gnss.satellites import (
    MU_GPS,
    Ephemeris,
    EphemerisLike,
    EphemerisTable,
    pseudorange_model,
    range_rate_model,
    signal_geometry,
)
from ..gnss.tight import TCXO, ClockModel
from ..gnss.time import SECONDS_PER_WEEK
from .trajectory import Trajectory

__all__ = [
    "GnssData",
    "antenna_kinematics",
    "simulate_gnss",
    "nominal_constellation",
    "SimulatedObservables",
    "VisibilityWindow",
    "simulate_observables",
]


@dataclass(frozen=True)
class GnssData:
    """Simulated GNSS antenna position and velocity fixes.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Epoch times [s] (those inside outages removed).
    r_e, v_e : ndarray, shape (m, 3)
        Measured antenna ECEF position [m] and velocity relative to the Earth [m/s].
    cov_r_e, cov_v_e : ndarray, shape (m, 3, 3)
        Their noise covariances in e [m^2], [m^2/s^2].
    r_e_true, v_e_true : ndarray, shape (m, 3)
        The noise-free antenna position and velocity.
    lever_arm_p : ndarray, shape (3,)
        IMU-to-antenna vector in body axes [m].
    """

    t: NDArray[np.float64]
    r_e: NDArray[np.float64]
    v_e: NDArray[np.float64]
    cov_r_e: NDArray[np.float64]
    cov_v_e: NDArray[np.float64]
    r_e_true: NDArray[np.float64]
    v_e_true: NDArray[np.float64]
    lever_arm_p: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.t)


def antenna_kinematics(
    traj: Trajectory, t: ArrayLike, lever_arm_p: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """True antenna position and velocity (noise-free).

    ``r_ant = r_e + C_pe l`` and its time derivative
    ``v_ant = v_e + C_pe (omega_ip_p x l) - omega_ie^e x (C_pe l)``
    (from ``dC_pe/dt = C_pe [omega_ip_p x] - [omega_ie^e x] C_pe``), i.e.
    ``v_e + C_pe (omega_ep_p x l)``.

    Parameters
    ----------
    traj : Trajectory
    t : array_like, shape (m,)
        Times [s].
    lever_arm_p : array_like, shape (3,)
        IMU-to-antenna vector, body axes [m].

    Returns
    -------
    r_e, v_e : ndarray, shape (m, 3)
    """
    lever = as_array(lever_arm_p, "lever_arm_p", (3,))
    k = traj.kinematics(t)
    l_e = k.C_pe @ lever
    r = k.r_e + l_e
    v = (
        k.v_e
        + np.einsum("nij,nj->ni", k.C_pe, cross(k.omega_ip_p, lever, axis=-1))
        - cross(earth.OMEGA_IE_E, l_e, axis=-1)
    )
    return r, v


def _sigma3(value: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = as_array(value, name)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    arr = as_array(arr, name, (3,))
    return positive(arr, name)


def simulate_gnss(
    traj: Trajectory,
    t: ArrayLike,
    *,
    lever_arm_p: ArrayLike = (0.0, 0.0, 0.0),
    sigma_r_n: ArrayLike = (1.0, 1.0, 2.0),
    sigma_v_n: ArrayLike = (0.05, 0.05, 0.1),
    rng: np.random.Generator | int | None = None,
    outages: Sequence[tuple[float, float]] = (),
) -> GnssData:
    """Antenna position and velocity fixes with white noise given in NED.

    The noise at each epoch is ``C_ne e_n`` with ``e_n ~ N(0, diag(sigma^2))``
    (NED at the true antenna position), and the returned covariance is
    ``C_ne diag(sigma^2) C_ne^T``.

    Parameters
    ----------
    traj : Trajectory
    t : array_like, shape (m,)
        Epoch times [s], strictly increasing, inside the trajectory span.
    lever_arm_p : array_like, shape (3,)
        IMU-to-antenna vector, body FRD axes [m].
    sigma_r_n : float or array_like, shape (3,)
        Position noise std in north, east, down [m], > 0.
    sigma_v_n : float or array_like, shape (3,)
        Velocity noise std in north, east, down [m/s], > 0.
    rng : numpy.random.Generator or int or None
    outages : sequence of (t0, t1)
        Closed time windows [s] whose epochs are removed.

    Returns
    -------
    GnssData

    Examples
    --------
    >>> traj = Trajectory.stationary(0.7, 0.2, 50.0, 10.0)
    >>> gnss = simulate_gnss(traj, np.arange(11.0), rng=0, outages=[(2.5, 5.0)])
    >>> gnss.t
    array([ 0.,  1.,  2.,  6.,  7.,  8.,  9., 10.])
    """
    t = increasing_times(t, "t")
    lever = as_array(lever_arm_p, "lever_arm_p", (3,))
    sr = _sigma3(sigma_r_n, "sigma_r_n")
    sv = _sigma3(sigma_v_n, "sigma_v_n")
    keep = np.ones(len(t), dtype=bool)
    for w0, w1 in time_windows(outages, "outages"):
        keep &= ~((t >= w0) & (t <= w1))
    t = t[keep]
    rng = np.random.default_rng(rng)
    r_true, v_true = antenna_kinematics(traj, t, lever)
    g = earth.ecef_to_geodetic(r_true)
    Cne = earth.C_ne(g.lat, g.lon)
    e_r = rng.standard_normal((len(t), 3)) * sr
    e_v = rng.standard_normal((len(t), 3)) * sv
    cov_r = np.einsum("nij,j,nkj->nik", Cne, sr**2, Cne)
    cov_v = np.einsum("nij,j,nkj->nik", Cne, sv**2, Cne)
    return GnssData(
        t=t,
        r_e=r_true + np.einsum("nij,nj->ni", Cne, e_r),
        v_e=v_true + np.einsum("nij,nj->ni", Cne, e_v),
        cov_r_e=cov_r,
        cov_v_e=cov_v,
        r_e_true=r_true,
        v_e_true=v_true,
        lever_arm_p=lever,
    )


def _frac(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return x - np.floor(x)


def nominal_constellation(
    week: int,
    toe: float,
    n_sats: int = 24,
    *,
    rng: np.random.Generator | int | None = None,
    harmonics: bool = False,
) -> list[Ephemeris]:
    """A GPS-like constellation of broadcast records, for simulation.

    Six planes 60 deg apart in right ascension, inclination 55 deg,
    ``sqrtA = 5153.7 m^(1/2)`` (a = 26 560.6 km, period 43 079 s, near half a
    sidereal day). Satellite j (PRN j + 1) is in plane ``j % 6``, slot
    ``j // 6``; slots are spaced evenly in argument of latitude and the planes
    are phased by 15 deg (Walker 24/6/1 for 24 satellites; up to 31 fill the
    planes round-robin). The node drifts at the J2 rate
    ``-3/2 n J2 (a_E/a)^2 cos i`` (~ -7.9e-9 rad/s); ``delta_n = idot = 0``.

    With ``rng=None`` the result is deterministic: eccentricities 0.002-0.010
    and arguments of perigee spread by a golden-ratio sequence, clock offsets
    within +-0.1 ms, drifts within +-5e-12 s/s, T_GD within +-5 ns. With an
    ``rng`` those are drawn at random instead (e 0.001-0.015, inclination
    55 +- 1 deg, node and slot jitter 0.5 deg, ``|af0| < 0.5 ms``,
    ``|af1| < 1e-11``, ``|tgd| < 1e-8 s``).

    Parameters
    ----------
    week : int
        GPS week of ``toe``.
    toe : float
        Reference time of ephemeris and clock, seconds of week [s].
    n_sats : int, default 24
        Number of satellites, 24..31; PRNs 1..n_sats.
    rng : numpy.random.Generator, int or None
        Source of the random parameters; None for the deterministic set.
    harmonics : bool, default False
        Give the harmonic correction terms typical magnitudes (crs 100 m,
        crc 200 m, cuc/cus 5e-6 rad, cic/cis 1e-7 rad) instead of zero.

    Returns
    -------
    list of Ephemeris
        One record per satellite, ``toc = toe``.

    Examples
    --------
    >>> ephs = nominal_constellation(2300, 0.0, n_sats=31)
    >>> len(ephs), ephs[0].prn, round(float(np.degrees(ephs[0].i0)), 1)
    (31, 1, 55.0)
    """
    week = whole_number(week, "week", 0)
    toe = scalar(toe, "toe")
    if not 0.0 <= toe < SECONDS_PER_WEEK:
        raise ValueError(
            f"Expected `toe` in [0, {SECONDS_PER_WEEK:.0f}) s of week, got {num(toe)}"
        )
    n = whole_number(n_sats, "n_sats", 24, 31)
    j = np.arange(n)
    plane = j % 6
    slot = j // 6
    per_plane = np.bincount(plane, minlength=6)[plane]
    sqrtA = np.full(n, 5153.7)
    inc = np.full(n, np.radians(55.0))
    raan = np.radians(60.0) * plane
    u0 = 2.0 * np.pi * slot / per_plane + np.radians(15.0) * plane
    golden = (np.sqrt(5.0) - 1.0) / 2.0
    if rng is None:
        e = 0.002 + 0.008 * _frac((j + 1) * golden)
        argp = 2.0 * np.pi * _frac((j + 1) * np.sqrt(2.0)) - np.pi
        af0 = 2e-4 * (_frac((j + 1) * np.sqrt(3.0)) - 0.5)
        af1 = 1e-11 * (_frac((j + 1) * np.sqrt(5.0)) - 0.5)
        tgd = 1e-8 * (_frac((j + 1) * np.sqrt(7.0)) - 0.5)
        hphase = 2.0 * np.pi * _frac((j + 1) * np.sqrt(11.0))
    else:
        gen = np.random.default_rng(rng)
        e = gen.uniform(0.001, 0.015, n)
        argp = gen.uniform(-np.pi, np.pi, n)
        inc = inc + np.radians(gen.normal(0.0, 1.0, n))
        raan = raan + np.radians(gen.normal(0.0, 0.5, n))
        u0 = u0 + np.radians(gen.normal(0.0, 0.5, n))
        af0 = gen.uniform(-5e-4, 5e-4, n)
        af1 = gen.uniform(-1e-11, 1e-11, n)
        tgd = gen.uniform(-1e-8, 1e-8, n)
        hphase = gen.uniform(0.0, 2.0 * np.pi, n)
    a = sqrtA**2
    n0 = np.sqrt(MU_GPS / a**3)
    omega_dot = -1.5 * n0 * _J2 * (_A_WGS84 / a) ** 2 * np.cos(inc)
    # small e: mean ~ true anomaly, so M0 = u0 - omega puts the slot where intended
    M0 = np.mod(u0 - argp + np.pi, 2.0 * np.pi) - np.pi
    # IS-GPS-200: the node's right ascension in the inertial frame aligned with ECEF at the
    # start of the week is OMEGA0 + OMEGADOT tk, so OMEGA0 is the plane's node at toe
    omega0 = np.mod(raan + np.pi, 2.0 * np.pi) - np.pi
    h = 1.0 if harmonics else 0.0
    ch, sh = np.cos(hphase), np.sin(hphase)
    return [
        Ephemeris(
            prn=int(k + 1),
            toe=toe,
            toc=toe,
            week=int(week),
            sqrtA=float(sqrtA[k]),
            e=float(e[k]),
            M0=float(M0[k]),
            delta_n=0.0,
            omega0=float(omega0[k]),
            i0=float(inc[k]),
            omega=float(argp[k]),
            omega_dot=float(omega_dot[k]),
            idot=0.0,
            cuc=h * 5e-6 * float(ch[k]),
            cus=h * 5e-6 * float(sh[k]),
            crc=h * 200.0 * float(ch[k]),
            crs=h * 100.0 * float(sh[k]),
            cic=h * 1e-7 * float(ch[k]),
            cis=h * 1e-7 * float(sh[k]),
            af0=float(af0[k]),
            af1=float(af1[k]),
            af2=0.0,
            tgd=float(tgd[k]),
        )
        for k in range(n)
    ]


@dataclass(frozen=True)
class SimulatedObservables:
    """Simulated observables with the truth that made them.

    Attributes
    ----------
    obs : GnssObservables
    clock_bias_m, clock_drift_mps : ndarray, shape (n,)
        True receiver clock bias [m] and drift [m/s].
    slow_error_m, slow_error_rate_mps : ndarray, shape (n, m)
        The slowly varying per-satellite error in each pseudorange [m] and rate [m/s].
    r_ant_e, v_ant_e : ndarray, shape (n, 3)
        True antenna position [m] and velocity [m/s].
    elevation : ndarray, shape (n, m)
        Elevation of each satellite [rad].
    ephemerides : EphemerisTable
    lever_arm_p : ndarray, shape (3,)
    """

    obs: GnssObservables
    clock_bias_m: NDArray[np.float64]
    clock_drift_mps: NDArray[np.float64]
    slow_error_m: NDArray[np.float64]
    slow_error_rate_mps: NDArray[np.float64]
    r_ant_e: NDArray[np.float64]
    v_ant_e: NDArray[np.float64]
    elevation: NDArray[np.float64]
    ephemerides: EphemerisTable
    lever_arm_p: NDArray[np.float64]


@dataclass(frozen=True)
class VisibilityWindow:
    """A time window in which only some satellites are tracked (urban canyon, trees).

    Attributes
    ----------
    t0_s, t1_s : float
        Closed window on the filter's time axis [s].
    keep : int or sequence of int
        An int ``n``: the ``n`` highest satellites are kept at each epoch;
        a sequence: the PRNs kept (those visible).
    """

    t0_s: float
    t1_s: float
    keep: int | tuple[int, ...]

    def __post_init__(self) -> None:
        t0 = float(as_array(self.t0_s, "t0_s", ()))
        t1 = float(as_array(self.t1_s, "t1_s", ()))
        if not t1 > t0:
            raise ValueError(f"Expected `t1_s` > `t0_s`, got ({num(t0)}, {num(t1)}) (reversed?)")
        keep = self.keep
        if isinstance(keep, (int, np.integer)):
            if keep < 0:
                raise ValueError(f"Expected `keep` >= 0 satellites, got {keep!r}")
            keep = int(keep)
        else:
            keep = tuple(int(p) for p in keep)
        object.__setattr__(self, "t0_s", t0)
        object.__setattr__(self, "t1_s", t1)
        object.__setattr__(self, "keep", keep)


def _apply_windows(t: NDArray, prn: NDArray, el: NDArray, visible: NDArray,
                   windows: Sequence[VisibilityWindow]) -> NDArray:
    vis = visible.copy()
    for w in windows:
        if not isinstance(w, VisibilityWindow):
            raise TypeError(f"Expected VisibilityWindow objects, got {type(w).__name__}")
        rows = np.flatnonzero((t >= w.t0_s) & (t <= w.t1_s))
        if isinstance(w.keep, int):
            for k in rows:
                cand = np.flatnonzero(vis[k])
                drop = cand[np.argsort(-el[k, cand])][w.keep:]
                vis[k, drop] = False
        else:
            keep = np.isin(prn, w.keep)
            vis[rows] &= keep
    return vis


def simulate_observables(
    trajectory: Trajectory,
    t: ArrayLike,
    ephemerides: EphemerisLike,
    *,
    tow0: float,
    prns: ArrayLike | None = None,
    lever_arm_p: ArrayLike = (0.0, 0.0, 0.0),
    clock: ClockModel = TCXO,
    clock_bias0_m: float = 1.0e4,
    clock_drift0_mps: float = 50.0,
    sigma_pr_m: float = 1.0,
    sigma_rr_mps: float = 0.05,
    weighting: Literal["elevation", "cn0"] = "elevation",
    cn0_zenith_dbhz: float = 48.0,
    cn0_horizon_dbhz: float = 33.0,
    elevation_mask_deg: float = 10.0,
    slow_error_m: float = 0.0,
    slow_error_periods_s: tuple[float, float] = (300.0, 1800.0),
    windows: Sequence[VisibilityWindow] = (),
    rng: np.random.Generator | int | None = None,
) -> SimulatedObservables:
    """Pseudoranges and range rates of a trajectory's antenna, epoch by epoch.

    Per epoch ``k`` (GPS time ``tow0 + t[k]``) and satellite::

        rho    = |r_sat - r_ant| + b_k - c dt_sv + m(el) a(t) + e_rho
        rhodot = rhodot_geom(r_ant, v_ant) + d_k - c dt_sv_dot (1 - g/c)
                 + m(el) a'(t) + e_rhodot

    with the geometry of :func:`insgnss.gnss.satellites.signal_geometry` at the true
    antenna position (light time, Sagnac) and
    :func:`insgnss.gnss.satellites.range_rate_model`.

    - Receiver clock ``[b, d]``: the two-state model of ``clock``, started at
      ``[clock_bias0_m, clock_drift0_mps]`` and propagated exactly
      (``x_{k+1} = Phi x_k + w_k``, ``w_k ~ N(0, Qd(dt))``).
    - White noise ``e``: standard deviation ``sigma / sin(el)``
      (``weighting="elevation"``) or from the C/N0,
      ``sigma * 10^((cn0_zenith - cn0) / 20)`` with ``cn0`` going linearly in
      ``sin(el)`` from ``cn0_horizon_dbhz`` to ``cn0_zenith_dbhz``
      (``weighting="cn0"``); the sigmas go into the observables, so the filter
      weights as the simulator drew.
    - Slowly varying per-satellite error (atmosphere-like, not modelled by the
      filter): ``a(t)`` a sum of three sinusoids with random phases and periods
      in ``slow_error_periods_s``, of RMS ``slow_error_m`` at the zenith,
      mapped by ``m(el) = 1 / sin(el)``; its rate ``m a'`` goes into the range
      rate (the slow change of ``m`` itself is left out, < 1 mm/s).
    - Satellites below ``elevation_mask_deg`` and those removed by ``windows``
      are NaN.

    Parameters
    ----------
    trajectory : insgnss.sim.trajectory.Trajectory
    t : array_like, shape (n,)
        Epoch times [s], inside the trajectory's span, strictly increasing.
    ephemerides : Ephemeris sequence or EphemerisTable
        E.g. :func:`insgnss.sim.gnss.nominal_constellation`.
    tow0 : float
        GPS seconds of week at ``t = 0``.
    prns : array_like of int, optional
        Satellites to simulate (default every PRN of ``ephemerides``).
    lever_arm_p : array_like, shape (3,)
        IMU-to-antenna vector, body axes [m].
    clock : ClockModel
    clock_bias0_m, clock_drift0_mps : float
        Clock bias [m] and drift [m/s] at the first epoch.
    sigma_pr_m, sigma_rr_mps : float
        Zenith standard deviations of the white noise [m], [m/s].
    weighting : {"elevation", "cn0"}
    cn0_zenith_dbhz, cn0_horizon_dbhz : float
        C/N0 at the zenith and the horizon [dB-Hz].
    elevation_mask_deg : float
        [deg].
    slow_error_m : float
        Zenith RMS of the slowly varying error [m] (0: none).
    slow_error_periods_s : (float, float)
        Range of its periods [s].
    windows : sequence of VisibilityWindow
    rng : numpy.random.Generator, int or None

    Returns
    -------
    SimulatedObservables
    """
    t = increasing_times(as_array(t, "t", (None,)), "t")
    n = len(t)
    table = ephemerides if isinstance(ephemerides, EphemerisTable) else \
        EphemerisTable.from_records(ephemerides)
    prn = np.unique(table.prn) if prns is None else np.asarray(prns, dtype=np.int64)
    if not isinstance(clock, ClockModel):
        raise TypeError(f"Expected `clock` to be a ClockModel, got {type(clock).__name__}")
    positive(sigma_pr_m, "sigma_pr_m")
    positive(sigma_rr_mps, "sigma_rr_mps")
    positive(slow_error_m, "slow_error_m", allow_zero=True)
    if weighting not in ("elevation", "cn0"):
        raise ValueError(f"Expected `weighting` 'elevation' or 'cn0', got {weighting!r}")
    p_lo, p_hi = (float(p) for p in slow_error_periods_s)
    if not 0.0 < p_lo <= p_hi:
        raise ValueError(f"Expected 0 < periods, got {slow_error_periods_s!r}")
    rng = np.random.default_rng(rng)
    lever = as_array(lever_arm_p, "lever_arm_p", (3,))
    tow = float(tow0) + t

    r_ant, v_ant = antenna_kinematics(trajectory, t, lever)
    geo = signal_geometry(r_ant, tow, table, prn, elevation_mask_deg=elevation_mask_deg)
    m = len(prn)

    # receiver clock, exact discretisation of the two-state model
    clk = np.empty((n, 2))
    clk[0] = [clock_bias0_m, clock_drift0_mps]
    z = rng.standard_normal((n, 2))
    dts = np.diff(t)
    for k in range(1, n):
        Phi, Qd = clock.discretize(dts[k - 1])
        clk[k] = Phi @ clk[k - 1] + np.linalg.cholesky(Qd) @ z[k]

    el = geo.elevation
    sin_el = np.sin(np.maximum(el, np.radians(1.0)))
    cn0 = cn0_horizon_dbhz + (cn0_zenith_dbhz - cn0_horizon_dbhz) * np.clip(sin_el, 0.0, 1.0)
    if weighting == "elevation":
        s_pr = sigma_from_elevation(sigma_pr_m, el)
        s_rr = sigma_from_elevation(sigma_rr_mps, el)
    else:
        s_pr = sigma_from_cn0(sigma_pr_m, cn0, cn0_zenith_dbhz)
        s_rr = sigma_from_cn0(sigma_rr_mps, cn0, cn0_zenith_dbhz)

    # slowly varying error: three random sinusoids per satellite
    periods = rng.uniform(p_lo, p_hi, (m, 3))
    phases = rng.uniform(0.0, 2.0 * np.pi, (m, 3))
    amp = slow_error_m / np.sqrt(1.5)
    arg = 2.0 * np.pi * t[:, None, None] / periods + phases  # (n, m, 3)
    a = amp * np.sin(arg).sum(axis=-1)
    a_dot = amp * (2.0 * np.pi / periods * np.cos(arg)).sum(axis=-1)
    mapping = 1.0 / np.sin(np.maximum(el, np.radians(5.0)))
    slow = mapping * a
    slow_rate = mapping * a_dot

    pr = pseudorange_model(r_ant, clk[:, 0], geo) + slow + s_pr * rng.standard_normal((n, m))
    rr = (range_rate_model(r_ant, v_ant, clk[:, 1], geo) + slow_rate
          + s_rr * rng.standard_normal((n, m)))
    vis = _apply_windows(t, prn, el, geo.visible, windows)
    pr = np.where(vis, pr, np.nan)
    rr = np.where(vis, rr, np.nan)
    obs = GnssObservables(
        t=t, tow=tow, prn=prn, pseudorange_m=pr, range_rate_mps=rr,
        sigma_pr_m=np.where(vis, s_pr, np.nan), sigma_rr_mps=np.where(vis, s_rr, np.nan),
        cn0_dbhz=np.where(vis, cn0, np.nan),
    )
    return SimulatedObservables(
        obs=obs, clock_bias_m=clk[:, 0], clock_drift_mps=clk[:, 1], slow_error_m=slow,
        slow_error_rate_mps=slow_rate, r_ant_e=r_ant, v_ant_e=v_ant, elevation=el,
        ephemerides=table, lever_arm_p=lever,
    )
