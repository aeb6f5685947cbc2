"""Error-state Kalman filter: the strapdown plus the error model plus measurements.

The filter composes :mod:`insgnss.strapdown` (the nonlinear navigation
solution), :mod:`insgnss.errors` (the linear error dynamics (6.1)-(6.5)) and
:mod:`insgnss.measurements` (each observation compared with the strapdown
solution, seed ch. 6). Two modes (seed, "open vs. closed loop"):

- **closed loop** (default): after each update the estimated errors are fed
  back: position, velocity and attitude are corrected, the sensor-error
  estimates are added to the running corrections applied to the following IMU
  data, and the error state is reset to zero. The linearisation point stays
  close to the truth, so the linear model stays valid.
- **open loop**: the strapdown runs free on the raw IMU data; the filter
  estimates its total error along the free-running solution, and the output is
  the free solution corrected by the estimate. Valid only while the free
  solution's errors stay in the linear range of (6.1): attitude errors of a few
  degrees make the neglected second-order terms (``|psi|^2 |f| / 2``, 0.05 m/s^2
  at 6 deg) comparable to the errors being estimated, and a free-running
  MEMS solution leaves that range within a minute. ``examples/open_vs_closed.py``
  shows both cases.

Covariance propagation: ``P`` is propagated lazily. IMU data are integrated in
batches between events (measurements, or the regular record grid of
:meth:`ErrorStateEKF.run`); at an event, the interval since the last one is cut
into sub-steps of ``cov_step_s`` (every IMU sample if ``cov_step_s`` is 0) and
``Phi, Qd`` come from :func:`insgnss.errors.transition_over` (midpoint
``F, G`` per sub-step, 5-term series, composed). The update is the Joseph form
with a Cholesky solve (see :func:`joseph_update`).

A measurement is applied at its own time: an IMU interval that contains it is
split in two, with the increments shared in proportion to the time.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import LinAlgError, cho_factor, cho_solve
from scipy.signal import lfilter
from scipy.stats import chi2

from . import earth
from . import errors as _errors
from ._validate import NumericalWarning, as_array, increasing_times, positive
from .attitude import rotvec_to_dcm
from .errors import NAV15, GravitySpec, StateLayout, with_turn_on
from .imu import ImuSpec
from .measurements import Measurement, correct_state
from .strapdown import GravityFn, NavSeries, NavState, integrate_unchecked, resolve_gravitation

__all__ = [
    "AuxModel",
    "InitialSigmas",
    "FilterConfig",
    "ErrorStateEKF",
    "FilterResult",
    "InnovationRecord",
    "UpdateResult",
    "GateWarning",
    "joseph_update",
    "initial_covariance",
]


class GateWarning(NumericalWarning):
    """Issued when a measurement is rejected by the innovation gate (if asked for)."""


DEFAULT_GATES: Mapping[str, float] = MappingProxyType(
    {
        "gnss_pos": 0.9999,
        "gnss_vel": 0.9999,
        "known_point": 0.9999,
        "zupt": 0.99999,
        "zaru": 0.99999,
        "heading": 0.9999,
        "nhc": 0.99999,
        "pseudorange": 0.9999,
        "range_rate": 0.9999,
    }
)


@dataclass(frozen=True)
class InitialSigmas:
    """Standard deviations of the initial error state.

    ``None`` for a sensor or gravity block takes the spec's own sigma
    (``ImuSpec.*_bias_total_sigma``, ``GravitySpec.sigma``). Tilt is the
    uncertainty of roll and pitch (north and east components of ``psi_n``),
    yaw that of heading (down component); ``psi_e = C_ne psi_n``.
    """

    position_m: float = 5.0
    velocity_mps: float = 0.5
    tilt_rad: float = np.radians(1.0)
    yaw_rad: float = np.radians(5.0)
    accel_bias_mps2: float | None = None
    gyro_bias_radps: float | None = None
    gravity_mps2: float | None = None

    def __post_init__(self) -> None:
        for name in ("position_m", "velocity_mps", "tilt_rad", "yaw_rad"):
            positive(getattr(self, name), name)
        for name in ("accel_bias_mps2", "gyro_bias_radps", "gravity_mps2"):
            if getattr(self, name) is not None:
                positive(getattr(self, name), name)
        if self.tilt_rad > np.pi or self.yaw_rad > 2 * np.pi:
            raise ValueError(
                f"Expected attitude sigmas in radians, got tilt_rad={self.tilt_rad!r}, "
                f"yaw_rad={self.yaw_rad!r} (degrees passed?)"
            )


@dataclass(frozen=True)
class AuxModel:
    """Dynamics of an auxiliary block of the error state (e.g. a receiver clock).

    The INS error model (:mod:`insgnss.errors`) leaves blocks it does not know
    with ``Phi = I`` and ``Qd = 0``; an AuxModel fills in its own block, which
    is assumed independent of the INS errors (block diagonal), and holds the
    block's nominal value, which closed-loop feedback corrects
    (``nominal <- nominal - dx``; errors are computed minus true).

    Attributes
    ----------
    block : str
        Name of the block in the layout.
    discretize : callable
        ``discretize(T) -> (Phi_b, Qd_b)`` over an interval of ``T`` seconds;
        the nominal value is propagated with ``Phi_b`` too (both modes: in open
        loop ``x`` then holds ``nominal - true`` as for the other blocks).
    nominal0 : array_like
        Initial nominal value of the block.
    sigma0 : array_like
        Initial standard deviations of the block's error.
    """

    block: str
    discretize: Callable[[float], tuple[NDArray, NDArray]]
    nominal0: NDArray[np.float64]
    sigma0: NDArray[np.float64]


@dataclass(frozen=True)
class FilterConfig:
    """Configuration of :class:`ErrorStateEKF`.

    Attributes
    ----------
    imu : ImuSpec
        The IMU error model the filter assumes.
    layout : StateLayout, optional
        Error-state layout (``NAV15``, ``GRAV18``, ``with_turn_on(...)`` or an
        extension). Default: ``NAV15`` if the spec has no turn-on biases, else
        ``with_turn_on(NAV15)`` (21 states), so that the turn-on constants are
        not modelled as decaying Gauss-Markov processes (docs/filter.md).
    gravity : GravitySpec, optional
        Gauss-Markov model of the gravity-model error (required for ``dg_e``).
    closed_loop : bool
        Closed loop (feedback) or open loop (free-running strapdown).
    cov_step_s : float
        Covariance sub-step [s]: ``F`` is re-evaluated every ``cov_step_s``
        (0: every IMU sample).
    f_smoothing_s : float
        Time constant [s] of an optional first-order low-pass applied to the
        specific force that enters ``F`` (``A_e = [C_pe f_p x]``); 0 (default)
        uses the mean per sub-step. At a standstill (an interval that starts
        with an accepted ZUPT) ``F`` uses the noise-free ``-g`` regardless. A lag
        makes the summed specific force disagree with the velocity change when
        a vehicle stops (measured: spurious heading information at the next
        ZUPTs), so leave it 0 unless the data are very noisy and steady.
    include_gamma : bool
        Keep ``Gamma dx`` in ``F`` (default; the seed's (6.5) drops it).
    gates : mapping of str to float
        Gate probability per measurement kind: reject when the NIS exceeds the
        chi-square quantile of that probability. 1.0 disables the gate.
    initial : InitialSigmas
        Initial uncertainty, when no ``P0`` is given.
    gravitation : callable, optional
        Gravitation model of the strapdown (default the normal field).
    warn_on_reject : bool
        Issue a :class:`GateWarning` for each rejection (they are always counted).
    aux : tuple of AuxModel
        Models of auxiliary blocks of ``layout`` (receiver clock, ...).
    gate_reset_after : int
        If > 0: after this many consecutive rejections of one kind, the next
        measurement of that kind is applied regardless of its NIS (a
        :class:`GateWarning` is issued and the update is marked ``forced``),
        after widening ``P`` by the innovation along the measured directions
        (``P += H^+ nu nu^T H^+T``), so that the state moves to it.
        This is the way out of the lock-out in which an overconfident filter
        rejects every fix that would correct it (tested on a 30 m datum jump).
        It is a blunt tool: on the shipped real drive with the 0.9999 GNSS gate,
        ``gate_reset_after=2`` made the 15 s outages worse (RMS of the per-outage
        largest horizontal error 14.4 m, against 3.08 m gated without it and
        2.87 m ungated). 0 (default) never forces.
    """

    imu: ImuSpec
    layout: StateLayout | None = None
    gravity: GravitySpec | None = None
    closed_loop: bool = True
    cov_step_s: float = 0.25
    f_smoothing_s: float = 0.0
    include_gamma: bool = True
    gates: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_GATES))
    initial: InitialSigmas = field(default_factory=InitialSigmas)
    gravitation: GravityFn | None = None
    warn_on_reject: bool = False
    aux: tuple[AuxModel, ...] = ()
    gate_reset_after: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.imu, ImuSpec):
            raise TypeError(f"Expected `imu` to be an ImuSpec, got {type(self.imu).__name__}")
        if self.layout is None:
            turn_on = self.imu.gyro_bias_turn_on > 0 or self.imu.accel_bias_turn_on > 0
            object.__setattr__(self, "layout", with_turn_on(NAV15) if turn_on else NAV15)
        if not isinstance(self.layout, StateLayout):
            raise TypeError(f"Expected `layout` to be a StateLayout, got {self.layout!r}")
        if "dg_e" in self.layout.names and self.gravity is None:
            raise ValueError("Expected `gravity` (a GravitySpec) for a layout with 'dg_e'")
        positive(self.cov_step_s, "cov_step_s", allow_zero=True)
        positive(self.f_smoothing_s, "f_smoothing_s", allow_zero=True)
        if int(self.gate_reset_after) != self.gate_reset_after or self.gate_reset_after < 0:
            raise ValueError(
                f"Expected `gate_reset_after` to be an int >= 0, got {self.gate_reset_after!r}"
            )
        gates = dict(DEFAULT_GATES)
        gates.update(self.gates)
        for kind, p in gates.items():
            if not 0.0 < p <= 1.0:
                raise ValueError(f"Expected gate probability for {kind!r} in (0, 1], got {p!r}")
        object.__setattr__(self, "gates", MappingProxyType(gates))
        for a in self.aux:
            if a.block not in self.layout.names:
                raise ValueError(
                    f"Expected aux block {a.block!r} in the layout {self.layout.names}"
                )


def initial_covariance(nav: NavState, config: FilterConfig) -> NDArray[np.float64]:
    """The default initial covariance from ``config.initial`` (documented there)."""
    s = config.initial
    lay = config.layout
    P = np.zeros((lay.dim, lay.dim))
    P[lay["dx_e"], lay["dx_e"]] = s.position_m**2 * np.eye(3)
    P[lay["dv_e"], lay["dv_e"]] = s.velocity_mps**2 * np.eye(3)
    Cne = nav.C_ne
    P[lay["psi_e"], lay["psi_e"]] = Cne @ np.diag([s.tilt_rad**2, s.tilt_rad**2,
                                                   s.yaw_rad**2]) @ Cne.T
    imu = config.imu
    # with turn-on states the Gauss-Markov states carry the in-run part only; a user
    # sigma (InitialSigmas) replaces the total, or the turn-on part when split
    for gm, on, total, in_run, turn_on, user, floor in (
        ("da_p", "da0_p", imu.accel_bias_total_sigma, imu.accel_bias_sigma,
         imu.accel_bias_turn_on, s.accel_bias_mps2, 1e-12),
        ("dw_p", "dw0_p", imu.gyro_bias_total_sigma, imu.gyro_bias_sigma,
         imu.gyro_bias_turn_on, s.gyro_bias_radps, 1e-15),
    ):
        split = on in lay.names
        if gm in lay.names:
            sig = in_run if split else (total if user is None else user)
            P[lay[gm], lay[gm]] = max(sig, floor) ** 2 * np.eye(3)
        if split:
            sig = turn_on if user is None else user
            P[lay[on], lay[on]] = max(sig, floor) ** 2 * np.eye(3)
    if "dg_e" in lay.names:
        sg = config.gravity.sigma if s.gravity_mps2 is None else s.gravity_mps2
        P[lay["dg_e"], lay["dg_e"]] = sg**2 * np.eye(3)
    for a in config.aux:
        sig = np.broadcast_to(np.asarray(a.sigma0, dtype=float), (lay[a.block].stop
                                                                  - lay[a.block].start,))
        P[lay[a.block], lay[a.block]] = np.diag(sig**2)
    return P


@dataclass(frozen=True)
class UpdateResult:
    """What one measurement update did."""

    kind: str
    t: float
    nu: NDArray[np.float64]  #: innovation (z - H x)
    S: NDArray[np.float64]  #: innovation covariance
    nis: float  #: normalised innovation squared
    accepted: bool
    dx: NDArray[np.float64]  #: the state correction K nu (zero when rejected)
    forced: bool = False  #: applied by ``gate_reset_after`` although the gate failed
    widening: NDArray[np.float64] | None = None  #: what a forced update added to P


def joseph_update(
    x: NDArray, P: NDArray, nu: NDArray, H: NDArray, R: NDArray
) -> tuple[NDArray, NDArray, NDArray, NDArray, float]:
    """Kalman update in Joseph form with a Cholesky solve.

    ``S = H P H^T + R``; ``K = P H^T S^-1`` by ``cho_solve``;
    ``x+ = x + K nu``; ``P+ = (I - K H) P (I - K H)^T + K R K^T``, symmetrised.
    filterpy's ``update`` computes the same Joseph form but inverts ``S`` with
    ``inv`` and works on column vectors; this keeps 1-D arrays and the Cholesky
    factor (which also gives the NIS).

    Returns
    -------
    x, P, S, dx, nis
    """
    PHt = P @ H.T
    S = H @ PHt + R
    S = 0.5 * (S + S.T)
    if S.shape == (1, 1):  # scalar measurement: no factorisation needed
        s = float(S[0, 0])
        if not s > 0.0:
            raise np.linalg.LinAlgError(f"Kalman update: innovation variance S = {s!r} <= 0")
        K = PHt / s
        dx = K @ nu
        nis = float(nu[0] ** 2 / s)
        IKH = np.eye(P.shape[0]) - K @ H
        P_new = IKH @ P @ IKH.T + K @ R @ K.T
        return x + dx, 0.5 * (P_new + P_new.T), S, dx, nis
    try:
        c = cho_factor(S, lower=True, check_finite=False)
    except LinAlgError:
        raise np.linalg.LinAlgError(
            "Kalman update: innovation covariance S is not positive definite "
            f"(eigenvalues {np.linalg.eigvalsh(S)})"
        ) from None
    Sinv_nu = cho_solve(c, nu, check_finite=False)
    nis = float(nu @ Sinv_nu)
    K = cho_solve(c, PHt.T, check_finite=False).T
    dx = K @ nu
    IKH = np.eye(P.shape[0]) - K @ H
    P_new = IKH @ P @ IKH.T + K @ R @ K.T
    return x + dx, 0.5 * (P_new + P_new.T), S, dx, nis


@dataclass
class _Pending:
    """IMU intervals integrated but not yet folded into P."""

    r_e: list[NDArray] = field(default_factory=list)  # boundary states (first shared)
    C_pe: list[NDArray] = field(default_factory=list)
    dv: list[NDArray] = field(default_factory=list)
    dt: list[NDArray] = field(default_factory=list)
    t0: float = 0.0

    def __bool__(self) -> bool:
        return bool(self.dt)


class ErrorStateEKF:
    """Loosely coupled error-state Kalman filter (step API; :meth:`run` for batches).

    Parameters
    ----------
    nav0 : NavState
        Initial navigation state (e.g. from :func:`insgnss.align.coarse_alignment`).
    config : FilterConfig
    P0 : array_like, shape (dim, dim), optional
        Initial covariance; default :func:`initial_covariance`.

    Examples
    --------
    >>> from insgnss.imu import TACTICAL
    >>> from insgnss.measurements import ZeroVelocity
    >>> nav0 = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0)
    >>> kf = ErrorStateEKF(nav0, FilterConfig(TACTICAL))
    >>> r_p = -nav0.C_pe.T @ earth.gravity_e(nav0.r_e) * 0.01
    >>> _ = kf.predict([0.01, 0.02], np.zeros((2, 3)), np.tile(r_p, (2, 1)))
    >>> kf.update(ZeroVelocity(0.02, sigma_mps=0.01)).accepted
    True
    """

    def __init__(
        self, nav0: NavState, config: FilterConfig, P0: ArrayLike | None = None
    ) -> None:
        if not isinstance(nav0, NavState):
            raise TypeError(f"Expected `nav0` to be a NavState, got {type(nav0).__name__}")
        if not isinstance(config, FilterConfig):
            raise TypeError(f"Expected `config` to be a FilterConfig, got {type(config).__name__}")
        self.config = config
        self.layout = config.layout
        n = self.layout.dim
        self._nav = nav0
        self.x = np.zeros(n)
        if P0 is None:
            self._P = initial_covariance(nav0, config)
        else:
            P0 = as_array(P0, "P0", (n, n))
            if np.abs(P0 - P0.T).max() > 1e-10 * np.abs(P0).max():
                raise ValueError("Expected `P0` to be symmetric")
            try:
                np.linalg.cholesky(P0)
            except np.linalg.LinAlgError:
                raise ValueError("Expected `P0` to be symmetric positive definite") from None
            self._P = 0.5 * (P0 + P0.T)
        #: closed-loop running estimates of the Gauss-Markov sensor errors (decay with
        #: the model) and of the turn-on constants (with ``with_turn_on`` layouts)
        self._corr_a = np.zeros(3)
        self._corr_w = np.zeros(3)
        self._corr_a0 = np.zeros(3)
        self._corr_w0 = np.zeros(3)
        self._prev_dth = np.zeros(3)
        self._prev_dv = np.zeros(3)
        self._omega_ip_p = nav0.C_pe.T @ earth.OMEGA_IE_E
        self._f_p = -nav0.C_pe.T @ earth.gravity_e(nav0.r_e)
        self._f_lp = self._f_p.copy()  # low-passed specific force for F
        self._zupt_t = -np.inf  # time of the last accepted ZUPT
        self._pending = _Pending()
        self._grav = resolve_gravitation(config.gravitation)
        self._beta_a = 1.0 / config.imu.accel_bias_tau
        self._beta_w = 1.0 / config.imu.gyro_bias_tau
        self.last_transition: NDArray | None = None  #: Phi of the last propagation
        self._gates: dict[tuple[str, int], float] = {}
        self._rejected_run: dict[str, int] = {}
        #: nominal values of the auxiliary blocks (closed loop corrects them)
        self.aux_nominal: dict[str, NDArray] = {
            a.block: np.array(a.nominal0, dtype=float) for a in config.aux
        }

    # --- state ---------------------------------------------------------------------

    @property
    def t(self) -> float:
        return self._nav.t

    @property
    def nav(self) -> NavState:
        """The strapdown's current state (closed loop: corrected; open loop: free)."""
        return self._nav

    @property
    def P(self) -> NDArray[np.float64]:
        """Error-state covariance at :attr:`t` (propagates pending data first)."""
        self._flush()
        return self._P

    @property
    def solution(self) -> NavState:
        """The best estimate of the navigation state at :attr:`t`."""
        if self.config.closed_loop:
            return self._nav
        self._flush()
        return correct_state(self._nav, self.x, self.layout)

    @property
    def accel_correction(self) -> NDArray[np.float64]:
        """Closed loop: the accelerometer error removed from the IMU data [m/s^2]."""
        return self._corr_a + self._corr_a0

    @property
    def gyro_correction(self) -> NDArray[np.float64]:
        """Closed loop: the gyro error removed from the IMU data [rad/s]."""
        return self._corr_w + self._corr_w0

    @property
    def sensor_errors(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Estimated accelerometer and gyro errors ``(da_p, dw_p)`` at :attr:`t`."""
        self._flush()
        lay = self.layout
        da = sum((self.x[lay[b]] for b in ("da_p", "da0_p") if b in lay.names), np.zeros(3))
        dw = sum((self.x[lay[b]] for b in ("dw_p", "dw0_p") if b in lay.names), np.zeros(3))
        return self.accel_correction + da, self.gyro_correction + dw

    # --- prediction ------------------------------------------------------------------

    def predict(self, t: ArrayLike, dtheta_p: ArrayLike, dv_p: ArrayLike) -> NavSeries:
        """Integrate IMU increments from :attr:`t` to ``t[-1]``.

        Parameters
        ----------
        t : array_like, shape (n,) or ()
            End times of the intervals [s], strictly increasing, ``t[0] > self.t``.
        dtheta_p, dv_p : array_like, shape (n, 3) or (3,)
            Raw (measured) angle [rad] and velocity [m/s] increments; closed loop
            removes the running sensor-error estimates.

        Returns
        -------
        NavSeries
            The strapdown states over the interval (``n + 1``, the first is the
            state at the old :attr:`t`).
        """
        t = np.atleast_1d(as_array(t, "t"))
        t = increasing_times(t, "t")
        n = len(t)
        dth = as_array(np.reshape(dtheta_p, (-1, 3)) if np.ndim(dtheta_p) == 1 else dtheta_p,
                       "dtheta_p", (n, 3))
        dv = as_array(np.reshape(dv_p, (-1, 3)) if np.ndim(dv_p) == 1 else dv_p, "dv_p", (n, 3))
        if n == 0:
            return NavSeries(np.array([self.t]), self._nav.r_e[None], self._nav.v_e[None],
                             self._nav.C_pe[None])
        if t[0] <= self.t:
            raise ValueError(
                f"Expected `t[0]` > the filter time {self.t!r}, got {t[0]!r} "
                "(IMU time repeating or going back?)"
            )
        return self._predict(t, dth, dv)

    def _predict(self, t: NDArray, dth: NDArray, dv: NDArray) -> NavSeries:
        dt = np.diff(np.concatenate([[self.t], t]))
        if self.config.closed_loop:
            dth = dth - self.gyro_correction * dt[:, None]
            dv = dv - self.accel_correction * dt[:, None]
        out = integrate_unchecked(self._nav, t, dth, dv, self._prev_dth, self._prev_dv, self._grav)
        self._prev_dth = dth[-1]
        self._prev_dv = dv[-1]
        self._omega_ip_p = dth[-1] / dt[-1]
        self._f_p = dv[-1] / dt[-1]
        self._nav = out.final
        pend = self._pending
        if not pend:
            pend.t0 = float(out.t[0])
            pend.r_e.append(out.r_e)
            pend.C_pe.append(out.C_pe)
        else:
            pend.r_e.append(out.r_e[1:])
            pend.C_pe.append(out.C_pe[1:])
        pend.dv.append(dv)
        pend.dt.append(dt)
        if self.config.closed_loop:
            # the running bias estimates follow the Gauss-Markov mean, so that the
            # residual da_p, dw_p obey the model's -beta dynamics
            T = float(dt.sum())
            self._corr_a = self._corr_a * np.exp(-self._beta_a * T)
            self._corr_w = self._corr_w * np.exp(-self._beta_w * T)
        return out

    def _flush(self) -> None:
        """Fold the pending IMU intervals into P (and x in open loop)."""
        pend = self._pending
        if not pend:
            return
        t0 = pend.t0
        r_e = np.concatenate(pend.r_e)
        C_pe = np.concatenate(pend.C_pe)
        dv = np.concatenate(pend.dv)
        dt = np.concatenate(pend.dt)
        self._pending = _Pending()
        step = self.config.cov_step_s
        m = len(dt)
        if step > 0 and m > 1:
            elapsed = np.cumsum(dt)
            n_groups = max(1, int(round(elapsed[-1] / step)))
            edges = np.searchsorted(elapsed, elapsed[-1] * np.arange(1, n_groups) / n_groups)
            edges = np.unique(np.concatenate([[0], edges + 1, [m]]))
            edges = edges[(edges >= 0) & (edges <= m)]
        else:
            edges = np.arange(m + 1)
        cfg = self.config
        f = dv / dt[:, None]
        if cfg.f_smoothing_s > 0:
            # the specific force in F (the A_e block) is low-passed: its sensor noise
            # would otherwise enter F as if it were known motion, and a filter fed with
            # frequent updates (ZUPT at 10 Hz) would draw heading information from it
            a = 1.0 - np.exp(-float(np.median(dt)) / cfg.f_smoothing_s)
            f, self._f_lp = lfilter([a], [1.0, a - 1.0], f, axis=0,
                                    zi=((1.0 - a) * self._f_lp)[None, :])
            self._f_lp = f[-1]
        dt_g = np.add.reduceat(dt, edges[:-1])
        if abs(self._zupt_t - t0) < 1e-9:
            # at a standstill (an accepted ZUPT at the start of the interval) the true
            # specific force is known without sensor noise: minus gravity
            g_e = earth.gravity_e(0.5 * (r_e[edges][1:] + r_e[edges][:-1]))
            C_mid = C_pe[edges][:-1]
            f_rest = -np.einsum("nji,nj->ni", C_mid, g_e)
            f_meas = np.add.reduceat(f * dt[:, None], edges[:-1], axis=0) / dt_g[:, None]
            # only while the measured mean specific force is that of rest (within
            # 0.5 m/s^2): an interval may run on after the vehicle starts to move
            still = np.linalg.norm(f_meas - f_rest, axis=1) < 0.5
            f_g = np.where(still[:, None], f_rest, f_meas)
        else:
            f_g = np.add.reduceat(f * dt[:, None], edges[:-1], axis=0) / dt_g[:, None]
        Phi, Qd = _transition(
            self.layout, r_e[edges], C_pe[edges], f_g, dt_g, cfg.imu, cfg.gravity,
            cfg.include_gamma,
        )
        if cfg.aux:
            T = float(dt.sum())
            Phi = Phi.copy()
            Qd = Qd.copy()
            for a in cfg.aux:
                b = self.layout[a.block]
                Phi_b, Qd_b = a.discretize(T)
                Phi[b, :] = 0.0
                Phi[:, b] = 0.0
                Qd[b, :] = 0.0
                Qd[:, b] = 0.0
                Phi[b, b] = Phi_b
                Qd[b, b] = Qd_b
                self.aux_nominal[a.block] = Phi_b @ self.aux_nominal[a.block]
        self.last_transition = Phi
        self._P = Phi @ self._P @ Phi.T + Qd
        self._P = 0.5 * (self._P + self._P.T)
        # closed loop keeps x = 0 except for states that are not fed back (dg_e)
        self.x = Phi @ self.x

    # --- update ----------------------------------------------------------------------

    def update(self, measurement: Measurement, *, feedback: bool = True) -> UpdateResult:
        """Apply one measurement at the filter's current time.

        The measurement's time must equal :attr:`t` (to 1 microsecond); use
        :meth:`run`, or split the IMU interval, to reach a time between samples.
        Rejected measurements (gate) change nothing and are reported.

        In closed loop the estimate is fed back after the update; with
        ``feedback=False`` it stays in ``x`` (the next update's innovation is
        ``z - H x``) until :meth:`feedback` is called, which is how :meth:`run`
        processes several measurements of one epoch (one feedback per epoch).
        """
        if not isinstance(measurement, Measurement):
            raise TypeError(
                f"Expected `measurement` to be a Measurement, got {type(measurement).__name__}"
            )
        if abs(measurement.t - self.t) > 1e-6:
            raise ValueError(
                f"Expected a measurement at the filter time {self.t!r}, got t = "
                f"{measurement.t!r}; predict to its time first"
            )
        self._flush()
        lay = self.layout
        z, H, R = measurement.linearise(self._nav, self._omega_ip_p, lay, self.aux_nominal)
        nu = z - H @ self.x
        x_new, P_new, S, dx, nis = joseph_update(self.x, self._P, nu, H, R)
        kind = measurement.kind
        accepted = nis <= self._gate(kind, len(nu))
        forced = False
        widening = None
        if accepted:
            self._rejected_run[kind] = 0
        elif self.config.gate_reset_after > 0:
            run = self._rejected_run.get(kind, 0) + 1
            if run > self.config.gate_reset_after:
                forced = accepted = True
                self._rejected_run[kind] = 0
                # the filter was overconfident by about nu: widen P along the
                # measured directions by the innovation (minimum-norm map H^+) and
                # update again, so that the state moves to the measurement
                Hp = np.linalg.pinv(H)
                widening = Hp @ np.outer(nu, nu) @ Hp.T
                self._P = self._P + widening
                # the record keeps the NIS and S that failed the gate
                x_new, P_new, _, dx, _ = joseph_update(self.x, self._P, nu, H, R)
                warnings.warn(
                    f"{kind} at t = {measurement.t:.3f} s applied despite NIS {nis:.3g} after "
                    f"{run - 1} consecutive rejections (gate_reset_after)",
                    GateWarning,
                    stacklevel=2,
                )
            else:
                self._rejected_run[kind] = run
        if not accepted:
            if self.config.warn_on_reject:
                warnings.warn(
                    f"{measurement.kind} at t = {measurement.t:.3f} s rejected: NIS {nis:.3g}",
                    GateWarning,
                    stacklevel=2,
                )
            return UpdateResult(kind, measurement.t, nu, S, nis, False, np.zeros(lay.dim))
        self._P = P_new
        if measurement.kind == "zupt":
            self._zupt_t = self.t
        self.x = x_new
        if feedback:
            self.feedback()
        return UpdateResult(kind, measurement.t, nu, S, nis, True, dx, forced, widening)

    def feedback(self) -> None:
        """Closed loop: feed the estimate in ``x`` back and reset it (no-op in open loop).

        Propagates pending IMU data first, so that ``x`` is the estimate at :attr:`t`.
        """
        self._flush()
        if self.config.closed_loop and np.any(self.x):
            self._feedback(self.x)

    def _gate(self, kind: str, dim: int) -> float:
        """Chi-square NIS threshold for a kind and dimension (cached)."""
        key = (kind, dim)
        thr = self._gates.get(key)
        if thr is None:
            p = self.config.gates.get(kind, 1.0)
            thr = np.inf if p >= 1.0 else float(chi2.ppf(p, dim))
            self._gates[key] = thr
        return thr

    def _feedback(self, dx: NDArray) -> None:
        """Closed loop: correct the strapdown and the sensor corrections, reset x."""
        lay = self.layout
        self._nav = correct_state(self._nav, dx, lay)
        names = lay.names
        if "da_p" in names:
            self._corr_a = self._corr_a + dx[lay["da_p"]]
        if "da0_p" in names:
            self._corr_a0 = self._corr_a0 + dx[lay["da0_p"]]
        if "dw_p" in names:
            self._corr_w = self._corr_w + dx[lay["dw_p"]]
            self._omega_ip_p = self._omega_ip_p - dx[lay["dw_p"]]
        if "dw0_p" in names:
            self._corr_w0 = self._corr_w0 + dx[lay["dw0_p"]]
            self._omega_ip_p = self._omega_ip_p - dx[lay["dw0_p"]]
        for block in self.aux_nominal:
            self.aux_nominal[block] = self.aux_nominal[block] - dx[lay[block]]
        self.x = np.zeros(lay.dim)
        if "dg_e" in lay.names:
            # the gravity-model error is not fed back into the strapdown's model:
            # keep its estimate in x (it is a property of the field, not the state)
            self.x[lay["dg_e"]] = dx[lay["dg_e"]]

    # --- batch -----------------------------------------------------------------------

    def run(
        self,
        t: ArrayLike,
        dtheta_p: ArrayLike,
        dv_p: ArrayLike,
        measurements: Iterable[Measurement] = (),
        *,
        record_interval_s: float = 1.0,
        output_every: int = 1,
        outages: Sequence[tuple[float, float]] = (),
        outage_kinds: Sequence[str] = ("gnss_pos", "gnss_vel"),
        store_smoother: bool = False,
    ) -> FilterResult:
        """Process a whole data set (batch API over the step API).

        Parameters
        ----------
        t : array_like, shape (n,)
            End times of the IMU intervals [s]; the first interval starts at :attr:`t`.
        dtheta_p, dv_p : array_like, shape (n, 3)
            Raw angle [rad] and velocity [m/s] increments.
        measurements : iterable of Measurement
            Any mix of kinds, any order; applied at their own times.
        record_interval_s : float
            Also record the covariance and estimates on this grid (for plots of
            the sigma envelope during outages); 0 records at measurements only.
        output_every : int
            Decimation of the IMU-rate navigation output.
        outages : sequence of (start, end)
            GNSS outage windows [s]: measurements of ``outage_kinds`` inside
            them are withheld (the withheld ones are counted in the result).
        store_smoother : bool
            Keep what the RTS smoother needs (priors, posteriors, transitions).

        Returns
        -------
        FilterResult
        """
        t = increasing_times(np.atleast_1d(as_array(t, "t")), "t")
        n = len(t)
        dth = as_array(dtheta_p, "dtheta_p", (n, 3))
        dv = as_array(dv_p, "dv_p", (n, 3))
        if n == 0:
            raise ValueError("Expected at least one IMU interval, got none")
        if t[0] <= self.t:
            raise ValueError(f"Expected `t[0]` > the filter time {self.t!r}, got {t[0]!r}")
        positive(record_interval_s, "record_interval_s", allow_zero=True)
        if output_every < 1:
            raise ValueError(f"Expected `output_every` >= 1, got {output_every!r}")
        t_start, t_end = self.t, float(t[-1])
        meas = sorted(measurements, key=lambda m: m.t)
        for m in meas:
            if not isinstance(m, Measurement):
                raise TypeError(f"Expected Measurement objects, got {type(m).__name__}")
            if not t_start - 1e-9 <= m.t <= t_end + 1e-9:
                raise ValueError(
                    f"Expected measurement times inside the IMU span [{t_start}, {t_end}], "
                    f"got a {m.kind} at t = {m.t!r}"
                )
        windows = [(float(a), float(b)) for a, b in outages]
        withheld = 0
        if windows:
            keep = []
            for m in meas:
                if m.kind in outage_kinds and any(a <= m.t <= b for a, b in windows):
                    withheld += 1
                else:
                    keep.append(m)
            meas = keep

        # event times: measurements and the record grid; split IMU intervals there
        ev = np.array([m.t for m in meas])
        if record_interval_s > 0:
            grid = np.arange(t_start + record_interval_s, t_end + 1e-9, record_interval_s)
            ev = np.concatenate([ev, grid])
        ev = np.unique(np.concatenate([np.minimum(ev[ev > t_start], t_end), [t_end]]))
        t_all, dth_all, dv_all, inserted = _split_at(t_start, t, dth, dv, ev)
        idx = np.searchsorted(t_all, ev)

        rec = _Recorder(self, output_every, store_smoother)
        rec.start()
        mi = 0
        start = 0
        if meas and meas[0].t <= t_start + 1e-9:  # measurements at the start time
            rec.prior()
            while mi < len(meas) and meas[mi].t <= t_start + 1e-9:
                rec.update(self.update(meas[mi], feedback=False))
                mi += 1
            self.feedback()
            rec.posterior()
        for e, k in zip(ev, idx, strict=True):
            stop = int(k) + 1
            if stop > start:
                x_before = self.x.copy()
                series = self._predict(t_all[start:stop], dth_all[start:stop],
                                       dv_all[start:stop])
                self._flush()
                rec.chunk(series, x_before, inserted[start:stop])
                start = stop
            rec.prior()
            while mi < len(meas) and meas[mi].t <= e + 1e-9:
                rec.update(self.update(meas[mi], feedback=False))
                mi += 1
            self.feedback()
            rec.posterior()
        result = rec.finish(withheld, windows)
        return result


def _transition(
    layout: StateLayout,
    r_e: NDArray,
    C_pe: NDArray,
    f_p: NDArray,
    dt: NDArray,
    imu: ImuSpec,
    gravity: GravitySpec | None,
    include_gamma: bool,
) -> tuple[NDArray, NDArray]:
    """:func:`insgnss.errors.transition_over` on boundary states the filter made
    itself (already valid), without its input checks: the midpoint states go to
    the same internal ``errors._transition`` (midpoint ``F, G`` of each sub-step,
    5-term series, composed)."""
    r = 0.5 * (r_e[1:] + r_e[:-1])
    C = 0.5 * (C_pe[1:] + C_pe[:-1])
    Phi, Qd = _errors._transition(layout, r[None], C[None], f_p[None], dt[None],
                                  _errors._betas(imu, gravity), imu, gravity, include_gamma, 5)
    return Phi[0], Qd[0]


def _split_at(
    t0: float, t: NDArray, dth: NDArray, dv: NDArray, events: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """Insert the event times into the IMU time grid, sharing increments pro rata.

    Returns the new times, increments, and a mask of the inserted (split) samples.
    """
    t_prev = np.concatenate([[t0], t[:-1]])
    k = np.searchsorted(t, events)  # first t[k] >= event
    inside = (k < len(t)) & (np.abs(t[np.minimum(k, len(t) - 1)] - events) > 1e-9)
    if not np.any(inside):
        return t, dth, dv, np.zeros(len(t), dtype=bool)
    k, e = k[inside], events[inside]
    order = np.argsort(e, kind="stable")
    k, e = k[order], e[order]
    # several events in one interval: split successively
    t_out = np.insert(t, k, e)
    # the increments of an interval are shared in proportion to the time
    dt_full = t - t_prev
    starts = np.concatenate([[t0], t_out[:-1]])
    dt_new = t_out - starts
    owner = np.searchsorted(t, t_out)  # interval index each new piece belongs to
    frac = dt_new / dt_full[owner]
    inserted = np.ones(len(t_out), dtype=bool)
    inserted[np.searchsorted(t_out, t)] = False
    return t_out, dth[owner] * frac[:, None], dv[owner] * frac[:, None], inserted


@dataclass(frozen=True)
class InnovationRecord:
    """Innovations of one measurement kind."""

    t: NDArray[np.float64]  #: (m,) times
    nu: NDArray[np.float64]  #: (m, d) innovations
    S: NDArray[np.float64]  #: (m, d, d) innovation covariances
    nis: NDArray[np.float64]  #: (m,) normalised innovation squared
    accepted: NDArray[np.bool_]  #: (m,)
    forced: NDArray[np.bool_] | None = None  #: (m,) applied by ``gate_reset_after``

    @property
    def n_rejected(self) -> int:
        return int((~self.accepted).sum())

    @property
    def n_forced(self) -> int:
        return 0 if self.forced is None else int(self.forced.sum())


@dataclass(frozen=True)
class FilterResult:
    """Everything a run produced, as arrays.

    Attributes
    ----------
    nav : NavSeries
        The corrected navigation solution at IMU rate (decimated by
        ``output_every``); closed loop: the strapdown with its corrections,
        open loop: the free solution corrected by the interpolated estimate.
    t_epoch : ndarray, shape (m,)
        Times of the records (measurements and the record grid).
    sigma : ndarray, shape (m, dim)
        Posterior standard deviations of all error states at ``t_epoch``.
    sigma_prior : ndarray, shape (m, dim)
    sigma_ned : ndarray, shape (m, 9)
        Posterior sigmas of position [m], velocity [m/s] and attitude psi [rad]
        in the local NED frame, from the full covariance blocks (north, east, down
        each; the attitude's down component is the yaw uncertainty).
    accel_error, gyro_error : ndarray, shape (m, 3)
        Estimated total sensor errors ``da_p`` [m/s^2], ``dw_p`` [rad/s]
        (Gauss-Markov plus turn-on blocks where the layout has both).
    accel_error_sigma, gyro_error_sigma : ndarray, shape (m, 3)
        Their standard deviations (of the sum of the blocks, correlations included).
    x : ndarray, shape (m, dim)
        Posterior error-state estimate (open loop: the total error of the free
        solution; closed loop: zero but for ``dg_e``).
    solution_epoch : NavSeries
        The posterior navigation solution at ``t_epoch``.
    innovations : dict of str to InnovationRecord
    withheld : int
        GNSS measurements withheld in outage windows.
    outages : list of (float, float)
    smoother : dict or None
        ``P_prior``, ``P_post``, ``Phi`` (transition from the previous record),
        ``x_prior``, ``x_post``, ``dx`` (the applied corrections) per record.
    layout : StateLayout
    closed_loop : bool
    aux : dict of str to ndarray
        Estimates of the auxiliary blocks (e.g. the receiver clock) at ``t_epoch``,
        shape (m, size) each: the nominal value corrected by ``x``.
    """

    nav: NavSeries
    t_epoch: NDArray[np.float64]
    sigma: NDArray[np.float64]
    sigma_prior: NDArray[np.float64]
    sigma_ned: NDArray[np.float64]
    accel_error: NDArray[np.float64]
    gyro_error: NDArray[np.float64]
    accel_error_sigma: NDArray[np.float64]
    gyro_error_sigma: NDArray[np.float64]
    x: NDArray[np.float64]
    solution_epoch: NavSeries
    innovations: dict[str, InnovationRecord]
    withheld: int
    outages: list[tuple[float, float]]
    smoother: dict[str, NDArray] | None
    layout: StateLayout
    closed_loop: bool
    aux: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def rejected(self) -> list[tuple[str, float, float]]:
        """(kind, t, NIS) of every rejected measurement."""
        out = []
        for kind, rec in self.innovations.items():
            for tt, nis, ok in zip(rec.t, rec.nis, rec.accepted, strict=True):
                if not ok:
                    out.append((kind, float(tt), float(nis)))
        return sorted(out, key=lambda r: r[1])

    def n_rejected(self, kind: str | None = None) -> int:
        if kind is None:
            return sum(r.n_rejected for r in self.innovations.values())
        rec = self.innovations.get(kind)
        return 0 if rec is None else rec.n_rejected

    def block_sigma(self, name: str) -> NDArray[np.float64]:
        """Posterior sigmas of one block at ``t_epoch``, shape (m, size)."""
        return self.sigma[:, self.layout[name]]

    def save_npz(self, path: str) -> None:
        """Save all arrays to a NumPy ``.npz`` file."""
        g = self.nav.geodetic
        arrays = {
            "t": self.nav.t, "r_e": self.nav.r_e, "v_e": self.nav.v_e, "C_pe": self.nav.C_pe,
            "lat": g.lat, "lon": g.lon, "h": g.h, "v_n": self.nav.v_n, "euler": self.nav.euler,
            "t_epoch": self.t_epoch, "sigma": self.sigma, "sigma_prior": self.sigma_prior,
            "sigma_ned": self.sigma_ned,
            "accel_error": self.accel_error, "gyro_error": self.gyro_error, "x": self.x,
            "state_labels": np.array(self.layout.labels),
        }
        for kind, rec in self.innovations.items():
            arrays[f"{kind}_t"] = rec.t
            arrays[f"{kind}_nu"] = rec.nu
            arrays[f"{kind}_nis"] = rec.nis
            arrays[f"{kind}_accepted"] = rec.accepted
        np.savez_compressed(path, **arrays)

    def save_csv(self, path: str) -> None:
        """Save the navigation solution (IMU rate) as CSV with units in the header."""
        g = self.nav.geodetic
        eul = np.degrees(self.nav.euler)
        data = np.column_stack([self.nav.t, np.degrees(g.lat), np.degrees(g.lon), g.h,
                                self.nav.v_n, eul])
        header = ("t_s,lat_deg,lon_deg,h_m,vn_mps,ve_mps,vd_mps,roll_deg,pitch_deg,yaw_deg")
        np.savetxt(path, data, delimiter=",", header=header, comments="",
                   fmt=["%.6f", "%.10f", "%.10f", "%.4f", "%.5f", "%.5f", "%.5f", "%.6f",
                        "%.6f", "%.6f"])


def _sum_of_blocks(layout: StateLayout, blocks: Sequence[str]) -> NDArray:
    """(3, dim) matrix that sums the 3-blocks of ``blocks`` present in ``layout``."""
    T = np.zeros((3, layout.dim))
    for b in blocks:
        if b in layout.names:
            T[:, layout[b]] = np.eye(3)
    return T


class _Recorder:
    """Collects the arrays of a :class:`FilterResult` during :meth:`ErrorStateEKF.run`."""

    def __init__(self, kf: ErrorStateEKF, output_every: int, store_smoother: bool) -> None:
        self.kf = kf
        self.every = output_every
        self.store = store_smoother
        self.nav_t: list[NDArray] = []
        self.nav_r: list[NDArray] = []
        self.nav_v: list[NDArray] = []
        self.nav_C: list[NDArray] = []
        self.count = 0
        self.t_ep: list[float] = []
        self.sig: list[NDArray] = []
        self.sig_prior: list[NDArray] = []
        self.sig_ned: list[NDArray] = []
        self.sig_a: list[NDArray] = []
        self.sig_w: list[NDArray] = []
        self._T_a = _sum_of_blocks(kf.layout, ("da_p", "da0_p"))
        self._T_w = _sum_of_blocks(kf.layout, ("dw_p", "dw0_p"))
        self.aux: dict[str, list[NDArray]] = {}
        self.ba: list[NDArray] = []
        self.bw: list[NDArray] = []
        self.xs: list[NDArray] = []
        self.sol: list[NavState] = []
        self.innov: dict[str, list[UpdateResult]] = {}
        self.P_prior: list[NDArray] = []
        self.P_post: list[NDArray] = []
        self.x_prior: list[NDArray] = []
        self.Phi: list[NDArray] = []
        self.dx: list[NDArray] = []
        self._dx_acc = np.zeros(kf.layout.dim)

    def start(self) -> None:
        kf = self.kf
        s = kf.solution
        self._append_nav(np.array([s.t]), s.r_e[None], s.v_e[None], s.C_pe[None])
        self._phi_acc = np.eye(kf.layout.dim)

    def _append_nav(self, t: NDArray, r: NDArray, v: NDArray, C: NDArray,
                    inserted: NDArray | None = None) -> None:
        # decimate by a running count of the original IMU samples, so that neither
        # chunk boundaries nor samples inserted at event times shift the phase;
        # without decimation the inserted samples are output too
        if self.every == 1:
            sel = np.ones(len(t), dtype=bool)
        else:
            orig = np.ones(len(t), dtype=bool) if inserted is None else ~inserted
            k = self.count + np.cumsum(orig) - 1
            sel = orig & (k % self.every == 0)
            self.count += int(orig.sum())
        if np.any(sel):
            self.nav_t.append(t[sel])
            self.nav_r.append(r[sel])
            self.nav_v.append(v[sel])
            self.nav_C.append(C[sel])

    def chunk(self, series: NavSeries, x_before: NDArray, inserted: NDArray) -> None:
        kf = self.kf
        t, r, v, C = series.t[1:], series.r_e[1:], series.v_e[1:], series.C_pe[1:]
        if not kf.config.closed_loop:
            # free solution corrected by the error estimate, interpolated in time
            # between the posterior at the chunk start and the prior at its end
            w = (t - series.t[0]) / (t[-1] - series.t[0])
            xs = (1.0 - w)[:, None] * x_before + w[:, None] * kf.x
            lay = kf.layout
            r = r - xs[:, lay["dx_e"]]
            v = v - xs[:, lay["dv_e"]]
            C = rotvec_to_dcm(xs[:, lay["psi_e"]]) @ C
        # the chunk's last state is replaced by the posterior in posterior()
        self._append_nav(t, r, v, C, inserted)
        if kf.last_transition is not None:
            self._phi_acc = kf.last_transition @ self._phi_acc

    def prior(self) -> None:
        kf = self.kf
        P = kf.P
        self.sig_prior.append(np.sqrt(np.diag(P)))
        if self.store:
            self.P_prior.append(P.copy())
            self.x_prior.append(kf.x.copy())
            self.Phi.append(self._phi_acc.copy())
        self._phi_acc = np.eye(kf.layout.dim)
        self._dx_acc = np.zeros(kf.layout.dim)

    def update(self, res: UpdateResult) -> None:
        self.innov.setdefault(res.kind, []).append(res)
        if self.store and res.widening is not None:
            # the smoother must see the prior the forced update was computed from
            self.P_prior[-1] = self.P_prior[-1] + res.widening
        self._dx_acc = self._dx_acc + res.dx

    def posterior(self) -> None:
        kf = self.kf
        P = kf.P
        self.t_ep.append(kf.t)
        self.sig.append(np.sqrt(np.diag(P)))
        Cne = kf.solution.C_ne
        lay = kf.layout
        self.sig_ned.append(np.concatenate([
            np.sqrt(np.diag(Cne.T @ P[lay[b], lay[b]] @ Cne)) for b in ("dx_e", "dv_e", "psi_e")
        ]))
        # the total sensor error is the sum of its blocks (correlated)
        self.sig_a.append(np.sqrt(np.diag(self._T_a @ P @ self._T_a.T)))
        self.sig_w.append(np.sqrt(np.diag(self._T_w @ P @ self._T_w.T)))
        da, dw = kf.sensor_errors
        self.ba.append(da)
        self.bw.append(dw)
        self.xs.append(kf.x.copy())
        for block, nom in kf.aux_nominal.items():
            self.aux.setdefault(block, []).append(nom - kf.x[kf.layout[block]])
        s = kf.solution
        self.sol.append(s)
        # replace the last output sample (same time) by the posterior solution
        if self.nav_t and self.nav_t[-1][-1] == s.t:
            self.nav_r[-1][-1] = s.r_e
            self.nav_v[-1][-1] = s.v_e
            self.nav_C[-1][-1] = s.C_pe
        if self.store:
            self.P_post.append(P.copy())
            self.dx.append(self._dx_acc.copy())

    def finish(self, withheld: int, windows: list[tuple[float, float]]) -> FilterResult:
        kf = self.kf
        nav = NavSeries(np.concatenate(self.nav_t), np.concatenate(self.nav_r),
                        np.concatenate(self.nav_v), np.concatenate(self.nav_C))
        sol = NavSeries(np.array([s.t for s in self.sol]), np.array([s.r_e for s in self.sol]),
                        np.array([s.v_e for s in self.sol]), np.array([s.C_pe for s in self.sol]))
        innov = {}
        for kind, lst in self.innov.items():
            innov[kind] = InnovationRecord(
                np.array([u.t for u in lst]),
                np.array([u.nu for u in lst]),
                np.array([u.S for u in lst]),
                np.array([u.nis for u in lst]),
                np.array([u.accepted for u in lst], dtype=bool),
                np.array([u.forced for u in lst], dtype=bool),
            )
        smoother = None
        if self.store:
            smoother = {
                "t": np.array(self.t_ep),
                "P_prior": np.array(self.P_prior),
                "P_post": np.array(self.P_post),
                "Phi": np.array(self.Phi),
                "x_prior": np.array(self.x_prior),
                "x_post": np.array(self.xs),
                "dx": np.array(self.dx),
            }
        return FilterResult(
            nav=nav,
            t_epoch=np.array(self.t_ep),
            sigma=np.array(self.sig),
            sigma_prior=np.array(self.sig_prior),
            sigma_ned=np.array(self.sig_ned),
            accel_error_sigma=np.array(self.sig_a),
            gyro_error_sigma=np.array(self.sig_w),
            aux={k: np.array(v) for k, v in self.aux.items()},
            accel_error=np.array(self.ba),
            gyro_error=np.array(self.bw),
            x=np.array(self.xs),
            solution_epoch=sol,
            innovations=innov,
            withheld=withheld,
            outages=windows,
            smoother=smoother,
            layout=kf.layout,
            closed_loop=kf.config.closed_loop,
        )
