"""Tightly coupled GNSS/INS: receiver clock states, pseudorange and range-rate updates.

Instead of a receiver's position/velocity fix, the filter of :mod:`insgnss.ekf`
takes each satellite's pseudorange and pseudorange rate as one scalar
measurement, so it keeps working with fewer than four satellites and gates
and weights each satellite on its own. ``docs/tight_coupling.md`` derives the
models below and reports the results.

Error state
-----------
The INS layout (``NAV15`` or ``GRAV18``) extended by a two-state receiver
clock block ``"clk"`` = ``[db, dd]``: the errors of the nominal clock bias
``b`` [m] (``c dt_rx``) and drift ``d`` [m/s] (``c dt_rx_dot``), computed minus
true like every error of the library. The nominal values live in the
filter's ``aux_nominal["clk"]`` (an :class:`insgnss.ekf.AuxModel`); closed-loop
feedback corrects them, ``nominal <- nominal - dx[clk]``.

Clock model (Brown & Hwang 2012, sec. 9.3), with white frequency noise of PSD
``Sf`` and random-walk frequency noise of PSD ``Sg``, in metres::

    b' = d + w_f,   d' = w_g
    Phi = [[1, T], [0, 1]]
    Qd  = [[Sf T + Sg T^3 / 3, Sg T^2 / 2], [Sg T^2 / 2, Sg T]]
    Sf = c^2 h0 / 2,   Sg = 2 pi^2 c^2 h_-2          (Allan-variance coefficients)

Measurements (satellite side frozen per epoch, :func:`insgnss.gnss.satellites.signal_geometry`)::

    r_ant = r_e + C_pe l_p,   v_ant = v_e + C_pe (omega_ip_p x l_p) - Omega_ie C_pe l_p
    rho   = |r_sat - r_ant| + b - c dt_sv                                 (pseudorange)
    rhodot = (1 + s/c) u.(v_sat - v_ant) / k + d - s                      (range rate)
    u = (r_sat - r_ant) / |r_sat - r_ant|,  k = 1 + u.(v_sat + Omega_ie x r_sat) / c,
    s = c dt_sv_dot

``H`` of the pseudorange: ``-u^T`` on ``dx_e``, ``-u^T [C_pe l_p x]`` on ``psi_e``,
``[1, 0]`` on the clock. The range rate's ``H`` is in :class:`RangeRate`.

What the module provides
------------------------
- :class:`ClockModel` (with :data:`TCXO` and :data:`OCXO`): the clock block's
  ``Phi``, ``Qd`` and its :class:`~insgnss.ekf.AuxModel`;
- :class:`Pseudorange`, :class:`RangeRate`: the measurements (kinds
  ``"pseudorange"``, ``"range_rate"``; gate them with :data:`TIGHT_GATES`);
- :func:`build_measurements`: observables (:class:`insgnss.gnss.observables.GnssObservables`)
  plus ephemerides to measurements;
- :func:`initial_clock`, :func:`clock_covariance`, :func:`tight_filter`: the
  clock initialisation from the first epoch and a configured filter.

The least-squares receiver solution is :mod:`insgnss.gnss.spp`; simulated
observables come from :func:`insgnss.sim.gnss.simulate_observables`.

Times: the measurement time ``t`` is the filter's time axis; ``tow`` is the GPS
time of reception (seconds of week) the satellite geometry is computed for. The
observables are taken at GPS time: receiver time tags must first be corrected
by the receiver clock (an error of the range rate times ``dt_rx``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import earth
from .._validate import as_array, positive
from ..attitude import cross
from ..ekf import AuxModel, ErrorStateEKF, FilterConfig, InitialSigmas, initial_covariance
from ..errors import GRAV18, NAV15, StateLayout
from ..imu import ImuSpec
from ..measurements import TIME_TOLERANCE_S, Linearised, Measurement
from ..strapdown import NavState
from .atmosphere import IONO_FREE_GAIN_L1, IONO_FREE_GAIN_L2, Klobuchar, TropoMapping, iono_free
from .observables import GnssObservables, usable_columns
from .satellites import (
    C_LIGHT,
    OMEGA_E_DOT_GPS,
    EphemerisLike,
    StateSource,
    as_satellite_source,
    signal_geometry,
)
from .spp import Ionosphere, Troposphere, pseudorange_corrections

__all__ = [
    "CLOCK_BLOCK",
    "TIGHT17",
    "TIGHT20",
    "TIGHT_GATES",
    "ClockModel",
    "TCXO",
    "OCXO",
    "Pseudorange",
    "RangeRate",
    "TightMeasurements",
    "build_measurements",
    "ClockInit",
    "initial_clock",
    "clock_covariance",
    "tight_filter",
]


CLOCK_BLOCK = "clk"  #: name of the receiver-clock block of the error state


#: 15 navigation states plus the clock bias and drift.
TIGHT17 = NAV15.extended(CLOCK_BLOCK, 2)


#: 18 states (with the gravity-model error) plus the clock.
TIGHT20 = GRAV18.extended(CLOCK_BLOCK, 2)


#: Gate probabilities of the tightly coupled kinds that :func:`tight_filter` applies
#: unless told otherwise (the same as the filter's defaults,
#: :data:`insgnss.gating.DEFAULT_GATES`; stated here as the tight filter's own).
TIGHT_GATES: Mapping[str, float] = MappingProxyType({"pseudorange": 0.9999,
                                                    "range_rate": 0.9999})


_W_IE = float(earth.OMEGA_IE)  # Earth rate of the strapdown (antenna velocity) [rad/s]


@dataclass(frozen=True)
class ClockModel:
    """Two-state receiver clock: bias and drift driven by white noises.

    Attributes
    ----------
    Sf : float
        PSD of the white frequency noise driving the bias [m^2/s]
        (``c^2 h0 / 2``).
    Sg : float
        PSD of the random-walk frequency noise driving the drift [m^2/s^3]
        (``2 pi^2 c^2 h_-2``).
    name : str

    Examples
    --------
    >>> Phi, Qd = TCXO.discretize(1.0)
    >>> Phi
    array([[1., 1.],
           [0., 1.]])
    >>> round(float(Qd[1, 1]), 4)  # Sg T [m^2/s^2]
    0.0355
    """

    Sf: float
    Sg: float
    name: str = "custom"

    def __post_init__(self) -> None:
        positive(self.Sf, "Sf")
        positive(self.Sg, "Sg")
        object.__setattr__(self, "Sf", float(self.Sf))
        object.__setattr__(self, "Sg", float(self.Sg))

    @classmethod
    def from_allan(cls, h0: float, h_minus2: float, name: str = "custom") -> ClockModel:
        """From the Allan-variance coefficients ``h0`` [s] and ``h_-2`` [1/s] of the
        fractional frequency (Brown & Hwang 2012, sec. 9.3): ``Sf = c^2 h0 / 2``,
        ``Sg = 2 pi^2 c^2 h_-2``. The flicker term ``h_-1`` has no finite-state
        model and is left out (as there)."""
        positive(h0, "h0")
        positive(h_minus2, "h_minus2")
        c2 = C_LIGHT**2
        return cls(Sf=c2 * h0 / 2.0, Sg=c2 * 2.0 * np.pi**2 * h_minus2, name=name)

    def discretize(self, T: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``Phi`` and ``Qd`` over ``T`` seconds (exact for this linear model).

        ``Phi = [[1, T], [0, 1]]``,
        ``Qd = [[Sf T + Sg T^3/3, Sg T^2/2], [Sg T^2/2, Sg T]]`` [m^2, m^2/s, m^2/s^2]
        (Brown & Hwang 2012, sec. 9.3).
        """
        T = float(T)
        if not T >= 0.0:
            raise ValueError(f"Expected an interval T >= 0 s, got {T!r}")
        Phi = np.array([[1.0, T], [0.0, 1.0]])
        Sf, Sg = self.Sf, self.Sg
        Qd = np.array(
            [[Sf * T + Sg * T**3 / 3.0, Sg * T**2 / 2.0], [Sg * T**2 / 2.0, Sg * T]]
        )
        return Phi, Qd

    def aux_model(
        self,
        bias_m: float,
        drift_mps: float,
        sigma_bias_m: float,
        sigma_drift_mps: float,
        block: str = CLOCK_BLOCK,
    ) -> AuxModel:
        """The :class:`~insgnss.ekf.AuxModel` of the clock block.

        Parameters
        ----------
        bias_m, drift_mps : float
            Initial nominal clock bias [m] and drift [m/s] (e.g. :func:`initial_clock`).
        sigma_bias_m, sigma_drift_mps : float
            Their initial standard deviations.
        block : str
            Block name in the layout.
        """
        nominal = as_array([bias_m, drift_mps], "clock nominal", (2,))
        sigma = as_array([sigma_bias_m, sigma_drift_mps], "clock sigma", (2,))
        positive(sigma, "clock sigma")
        return AuxModel(block=block, discretize=self.discretize, nominal0=nominal, sigma0=sigma)


#: Low-quality TCXO, ``h0`` = 2e-19 s, ``h_-2`` = 2e-20 1/s (Brown & Hwang 2012, sec. 9.3):
#: Sf = 0.0090 m^2/s, Sg = 0.0355 m^2/s^3.
TCXO = ClockModel.from_allan(2e-19, 2e-20, name="TCXO")


#: Oven-controlled crystal, ``h0`` = 2e-25 s, ``h_-2`` = 6e-25 1/s (same table):
#: Sf = 9.0e-9 m^2/s, Sg = 1.06e-6 m^2/s^3.
OCXO = ClockModel.from_allan(2e-25, 6e-25, name="OCXO")


def _clock_nominal(aux: Mapping[str, NDArray] | None, block: str, kind: str) -> NDArray:
    if aux is None or block not in aux:
        raise ValueError(
            f"A {kind} measurement needs the nominal receiver clock aux[{block!r}] = "
            "[bias_m, drift_mps]. In a filter it comes from the clock block's AuxModel: "
            "build the filter with tight_filter(...), or give FilterConfig "
            f"aux=(TCXO.aux_model(bias_m, drift_mps, sigma_bias_m, sigma_drift_mps, {block!r}),) "
            f"and a layout with the block. Calling predict or linearise directly, pass "
            f"aux={{{block!r}: np.array([bias_m, drift_mps])}}"
        )
    return aux[block]


def _clock_slice(layout: StateLayout, block: str) -> slice:
    if block not in layout:
        raise ValueError(
            f"Expected a layout with the clock block {block!r} (e.g. NAV15.extended({block!r}, "
            f"2)), got blocks {layout.names}"
        )
    sl = layout[block]
    if sl.stop - sl.start != 2:
        raise ValueError(
            f"Expected block {block!r} of size 2 (clock bias, drift), got {sl.stop - sl.start}"
        )
    return sl


_M = TypeVar("_M", bound=Measurement)


def _unchecked(cls: type[_M], **fields: object) -> _M:
    """An instance of a frozen dataclass with its fields set, skipping
    ``__post_init__`` (for values built and checked in bulk)."""
    obj = object.__new__(cls)
    for name, value in fields.items():
        object.__setattr__(obj, name, value)
    return obj


@dataclass(frozen=True)
class Pseudorange(Measurement):
    """One satellite's code pseudorange.

    ``h = |r_sat_e - r_ant| + b - c dt_sv`` with ``r_ant = r_e + C_pe l_p`` and
    ``b`` the nominal receiver clock bias (``aux[block][0]``);
    ``dh = -u^T dx_e - u^T [C_pe l_p x] psi_e + db`` with
    ``u = (r_sat_e - r_ant) / |r_sat_e - r_ant|``. The satellite side (its
    position at transmission rotated into the ECEF frame of reception, its clock)
    is frozen, so :meth:`predict` is a pure function of the navigation state and
    the nominal clock; the change of the light time with the receiver position
    is neglected (relative effect < 1.3e-5, as in
    :func:`insgnss.gnss.satellites.pseudorange_model`).

    Parameters
    ----------
    t : float
        Time [s] on the filter's axis.
    prn : int
        Satellite PRN (for reports).
    rho_m : float
        Observed pseudorange [m].
    sigma_m : float
        Its standard deviation [m].
    r_sat_e : array_like, shape (3,)
        Satellite position at transmission, ECEF of the reception time [m]
        (``Geometry.r_sat_e``).
    sat_clock_m : float
        Satellite clock correction ``c dt_sv`` [m] (``C_LIGHT * Geometry.clock_bias_s``).
    corrections_m : float
        Modelled delays added to the prediction (troposphere, ionosphere) [m].
    lever_arm_p : array_like, shape (3,)
        IMU-to-antenna vector, body axes [m].
    block : str
        Name of the clock block.

    Examples
    --------
    >>> nav = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0)
    >>> m = Pseudorange(0.0, prn=5, rho_m=2.2e7, sigma_m=2.0,
    ...                 r_sat_e=nav.r_e * 4.0, sat_clock_m=0.0)
    >>> h = m.predict(nav, None, {"clk": np.array([10.0, 0.0])})[0]
    >>> round(float(h - 3.0 * np.linalg.norm(nav.r_e)), 6)  # range 3 |r_e|, plus the clock
    10.0
    """

    kind: ClassVar[str] = "pseudorange"
    prn: int = 0
    rho_m: float = float("nan")
    sigma_m: float = 1.0
    r_sat_e: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    sat_clock_m: float = 0.0
    corrections_m: float = 0.0
    lever_arm_p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    block: str = CLOCK_BLOCK

    def __post_init__(self) -> None:
        super().__post_init__()
        rho = float(as_array(self.rho_m, "rho_m", ()))  # rejects NaN / inf
        object.__setattr__(self, "rho_m", rho)
        object.__setattr__(self, "sigma_m", float(positive(as_array(self.sigma_m, "sigma_m",
                                                                    ()), "sigma_m")))
        r = as_array(self.r_sat_e, "r_sat_e", (3,))
        if np.linalg.norm(r) < 1.0e7:
            raise ValueError(f"Expected `r_sat_e` in ECEF metres (|r| > 10 000 km), got {r}")
        object.__setattr__(self, "r_sat_e", r)
        object.__setattr__(self, "sat_clock_m", float(as_array(self.sat_clock_m,
                                                               "sat_clock_m", ())))
        object.__setattr__(self, "corrections_m", float(as_array(self.corrections_m,
                                                                 "corrections_m", ())))
        object.__setattr__(self, "lever_arm_p", as_array(self.lever_arm_p, "lever_arm_p", (3,)))
        object.__setattr__(self, "prn", int(self.prn))

    @classmethod
    def _trusted(cls, t: float, prn: int, rho_m: float, sigma_m: float, r_sat_e: NDArray,
                 sat_clock_m: float, lever_arm_p: NDArray, block: str,
                 corrections_m: float = 0.0) -> Pseudorange:
        return _unchecked(cls, t=t, prn=prn, rho_m=rho_m, sigma_m=sigma_m, r_sat_e=r_sat_e,
                          sat_clock_m=sat_clock_m, corrections_m=corrections_m,
                          lever_arm_p=lever_arm_p, block=block)

    def observed(self) -> NDArray[np.float64]:
        return np.array([self.rho_m])

    def covariance(self) -> NDArray[np.float64]:
        return np.array([[self.sigma_m**2]])

    def _geometry(self, nav: NavState) -> tuple[tuple, tuple, float]:
        """Lever arm in e, unit line of sight and range, in Python floats (these run
        once per satellite and epoch: numpy's per-call overhead would dominate)."""
        (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = nav.C_pe.tolist()
        lx, ly, lz = self.lever_arm_p.tolist()
        l_e = (c00 * lx + c01 * ly + c02 * lz, c10 * lx + c11 * ly + c12 * lz,
               c20 * lx + c21 * ly + c22 * lz)
        rx, ry, rz = nav.r_e.tolist()
        sx, sy, sz = self.r_sat_e.tolist()
        dx, dy, dz = sx - rx - l_e[0], sy - ry - l_e[1], sz - rz - l_e[2]
        rng = math.sqrt(dx * dx + dy * dy + dz * dz)
        return l_e, (dx / rng, dy / rng, dz / rng), rng

    def predict(
        self, nav: NavState, omega_ip_p: NDArray | None = None,
        aux: Mapping[str, NDArray] | None = None,
    ) -> NDArray[np.float64]:
        """``h`` at a navigation state and nominal clock ``aux[block] = [b, d]``."""
        clk = _clock_nominal(aux, self.block, self.kind)
        _, _, rng = self._geometry(nav)
        return np.array([rng + clk[0] - self.sat_clock_m + self.corrections_m])

    def jacobian(self, nav: NavState, omega_ip_p: NDArray | None,
                 layout: StateLayout) -> NDArray:
        """``H`` (1, dim): ``-u^T`` on dx_e, ``-u^T [C_pe l_p x]`` on psi_e, 1 on the bias."""
        H = np.zeros((1, layout.dim))
        self._fill(H[0], nav, layout)
        return H

    def _fill(self, row: NDArray, nav: NavState, layout: StateLayout) -> float:
        l_e, u, rng = self._geometry(nav)
        row[layout["dx_e"]] = (-u[0], -u[1], -u[2])
        row[layout["psi_e"]] = cross(np.array(l_e), np.array(u))  # -u^T [l_e x] = (l_e x u)^T
        row[_clock_slice(layout, self.block).start] = 1.0
        return rng

    def linearise(
        self,
        nav: NavState,
        omega_ip_p: NDArray,
        layout: StateLayout,
        aux: Mapping[str, NDArray] | None = None,
    ) -> Linearised:
        clk = _clock_nominal(aux, self.block, self.kind)
        H = np.zeros((1, layout.dim))
        rng = self._fill(H[0], nav, layout)
        z = np.array([rng + clk[0] - self.sat_clock_m + self.corrections_m - self.rho_m])
        return Linearised(z, H, np.array([[self.sigma_m * self.sigma_m]]))


@dataclass(frozen=True)
class RangeRate(Measurement):
    """One satellite's pseudorange rate (from the Doppler, ``-L1_WAVELENGTH * doppler_hz``).

    ``h = (1 + s/c) u.(v_sat_e - v_ant) / k + d - s`` (the model of
    :func:`insgnss.gnss.satellites.range_rate_model`), with ``v_ant = v_e + C_pe (omega_ip_p x
    l_p) - Omega_ie C_pe l_p``, ``k = 1 + u.(v_sat_e + Omega_ie x r_sat_e) / c``,
    ``s = c dt_sv_dot`` and ``d`` the nominal clock drift (``aux[block][1]``).

    With ``g_v = -(1 + s/c) u^T / k`` (``dh / dv_ant``) and ``g_r = dh / dr_ant =
    (1 + s/c) [-(w - (u.w) u)^T / (k rho) + (u.w) (q - (u.q) u)^T / (k^2 c rho)]``,
    ``w = v_sat_e - v_ant``, ``q = v_sat_e + Omega_ie x r_sat_e``::

        dh = g_r dx_e + g_v dv_e
             + (g_r [l_e x] + g_v ([C_pe (omega x l_p) x] - Omega [l_e x])) psi_e
             - g_v C_pe [l_p x] dw_p + dd

    (the same ``dw_p`` column also on a turn-on gyro block ``dw0_p`` if the layout has one).

    Parameters
    ----------
    t : float
    prn : int
    rate_mps : float
        Observed range rate [m/s].
    sigma_mps : float
        Its standard deviation [m/s].
    r_sat_e, v_sat_e : array_like, shape (3,)
        Satellite position [m] and velocity relative to ECEF [m/s] at
        transmission, ECEF of the reception time (``Geometry``).
    sat_drift_mps : float
        ``c dt_sv_dot`` [m/s] (``C_LIGHT * Geometry.clock_drift_s_per_s``).
    lever_arm_p : array_like, shape (3,)
    block : str
    light_time : bool
        The light-time factor ``1 / k`` (default True: the exact rate of the
        light-time-corrected pseudorange). False drops it (``k = 1``), for range
        rates made by a simulator or a receiver without it: the two differ by up
        to ``|v| * 1.3e-5``, about 1 cm/s at 800 m/s.
    """

    kind: ClassVar[str] = "range_rate"
    prn: int = 0
    rate_mps: float = float("nan")
    sigma_mps: float = 0.1
    r_sat_e: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    v_sat_e: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    sat_drift_mps: float = 0.0
    lever_arm_p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    block: str = CLOCK_BLOCK
    light_time: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.light_time, (bool, np.bool_)):
            raise TypeError(f"Expected `light_time` to be True or False, got {self.light_time!r}")
        object.__setattr__(self, "rate_mps", float(as_array(self.rate_mps, "rate_mps", ())))
        object.__setattr__(self, "sigma_mps", float(positive(as_array(
            self.sigma_mps, "sigma_mps", ()), "sigma_mps")))
        r = as_array(self.r_sat_e, "r_sat_e", (3,))
        if np.linalg.norm(r) < 1.0e7:
            raise ValueError(f"Expected `r_sat_e` in ECEF metres (|r| > 10 000 km), got {r}")
        object.__setattr__(self, "r_sat_e", r)
        object.__setattr__(self, "v_sat_e", as_array(self.v_sat_e, "v_sat_e", (3,)))
        object.__setattr__(self, "sat_drift_mps", float(as_array(self.sat_drift_mps,
                                                                 "sat_drift_mps", ())))
        object.__setattr__(self, "lever_arm_p", as_array(self.lever_arm_p, "lever_arm_p", (3,)))
        object.__setattr__(self, "prn", int(self.prn))

    @classmethod
    def _trusted(cls, t: float, prn: int, rate_mps: float, sigma_mps: float, r_sat_e: NDArray,
                 v_sat_e: NDArray, sat_drift_mps: float, lever_arm_p: NDArray,
                 block: str, light_time: bool = True) -> RangeRate:
        return _unchecked(cls, t=t, prn=prn, rate_mps=rate_mps, sigma_mps=sigma_mps,
                          r_sat_e=r_sat_e, v_sat_e=v_sat_e, sat_drift_mps=sat_drift_mps,
                          lever_arm_p=lever_arm_p, block=block, light_time=light_time)

    def observed(self) -> NDArray[np.float64]:
        return np.array([self.rate_mps])

    def covariance(self) -> NDArray[np.float64]:
        return np.array([[self.sigma_mps**2]])

    def _model(self, nav: NavState, omega_ip_p: NDArray, row: NDArray | None,
               layout: StateLayout | None) -> float:
        """The range rate without the receiver drift; fills ``row`` with H if given.

        Python floats throughout (see :meth:`Pseudorange._geometry`)."""
        C = nav.C_pe.tolist()
        (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = C
        lx, ly, lz = self.lever_arm_p.tolist()
        l_e = (c00 * lx + c01 * ly + c02 * lz, c10 * lx + c11 * ly + c12 * lz,
               c20 * lx + c21 * ly + c22 * lz)
        wx, wy, wz = cross(omega_ip_p, self.lever_arm_p).tolist()
        wl_e = (c00 * wx + c01 * wy + c02 * wz, c10 * wx + c11 * wy + c12 * wz,
                c20 * wx + c21 * wy + c22 * wz)
        W = _W_IE
        vx, vy, vz = nav.v_e.tolist()
        # v_ant = v_e + C (omega x l) - Omega_ie C l,  Omega_ie l_e = (-W l_y, W l_x, 0)
        v_ant = (vx + wl_e[0] + W * l_e[1], vy + wl_e[1] - W * l_e[0], vz + wl_e[2])
        rx, ry, rz = nav.r_e.tolist()
        sx, sy, sz = self.r_sat_e.tolist()
        dx, dy, dz = sx - rx - l_e[0], sy - ry - l_e[1], sz - rz - l_e[2]
        rng = math.sqrt(dx * dx + dy * dy + dz * dz)
        u = (dx / rng, dy / rng, dz / rng)
        qx, qy, qz = self.v_sat_e.tolist()
        wv = (qx - v_ant[0], qy - v_ant[1], qz - v_ant[2])  # v_sat - v_ant
        q = (qx - OMEGA_E_DOT_GPS * sy, qy + OMEGA_E_DOT_GPS * sx, qz)  # inertial v_sat
        uq = u[0] * q[0] + u[1] * q[1] + u[2] * q[2]
        uw = u[0] * wv[0] + u[1] * wv[1] + u[2] * wv[2]
        k = 1.0 + uq / C_LIGHT if self.light_time else 1.0
        s = self.sat_drift_mps
        f = 1.0 + s / C_LIGHT
        if row is not None and layout is not None:
            a = -f / k
            g_v = (a * u[0], a * u[1], a * u[2])
            b1 = -f / (k * rng)
            b2 = f * uw / (k * k * C_LIGHT * rng) if self.light_time else 0.0
            g_r = tuple(b1 * (wv[i] - uw * u[i]) + b2 * (q[i] - uq * u[i]) for i in range(3))
            row[layout["dx_e"]] = g_r
            row[layout["dv_e"]] = g_v
            # with a^T [b x] = (a x b)^T: psi_e gets g_r [l_e x] + g_v [wl_e x]
            # - (g_v Omega) [l_e x] = ((g_r - g_v Omega) x l_e + g_v x wl_e)^T, where
            # g_v Omega = (W g_v[1], -W g_v[0], 0); the gyro errors -g_v C [l_p x] =
            # -((C^T g_v) x l_p)^T = (l_p x C^T g_v)^T
            gv = np.array(g_v)
            g_rel = np.array((g_r[0] - W * g_v[1], g_r[1] + W * g_v[0], g_r[2]))
            row[layout["psi_e"]] = cross(g_rel, np.array(l_e)) + cross(gv, np.array(wl_e))
            g_w = cross(self.lever_arm_p, nav.C_pe.T @ gv)
            for blk in layout.sensor_blocks("gyro"):  # Gauss-Markov and turn-on gyro errors
                row[layout[blk]] = g_w
            row[_clock_slice(layout, self.block).start + 1] = 1.0
        return f * uw / k - s

    def predict(
        self, nav: NavState, omega_ip_p: NDArray,
        aux: Mapping[str, NDArray] | None = None,
    ) -> NDArray[np.float64]:
        """``h`` at a navigation state, angular rate [rad/s] and nominal clock."""
        clk = _clock_nominal(aux, self.block, self.kind)
        return np.array([self._model(nav, np.asarray(omega_ip_p, dtype=float), None, None)
                         + clk[1]])

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout) -> NDArray:
        H = np.zeros((1, layout.dim))
        self._model(nav, np.asarray(omega_ip_p, dtype=float), H[0], layout)
        return H

    def jacobian_gyro(self, nav: NavState, omega_ip_p: NDArray) -> NDArray:
        """``dh / d omega_ip_p`` (1, 3), for the finite-difference test of the dw_p block."""
        lay = NAV15.extended(self.block, 2)
        return self.jacobian(nav, omega_ip_p, lay)[:, lay["dw_p"]]

    def linearise(
        self,
        nav: NavState,
        omega_ip_p: NDArray,
        layout: StateLayout,
        aux: Mapping[str, NDArray] | None = None,
    ) -> Linearised:
        clk = _clock_nominal(aux, self.block, self.kind)
        H = np.zeros((1, layout.dim))
        h = self._model(nav, omega_ip_p, H[0], layout) + clk[1]
        return Linearised(np.array([h - self.rate_mps]), H,
                          np.array([[self.sigma_mps * self.sigma_mps]]))


@dataclass(frozen=True)
class TightMeasurements:
    """Measurements made from observables, per epoch, with what was left out.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Epoch times [s].
    by_epoch : list of list of Measurement
        The :class:`Pseudorange` and :class:`RangeRate` objects of each epoch.
    n_missing : int
        Observations that were NaN (not tracked), skipped.
    n_no_ephemeris : int
        Observations of satellites without an ephemeris, skipped
        (``on_missing_ephemeris="skip"``).
    prns_without_ephemeris : tuple of int
    """

    t: NDArray[np.float64]
    by_epoch: list[list[Measurement]]
    n_missing: int
    n_no_ephemeris: int
    prns_without_ephemeris: tuple[int, ...]

    def flat(self, start: int = 0, stop: int | None = None) -> list[Measurement]:
        """All measurements of epochs ``start:stop`` in one list."""
        return [m for ep in self.by_epoch[start:stop] for m in ep]

    @property
    def n_measurements(self) -> int:
        return sum(len(ep) for ep in self.by_epoch)


def build_measurements(
    obs: GnssObservables,
    ephemerides: EphemerisLike | StateSource,
    r_approx_e: ArrayLike,
    *,
    lever_arm_p: ArrayLike = (0.0, 0.0, 0.0),
    range_rates: bool = True,
    on_missing_ephemeris: Literal["raise", "skip"] = "raise",
    apply_tgd: bool | None = None,
    block: str = CLOCK_BLOCK,
    ionosphere: Ionosphere = "none",
    klobuchar: Klobuchar | None = None,
    troposphere: Troposphere = "none",
    tropo_mapping: TropoMapping = "black_eisner",
    elevation_mask_deg: float | None = None,
    range_rate_light_time: bool = True,
    relative_humidity: float = 0.5,
) -> TightMeasurements:
    """One :class:`Pseudorange` and one :class:`RangeRate` per observed satellite and epoch.

    The satellite geometry (position and velocity at transmission, Sagnac
    rotation, clock) is computed once per epoch with
    :func:`insgnss.gnss.satellites.signal_geometry` for an approximate receiver position:
    an error ``e`` of it changes the light time by ``e / c`` and the modelled
    range by at most ``e * 1.3e-5`` (1.3 cm per km), so any position within a
    few hundred metres (a single-point solution, the INS prediction, a
    fixed point for a short drive) will do.

    Parameters
    ----------
    obs : GnssObservables
    ephemerides : Ephemeris sequence, EphemerisTable, or StateSource
        Broadcast records, or satellite states from elsewhere
        (:data:`insgnss.gnss.satellites.StateSource`: precise orbits, another
        library's computation) as a function of PRN and transmission time on
        ``obs.tow``'s axis; the light time, the Sagnac rotation and the
        corrections are done here either way. A source is asked for every
        observed satellite (no missing-ephemeris check); ``apply_tgd`` does not
        apply to it.
    r_approx_e : array_like, shape (3,) or (n, 3)
        Approximate antenna position, one for all epochs or one per epoch [m].
    lever_arm_p : array_like, shape (3,)
        IMU-to-antenna vector, body axes [m].
    range_rates : bool
        Make :class:`RangeRate` measurements too.
    on_missing_ephemeris : {"raise", "skip"}
        Observations of a satellite without an ephemeris: raise ``ValueError``
        naming the PRNs, or leave them out and count them.
    apply_tgd : bool, optional
        Subtract T_GD from the satellite clock: default True for the L1
        pseudorange, False for the ionosphere-free combination (IS-GPS-200
        20.3.3.3.3.2), which refuses True.
    block : str
        Name of the clock block.
    ionosphere : {"none", "klobuchar", "iono-free"}
        As in :func:`insgnss.gnss.spp.single_point`: the broadcast model's delay
        goes into each :class:`Pseudorange`'s ``corrections_m``; ``"iono-free"``
        combines ``obs.pseudorange_l2_m`` with the L1 pseudorange (sigma 2.98
        times).
    klobuchar : Klobuchar, optional
        The broadcast coefficients, for ``"klobuchar"``.
    troposphere : {"none", "saastamoinen"}
        The Saastamoinen delay goes into ``corrections_m``.
    tropo_mapping : {"black_eisner", "cosecant"}
    elevation_mask_deg : float, optional
        Leave out the observations of satellites below it (seen from
        ``r_approx_e``) [deg]; they are counted as missing.
    range_rate_light_time : bool
        :attr:`RangeRate.light_time` of the range rates (False for range rates
        made without the light-time factor, e.g. by a simulator).
    relative_humidity : float
        Of the troposphere model's standard atmosphere, in [0, 1], as in
        :func:`insgnss.gnss.spp.single_point`.

    Returns
    -------
    TightMeasurements
        NaN observations (not tracked) are skipped and counted.

    Raises
    ------
    ValueError
        Observables on receiver time tags (``obs.time_tag == "receiver"``:
        convert them with ``obs.with_gps_time(clock_bias_m)``, e.g. with the
        single-point clock), an option out of its list, ``"klobuchar"``
        without coefficients, ``"iono-free"`` without L2 pseudoranges or with
        ``apply_tgd=True``.
    """
    if not isinstance(obs, GnssObservables):
        raise TypeError(f"Expected `obs` to be GnssObservables, got {type(obs).__name__}")
    if obs.time_tag != "gps":
        raise ValueError(
            "Expected observables on GPS time, got `obs.time_tag` 'receiver' (receiver time "
            "tags, as in RINEX): convert them with obs.with_gps_time(clock_bias_m), e.g. "
            "with the clock of insgnss.gnss.spp.single_point; the satellites would otherwise "
            "be placed at the wrong time (range rate x receiver clock error)"
        )
    if ionosphere not in ("none", "klobuchar", "iono-free"):
        raise ValueError(f"Expected `ionosphere` one of ['none', 'klobuchar', 'iono-free'], "
                         f"got {ionosphere!r}")
    if ionosphere == "klobuchar" and not isinstance(klobuchar, Klobuchar):
        raise ValueError("ionosphere='klobuchar' needs the broadcast coefficients: pass "
                         "`klobuchar` (e.g. read_rinex_header(nav_file).klobuchar)")
    if ionosphere == "iono-free":
        if obs.pseudorange_l2_m is None:
            raise ValueError("ionosphere='iono-free' needs L2 pseudoranges: "
                             "`obs.pseudorange_l2_m` is None")
        if apply_tgd:
            raise ValueError("Expected `apply_tgd` False or None with ionosphere='iono-free' "
                             "(IS-GPS-200 20.3.3.3.3.2: T_GD is the L1 user's term)")
    tgd = (ionosphere != "iono-free") if apply_tgd is None else bool(apply_tgd)
    mask = -90.0 if elevation_mask_deg is None else float(elevation_mask_deg)
    if not np.isfinite(mask) or abs(mask) > 90.0:
        raise ValueError(f"Expected `elevation_mask_deg` in [-90, 90] deg, got {mask!r}")
    n = len(obs)
    r_approx = as_array(r_approx_e, "r_approx_e")
    if r_approx.shape not in ((3,), (n, 3)):
        raise ValueError(f"Expected `r_approx_e` of shape (3,) or ({n}, 3), got {r_approx.shape}")
    lever = as_array(lever_arm_p, "lever_arm_p", (3,))
    source = as_satellite_source(ephemerides)
    have, n_no_eph, lacking = usable_columns(obs, source, on_missing_ephemeris)
    pr = obs.pseudorange_m[:, have]
    spr = obs.sigma_pr_m[:, have]
    if ionosphere == "iono-free":
        assert obs.pseudorange_l2_m is not None
        pr = iono_free(pr, obs.pseudorange_l2_m[:, have])
        spr = spr * float(np.hypot(IONO_FREE_GAIN_L1, IONO_FREE_GAIN_L2))
    rr = obs.range_rate_mps[:, have]
    srr = obs.sigma_rr_mps[:, have]
    prn = obs.prn[have]
    by_epoch: list[list[Measurement]] = [[] for _ in range(n)]
    n_masked = 0
    if prn.size:
        r_geo = np.broadcast_to(r_approx, (n, 3))
        geo = signal_geometry(r_geo, obs.tow, source, prn, elevation_mask_deg=mask,
                              apply_tgd=tgd)
        iono, tropo = pseudorange_corrections(
            r_geo, geo, ionosphere="klobuchar" if ionosphere == "klobuchar" else "none",
            klobuchar=klobuchar, troposphere=troposphere, tropo_mapping=tropo_mapping,
            relative_humidity=relative_humidity)
        corr = iono + tropo
        sat_clk = C_LIGHT * geo.clock_bias_s
        sat_drift = C_LIGHT * geo.clock_drift_s_per_s
        low = ~geo.visible
        n_masked = int((np.isfinite(pr) & low).sum()
                       + ((np.isfinite(rr) & low).sum() if range_rates else 0))
        ok_pr = np.isfinite(pr) & geo.visible
        ok_rr = np.isfinite(rr) & range_rates & geo.visible
        for k in range(n):
            tk = float(obs.t[k])
            ep = by_epoch[k]
            for j in np.flatnonzero(ok_pr[k]):
                ep.append(Pseudorange._trusted(tk, int(prn[j]), float(pr[k, j]),
                                               float(spr[k, j]), geo.r_sat_e[k, j].copy(),
                                               float(sat_clk[k, j]), lever, block,
                                               float(corr[k, j])))
            for j in np.flatnonzero(ok_rr[k]):
                ep.append(RangeRate._trusted(tk, int(prn[j]), float(rr[k, j]), float(srr[k, j]),
                                             geo.r_sat_e[k, j].copy(), geo.v_sat_e[k, j].copy(),
                                             float(sat_drift[k, j]), lever, block,
                                             range_rate_light_time))
    n_missing = int((~np.isfinite(pr)).sum() + (~np.isfinite(rr)).sum()) if range_rates \
        else int((~np.isfinite(pr)).sum())
    return TightMeasurements(t=obs.t, by_epoch=by_epoch, n_missing=n_missing + n_masked,
                             n_no_ephemeris=n_no_eph, prns_without_ephemeris=lacking)


@dataclass(frozen=True)
class ClockInit:
    """The receiver clock from one epoch's observables, given the INS state.

    ``bias_m = sum w_k (y_k - h_k(nav, b=0)) / sum w_k`` over the pseudoranges
    (weights ``1 / sigma^2``), likewise ``drift_mps`` over the range rates.
    Its error is ``J dx + n``: ``J`` (2, dim) is minus the weighted mean of the
    measurements' ``H`` rows (navigation columns), ``n`` has variance
    ``1 / sum w_k``; :func:`clock_covariance` puts both into ``P0``.

    Attributes
    ----------
    t : float
    bias_m, drift_mps : float
    sigma_bias_m, sigma_drift_mps : float
        Standard deviations, including the INS error if a covariance was given.
    J : ndarray, shape (2, dim)
    noise_var : ndarray, shape (2,)
    n_pseudorange, n_range_rate : int
    layout : StateLayout
    block : str
    """

    t: float
    bias_m: float
    drift_mps: float
    sigma_bias_m: float
    sigma_drift_mps: float
    J: NDArray[np.float64]
    noise_var: NDArray[np.float64]
    n_pseudorange: int
    n_range_rate: int
    layout: StateLayout
    block: str


def initial_clock(
    measurements: Sequence[Measurement],
    nav: NavState,
    layout: StateLayout,
    *,
    P: ArrayLike | None = None,
    omega_ip_p: ArrayLike | None = None,
    sigma_drift_mps: float = 300.0,
) -> ClockInit:
    """Clock bias and drift from the first epoch, given the INS position and velocity.

    Parameters
    ----------
    measurements : sequence of Measurement
        The :class:`Pseudorange` and :class:`RangeRate` of one epoch at
        ``nav.t`` (others are ignored).
    nav : NavState
        The INS state at that epoch.
    layout : StateLayout
        The filter's layout, with the clock block.
    P : array_like, shape (dim, dim), optional
        Covariance of the INS error (the clock rows are ignored); adds its
        effect to the returned sigmas.
    omega_ip_p : array_like, shape (3,), optional
        Angular rate for the lever-arm velocity [rad/s]; default the Earth rate
        (the vehicle at rest).
    sigma_drift_mps : float
        Drift sigma [m/s] when the epoch has no range rates (drift set to 0;
        300 m/s is 1 ppm).

    Returns
    -------
    ClockInit

    Raises
    ------
    ValueError
        No pseudorange at ``nav.t``.
    """
    if not isinstance(nav, NavState):
        raise TypeError(f"Expected `nav` to be a NavState, got {type(nav).__name__}")
    w = nav.C_pe.T @ earth.OMEGA_IE_E if omega_ip_p is None else \
        as_array(omega_ip_p, "omega_ip_p", (3,))
    prs = [m for m in measurements
           if isinstance(m, Pseudorange) and abs(m.t - nav.t) <= TIME_TOLERANCE_S]
    rrs = [m for m in measurements
           if isinstance(m, RangeRate) and abs(m.t - nav.t) <= TIME_TOLERANCE_S]
    if not prs:
        raise ValueError(f"Expected at least one Pseudorange at t = {nav.t!r} to initialise "
                         "the clock, got none")
    block = prs[0].block
    sl = _clock_slice(layout, block)
    zero = {block: np.zeros(2)}
    J = np.zeros((2, layout.dim))
    est = np.zeros(2)
    var = np.zeros(2)
    groups: tuple[list[Pseudorange] | list[RangeRate], ...] = (prs, rrs)
    for i, group in enumerate(groups):
        if not group:
            var[i] = sigma_drift_mps**2
            continue
        wts = np.array([1.0 / m.covariance()[0, 0] for m in group])
        y = np.array([m.observed()[0] - m.predict(nav, w, zero)[0] for m in group])
        Hs = np.array([m.jacobian(nav, w, layout)[0] for m in group])
        est[i] = wts @ y / wts.sum()
        J[i] = -(wts @ Hs) / wts.sum()
        J[i, sl] = 0.0
        var[i] = 1.0 / wts.sum()
    sig = var.copy()
    if P is not None:
        Pn = as_array(P, "P", (layout.dim, layout.dim)).copy()
        Pn[sl, :] = 0.0
        Pn[:, sl] = 0.0
        sig = sig + np.einsum("ij,jk,ik->i", J, Pn, J)
    return ClockInit(t=nav.t, bias_m=float(est[0]), drift_mps=float(est[1]),
                     sigma_bias_m=float(np.sqrt(sig[0])), sigma_drift_mps=float(np.sqrt(sig[1])),
                     J=J, noise_var=var, n_pseudorange=len(prs), n_range_rate=len(rrs),
                     layout=layout, block=block)


def clock_covariance(P: ArrayLike, init: ClockInit) -> NDArray[np.float64]:
    """``P0`` with the clock block and its correlation with the INS errors.

    With the clock error ``e = J dx + n`` (:class:`ClockInit`):
    ``P0 = A P A^T + diag(0, ..., var n)``, ``A`` the identity with the clock
    rows replaced by ``J``; the clock rows and columns of ``P`` are ignored.
    """
    lay = init.layout
    sl = lay[init.block]
    P_ins = as_array(P, "P", (lay.dim, lay.dim)).copy()
    P_ins[sl, :] = 0.0
    P_ins[:, sl] = 0.0
    A = np.eye(lay.dim)
    A[sl, :] = init.J
    P0 = A @ P_ins @ A.T
    P0[sl, sl] += np.diag(init.noise_var)
    return 0.5 * (P0 + P0.T)


def tight_filter(
    nav0: NavState,
    imu: ImuSpec,
    first_epoch: Sequence[Measurement],
    *,
    clock: ClockModel = TCXO,
    layout: StateLayout | None = None,
    initial: InitialSigmas | None = None,
    gates: Mapping[str, float] | None = None,
    omega_ip_p: ArrayLike | None = None,
    clock_init: tuple[float, float, float, float] | None = None,
    **config: Any,
) -> ErrorStateEKF:
    """An :class:`~insgnss.ekf.ErrorStateEKF` with the clock block, initialised.

    ``layout`` (``NAV15``, ``GRAV18``, ...; default the layout ``FilterConfig``
    chooses for ``imu``) is extended by the clock block; the
    clock is initialised by :func:`initial_clock` from ``first_epoch`` at
    ``nav0`` (whose measurements should then not be given to the filter again:
    their noise would count twice), ``P0`` by :func:`clock_covariance` on
    :func:`insgnss.ekf.initial_covariance`. ``gates`` default to
    :data:`TIGHT_GATES`; further keywords go to :class:`~insgnss.ekf.FilterConfig`
    (``gravity``, ``closed_loop``, ``cov_step_s``, ...).

    With ``clock_init = (bias_m, drift_mps, sigma_bias_m, sigma_drift_mps)`` the
    clock is known instead (for instance the clock of a single-point solution at
    the first epoch, :func:`insgnss.gnss.spp.single_point`, and its sigmas, or
    a receiver's own estimate); ``first_epoch`` may then be empty, and the
    clock block of ``P0`` is ``diag(sigma_bias_m^2, sigma_drift_mps^2)``,
    uncorrelated with the INS errors.

    In open loop (``closed_loop=False``) the filter propagates the nominal clock with
    the clock model's ``Phi`` but never corrects it, and ``x[clk]`` holds the error
    of that nominal as for every block; the clock estimate is then
    ``aux_nominal - x[clk]``, in either mode.

    Examples
    --------
    See ``examples/tightly_coupled.py``.
    """
    if clock_init is not None:
        c0 = as_array(clock_init, "clock_init", (4,))
        if not (c0[2] > 0.0 and c0[3] > 0.0):
            raise ValueError("Expected `clock_init` = (bias_m, drift_mps, sigma_bias_m, "
                             f"sigma_drift_mps) with positive sigmas, got {c0.tolist()}")
    elif not first_epoch:
        raise ValueError("Expected the measurements of the first epoch (or a known clock, "
                         "`clock_init`), got none")
    block = getattr(first_epoch[0], "block", CLOCK_BLOCK) if first_epoch else CLOCK_BLOCK
    if layout is None:
        layout = FilterConfig(imu).state_layout
    lay = layout if block in layout else layout.extended(block, 2)
    g = dict(TIGHT_GATES)
    if gates is not None:
        g.update(gates)
    kwargs = dict(config)
    if initial is not None:
        kwargs["initial"] = initial
    provisional = clock.aux_model(0.0, 0.0, 1.0, 1.0, block)
    cfg0 = FilterConfig(imu, layout=lay, gates=g, aux=(provisional,), **kwargs)
    P_base = initial_covariance(nav0, cfg0)
    if clock_init is not None:
        b0, d0, sb, sd = (float(v) for v in c0)
        aux = clock.aux_model(b0, d0, sb, sd, block)
        cfg = FilterConfig(imu, layout=lay, gates=g, aux=(aux,), **kwargs)
        P0 = P_base.copy()
        sl = lay[block]
        P0[sl, :] = 0.0
        P0[:, sl] = 0.0
        P0[sl, sl] = np.diag([sb * sb, sd * sd])
        return ErrorStateEKF(nav0, cfg, P0)
    init = initial_clock(first_epoch, nav0, lay, P=P_base, omega_ip_p=omega_ip_p)
    aux = clock.aux_model(init.bias_m, init.drift_mps, init.sigma_bias_m, init.sigma_drift_mps,
                          block)
    cfg = FilterConfig(imu, layout=lay, gates=g, aux=(aux,), **kwargs)
    return ErrorStateEKF(nav0, cfg, clock_covariance(P_base, init))
