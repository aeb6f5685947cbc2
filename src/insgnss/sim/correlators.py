"""Simulated GPS L1 C/A correlator outputs (early, prompt, late) from true and NCO parameters.

No sampled RF signal: each coherent accumulation of length ``T`` is computed
in closed form from the tracking errors over the interval, the standard way
receiver tracking and deep integration are studied (Van Dierendonck in
Parkinson & Spilker 1996, vol. I ch. 8; Kaplan & Hegarty 2017, ch. 8; Groves
2013, sec. 9.1.4 and 10.3.7). ``docs/deep_coupling.md`` states the model and
checks it.

Model
-----
For one satellite and one accumulation, with the code-phase error ``dtau``
[chips] (true minus NCO, at the middle of the interval), the carrier phase
error ``dphi`` [rad] at the start of the interval, the frequency error ``df``
[Hz] (constant over the interval), the carrier-to-noise density ratio
``c = 10^(C/N0 / 10)`` [Hz] and the data bit ``D`` (+-1, or 1 for a pilot)::

    S(delta) = sqrt(2 c T) D R(dtau - delta) sinc(df T) exp(j (pi df T + dphi)) + n(delta)

with ``sinc(x) = sin(pi x) / (pi x)`` (numpy's ``np.sinc``, which already
contains the ``pi``), ``R`` the C/A code autocorrelation with an infinite
front-end bandwidth, the triangle ``R(x) = max(0, 1 - |x|)`` (the code's
cross-correlation sidelobes, about -24 dB, are left out), and replica offsets
``delta = -d/2, 0, +d/2`` chips for early, prompt and late (``d`` the
early-late spacing). The complex noise ``n`` has unit variance per component
(the accumulations are scaled by the noise floor), so the post-correlation
signal-to-noise ratio of the prompt, ``|S|^2 / E|n|^2``, is ``c T``. The noise
of two taps is correlated by ``R`` of their spacing (the same noise
correlated against two shifted replicas): ``E[n(a) n(b)^*] / 2 = R(a - b)``.

Each accumulation is simulated as two halves of ``T / 2`` (independent noise,
each half's signal the mean phasor over its half), whose sum is the
accumulation above; a frequency discriminator uses the two prompt halves
(:func:`insgnss.gnss.tracking.frequency_discriminator`), so that its errors
are independent from one accumulation to the next.

Carrier phase and frequency are counted in the range sense here:
``dphi = 2 pi e_phi / lambda`` with ``e_phi`` the carrier (path-length)
error, true minus NCO, [m]; ``df = de_phi/dt / lambda``.

Also here
---------
- :func:`cn0_from_elevation`, :func:`attenuation_db`: C/N0 profiles (elevation,
  blockage windows, piecewise-linear attenuation ramps);
- :func:`signal_truth`: the true pseudorange and range rate of each satellite
  along a trajectory from the library's satellite geometry, with the
  two-state receiver clock of :mod:`insgnss.gnss.tight`;
- :func:`data_bits`: a random 50 bit/s navigation-data stream.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array, increasing_times, num
from ..gnss.satellites import (
    C_LIGHT,
    L1_WAVELENGTH,
    EphemerisLike,
    EphemerisTable,
    pseudorange_model,
    range_rate_model,
    signal_geometry,
)
from ..gnss.tight import TCXO, ClockModel
from ..gnss.tracking import CA_CHIP_M, CA_CHIP_RATE_HZ
from .gnss import antenna_kinematics
from .trajectory import Trajectory

__all__ = [
    "CA_CHIP_RATE_HZ",
    "CA_CHIP_M",
    "DATA_BIT_S",
    "autocorrelation",
    "tap_covariance",
    "Accumulations",
    "simulate_accumulations",
    "CorrelatorBank",
    "data_bits",
    "cn0_from_elevation",
    "attenuation_db",
    "SignalTruth",
    "signal_truth",
]

DATA_BIT_S = 0.020  #: navigation-data bit length of GPS L1 C/A [s] (50 bit/s)


def autocorrelation(x_chips: ArrayLike) -> NDArray[np.float64]:
    """C/A code autocorrelation with an infinite front-end bandwidth: ``max(0, 1 - |x|)``.

    Parameters
    ----------
    x_chips : array_like
        Code offset [chips].

    Returns
    -------
    ndarray
        ``R(x)``, same shape.

    Examples
    --------
    >>> autocorrelation([0.0, 0.25, 1.5]).tolist()
    [1.0, 0.75, 0.0]
    """
    x = np.asarray(x_chips, dtype=float)
    return np.maximum(0.0, 1.0 - np.abs(x))


def tap_covariance(spacing_chips: float) -> NDArray[np.float64]:
    """Noise covariance of the early, prompt, late taps per component, ``R(a - b)``.

    Parameters
    ----------
    spacing_chips : float
        Early-late spacing ``d`` [chips], in (0, 2).

    Returns
    -------
    ndarray, shape (3, 3)
        ``[[1, R(d/2), R(d)], [R(d/2), 1, R(d/2)], [R(d), R(d/2), 1]]``.

    Examples
    --------
    >>> tap_covariance(0.5)[0].tolist()
    [1.0, 0.75, 0.5]
    """
    d = _spacing(spacing_chips)
    off = np.array([-d / 2.0, 0.0, d / 2.0])
    return autocorrelation(off[:, None] - off[None, :])


def _spacing(spacing_chips: float) -> float:
    d = float(as_array(spacing_chips, "spacing_chips", ()))
    if not 0.0 < d < 2.0:
        raise ValueError(f"Expected `spacing_chips` (early-late spacing) in (0, 2) chips, "
                         f"got {num(d)}")
    return d


def _coherent_time(T_s: float) -> float:
    T = float(as_array(T_s, "T_s", ()))
    if not 0.001 - 1e-12 <= T <= 0.020 + 1e-12:
        raise ValueError(f"Expected a coherent integration time `T_s` of 1 to 20 ms for GPS "
                         f"L1 C/A, got {num(T)} s (milliseconds passed as seconds?)")
    return T


@dataclass(frozen=True)
class Accumulations:
    """Early, prompt and late complex accumulations, unit noise variance per component.

    Attributes
    ----------
    early, prompt, late : ndarray, complex, shape (...)
        ``I + jQ`` of each tap over the whole interval ``T``.
    prompt_halves : ndarray, complex, shape (..., 2)
        The prompt over the first and second half of the interval
        (``prompt = prompt_halves.sum(-1)``).
    T_s : float
        Coherent integration time [s].
    spacing_chips : float
        Early-late spacing [chips].
    """

    early: NDArray[np.complex128]
    prompt: NDArray[np.complex128]
    late: NDArray[np.complex128]
    prompt_halves: NDArray[np.complex128]
    T_s: float
    spacing_chips: float


def simulate_accumulations(
    dtau_chips: ArrayLike,
    df_hz: ArrayLike,
    dphi_rad: ArrayLike,
    cn0_dbhz: ArrayLike,
    *,
    T_s: float = 0.020,
    spacing_chips: float = 0.5,
    data_bit: ArrayLike = 1.0,
    rng: np.random.Generator | int | None = None,
) -> Accumulations:
    """Correlator outputs for given tracking errors (the model of the module docstring).

    All inputs broadcast to one shape (satellites, epochs, runs, in any
    arrangement).

    Parameters
    ----------
    dtau_chips : array_like
        Code-phase error, true minus NCO, at mid-interval [chips].
    df_hz : array_like
        Carrier frequency error over the interval [Hz].
    dphi_rad : array_like
        Carrier phase error at the start of the interval [rad].
    cn0_dbhz : array_like
        Carrier-to-noise density ratio [dB-Hz].
    T_s : float
        Coherent integration time, 1 to 20 ms [s].
    spacing_chips : float
        Early-late spacing ``d`` [chips].
    data_bit : array_like
        Navigation-data bit (+-1) of each accumulation; 1 for a pilot (data-free) signal.
    rng : numpy.random.Generator, int or None

    Returns
    -------
    Accumulations

    Examples
    --------
    >>> acc = simulate_accumulations(0.0, 0.0, 0.0, 45.0, rng=0)
    >>> bool(abs(acc.prompt) > abs(acc.early))  # 20 dB above the noise at 45 dB-Hz, 20 ms
    True
    """
    bank = CorrelatorBank(T_s, spacing_chips)
    dtau = as_array(dtau_chips, "dtau_chips")
    df = as_array(df_hz, "df_hz")
    dphi = as_array(dphi_rad, "dphi_rad")
    cn0 = as_array(cn0_dbhz, "cn0_dbhz")
    bit = as_array(data_bit, "data_bit")
    return bank.accumulate(dtau, df, dphi, cn0, bit, np.random.default_rng(rng))


class CorrelatorBank:
    """The correlator model with its settings checked once, for closed loops.

    :meth:`accumulate` is :func:`simulate_accumulations` without the input
    checks (float arrays that broadcast, a Generator), called once per
    accumulation by a tracking simulation.

    Parameters
    ----------
    T_s : float
        Coherent integration time, 1 to 20 ms [s].
    spacing_chips : float
        Early-late spacing [chips].

    Examples
    --------
    >>> bank = CorrelatorBank(0.02, 0.5)
    >>> acc = bank.accumulate(np.zeros(3), np.zeros(3), np.zeros(3), np.full(3, 40.0),
    ...                       np.ones(3), np.random.default_rng(0))
    >>> acc.prompt.shape
    (3,)
    """

    def __init__(self, T_s: float = 0.020, spacing_chips: float = 0.5) -> None:
        self.T = _coherent_time(T_s)
        self.d = _spacing(spacing_chips)
        self.offsets = np.array([-self.d / 2.0, 0.0, self.d / 2.0])
        self.L = np.linalg.cholesky(tap_covariance(self.d))
        self._Lt = np.sqrt(0.5) * self.L.T  # row vectors of noise times L^T

    def accumulate(self, dtau_chips: NDArray, df_hz: NDArray, dphi_rad: NDArray,
                   cn0_dbhz: NDArray, data_bit: NDArray, rng: np.random.Generator | None,
                   normals: NDArray | None = None) -> Accumulations:
        """Early, prompt, late and the prompt halves (the model of the module docstring).

        The arguments broadcast to one shape ``s``; ``rng`` is a Generator, or
        ``normals`` (shape ``s + (2, 2, 3)``: half, real/imaginary, tap) are
        standard normal draws made beforehand (a closed loop draws them for
        all its epochs at once).
        """
        T = self.T
        shape = np.broadcast_shapes(np.shape(dtau_chips), np.shape(df_hz), np.shape(dphi_rad),
                                    np.shape(cn0_dbhz), np.shape(data_bit))
        # sqrt(2 c T) D / 2 per half, times the mean phasor of each half:
        # sinc(df T/2) exp(j (dphi + pi df T/2 (1 or 3)))
        x = df_hz * (T / 2.0)
        half_amp = np.sqrt((0.5 * T) * 10.0 ** (0.1 * cn0_dbhz)) * data_bit * np.sinc(x)
        e1 = np.exp(1j * (dphi_rad + np.pi * x))  # np.sinc(x) = sin(pi x)/(pi x): no extra pi
        h1 = half_amp * e1
        h2 = h1 * np.exp(2j * np.pi * x)
        Rk = np.maximum(0.0, 1.0 - np.abs(np.asarray(dtau_chips)[..., None] - self.offsets))
        # noise: per half and component variance 1/2, taps correlated by R (Cholesky)
        if normals is None:
            if rng is None:
                raise ValueError("Expected a Generator `rng` or the `normals`, got neither")
            normals = rng.standard_normal(shape + (2, 2, 3))  # (..., half, re/im, tap)
        z = normals @ self._Lt
        taps1 = Rk * h1[..., None] + (z[..., 0, 0, :] + 1j * z[..., 0, 1, :])
        h2 = h2 if np.shape(h2) == shape else np.broadcast_to(h2, shape)
        taps2 = Rk * h2[..., None] + (z[..., 1, 0, :] + 1j * z[..., 1, 1, :])
        total = taps1 + taps2
        halves = np.stack([taps1[..., 1], taps2[..., 1]], axis=-1)
        return Accumulations(early=total[..., 0], prompt=total[..., 1], late=total[..., 2],
                             prompt_halves=halves, T_s=T, spacing_chips=self.d)


def data_bits(n: int, T_s: float = 0.020, *, pilot: bool = False,
              rng: np.random.Generator | int | None = None) -> NDArray[np.float64]:
    """Navigation-data bits (+-1) for ``n`` consecutive accumulations aligned to the bits.

    Parameters
    ----------
    n : int
        Number of accumulations.
    T_s : float
        Coherent integration time [s]; ``DATA_BIT_S / T_s`` must be a whole number
        (the accumulations never straddle a bit edge).
    pilot : bool
        All ones (a data-free pilot).
    rng : numpy.random.Generator, int or None

    Returns
    -------
    ndarray, shape (n,)

    Examples
    --------
    >>> data_bits(4, pilot=True).tolist()
    [1.0, 1.0, 1.0, 1.0]
    """
    T = _coherent_time(T_s)
    per_bit = DATA_BIT_S / T
    if abs(per_bit - round(per_bit)) > 1e-9:
        raise ValueError(f"Expected `T_s` dividing the 20 ms data bit (1, 2, 4, 5, 10, 20 ms), "
                         f"got {num(T)} s")
    if pilot:
        return np.ones(int(n))
    k = int(round(per_bit))
    gen = np.random.default_rng(rng)
    bits = gen.choice([-1.0, 1.0], size=-(-int(n) // k))
    return np.repeat(bits, k)[: int(n)]


def cn0_from_elevation(elevation_rad: ArrayLike, zenith_dbhz: float = 45.0,
                       horizon_dbhz: float = 35.0) -> NDArray[np.float64]:
    """C/N0 going linearly in ``sin(elevation)`` from the horizon to the zenith value.

    The same law as :func:`insgnss.sim.gnss.simulate_observables` (``weighting="cn0"``).

    Parameters
    ----------
    elevation_rad : array_like
        [rad]; negative values give the horizon value.
    zenith_dbhz, horizon_dbhz : float
        [dB-Hz].

    Returns
    -------
    ndarray
        [dB-Hz].

    Examples
    --------
    >>> cn0_from_elevation(np.pi / 6, 45.0, 35.0).round(6).tolist()
    40.0
    """
    el = as_array(elevation_rad, "elevation_rad")
    s = np.clip(np.sin(el), 0.0, 1.0)
    return horizon_dbhz + (zenith_dbhz - horizon_dbhz) * s


def attenuation_db(t: ArrayLike, knots_t_s: Sequence[float],
                   knots_db: Sequence[float]) -> NDArray[np.float64]:
    """A piecewise-linear attenuation profile (ramps, plateaus; constant outside the knots).

    Parameters
    ----------
    t : array_like, shape (n,)
        Times [s].
    knots_t_s : sequence of float
        Knot times, increasing [s].
    knots_db : sequence of float
        Attenuation at the knots [dB] (>= 0 means weaker).

    Returns
    -------
    ndarray, shape (n,)
        [dB]; subtract from a C/N0.

    Examples
    --------
    >>> attenuation_db([0.0, 5.0, 20.0], [0.0, 10.0], [0.0, 20.0]).tolist()
    [0.0, 10.0, 20.0]
    """
    tt = as_array(t, "t")
    kt = increasing_times(knots_t_s, "knots_t_s")
    kd = as_array(knots_db, "knots_db", (len(kt),))
    return np.interp(tt, kt, kd)


@dataclass(frozen=True)
class SignalTruth:
    """True signal parameters of each satellite along a trajectory.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Epochs on the trajectory's time axis [s] (accumulation boundaries).
    tow : ndarray, shape (n,)
        GPS seconds of week of reception.
    prn : ndarray of int, shape (m,)
    pseudorange_m : ndarray, shape (n, m)
        True code (and carrier, no ionosphere) pseudorange: range plus receiver
        clock minus satellite clock [m].
    range_rate_mps : ndarray, shape (n, m)
        Its rate [m/s] (:func:`insgnss.gnss.satellites.range_rate_model`).
    elevation : ndarray, shape (n, m)
        [rad].
    r_sat_e, v_sat_e : ndarray, shape (n, m, 3)
        Satellite position and velocity at transmission, ECEF of reception [m], [m/s].
    sat_clock_m, sat_drift_mps : ndarray, shape (n, m)
        ``c dt_sv`` [m] and ``c dt_sv_dot`` [m/s].
    clock_bias_m, clock_drift_mps : ndarray, shape (n,)
        True receiver clock [m], [m/s].
    r_ant_e, v_ant_e : ndarray, shape (n, 3)
        True antenna position and velocity [m], [m/s].
    """

    t: NDArray[np.float64]
    tow: NDArray[np.float64]
    prn: NDArray[np.int64]
    pseudorange_m: NDArray[np.float64]
    range_rate_mps: NDArray[np.float64]
    elevation: NDArray[np.float64]
    r_sat_e: NDArray[np.float64]
    v_sat_e: NDArray[np.float64]
    sat_clock_m: NDArray[np.float64]
    sat_drift_mps: NDArray[np.float64]
    clock_bias_m: NDArray[np.float64]
    clock_drift_mps: NDArray[np.float64]
    r_ant_e: NDArray[np.float64]
    v_ant_e: NDArray[np.float64]

    @property
    def carrier_doppler_hz(self) -> NDArray[np.float64]:
        """``-range_rate / lambda_L1`` [Hz], shape (n, m)."""
        return -self.range_rate_mps / L1_WAVELENGTH


def signal_truth(
    trajectory: Trajectory,
    t: ArrayLike,
    ephemerides: EphemerisLike,
    prns: ArrayLike,
    *,
    tow0: float,
    lever_arm_p: ArrayLike = (0.0, 0.0, 0.0),
    clock: ClockModel = TCXO,
    clock_bias0_m: float = 1.0e4,
    clock_drift0_mps: float = 50.0,
    rng: np.random.Generator | int | None = None,
) -> SignalTruth:
    """True pseudoranges and range rates at the accumulation epochs.

    The geometry is :func:`insgnss.gnss.satellites.signal_geometry` at the true
    antenna position (light time, Sagnac rotation, satellite clock); the
    receiver clock ``[b, d]`` follows ``clock``'s two-state model, propagated
    exactly from ``[clock_bias0_m, clock_drift0_mps]`` as in
    :func:`insgnss.sim.gnss.simulate_observables`.

    Parameters
    ----------
    trajectory : Trajectory
    t : array_like, shape (n,)
        Epochs [s], strictly increasing, inside the trajectory.
    ephemerides : Ephemeris sequence or EphemerisTable
    prns : array_like of int, shape (m,)
        The satellites (all are simulated whatever their elevation; see ``elevation``).
    tow0 : float
        GPS seconds of week at ``t = 0``.
    lever_arm_p : array_like, shape (3,)
        IMU-to-antenna vector, body axes [m].
    clock : ClockModel
    clock_bias0_m, clock_drift0_mps : float
    rng : numpy.random.Generator, int or None

    Returns
    -------
    SignalTruth
    """
    tt = increasing_times(as_array(t, "t", (None,)), "t")
    if not isinstance(clock, ClockModel):
        raise TypeError(f"Expected `clock` to be a ClockModel, got {type(clock).__name__}")
    table = ephemerides if isinstance(ephemerides, EphemerisTable) else \
        EphemerisTable.from_records(ephemerides)
    prn = np.asarray(prns, dtype=np.int64).ravel()
    gen = np.random.default_rng(rng)
    r_ant, v_ant = antenna_kinematics(trajectory, tt, lever_arm_p)
    tow = float(tow0) + tt
    geo = signal_geometry(r_ant, tow, table, prn, elevation_mask_deg=-90.0)
    n = len(tt)
    clk = np.empty((n, 2))
    clk[0] = [clock_bias0_m, clock_drift0_mps]
    z = gen.standard_normal((n, 2))
    dts = np.diff(tt)
    cache: dict[float, tuple[NDArray, NDArray]] = {}
    for k in range(1, n):
        key = round(float(dts[k - 1]), 12)
        if key not in cache:
            Phi, Qd = clock.discretize(dts[k - 1])
            cache[key] = (Phi, np.linalg.cholesky(Qd))
        Phi, Lq = cache[key]
        clk[k] = Phi @ clk[k - 1] + Lq @ z[k]
    rho = pseudorange_model(r_ant, clk[:, 0], geo)
    rate = range_rate_model(r_ant, v_ant, clk[:, 1], geo)
    return SignalTruth(
        t=tt, tow=tow, prn=prn, pseudorange_m=rho, range_rate_mps=rate,
        elevation=geo.elevation, r_sat_e=geo.r_sat_e, v_sat_e=geo.v_sat_e,
        sat_clock_m=C_LIGHT * geo.clock_bias_s, sat_drift_mps=C_LIGHT * geo.clock_drift_s_per_s,
        clock_bias_m=clk[:, 0], clock_drift_mps=clk[:, 1], r_ant_e=r_ant, v_ant_e=v_ant,
    )
