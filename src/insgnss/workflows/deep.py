"""Closed-loop tracking simulation: scalar, tight, vector and deeply coupled GNSS/INS.

A simulation study (it imports :mod:`insgnss.sim`): the correlators of
:mod:`insgnss.sim.correlators` are driven by the NCOs of four receivers, one
accumulation ``T`` at a time, vectorised over the satellites:

- ``"scalar"``: per channel an FLL-assisted Costas PLL and a carrier-aided DLL
  (:class:`insgnss.gnss.tracking.CarrierLoop`, :class:`~insgnss.gnss.tracking.CodeLoop`),
  no navigation filter in the loop; a channel whose lock detector declares
  loss of lock is dropped (no reacquisition is simulated);
- ``"tight"``: the same discriminators and per-channel loops, whose
  pseudoranges and range rates (NCO plus discriminator) feed the tightly
  coupled filter (the model of :mod:`insgnss.gnss.tight`: 15 INS error states
  plus the receiver clock, run by :class:`InsTrackingFilter`); the filter's
  predicted range rate aids the carrier loops (INS-aided tracking, Groves 2013
  sec. 14.3), which can then be narrower; the code loops stay per channel;
- ``"deep"``: no per-channel loop filters: the same filter takes each
  satellite's code and frequency discriminators as measurements of the range
  and range-rate errors (variances from the estimated C/N0,
  :func:`insgnss.gnss.tracking.code_discriminator_variance` and
  :func:`~insgnss.gnss.tracking.frequency_discriminator_variance`), and its
  predicted range and range rate set every code and carrier NCO at the start
  of each accumulation;
- ``"vector"``: as deep, with a kinematic model (position, velocity,
  acceleration driven by white jerk, plus the clock) in place of the strapdown
  INS: what the INS adds.

The measurement of a satellite at mid-accumulation is ``NCO + discriminator``
(pseudorange ``rho_nco + dtau_hat`` [m], range rate
``rate_nco + lambda df_hat``), whose error is the discriminator's noise as long
as the tracking error stays in the linear range. The antenna is at the IMU
(no lever arm). ``docs/deep_coupling.md`` reports the results.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import ekf
from .._validate import as_array, num
from ..errors import NAV15, StateLayout, transition_unchecked
from ..gnss.satellites import C_LIGHT, L1_WAVELENGTH, OMEGA_E_DOT_GPS, EphemerisTable
from ..gnss.tight import CLOCK_BLOCK, TIGHT17, ClockModel
from ..gnss.tracking import (
    CA_CHIP_M,
    CarrierLoop,
    Cn0Estimator,
    LockDetector,
    code_discriminator,
    code_discriminator_variance,
    costas_discriminator,
    frequency_discriminator,
    frequency_discriminator_variance,
    phase_lock_indicator,
)
from ..imu import TACTICAL, ImuSpec
from ..measurements import Linearised, Measurement, correct_state, inject_error
from ..sim.correlators import (
    CorrelatorBank,
    SignalTruth,
    attenuation_db,
    cn0_from_elevation,
    data_bits,
    signal_truth,
)
from ..sim.gnss import antenna_kinematics, nominal_constellation
from ..sim.scenarios import car_drive
from ..sim.trajectory import Trajectory, accelerate, cruise, rest, turn
from ..strapdown import NavSeries, NavState, integrate_unchecked, resolve_gravitation

__all__ = [
    "Method",
    "METHODS",
    "LoopSettings",
    "DeepConfig",
    "TrackingScenario",
    "make_scenario",
    "signal_model",
    "DiscriminatorMeasurements",
    "TRACKING_TCXO",
    "InsTrackingFilter",
    "KinematicFilter",
    "TrackingRun",
    "run_tracking",
    "lock_loss_cn0",
]

#: A TCXO for tracking studies: the random-walk frequency noise of
#: :data:`insgnss.gnss.tight.TCXO` (``h_-2`` = 2e-20 1/s) with a white frequency noise
#: 100 times lower (h0 = 2e-21 s, Allan deviation 2.2e-10 at 20 ms, typical of
#: real TCXOs at short averaging times). The ``TCXO`` of the tight module
#: (h0 = 2e-19 s, Brown & Hwang's low-quality oscillator) makes the mean frequency
#: over 20 ms jump by 3.5 Hz RMS, which would dominate every carrier loop.
TRACKING_TCXO = ClockModel.from_allan(2e-21, 2e-20, name="tracking TCXO")

Method = Literal["scalar", "tight", "vector", "deep"]
METHODS: tuple[str, ...] = ("scalar", "tight", "vector", "deep")
_W = OMEGA_E_DOT_GPS


@dataclass(frozen=True)
class LoopSettings:
    """Bandwidths of one channel's loops.

    Attributes
    ----------
    dll_bandwidth_hz : float
        Carrier-aided first-order DLL [Hz].
    pll_bandwidth_hz, fll_bandwidth_hz : float
        FLL-assisted PLL [Hz] (``pll_bandwidth_hz = 0``: FLL only).
    pll_order : {2, 3}
    """

    dll_bandwidth_hz: float = 1.0
    pll_bandwidth_hz: float = 6.0
    fll_bandwidth_hz: float = 4.0
    pll_order: int = 3


@dataclass(frozen=True)
class DeepConfig:
    """Receiver settings shared by the four methods.

    Attributes
    ----------
    T_s : float
        Coherent integration time [s] (also the filter's measurement interval).
    spacing_chips : float
        Early-late spacing [chips].
    pilot : bool
        Data-free signal (else 50 bit/s data, bits aligned with the accumulations).
    scalar_loops : LoopSettings
        The scalar receiver's loops.
    aided_loops : LoopSettings
        The tight receiver's loops (carrier aided by the filter's range rate).
    lock : LockDetector
        Thresholds on the estimated C/N0 (1 s moments estimator).
    cn0_tau_s : float
        Time constant of the C/N0 estimator [s].
    code_lock_chips : float
        A channel is in code lock while its true code error is below this [chips].
    gate_sigma : float
        Deep, vector, tight: a satellite's measurement is left out when its
        innovation exceeds this many standard deviations.
    jerk_psd : float
        Vector mode: PSD of the white jerk per axis [m^2/s^5].
    """

    T_s: float = 0.020
    spacing_chips: float = 0.5
    pilot: bool = False
    scalar_loops: LoopSettings = field(default_factory=LoopSettings)
    aided_loops: LoopSettings = field(
        default_factory=lambda: LoopSettings(dll_bandwidth_hz=0.5, pll_bandwidth_hz=0.0,
                                             fll_bandwidth_hz=1.0, pll_order=3))
    lock: LockDetector = field(default_factory=lambda: LockDetector(15.0, 18.0, 0.5))
    cn0_tau_s: float = 1.0
    code_lock_chips: float = 0.5
    gate_sigma: float = 5.0
    jerk_psd: float = 4.0


@dataclass(frozen=True)
class TrackingScenario:
    """What the four receivers see: truth, C/N0, data bits, IMU data.

    Attributes
    ----------
    name : str
    T_s : float
        Accumulation length [s].
    truth : SignalTruth
        Signal truth at the accumulation boundaries ``t_k = k T`` (n + 1 epochs).
    cn0_dbhz : ndarray, shape (n, m)
        C/N0 of each accumulation [dB-Hz].
    bits : ndarray, shape (n, m)
        Data bit of each accumulation.
    imu_t, dtheta_p, dv_p : ndarray, shapes (N,), (N, 3), (N, 3)
        IMU increments (end times [s]).
    imu : ImuSpec
    truth0 : NavState
        True state at ``t = 0``.
    trajectory : Trajectory
    clock : ClockModel
    """

    name: str
    T_s: float
    truth: SignalTruth
    cn0_dbhz: NDArray[np.float64]
    bits: NDArray[np.float64]
    imu_t: NDArray[np.float64]
    dtheta_p: NDArray[np.float64]
    dv_p: NDArray[np.float64]
    imu: ImuSpec
    truth0: NavState
    trajectory: Trajectory
    clock: ClockModel

    @property
    def n_epochs(self) -> int:
        return self.cn0_dbhz.shape[0]

    @property
    def t_mid(self) -> NDArray[np.float64]:
        """Mid-accumulation times [s], shape (n,)."""
        return self.truth.t[:-1] + 0.5 * self.T_s


def _segments(kind: str, duration_s: float) -> list:
    if kind == "manoeuvre":
        segs = [rest(2.0), accelerate(8.0, 25.0), cruise(3.0)]
        while sum(s.duration for s in segs) < duration_s:
            segs += [turn(2.5, np.radians(100.0)), cruise(1.5), turn(2.5, np.radians(-100.0)),
                     cruise(3.0)]
        return segs
    segs = [rest(2.0), accelerate(10.0, 15.0), cruise(10.0)]
    while sum(s.duration for s in segs) < duration_s:
        segs += [turn(10.0, np.radians(45.0)), cruise(15.0), turn(10.0, np.radians(-45.0)),
                 cruise(15.0)]
    return segs


def make_scenario(
    kind: Literal["ramp", "manoeuvre", "canyon", "constant"] = "ramp",
    *,
    duration_s: float | None = None,
    imu: ImuSpec | None = None,
    n_sats: int = 10,
    T_s: float = 0.020,
    imu_rate_hz: float = 100.0,
    cn0_start_dbhz: float = 45.0,
    ramp_start_s: float = 10.0,
    ramp_db_per_s: float = 0.5,
    cn0_end_dbhz: float = 8.0,
    cn0_dbhz: float = 30.0,
    canyon: tuple[float, float, float] = (20.0, 50.0, 25.0),
    pilot: bool = False,
    tow0: float = 345600.0 + 3.0 * 3600.0,
    rng: np.random.Generator | int | None = None,
) -> TrackingScenario:
    """One of the study's scenarios.

    - ``"ramp"``: a gentle car drive (15 m/s, 45 deg turns); every satellite's
      C/N0 is ``cn0_start_dbhz`` until ``ramp_start_s`` and then falls by
      ``ramp_db_per_s`` down to ``cn0_end_dbhz`` (the same for all satellites,
      so that the C/N0 of a loss of lock is that of the ramp);
    - ``"manoeuvre"``: accelerating to 25 m/s, then 100 deg turns in 2.5 s
      (peak lateral acceleration about 3 g) at ``cn0_dbhz`` for all satellites;
    - ``"canyon"``: the gentle drive with C/N0 from the elevation (45 dB-Hz at
      the zenith, 35 at the horizon), attenuated by ``canyon[2]`` dB from
      ``canyon[0]`` to ``canyon[1]`` s (1 s ramps);
    - ``"constant"``: the gentle drive at ``cn0_dbhz``.

    The ``n_sats`` highest satellites of :func:`insgnss.sim.gnss.nominal_constellation`
    at ``t = 0`` are used. The IMU increments come from
    :func:`insgnss.sim.scenarios.car_drive` (exact plus the errors of ``imu``,
    default :data:`insgnss.imu.TACTICAL`); the receiver clock is :data:`TRACKING_TCXO`.

    Returns
    -------
    TrackingScenario
    """
    if kind not in ("ramp", "manoeuvre", "canyon", "constant"):
        raise ValueError(f"Expected `kind` one of 'ramp', 'manoeuvre', 'canyon', 'constant', "
                         f"got {kind!r}")
    imu = TACTICAL if imu is None else imu
    if duration_s is None:
        duration_s = {"ramp": ramp_start_s + (cn0_start_dbhz - cn0_end_dbhz) / ramp_db_per_s,
                      "manoeuvre": 40.0, "canyon": 80.0, "constant": 30.0}[kind]
    duration_s = round(float(duration_s) / T_s) * T_s  # whole accumulations
    if not duration_s >= 1.0:
        raise ValueError(f"Expected `duration_s` of at least 1 s (the IMU simulation's GNSS "
                         f"epochs are 1 Hz), got {num(duration_s)}")
    per_half = imu_rate_hz * T_s / 2.0
    if abs(per_half - round(per_half)) > 1e-9 or round(per_half) < 1:
        raise ValueError(f"Expected `imu_rate_hz` * `T_s` / 2 a whole number (IMU samples at the "
                         f"accumulation boundaries and middles), got {num(imu_rate_hz)} Hz * "
                         f"{num(T_s)} s / 2 = {num(per_half)}")
    gen = np.random.default_rng(rng)
    traj = Trajectory.from_segments(np.radians(48.78), np.radians(9.18), 300.0, 0.0,
                                    np.radians(30.0), _segments(kind, duration_s + 1.0),
                                    vehicle="car")
    sc = car_drive(duration_s, imu, imu_rate_hz=imu_rate_hz, trajectory=traj, rng=gen,
                   lever_arm_p=(0.0, 0.0, 0.0))
    n = int(round(duration_s / T_s))
    t = np.arange(n + 1) * T_s
    table = EphemerisTable.from_records(nominal_constellation(2300, 345600.0, 31))
    probe = signal_truth(traj, t[:1], table, np.arange(1, 32), tow0=tow0)
    el0 = probe.elevation[0]
    order = np.argsort(-el0)
    prns = np.sort(np.arange(1, 32)[order[:n_sats]])
    if el0[order[n_sats - 1]] < np.radians(5.0):
        raise ValueError(f"Expected `n_sats` satellites above 5 deg, got only "
                         f"{int((el0 >= np.radians(5.0)).sum())}")
    truth = signal_truth(traj, t, table, prns, tow0=tow0, clock=TRACKING_TCXO, rng=gen)
    tm = t[:-1] + T_s / 2.0
    m = len(prns)
    if kind == "ramp":
        c = cn0_start_dbhz - attenuation_db(
            tm, [ramp_start_s, ramp_start_s + (cn0_start_dbhz - cn0_end_dbhz) / ramp_db_per_s],
            [0.0, cn0_start_dbhz - cn0_end_dbhz])
        cn0 = np.repeat(c[:, None], m, axis=1)
    elif kind == "canyon":
        el_mid = 0.5 * (truth.elevation[:-1] + truth.elevation[1:])
        t0, t1, db = canyon
        att = attenuation_db(tm, [t0 - 1.0, t0, t1, t1 + 1.0], [0.0, db, db, 0.0])
        cn0 = cn0_from_elevation(el_mid, 45.0, 35.0) - att[:, None]
    else:
        cn0 = np.full((n, m), float(cn0_dbhz))
    bits = np.stack([data_bits(n, T_s, pilot=pilot, rng=gen) for _ in range(m)], axis=1)
    return TrackingScenario(name=kind, T_s=T_s, truth=truth, cn0_dbhz=cn0, bits=bits,
                            imu_t=sc.t, dtheta_p=sc.dtheta_p, dv_p=sc.dv_p, imu=imu,
                            truth0=sc.truth0, trajectory=traj, clock=TRACKING_TCXO)


def signal_model(
    r_e: NDArray, v_e: NDArray, bias_m: float, drift_mps: float, r_sat_e: NDArray,
    v_sat_e: NDArray, sat_clock_m: NDArray, sat_drift_mps: NDArray,
    v_sat_inertial_e: NDArray | None = None, *, jacobians: bool = False,
) -> tuple[NDArray, NDArray, NDArray | None, NDArray | None, NDArray | None]:
    """Pseudorange and range rate of several satellites from one receiver state.

    The models of :func:`insgnss.gnss.satellites.pseudorange_model` and
    :func:`~insgnss.gnss.satellites.range_rate_model` (satellite side frozen)::

        rho = |r_sat - r| + b - c dt_sv
        g = u.(v_sat - v) / k,  k = 1 + u.(v_sat + Omega x r_sat) / c
        rhodot = g + d - s (1 - g / c)

    Parameters
    ----------
    r_e, v_e : ndarray, shape (3,)
        Receiver position [m] and velocity [m/s], ECEF.
    bias_m, drift_mps : float
        Receiver clock [m], [m/s].
    r_sat_e, v_sat_e : ndarray, shape (m, 3)
    sat_clock_m, sat_drift_mps : ndarray, shape (m,)
    v_sat_inertial_e : ndarray, shape (m, 3), optional
        ``v_sat_e + Omega x r_sat_e`` if already computed (Earth rate of IS-GPS-200).
    jacobians : bool
        Also return ``d rho / d r`` (``-u``), ``d rhodot / d r`` and ``d rhodot / d v``.

    Returns
    -------
    rho, rate : ndarray, shape (m,)
    d_rho_dr, d_rate_dr, d_rate_dv : ndarray, shape (m, 3), or None

    Examples
    --------
    >>> r = np.array([6.4e6, 0.0, 0.0]); sat = np.array([[2.6e7, 0.0, 0.0]])
    >>> rho, rate, *_ = signal_model(r, np.zeros(3), 5.0, 0.0, sat, np.zeros((1, 3)),
    ...                              np.zeros(1), np.zeros(1))
    >>> float(rho[0])
    19600005.0
    """
    los = r_sat_e - r_e
    rng = np.sqrt((los * los).sum(axis=1))
    u = los / rng[:, None]
    w = v_sat_e - v_e
    if v_sat_inertial_e is None:
        q = v_sat_e.copy()
        q[:, 0] -= _W * r_sat_e[:, 1]
        q[:, 1] += _W * r_sat_e[:, 0]
    else:
        q = v_sat_inertial_e
    uw = (u * w).sum(axis=1)
    uq = (u * q).sum(axis=1)
    k = 1.0 + uq / C_LIGHT
    g = uw / k
    rho = rng + bias_m - sat_clock_m
    rate = g + drift_mps - sat_drift_mps * (1.0 - g / C_LIGHT)
    if not jacobians:
        return rho, rate, None, None, None
    f = (1.0 + sat_drift_mps / C_LIGHT)[:, None]
    d_rate_dv = -f * u / k[:, None]
    d_rate_dr = f * (-(w - uw[:, None] * u) / (k * rng)[:, None]
                     + (uw / (k * k * C_LIGHT * rng))[:, None] * (q - uq[:, None] * u))
    return rho, rate, -u, d_rate_dr, d_rate_dv


@dataclass(frozen=True)
class DiscriminatorMeasurements(Measurement):
    """Pseudoranges and range rates of several satellites at one time, as one measurement.

    For the :class:`~insgnss.ekf.ErrorStateEKF` with a clock block (:func:`tight_filter`):
    ``h = [rho_i for the code rows; rhodot_j for the rate rows]`` of
    :func:`signal_model` at the filter's position, velocity and nominal clock
    (``aux[block] = [b, d]``); ``H`` rows ``[d rho / d r, 0, 0, 1, 0]`` and
    ``[d rhodot / d r, d rhodot / d v, 0, 0, 1]`` over ``dx_e, dv_e, psi_e``
    and the clock (no lever arm: the attitude does not enter). One update per
    epoch instead of one per satellite (the same result for a diagonal ``R``).

    Parameters
    ----------
    t : float
    rho_m : ndarray, shape (m,)
        Measured pseudoranges (NaN: none for that satellite) [m].
    sigma_rho_m : ndarray, shape (m,)
    rate_mps : ndarray, shape (m,)
        Measured range rates (NaN: none) [m/s].
    sigma_rate_mps : ndarray, shape (m,)
    r_sat_e, v_sat_e : ndarray, shape (m, 3)
    sat_clock_m, sat_drift_mps : ndarray, shape (m,)
    block : str
    """

    kind: ClassVar[str] = "discriminators"
    rho_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    sigma_rho_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    rate_mps: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    sigma_rate_mps: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    r_sat_e: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    v_sat_e: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    sat_clock_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    sat_drift_mps: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    block: str = CLOCK_BLOCK

    def __post_init__(self) -> None:
        super().__post_init__()
        m = len(self.rho_m)
        for name, shape in (("sigma_rho_m", (m,)), ("rate_mps", (m,)), ("sigma_rate_mps", (m,)),
                            ("r_sat_e", (m, 3)), ("v_sat_e", (m, 3)), ("sat_clock_m", (m,)),
                            ("sat_drift_mps", (m,))):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"Expected `{name}` of shape {shape}, got "
                                 f"{np.shape(getattr(self, name))}")
        for name in ("sigma_rho_m", "sigma_rate_mps"):
            s = np.asarray(getattr(self, name))
            ok = np.isfinite(s) & (s > 0.0)
            used = np.isfinite(self.rho_m if name == "sigma_rho_m" else self.rate_mps)
            if np.any(used & ~ok):
                raise ValueError(f"Expected positive `{name}` for every measurement, got "
                                 f"{s[used & ~ok].tolist()}")

    @property
    def _code(self) -> NDArray[np.bool_]:
        return np.isfinite(self.rho_m)

    @property
    def _rate(self) -> NDArray[np.bool_]:
        return np.isfinite(self.rate_mps)

    def observed(self) -> NDArray[np.float64]:
        return np.concatenate([self.rho_m[self._code], self.rate_mps[self._rate]])

    def covariance(self) -> NDArray[np.float64]:
        return np.diag(np.concatenate([self.sigma_rho_m[self._code],
                                       self.sigma_rate_mps[self._rate]]) ** 2)

    def predict(self, nav: NavState, omega_ip_p: NDArray | None = None,
                aux: Mapping[str, NDArray] | None = None) -> NDArray[np.float64]:
        clk = self._clock(aux)
        rho, rate, *_ = signal_model(nav.r_e, nav.v_e, clk[0], clk[1], self.r_sat_e,
                                     self.v_sat_e, self.sat_clock_m, self.sat_drift_mps)
        return np.concatenate([rho[self._code], rate[self._rate]])

    def _clock(self, aux: Mapping[str, NDArray] | None) -> NDArray:
        if aux is None or self.block not in aux:
            raise ValueError(f"A discriminator measurement needs the nominal clock "
                             f"aux[{self.block!r}] = [bias_m, drift_mps]")
        return aux[self.block]

    def jacobian(self, nav: NavState, omega_ip_p: NDArray | None,
                 layout: StateLayout) -> NDArray[np.float64]:
        _, _, H = self._linear(nav, layout, np.zeros(2))
        return H

    def _linear(self, nav: NavState, layout: StateLayout,
                clk: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        rho, rate, dr, rr, rv = signal_model(nav.r_e, nav.v_e, clk[0], clk[1], self.r_sat_e,
                                             self.v_sat_e, self.sat_clock_m,
                                             self.sat_drift_mps, jacobians=True)
        c, r = self._code, self._rate
        nc = int(c.sum())
        H = np.zeros((nc + int(r.sum()), layout.dim))
        cb = layout[self.block].start
        H[:nc, layout["dx_e"]] = dr[c]  # type: ignore[index]
        H[:nc, cb] = 1.0
        H[nc:, layout["dx_e"]] = rr[r]  # type: ignore[index]
        H[nc:, layout["dv_e"]] = rv[r]  # type: ignore[index]
        H[nc:, cb + 1] = 1.0
        return rho[c], rate[r], H

    def linearise(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout,
                  aux: Mapping[str, NDArray] | None = None) -> Linearised:
        clk = self._clock(aux)
        rho, rate, H = self._linear(nav, layout, clk)
        z = np.concatenate([rho - self.rho_m[self._code], rate - self.rate_mps[self._rate]])
        return Linearised(z, H, self.covariance())


class InsTrackingFilter:
    """The tightly coupled error-state filter (15 INS states plus the clock) for tracking loops.

    The model of :func:`insgnss.gnss.tight.tight_filter` (layout
    :data:`insgnss.gnss.tight.TIGHT17`: ``dx_e, dv_e, psi_e, da_p, dw_p`` and the
    clock ``[db, dd]``; ``Phi``, ``Qd`` from
    :func:`insgnss.errors.transition_unchecked`, the clock's from its
    :class:`~insgnss.gnss.tight.ClockModel`; Joseph-form updates as
    :func:`insgnss.ekf.joseph_update`), organised for a closed tracking loop
    that needs the estimate at every half accumulation: the strapdown
    (:func:`insgnss.strapdown.integrate_unchecked`) and the transition matrices
    are computed for ``chunk_s`` of IMU data at once, the error estimate ``x``
    is carried (``x <- Phi x``) and fed back into the strapdown, the sensor
    corrections and the nominal clock at the end of each chunk. In between,
    the estimate is the strapdown corrected by ``x``
    (:func:`insgnss.measurements.correct_state`).

    Parameters
    ----------
    nav0 : NavState
        Initial (computed) navigation state.
    P0 : ndarray, shape (17, 17)
        Initial covariance in the layout ``TIGHT17``.
    clock0 : (float, float)
        Nominal clock bias [m] and drift [m/s].
    imu : ImuSpec
        The IMU model of ``Qd`` and of the bias blocks.
    clock : ClockModel
    imu_t, dtheta_p, dv_p : ndarray
        The whole IMU stream (end times [s], raw increments [rad], [m/s]); the
        filter reads it chunk by chunk, as data arriving.
    step_s : float
        The filter's step: the measurement and NCO epochs are multiples of it
        [s] (half an accumulation).
    chunk_s : float
        Feedback interval [s].

    Examples
    --------
    See :func:`run_tracking`.
    """

    layout: StateLayout = TIGHT17

    def __init__(self, nav0: NavState, P0: NDArray, clock0: tuple[float, float],
                 imu: ImuSpec, clock: ClockModel, imu_t: NDArray, dtheta_p: NDArray,
                 dv_p: NDArray, step_s: float, chunk_s: float = 1.0) -> None:
        lay = self.layout
        self.P = as_array(P0, "P0", (lay.dim, lay.dim)).copy()
        self.x = np.zeros(lay.dim)
        self._eye = np.eye(lay.dim)
        self.clk = np.array(clock0, dtype=float)
        self.imu, self.clock = imu, clock
        self.imu_t, self.dth, self.dv = imu_t, dtheta_p, dv_p
        per = (imu_t[1] - imu_t[0]) if len(imu_t) > 1 else step_s
        self.per_step = max(1, int(round(step_s / per)))
        self.steps_per_chunk = max(1, int(round(chunk_s / step_s)))
        self.step_s = float(step_s)
        self.grav = resolve_gravitation(None)
        self.nav = nav0
        self.bias_a = np.zeros(3)
        self.bias_g = np.zeros(3)
        self.prev_dth = np.zeros(3)
        self.prev_dv = np.zeros(3)
        self.j = 0  # next IMU sample
        self.i = 0  # step within the chunk
        self._sx, self._sv = lay["dx_e"], lay["dv_e"]
        self._sc = lay[CLOCK_BLOCK]
        self._sa, self._sg = lay["da_p"], lay["dw_p"]
        self._Pc, self._Qc = clock.discretize(self.step_s)
        self._decay_a = np.exp(-step_s * self.steps_per_chunk / imu.accel_bias_tau)
        self._decay_g = np.exp(-step_s * self.steps_per_chunk / imu.gyro_bias_tau)
        self._new_chunk()

    def _new_chunk(self) -> None:
        n_steps = min(self.steps_per_chunk, (len(self.imu_t) - self.j) // self.per_step)
        self.n_steps = n_steps
        self.i = 0
        if n_steps == 0:  # the IMU data are used up: the fed-back state is the estimate
            nav = self.nav
            self.series = NavSeries(np.array([nav.t]), nav.r_e[None], nav.v_e[None],
                                    nav.C_pe[None])
            return
        j0, j1 = self.j, self.j + n_steps * self.per_step
        t = self.imu_t[j0:j1]
        dt = np.diff(np.concatenate([[self.nav.t], t]))
        dth = self.dth[j0:j1] - self.bias_g * dt[:, None]
        dv = self.dv[j0:j1] - self.bias_a * dt[:, None]
        series = integrate_unchecked(self.nav, t, dth, dv, self.prev_dth, self.prev_dv,
                                     self.grav)
        self.prev_dth, self.prev_dv = dth[-1], dv[-1]
        self.series = series
        p = self.per_step
        r_mid = 0.5 * (series.r_e[1:] + series.r_e[:-1]).reshape(n_steps, p, 3)
        C_mid = 0.5 * (series.C_pe[1:] + series.C_pe[:-1]).reshape(n_steps, p, 3, 3)
        f = (dv / dt[:, None]).reshape(n_steps, p, 3)
        Phi, Qd = transition_unchecked(NAV15, r_mid, C_mid, f, dt.reshape(n_steps, p), self.imu)
        d = self.layout.dim
        self.Phi = np.zeros((n_steps, d, d))
        self.Qd = np.zeros((n_steps, d, d))
        self.Phi[:, :15, :15] = Phi
        self.Qd[:, :15, :15] = Qd
        self.Phi[:, 15:, 15:] = self._Pc
        self.Qd[:, 15:, 15:] = self._Qc
        self.i = 0

    @property
    def t(self) -> float:
        return float(self.series.t[self.i * self.per_step])

    def step(self) -> None:
        """Propagate by one step (``step_s``); feed back at the end of a chunk."""
        Phi = self.Phi[self.i]
        self.x = Phi @ self.x
        self.P = Phi @ self.P @ Phi.T + self.Qd[self.i]
        self.clk = self._Pc @ self.clk
        self.i += 1
        if self.i == self.n_steps:
            self._feedback()
            self.j += self.n_steps * self.per_step
            self._new_chunk()

    def _feedback(self) -> None:
        x = self.x
        self.nav = correct_state(self.series.final, x, self.layout)
        self.bias_a = self.bias_a * self._decay_a + x[self._sa]
        self.bias_g = self.bias_g * self._decay_g + x[self._sg]
        self.clk = self.clk - x[self._sc]
        self.x = np.zeros_like(x)

    def estimate(self) -> tuple[NDArray, NDArray, float, float]:
        """Position [m], velocity [m/s], clock bias [m] and drift [m/s]: strapdown minus ``x``."""
        k = self.i * self.per_step
        x = self.x
        b, d = self.clk - x[self._sc]
        return (self.series.r_e[k] - x[self._sx], self.series.v_e[k] - x[self._sv],
                float(b), float(d))

    def signals(self, sats: tuple[NDArray, ...], jacobians: bool = False) -> tuple:
        """:func:`signal_model` at the estimate for satellites ``(r_sat_e, v_sat_e,
        sat_clock_m, sat_drift_mps[, v_sat_inertial_e])``."""
        r, v, b, d = self.estimate()
        return signal_model(r, v, b, d, *sats, jacobians=jacobians)

    def update(self, nu: NDArray, H: NDArray, R_diag: NDArray) -> None:
        """Joseph-form update with the innovation ``nu = y - h(estimate)``.

        ``H`` is ``dh/d(state)``; with ``x`` the error (computed minus true),
        ``y - h(computed) = -H x + noise``: the error state's measurement matrix
        is ``-H`` and its innovation ``nu``."""
        # the Joseph form of insgnss.ekf.joseph_update, with numpy's solve (this
        # runs once per accumulation: scipy's per-call overhead would dominate)
        Hj = -H
        PHt = self.P @ Hj.T
        S = Hj @ PHt
        S.flat[:: len(R_diag) + 1] += R_diag
        K = np.linalg.solve(S, PHt.T).T
        self.x = self.x + K @ nu
        IKH = self._eye - K @ Hj
        P = IKH @ self.P @ IKH.T + (K * R_diag) @ K.T
        self.P = 0.5 * (P + P.T)

    def h_rows(self, dr: NDArray, rr: NDArray, rv: NDArray) -> tuple[NDArray, NDArray]:
        """``dh/d(estimate)`` rows of the pseudoranges and range rates, (m, 17) each."""
        m = dr.shape[0]
        d = self.layout.dim
        Hr = np.zeros((m, d))
        Hr[:, self._sx] = dr
        Hr[:, self._sc.start] = 1.0
        Hv = np.zeros((m, d))
        Hv[:, self._sx] = rr
        Hv[:, self._sv] = rv
        Hv[:, self._sc.start + 1] = 1.0
        return Hr, Hv


class KinematicFilter:
    """Vector-tracking navigation filter without an INS: position, velocity, acceleration, clock.

    Full-state EKF, state ``[r_e (3), v_e (3), a_e (3), b, d]`` with white jerk
    of PSD ``q`` per ECEF axis (the exact discretisation of the triple
    integrator: ``Qd`` terms ``q T^5/20, q T^4/8, q T^3/6, q T^3/3, q T^2/2, q T``)
    and the two-state clock of ``clock``. The Earth rotation is neglected in the
    dynamics (its Coriolis acceleration, < 2.5e-3 m/s^2 at 17 m/s, is left to
    the jerk noise). Measurements: :func:`signal_model`, Joseph-form updates.

    Parameters
    ----------
    r_e, v_e : array_like, shape (3,)
        Initial position [m], velocity [m/s].
    bias_m, drift_mps : float
        Initial clock.
    sigmas : tuple of float
        Initial sigmas of position [m], velocity [m/s], acceleration [m/s^2],
        bias [m], drift [m/s].
    jerk_psd : float
        [m^2/s^5].
    clock : ClockModel

    Examples
    --------
    >>> kf = KinematicFilter(np.array([6.4e6, 0, 0]), np.zeros(3), 0.0, 0.0,
    ...                      (1.0, 0.1, 0.1, 1.0, 0.1), 1.0, TRACKING_TCXO)
    >>> kf.predict(0.02)
    >>> kf.x.shape
    (11,)
    """

    def __init__(self, r_e: ArrayLike, v_e: ArrayLike, bias_m: float, drift_mps: float,
                 sigmas: tuple[float, float, float, float, float], jerk_psd: float,
                 clock: ClockModel) -> None:
        self.x = np.concatenate([as_array(r_e, "r_e", (3,)), as_array(v_e, "v_e", (3,)),
                                 np.zeros(3), [float(bias_m), float(drift_mps)]])
        sp, sv, sa, sb, sd = (float(s) for s in sigmas)
        self.P = np.diag([sp**2] * 3 + [sv**2] * 3 + [sa**2] * 3 + [sb**2, sd**2])
        self.q = float(jerk_psd)
        self.clock = clock
        self._cache: dict[float, tuple[NDArray, NDArray]] = {}

    def _discrete(self, T: float) -> tuple[NDArray, NDArray]:
        key = round(T, 12)
        if key not in self._cache:
            q = self.q
            P1 = np.array([[1.0, T, T * T / 2.0], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
            Q1 = q * np.array([[T**5 / 20.0, T**4 / 8.0, T**3 / 6.0],
                               [T**4 / 8.0, T**3 / 3.0, T**2 / 2.0],
                               [T**3 / 6.0, T**2 / 2.0, T]])
            Phi = np.zeros((11, 11))
            Qd = np.zeros((11, 11))
            I3 = np.eye(3)
            for i in range(3):
                for j in range(3):
                    Phi[3 * i:3 * i + 3, 3 * j:3 * j + 3] = P1[i, j] * I3
                    Qd[3 * i:3 * i + 3, 3 * j:3 * j + 3] = Q1[i, j] * I3
            Pc, Qc = self.clock.discretize(T)
            Phi[9:, 9:] = Pc
            Qd[9:, 9:] = Qc
            self._cache[key] = (Phi, Qd)
        return self._cache[key]

    def predict(self, T: float) -> None:
        """Propagate over ``T`` seconds."""
        Phi, Qd = self._discrete(float(T))
        self.x = Phi @ self.x
        self.P = Phi @ self.P @ Phi.T + Qd

    def signals(self, sats: tuple[NDArray, ...], jacobians: bool = False) -> tuple:
        """:func:`signal_model` at the state for satellites ``(r_sat_e, v_sat_e,
        sat_clock_m, sat_drift_mps[, v_sat_inertial_e])``."""
        x = self.x
        return signal_model(x[0:3], x[3:6], x[9], x[10], *sats, jacobians=jacobians)

    def update(self, z: NDArray, H: NDArray, R_diag: NDArray) -> None:
        """Joseph-form update with innovation ``z`` (measured minus predicted)."""
        S = H @ self.P @ H.T + np.diag(R_diag)
        K = np.linalg.solve(S, H @ self.P).T
        self.x = self.x + K @ z
        IKH = np.eye(11) - K @ H
        self.P = IKH @ self.P @ IKH.T + (K * R_diag) @ K.T
        self.P = 0.5 * (self.P + self.P.T)


@dataclass(frozen=True)
class TrackingRun:
    """One closed-loop run of one method.

    Attributes
    ----------
    method : str
    t : ndarray, shape (n,)
        Mid-accumulation times [s].
    cn0_dbhz : ndarray, shape (n, m)
        True C/N0.
    cn0_est_dbhz : ndarray, shape (n, m)
        The estimator's.
    code_error_m : ndarray, shape (n, m)
        True code tracking error at mid-accumulation, true minus NCO [m].
    freq_error_hz : ndarray, shape (n, m)
        True carrier frequency error [Hz] (range sense).
    phase_error_rad : ndarray, shape (n, m)
        True carrier phase error at mid-accumulation, wrapped to (-pi/2, pi/2] (Costas) [rad].
    code_disc_m : ndarray, shape (n, m)
        Code discriminator output [m].
    detector_lock : ndarray of bool, shape (n, m)
        Code lock declared by the detector.
    alive : ndarray of bool, shape (n, m)
        Channel still running (scalar, tight: not yet dropped).
    code_lock : ndarray of bool, shape (n, m)
        Alive and ``|code_error| < code_lock_chips``.
    nees : ndarray, shape (n,)
        Normalised estimation error squared of the filter's position and velocity
        at ``t`` (6 degrees of freedom; NaN for scalar).
    pos_error_e : ndarray, shape (n, 3)
        Navigation position minus true antenna position at ``t`` [m] (scalar: a
        1 Hz least-squares fix from the code NCOs' pseudoranges, NaN in between).
    runtime_s : float
        Wall time of the closed loop [s].
    cpu_s : float
        CPU time [s].
    """

    method: str
    t: NDArray[np.float64]
    cn0_dbhz: NDArray[np.float64]
    cn0_est_dbhz: NDArray[np.float64]
    code_error_m: NDArray[np.float64]
    freq_error_hz: NDArray[np.float64]
    phase_error_rad: NDArray[np.float64]
    code_disc_m: NDArray[np.float64]
    detector_lock: NDArray[np.bool_]
    alive: NDArray[np.bool_]
    code_lock: NDArray[np.bool_]
    nees: NDArray[np.float64]
    pos_error_e: NDArray[np.float64]
    runtime_s: float
    cpu_s: float

    @property
    def n_tracked(self) -> NDArray[np.int64]:
        """Satellites in code lock per epoch, shape (n,)."""
        return np.asarray(self.code_lock.sum(axis=1))


def _ls_fix(sats: tuple, rho: NDArray, sigma: NDArray, r0: NDArray,
            b0: float) -> tuple[NDArray, float] | None:
    ok = np.isfinite(rho)
    if ok.sum() < 4:
        return None
    r, b = r0.copy(), b0
    for _ in range(4):
        pr, _, dr, _, _ = signal_model(r, np.zeros(3), b, 0.0, *(a[ok] for a in sats),
                                       jacobians=True)
        assert dr is not None
        A = np.hstack([dr, np.ones((int(ok.sum()), 1))]) / sigma[ok][:, None]
        dy = (rho[ok] - pr) / sigma[ok]
        step = np.linalg.lstsq(A, dy, rcond=None)[0]
        r = r + step[:3]
        b = b + step[3]
        if np.abs(step).max() < 1e-3:
            break
    return r, b


def run_tracking(
    scenario: TrackingScenario,
    method: Method,
    *,
    config: DeepConfig | None = None,
    imu: ImuSpec | None = None,
    initial: ekf.InitialSigmas | None = None,
    rng: np.random.Generator | int | None = None,
) -> TrackingRun:
    """Run one method's receiver through a scenario, accumulation by accumulation.

    The NCOs start from an acquisition-like state (code within ~10 m, Doppler
    within ~0.3 m/s of the truth), the navigation filters from the truth with
    an error drawn from their initial covariance (``initial``; the clock from
    a 3 m / 0.1 m/s prior, as from a preceding fix).

    Parameters
    ----------
    scenario : TrackingScenario
    method : {"scalar", "tight", "vector", "deep"}
    config : DeepConfig, optional
    imu : ImuSpec, optional
        The IMU model the filter assumes (default the scenario's).
    initial : insgnss.ekf.InitialSigmas, optional
        Initial navigation sigmas (default 3 m, 0.1 m/s, 0.1 deg tilt, 0.5 deg yaw).
    rng : numpy.random.Generator, int or None
        Noise of the correlators and the initial errors.

    Returns
    -------
    TrackingRun

    Examples
    --------
    >>> sc = make_scenario("constant", duration_s=1.0, cn0_dbhz=40.0, rng=1)
    >>> run = run_tracking(sc, "deep", rng=2)
    >>> bool(run.code_lock.all()), run.code_error_m.shape
    (True, (50, 10))
    """
    if method not in METHODS:
        raise ValueError(f"Expected `method` one of {list(METHODS)}, got {method!r}")
    if not isinstance(scenario, TrackingScenario):
        raise TypeError(f"Expected a TrackingScenario, got {type(scenario).__name__}")
    cfg = DeepConfig() if config is None else config
    if abs(cfg.T_s - scenario.T_s) > 1e-12:
        raise ValueError(f"Expected `config.T_s` equal to the scenario's {num(scenario.T_s)} s, "
                         f"got {num(cfg.T_s)}")
    imu = scenario.imu if imu is None else imu
    initial = ekf.InitialSigmas(position_m=3.0, velocity_mps=0.1, tilt_rad=np.radians(0.1),
                                yaw_rad=np.radians(0.5)) if initial is None else initial
    gen = np.random.default_rng(rng)
    tr = scenario.truth
    T, d, lam = scenario.T_s, cfg.spacing_chips, L1_WAVELENGTH
    n, m = scenario.cn0_dbhz.shape
    rho_t, rate_t = tr.pseudorange_m, tr.range_rate_mps
    bank = CorrelatorBank(T, d)
    q_sat = tr.v_sat_e + _W * np.stack([-tr.r_sat_e[..., 1], tr.r_sat_e[..., 0],
                                        np.zeros(tr.r_sat_e.shape[:2])], axis=-1)
    sat_arrays = (tr.r_sat_e, tr.v_sat_e, tr.sat_clock_m, tr.sat_drift_mps, q_sat)
    sat_mid = tuple(0.5 * (a[1:] + a[:-1]) for a in sat_arrays)  # at mid-interval

    # --- acquisition-like start of the NCOs and the carrier error
    rho_c = rho_t[0] + gen.normal(0.0, 10.0, m)  # code NCO at t_k [m]
    rate_car = rate_t[0] + gen.normal(0.0, 0.3, m)  # carrier NCO range rate [m/s]
    rate_c = rate_car.copy()  # code NCO rate [m/s]
    e_car = gen.uniform(-lam / 2, lam / 2, m)  # carrier error at t_k [m]

    # --- the navigation filter
    kf: InsTrackingFilter | None = None
    vf: KinematicFilter | None = None
    b0 = tr.clock_bias_m[0] + gen.normal(0.0, 3.0)
    d0 = tr.clock_drift_mps[0] + gen.normal(0.0, 0.1)
    if method in ("tight", "deep"):
        cfg0 = ekf.FilterConfig(imu, layout=NAV15, initial=initial)
        P15 = ekf.initial_covariance(scenario.truth0, cfg0)
        dx0 = np.zeros(NAV15.dim)
        dx0[:9] = np.linalg.cholesky(P15[:9, :9]) @ gen.standard_normal(9)
        nav0 = inject_error(scenario.truth0, dx0, NAV15)
        P0 = np.zeros((TIGHT17.dim, TIGHT17.dim))
        P0[:15, :15] = P15
        P0[15:, 15:] = np.diag([3.0**2, 0.1**2])
        kf = InsTrackingFilter(nav0, P0, (b0, d0), imu, scenario.clock, scenario.imu_t,
                               scenario.dtheta_p, scenario.dv_p, T / 2.0)
    elif method == "vector":
        r0, v0 = tr.r_ant_e[0], tr.v_ant_e[0]
        vf = KinematicFilter(r0 + gen.normal(0.0, 3.0, 3), v0 + gen.normal(0.0, 0.1, 3), b0, d0,
                             (3.0 * math.sqrt(3), 0.1 * math.sqrt(3), 0.5, 3.0, 0.1),
                             cfg.jerk_psd, scenario.clock)
    loops = cfg.scalar_loops if method == "scalar" else cfg.aided_loops
    carrier = None
    if method in ("scalar", "tight"):
        f0 = rate_car / lam if method == "scalar" else np.zeros(m)
        carrier = CarrierLoop(f0, loops.pll_bandwidth_hz, loops.fll_bandwidth_hz,
                              pll_order=loops.pll_order, T_s=T)
    B_dll = loops.dll_bandwidth_hz
    est = Cn0Estimator(m, T, tau_s=cfg.cn0_tau_s, cn0_init_dbhz=float(scenario.cn0_dbhz[0].max()))
    locked = np.ones(m, dtype=bool)
    alive = np.ones(m, dtype=bool)
    nb_i = np.zeros(m)  # narrowband prompt I, Q (data bit removed) for the phase lock indicator
    nb_q = np.zeros(m)
    a_nb = min(1.0, T / 0.2)
    fll_on = np.ones(m, dtype=bool)
    s_code = CA_CHIP_M
    out = {k: np.full((n, m), np.nan) for k in ("cn0e", "code", "freq", "phase", "disc")}
    det = np.zeros((n, m), dtype=bool)
    alv = np.zeros((n, m), dtype=bool)
    nav_mid = np.full((n, 3), np.nan)
    ls_r: NDArray | None = None
    ls_b = b0
    gate2 = cfg.gate_sigma**2
    r_true_mid, v_true_mid = antenna_kinematics(scenario.trajectory, scenario.t_mid, np.zeros(3))
    err_pv = np.full((n, 6), np.nan)
    P_pv = np.tile(np.eye(6), (n, 1, 1))
    per_second = max(1, int(round(1.0 / T)))
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    normals = gen.standard_normal((n, m, 2, 2, 3))

    for k in range(n):
        # ---- NCO commands for interval k from the filters (deep, vector)
        if k > 0 and method == "deep":
            assert kf is not None
            rho_c, rate_c, *_ = kf.signals(tuple(a[k] for a in sat_arrays))
            rate_car = rate_c
        elif k > 0 and method == "vector":
            assert vf is not None
            rho_c, rate_c, *_ = vf.signals(tuple(a[k] for a in sat_arrays))
            rate_car = rate_c
        # ---- truth and correlators
        dphase = rho_t[k + 1] - rho_t[k]
        dtau_m = 0.5 * (rho_t[k] + rho_t[k + 1]) - (rho_c + 0.5 * T * rate_c)
        df_hz = (dphase / T - rate_car) / lam
        acc = bank.accumulate(dtau_m / CA_CHIP_M, df_hz, np.asarray((2.0 * np.pi / lam) * e_car),
                              scenario.cn0_dbhz[k], scenario.bits[k], None, normals[k])
        e_mid = e_car + 0.5 * (dphase - rate_car * T)
        e_car = e_car + dphase - rate_car * T
        c_hat = est.update(acc.prompt)
        disc_m = code_discriminator(acc.early, acc.late, c_hat, T, d) * CA_CHIP_M
        fdisc_mps = frequency_discriminator(acc.prompt_halves, T) * lam
        locked = cfg.lock.code_lock(10.0 * np.log10(c_hat), locked)
        if method in ("scalar", "tight"):
            alive &= locked
        out["cn0e"][k] = c_hat
        out["code"][k] = dtau_m
        out["freq"][k] = df_hz
        out["phase"][k] = e_mid
        out["disc"][k] = disc_m
        det[k] = locked
        alv[k] = alive
        # ---- measurements at mid-interval: NCO + discriminator, variances from C/N0
        y_rho = rho_c + 0.5 * T * rate_c + disc_m
        y_rate = rate_car + fdisc_mps
        v_rho = (s_code * s_code) * code_discriminator_variance(c_hat, T, d)
        v_rate = (lam * lam) * frequency_discriminator_variance(c_hat, T)
        use = locked & alive
        # ---- method updates, NCOs for interval k + 1
        if carrier is not None:
            sg = np.where(acc.prompt.real >= 0.0, 1.0, -1.0)
            nb_i += a_nb * (acc.prompt.real * sg - nb_i)
            nb_q += a_nb * (acc.prompt.imag * sg - nb_q)
            phase_locked = cfg.lock.phase_lock(phase_lock_indicator(nb_i, nb_q), locked)
            fll_on = ~phase_locked if loops.pll_bandwidth_hz > 0 else np.ones(m, dtype=bool)
        if method == "scalar":
            assert carrier is not None
            f_nco = carrier.update(costas_discriminator(acc.prompt), fdisc_mps / lam,
                                   fll_on=fll_on)
            rho_c = rho_c + T * rate_c
            rate_car = lam * f_nco
            rate_c = rate_car + 4.0 * B_dll * disc_m
            if k % per_second == 0:
                # the code NCO's pseudorange (smoothed by the DLL), equal weights
                fix = _ls_fix(tuple(a[k] for a in sat_mid),
                              np.where(use, rho_c + 0.5 * T * rate_c, np.nan), np.ones(m),
                              tr.r_ant_e[0] if ls_r is None else ls_r, ls_b)
                if fix is not None:
                    ls_r, ls_b = fix
                    nav_mid[k] = ls_r
            continue
        if method in ("tight", "deep"):
            assert kf is not None
            kf.step()  # to mid-interval
            rho_p, rate_p, dr, rr, rv = kf.signals(tuple(a[k] for a in sat_mid), True)
            Hr, Hv = kf.h_rows(dr, rr, rv)
            P = kf.P
        else:
            assert vf is not None
            vf.predict(0.5 * T)
            rho_p, rate_p, dr, rr, rv = vf.signals(tuple(a[k] for a in sat_mid), True)
            Hr = np.zeros((m, 11))
            Hr[:, 0:3] = dr
            Hr[:, 9] = 1.0
            Hv = np.zeros((m, 11))
            Hv[:, 0:3] = rr
            Hv[:, 3:6] = rv
            Hv[:, 10] = 1.0
            P = vf.P
        # per-satellite innovation screen against S = H P H^T + R
        nu_r = y_rho - rho_p
        nu_v = y_rate - rate_p
        S_r = ((Hr @ P) * Hr).sum(axis=1) + v_rho
        S_v = ((Hv @ P) * Hv).sum(axis=1) + v_rate
        ok_r = use & (nu_r * nu_r < gate2 * S_r)
        ok_v = use & (nu_v * nu_v < gate2 * S_v)
        if ok_r.any() or ok_v.any():
            H = np.concatenate([Hr[ok_r], Hv[ok_v]])
            nu = np.concatenate([nu_r[ok_r], nu_v[ok_v]])
            R = np.concatenate([v_rho[ok_r], v_rate[ok_v]])
            if kf is not None:
                kf.update(nu, H, R)
            else:
                assert vf is not None
                vf.update(nu, H, R)
        if kf is not None:
            r_hat, v_hat, _, _ = kf.estimate()
            nav_mid[k] = r_hat
            err_pv[k, :3] = r_hat - r_true_mid[k]
            err_pv[k, 3:] = v_hat - v_true_mid[k]
            P_pv[k] = kf.P[:6, :6]
            kf.step()  # to the end of the interval
            if method == "tight":
                assert carrier is not None
                _, rate_aid, *_ = kf.signals(tuple(a[k + 1] for a in sat_arrays))
                f_nco = carrier.update(costas_discriminator(acc.prompt), fdisc_mps / lam,
                                       rate_aid / lam, fll_on=fll_on)
                rho_c = rho_c + T * rate_c
                rate_car = lam * f_nco
                rate_c = rate_car + 4.0 * B_dll * disc_m
        else:
            assert vf is not None
            nav_mid[k] = vf.x[0:3]
            err_pv[k, :3] = vf.x[0:3] - r_true_mid[k]
            err_pv[k, 3:] = vf.x[3:6] - v_true_mid[k]
            P_pv[k] = vf.P[:6, :6]
            vf.predict(0.5 * T)
    runtime = time.perf_counter() - t_wall
    cpu = time.process_time() - t_cpu
    t_mid = scenario.t_mid
    nees = np.einsum("ni,ni->n", err_pv, np.linalg.solve(P_pv, err_pv[..., None])[..., 0])
    ph = 2.0 * np.pi * out["phase"] / lam
    lock = alv & (np.abs(out["code"]) < cfg.code_lock_chips * CA_CHIP_M)
    return TrackingRun(method=method, t=t_mid, cn0_dbhz=scenario.cn0_dbhz,
                       cn0_est_dbhz=10.0 * np.log10(out["cn0e"]), code_error_m=out["code"],
                       freq_error_hz=out["freq"], phase_error_rad=(ph + np.pi / 2) % np.pi
                       - np.pi / 2, code_disc_m=out["disc"], detector_lock=det, alive=alv,
                       code_lock=lock, nees=nees, pos_error_e=nav_mid - r_true_mid,
                       runtime_s=runtime,
                       cpu_s=cpu)


def lock_loss_cn0(run: TrackingRun, fraction: float = 0.5, *,
                  criterion: Literal["receiver", "code"] = "receiver",
                  t_from_s: float = 0.0) -> float:
    """The C/N0 at which a run has lost lock on ``fraction`` of its satellites.

    The first epoch after ``t_from_s`` at which at most ``(1 - fraction)`` of
    the satellites are in lock (at least ``fraction`` lost), and the mean true C/N0 of that epoch
    [dB-Hz]; NaN if never. ``criterion="code"``: code lock from the truth
    (:attr:`TrackingRun.code_lock`: the channel runs and its code error is
    below ``DeepConfig.code_lock_chips``); ``"receiver"``: that and the
    receiver's own lock detector (:attr:`TrackingRun.detector_lock`), i.e. the
    channel is aligned *and* the receiver knows it.

    Examples
    --------
    See ``examples/deeply_coupled.py``.
    """
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"Expected `fraction` in (0, 1), got {num(fraction)}")
    if criterion not in ("receiver", "code"):
        raise ValueError(f"Expected `criterion` 'receiver' or 'code', got {criterion!r}")
    ok = run.code_lock & run.detector_lock if criterion == "receiver" else run.code_lock
    m = ok.shape[1]
    lost = (ok.sum(axis=1) <= (1.0 - fraction) * m + 1e-9) & (run.t >= t_from_s)
    idx = np.flatnonzero(lost)
    if idx.size == 0:
        return float("nan")
    return float(np.mean(run.cn0_dbhz[idx[0]]))
