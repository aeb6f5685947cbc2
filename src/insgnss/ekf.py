"""Error-state Kalman filter: the strapdown plus the error model plus measurements.

The filter composes :mod:`insgnss.strapdown` (the nonlinear navigation
solution), :mod:`insgnss.errors` (the linear error dynamics (6.1)-(6.5)) and
:mod:`insgnss.measurements` (each observation compared with the strapdown
solution, seed ch. 6). :class:`ErrorStateEKF` is the stateful filter with its
step API (``predict``, ``update``, ``feedback``); the batch API
:meth:`ErrorStateEKF.run` is :func:`insgnss.runner.run` over that step API, the
gate is a :class:`insgnss.gating.Gate`, and the results are the dataclasses of
:mod:`insgnss.results`. Two modes (seed, "open vs. closed loop"):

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
``Phi, Qd`` come from :func:`insgnss.errors.transition_unchecked` (midpoint
``F, G`` per sub-step, 5-term series, composed), the kernel of
:func:`insgnss.errors.transition_over`. The update is the Joseph form with a
Cholesky solve (see :func:`joseph_update`).

Times: a measurement applies at the filter's time if it is within
:data:`insgnss.measurements.TIME_TOLERANCE_S` of it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotrs as _potrs
from scipy.linalg.lapack import dtrtrs as _trtrs
from scipy.signal import lfilter

from . import earth, errors_n, runner, strapdown_n
from ._validate import angle, as_array, increasing_times, num, positive, scalar
from .attitude import euler_to_dcm
from .errors import (
    KNOWN_BLOCKS,
    NAV15,
    SENSOR_BLOCKS,
    GravitySpec,
    StateLayout,
    transition_unchecked,
    with_turn_on,
)
from .gating import DEFAULT_GATES, Gate, fading_scale, known_kinds
from .imu import ImuSpec
from .measurements import ODO_SCALE_BLOCK, TIME_TOLERANCE_S, Measurement, correct_state
from .results import FilterResult, UpdateResult
from .strapdown import (
    UNIT_CHECK_WINDOW_S,
    GravityFn,
    NavSeries,
    NavState,
    check_increments,
    check_mean_specific_force,
    integrate_unchecked,
    resolve_gravitation,
)

__all__ = [
    "AuxModel",
    "odometer_scale_model",
    "InitialSigmas",
    "FilterConfig",
    "ErrorStateEKF",
    "FilterResult",
    "KalmanUpdate",
    "joseph_update",
    "initial_covariance",
]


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
        for name, limit, unit in (("position_m", 1e7, "m"), ("velocity_mps", 1e4, "m/s"),
                                  ("accel_bias_mps2", 100.0, "m/s^2"),
                                  ("gyro_bias_radps", 30.0, "rad/s"), ("gravity_mps2", 1.0,
                                                                      "m/s^2")):
            value = getattr(self, name)
            if value is not None and value > limit:
                raise ValueError(
                    f"Expected `{name}` at most {limit:g} {unit} (a larger initial sigma is not "
                    f"a navigation uncertainty), got {value:.4g}"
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
class _ScalarProcess:
    """``Phi, Qd`` of one state: first-order Gauss-Markov (finite ``tau_s``) or
    random walk (``tau_s`` None; a random constant with ``q = 0``)."""

    tau_s: float | None
    sigma: float  # Gauss-Markov: steady-state standard deviation
    q: float  # random walk: noise density [1/sqrt(s)]

    def __call__(self, T: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        T = float(T)
        if not T >= 0.0:
            raise ValueError(f"Expected an interval T >= 0 s, got {T!r}")
        if self.tau_s is None:
            return np.ones((1, 1)), np.array([[self.q * self.q * T]])
        phi = np.exp(-T / self.tau_s)
        return np.array([[phi]]), np.array([[self.sigma**2 * -np.expm1(-2.0 * T / self.tau_s)]])


def odometer_scale_model(
    sigma0: float = 0.01,
    *,
    nominal0: float = 0.0,
    tau_s: float | None = None,
    sigma_gm: float | None = None,
    random_walk_per_rt_s: float = 0.0,
    block: str = ODO_SCALE_BLOCK,
) -> AuxModel:
    """The :class:`AuxModel` of an odometer's scale error ``k`` (one state).

    ``k`` is the relative error of the wheel speed (:class:`insgnss.measurements.Odometer`:
    measured = ``(1 + k)`` true; a tyre 1 % larger than assumed gives ``k = -0.01``
    for a speed computed from the nominal radius). Two models:

    - ``tau_s=None`` (default): a random constant, plus an optional random walk,
      ``k' = w``, ``w`` white of density ``random_walk_per_rt_s``;
      ``Phi = 1``, ``Qd = q^2 T`` (exact). Tyre radius and pressure change
      slowly: a constant, or a walk of 1e-5 /sqrt(s) (1e-5 per second, 6e-4 over an
      hour), is the usual choice.
    - ``tau_s`` finite: first-order Gauss-Markov with correlation time ``tau_s``
      and steady-state sigma ``sigma_gm`` (default ``sigma0``),
      ``Phi = exp(-T/tau)``, ``Qd = sigma_gm^2 (1 - exp(-2 T / tau))`` (exact).

    Add the block to the layout with ``layout.extended(block, 1)``.

    Parameters
    ----------
    sigma0 : float
        Initial standard deviation of ``k`` (relative, 0.01 = 1 %), in (0, 0.5].
    nominal0 : float
        Initial nominal ``k`` (a calibration from an earlier run), in (-0.5, 0.5).
    tau_s : float or None
        Correlation time [s], > 0; None for a random constant / random walk.
    sigma_gm : float or None
        Gauss-Markov steady-state standard deviation, in (0, 0.5]; only with ``tau_s``.
    random_walk_per_rt_s : float
        Random-walk density [1/sqrt(s)], >= 0; only without ``tau_s``.
    block : str
        Block name (default :data:`insgnss.measurements.ODO_SCALE_BLOCK`).

    Returns
    -------
    AuxModel

    Raises
    ------
    ValueError
        A sigma beyond 0.5 (a percentage passed where a fraction is expected?),
        a non-positive ``tau_s``, ``sigma_gm`` without ``tau_s`` or a random walk with it.

    Examples
    --------
    >>> from insgnss.errors import NAV15
    >>> from insgnss.imu import TACTICAL
    >>> aux = odometer_scale_model(0.02)
    >>> cfg = FilterConfig(TACTICAL, layout=NAV15.extended("odo_scale", 1), aux=(aux,))
    >>> aux.discretize(10.0)
    (array([[1.]]), array([[0.]]))
    >>> Phi, Qd = odometer_scale_model(0.02, tau_s=100.0).discretize(10.0)
    >>> round(float(Phi[0, 0]), 6), round(float(Qd[0, 0]), 8)  # exp(-0.1), 4e-4 (1 - exp(-0.2))
    (0.904837, 7.251e-05)
    """
    def fraction(value: float, name: str) -> float:
        v = scalar(value, name)
        if not 0.0 < v <= 0.5:
            raise ValueError(f"Expected `{name}` in (0, 0.5] (a fraction: 1 % is 0.01), got "
                             f"{num(v)}")
        return v

    s0 = fraction(sigma0, "sigma0")
    k0 = scalar(nominal0, "nominal0")
    if not abs(k0) < 0.5:
        raise ValueError(f"Expected `nominal0` in (-0.5, 0.5) (a fraction), got {num(k0)}")
    q = float(positive(random_walk_per_rt_s, "random_walk_per_rt_s", allow_zero=True))
    if not isinstance(block, str) or not block:
        raise TypeError(f"Expected `block` to be a non-empty str, got {block!r}")
    if tau_s is None:
        if sigma_gm is not None:
            raise ValueError("Expected `sigma_gm` only with `tau_s` (a Gauss-Markov "
                             "process); without it the scale is a random constant / walk")
        process = _ScalarProcess(None, 0.0, q)
    else:
        tau = scalar(tau_s, "tau_s")
        if not (tau > 0.0 and np.isfinite(tau)):
            raise ValueError(f"Expected `tau_s` > 0 and finite (None for a random constant), "
                             f"got {num(tau)}")
        if q:
            raise ValueError("Expected `random_walk_per_rt_s` = 0 with `tau_s`: a "
                             "Gauss-Markov scale has its noise from `sigma_gm`")
        sg = s0 if sigma_gm is None else fraction(sigma_gm, "sigma_gm")
        process = _ScalarProcess(tau, sg, 0.0)
    return AuxModel(block=block, discretize=process, nominal0=np.array([k0]),
                    sigma0=np.array([s0]))


@dataclass(frozen=True)
class FilterConfig:
    """Configuration of :class:`ErrorStateEKF`.

    Attributes
    ----------
    imu : ImuSpec
        The IMU error model the filter assumes.
    layout : StateLayout, optional
        Error-state layout asked for (``NAV15``, ``GRAV18``, ``with_turn_on(...)``
        or an extension); None (default) leaves the choice to the spec, see
        :attr:`state_layout`.
    state_layout : StateLayout
        The layout the filter runs on (not an argument): ``layout`` if given,
        else ``NAV15`` if the spec has no turn-on biases and
        ``with_turn_on(NAV15)`` (21 states) if it has, so that the turn-on
        constants are not modelled as decaying Gauss-Markov processes
        (docs/filter.md).
    gravity : GravitySpec, optional
        Gauss-Markov model of the gravity-model error (required for ``dg_e``).
    closed_loop : bool
        Closed loop (feedback) or open loop (free-running strapdown).
    cov_step_s : float
        Covariance sub-step [s], >= 0: ``F`` is re-evaluated every
        ``cov_step_s`` (0: every IMU sample).
    f_smoothing_s : float
        Time constant [s], >= 0, of a first-order low-pass applied to the
        specific force that enters ``F`` (``A_e = [C_pe f_p x]``); 0 (default)
        uses the mean per sub-step. After an accepted measurement that says the
        vehicle is at rest (:attr:`insgnss.measurements.Measurement.rest_tolerance_mps2`),
        ``F`` uses the noise-free ``-g`` instead, regardless. A low-pass lags the
        specific force when the vehicle's acceleration changes (docs/filter.md).
    include_gamma : bool
        Keep ``Gamma dx`` in ``F`` (default; the seed's (6.5) drops it).
    gates : mapping of str to float
        Gate probability per measurement kind, in (0, 1]: the NIS up to the
        chi-square quantile of that probability is an ordinary update (1.0: no
        gate, every measurement is applied). Given kinds update
        :data:`insgnss.gating.DEFAULT_GATES` and must be kinds of
        :class:`~insgnss.measurements.Measurement` subclasses; the attribute
        holds the merged, read-only mapping.
    gate_outlier_tail : float
        Beyond the gate and up to ``chi2_m(1 - gate_outlier_tail)`` a
        measurement is faded in (the navigation blocks of ``P`` inflated until it
        passes); beyond, it is an outlier and rejected (:mod:`insgnss.gating`,
        docs/reliability.md).
    gate_max_inflation : float
        Largest factor by which a fading update may inflate the navigation
        blocks of ``P`` (> 1); a measurement that needs more is rejected: its
        innovation is mostly its own noise, not the filter's error.
    gate_recover_after : int
        After this many rejections in a row of one kind whose innovations agree
        with each other, the next is applied with a fading update (the filter,
        not the measurements, is wrong); 0 never recovers.
    gate_persistence : float
        How closely the rejected innovations must agree for a recovery: their
        scatter relative to their mean, whitened by ``R``.
    initial : InitialSigmas
        Initial uncertainty, when no ``P0`` is given.
    gravitation : callable, optional
        Gravitation model of the strapdown (default the normal field).
    warn_on_reject : bool
        Issue a :class:`~insgnss.gating.GateWarning` for each rejection (they
        are always counted).
    aux : tuple of AuxModel
        Models of auxiliary blocks of the layout (receiver clock, ...).
    frame : {"e", "n"}
        The mechanisation and error model: ``"e"`` (default) the Earth-fixed
        strapdown (:mod:`insgnss.strapdown`) with the psi-angle model
        (:mod:`insgnss.errors`); ``"n"`` the local-level NED strapdown
        (:mod:`insgnss.strapdown_n`) with the phi-angle model
        (:mod:`insgnss.errors_n`). With ``"n"`` an e-frame ``layout`` is translated
        block by block (``dx_e -> dr_n``, ``psi_e -> phi_n``, ...); the measurements
        serve both through one ``h(x)`` (``H_n = H_e T``, docs/nframe.md).

    Raises
    ------
    TypeError
        ``imu`` not an ImuSpec, ``layout`` not a StateLayout.
    ValueError
        A ``frame`` other than "e" or "n", an n-frame layout with ``frame="e"``;
        a layout with ``dg_e`` but no ``gravity``; negative ``cov_step_s`` or
        ``f_smoothing_s``; a gate probability outside (0, 1] or for a kind no
        measurement has; gate parameters out of range; an aux block not in the
        layout, two aux models for one block; a block of the layout that is neither
        an INS block (:data:`insgnss.errors.KNOWN_BLOCKS`) nor has an AuxModel in
        ``aux`` (a receiver clock ``"clk"`` without its ``ClockModel``, an
        odometer scale ``"odo_scale"`` without :func:`odometer_scale_model`): the
        filter would hold it constant, without noise or a nominal value.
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
    gate_outlier_tail: float = 1e-9
    gate_max_inflation: float = 100.0
    gate_recover_after: int = 2
    gate_persistence: float = 0.25
    frame: str = "e"
    state_layout: StateLayout = field(init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.imu, ImuSpec):
            raise TypeError(f"Expected `imu` to be an ImuSpec, got {type(self.imu).__name__}")
        if self.frame not in ("e", "n"):
            raise ValueError(f"Expected `frame` to be 'e' (ECEF, psi-angle) or 'n' (local "
                             f"NED, phi-angle), got {self.frame!r}")
        lay = self.layout
        if lay is None:
            turn_on = self.imu.gyro_bias_turn_on > 0 or self.imu.accel_bias_turn_on > 0
            lay = with_turn_on(NAV15) if turn_on else NAV15
        elif not isinstance(lay, StateLayout):
            raise TypeError(f"Expected `layout` to be a StateLayout, got {lay!r}")
        # frame "n": the n-frame blocks in the same positions (an e layout is translated)
        lay = errors_n.n_equivalent(lay) if self.frame == "n" else lay
        if self.frame == "e" and errors_n.is_n_layout(lay):
            raise ValueError(f"Expected an e-frame layout for frame='e', got {lay.names} "
                             "(pass frame='n' for the n-frame blocks)")
        object.__setattr__(self, "state_layout", lay)
        if ("dg_e" in lay.names or "dg_n" in lay.names) and self.gravity is None:
            raise ValueError("Expected `gravity` (a GravitySpec) for a layout with 'dg_e'")
        positive(self.cov_step_s, "cov_step_s", allow_zero=True)
        positive(self.f_smoothing_s, "f_smoothing_s", allow_zero=True)
        if not isinstance(self.gates, Mapping):
            raise TypeError(
                "Expected `gates` to be a mapping of measurement kind to gate probability, "
                f"got {type(self.gates).__name__}"
            )
        if not (isinstance(self.gate_max_inflation, int | float)
                and self.gate_max_inflation > 1.0):
            raise ValueError(
                f"Expected `gate_max_inflation` > 1, got {self.gate_max_inflation!r}"
            )
        known = known_kinds()
        unknown = sorted(k for k in self.gates if k not in known)
        if unknown:
            raise ValueError(
                f"Expected `gates` keys to be measurement kinds ({', '.join(sorted(known))}), "
                f"got {', '.join(map(repr, unknown))}"
            )
        # the gate validates the probabilities and its parameters
        object.__setattr__(self, "gates", self.make_gate().probabilities)
        for a in self.aux:
            if a.block not in lay.names:
                raise ValueError(f"Expected aux block {a.block!r} in the layout {lay.names}")
        modelled = [a.block for a in self.aux]
        for name in set(modelled):
            if modelled.count(name) > 1:
                raise ValueError(f"Expected one AuxModel per block in `aux`, got "
                                 f"{modelled.count(name)} for {name!r}")
        for name in lay.names:
            if name not in KNOWN_BLOCKS and name not in errors_n.N_BLOCKS and name not in modelled:
                raise ValueError(
                    f"Expected an AuxModel in `aux` for block {name!r} of the layout: it is "
                    "not an INS error block, so the filter has no dynamics or nominal value "
                    "for it. Pass its model: for a receiver clock ('clk') "
                    "insgnss.gnss.tight.ClockModel.aux_model(...) (or build the filter with "
                    "insgnss.gnss.tight.tight_filter, which initialises the clock), for an "
                    "odometer scale factor ('odo_scale') insgnss.ekf.odometer_scale_model(); "
                    "or leave the block out of the layout"
                )


    def make_gate(self) -> Gate:
        """A new :class:`~insgnss.gating.Gate` with this configuration's policy."""
        return Gate(self.gates, outlier_tail=self.gate_outlier_tail,
                    recover_after=self.gate_recover_after, persistence=self.gate_persistence,
                    warn_each=self.warn_on_reject)


def initial_covariance(nav: NavState, config: FilterConfig) -> NDArray[np.float64]:
    """The default initial covariance from ``config.initial``.

    Position, velocity and attitude sigmas of :class:`InitialSigmas` (tilt and
    yaw in the local NED frame at ``nav``), the sensor-error sigmas of the spec
    or of ``InitialSigmas`` (split between Gauss-Markov and turn-on blocks when
    the layout has both), the gravity-model sigma, and each aux block's
    ``sigma0``; block diagonal.

    Parameters
    ----------
    nav : NavState
        The initial navigation state (its position sets the NED axes).
    config : FilterConfig

    Returns
    -------
    ndarray, shape (dim, dim)
        For ``config.state_layout``.
    """
    s = config.initial
    lay = config.state_layout
    P = np.zeros((lay.dim, lay.dim))
    pos, vel, att = errors_n.nav_blocks(lay)
    P[lay[pos], lay[pos]] = s.position_m**2 * np.eye(3)
    P[lay[vel], lay[vel]] = s.velocity_mps**2 * np.eye(3)
    Cne = np.eye(3) if config.frame == "n" else nav.C_ne  # phi_n is in NED already
    P[lay[att], lay[att]] = Cne @ np.diag([s.tilt_rad**2, s.tilt_rad**2,
                                           s.yaw_rad**2]) @ Cne.T
    imu = config.imu
    # with turn-on states the Gauss-Markov states carry the in-run part only; a user
    # sigma (InitialSigmas) replaces the total, or the turn-on part when split
    for (gm, on), total, in_run, turn_on, user, floor in (
        (SENSOR_BLOCKS["accel"], imu.accel_bias_total_sigma, imu.accel_bias_sigma,
         imu.accel_bias_turn_on, s.accel_bias_mps2, 1e-12),
        (SENSOR_BLOCKS["gyro"], imu.gyro_bias_total_sigma, imu.gyro_bias_sigma,
         imu.gyro_bias_turn_on, s.gyro_bias_radps, 1e-15),
    ):
        split = on in lay.names
        if gm in lay.names:
            sig = in_run if split else (total if user is None else user)
            P[lay[gm], lay[gm]] = max(sig, floor) ** 2 * np.eye(3)
        if split:
            sig = turn_on if user is None else user
            P[lay[on], lay[on]] = max(sig, floor) ** 2 * np.eye(3)
    grav = config.gravity
    dg = "dg_n" if config.frame == "n" else "dg_e"
    if dg in lay.names and grav is not None:  # FilterConfig requires it with dg_e
        sg = grav.sigma if s.gravity_mps2 is None else s.gravity_mps2
        P[lay[dg], lay[dg]] = sg**2 * np.eye(3)
    for a in config.aux:
        b = lay[a.block]
        sig_b = np.broadcast_to(np.asarray(a.sigma0, dtype=float), (b.stop - b.start,))
        P[b, b] = np.diag(sig_b**2)
    return P


class KalmanUpdate(NamedTuple):
    """The result of :func:`joseph_update`."""

    x: NDArray[np.float64]  #: (n,) updated state ``x + dx``
    P: NDArray[np.float64]  #: (n, n) updated covariance, symmetric
    S: NDArray[np.float64]  #: (m, m) innovation covariance ``H P H^T + R``
    dx: NDArray[np.float64]  #: (n,) the correction ``K nu``
    nis: float  #: normalised innovation squared ``nu^T S^-1 nu``


def joseph_update(
    x: NDArray, P: NDArray, nu: NDArray, H: NDArray, R: NDArray
) -> KalmanUpdate:
    """Kalman update in Joseph form with a Cholesky solve.

    ``S = H P H^T + R``; ``K = P H^T S^-1`` by ``cho_solve``;
    ``x+ = x + K nu``; ``P+ = (I - K H) P (I - K H)^T + K R K^T``, symmetrised.
    filterpy's ``update`` computes the same Joseph form but inverts ``S`` with
    ``inv`` and works on column vectors; this keeps 1-D arrays and the Cholesky
    factor (which also gives the NIS). Not validated (the filter's own arrays).

    Parameters
    ----------
    x : ndarray, shape (n,)
        State estimate before the update.
    P : ndarray, shape (n, n)
        Its covariance, symmetric positive semi-definite.
    nu : ndarray, shape (m,)
        Innovation ``z - H x``.
    H : ndarray, shape (m, n)
        Measurement matrix.
    R : ndarray, shape (m, m)
        Measurement noise covariance, symmetric positive definite.

    Returns
    -------
    KalmanUpdate
        ``x``, ``P``, ``S``, ``dx``, ``nis``.

    Raises
    ------
    numpy.linalg.LinAlgError
        ``S`` is not positive definite.

    Examples
    --------
    >>> up = joseph_update(np.zeros(2), np.eye(2), np.array([1.0]),
    ...                    np.array([[1.0, 0.0]]), np.array([[1.0]]))
    >>> up.x, float(up.nis)
    (array([0.5, 0. ]), 0.5)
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
    else:
        # the Cholesky factor and solves of scipy.linalg.cho_factor / cho_solve, called
        # through LAPACK directly (their wrappers cost more than the 3 x 3 solve)
        c, info = _potrf(S, lower=1, clean=1, overwrite_a=0)
        if info != 0:
            raise np.linalg.LinAlgError(
                "Kalman update: innovation covariance S is not positive definite "
                f"(eigenvalues {np.linalg.eigvalsh(S)})"
            )
        rhs = np.empty((len(nu), 1 + PHt.shape[0]), order="F")
        rhs[:, 0] = nu
        rhs[:, 1:] = PHt.T
        sol, info = _potrs(c, rhs, lower=1)
        nis = float(nu @ sol[:, 0])
        K = sol[:, 1:].T
        dx = K @ nu
    IKH = -(K @ H)
    IKH.flat[:: IKH.shape[0] + 1] += 1.0
    KR = K @ R
    P_new = IKH @ P @ IKH.T
    P_new += KR @ K.T
    P_new += P_new.T
    P_new *= 0.5
    return KalmanUpdate(x + dx, P_new, S, dx, nis)


def _whitened(R: NDArray, nu: NDArray) -> NDArray:
    """``L^-1 nu`` for the Cholesky factor ``L`` of ``R`` (``R = L L^T``)."""
    if R.shape == (1, 1):
        return nu / np.sqrt(R[0, 0])
    L, info = _potrf(R, lower=1, clean=1, overwrite_a=0)
    if info != 0:
        raise np.linalg.LinAlgError("Expected a measurement covariance R that is positive "
                                    f"definite, got eigenvalues {np.linalg.eigvalsh(R)}")
    out, info = _trtrs(L, nu, lower=1)
    return out


@dataclass
class _Pending:
    """IMU intervals integrated but not yet folded into P."""

    r_e: list[NDArray] = field(default_factory=list)  # boundary states (first shared)
    #: frame "n": boundary states' (lat, lon, h, v_n), rows of 6
    n_state: list[NDArray] = field(default_factory=list)
    C_pe: list[NDArray] = field(default_factory=list)
    dv: list[NDArray] = field(default_factory=list)
    dt: list[NDArray] = field(default_factory=list)
    t0: float = 0.0

    def __bool__(self) -> bool:
        return bool(self.dt)


class ErrorStateEKF:
    """Loosely or tightly coupled error-state Kalman filter: the step API, and :meth:`run`.

    Parameters
    ----------
    nav0 : NavState
        Initial navigation state (e.g. from :func:`insgnss.align.coarse_alignment`).
    config : FilterConfig
    P0 : array_like, shape (dim, dim), optional
        Initial covariance, symmetric positive definite; default
        :func:`initial_covariance`.

    Attributes
    ----------
    config : FilterConfig
    layout : StateLayout
        ``config.state_layout``.
    x : ndarray, shape (dim,)
        Error-state estimate at :attr:`t` (closed loop: zero after feedback, but
        for ``dg_e``); current once :attr:`P` or :meth:`flush` has propagated
        the pending IMU data.
    gate : Gate
        The innovation gate (:meth:`FilterConfig.make_gate`); its counts are the
        run's health (:attr:`insgnss.results.FilterResult.health`).
    aux_nominal : dict of str to ndarray
        Nominal values of the auxiliary blocks, propagated with each block's
        ``Phi`` in both modes and corrected by feedback in closed loop.
    last_transition : ndarray, shape (dim, dim), or None
        ``Phi`` of the last propagation.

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
        self.layout: StateLayout = config.state_layout
        #: frame "n": the layout the measurements' H are built on, and the n-frame state
        #: of the strapdown (valid while ``_nav_n_of is _nav``)
        self._frame_n = config.frame == "n"
        self._layout_e = errors_n.e_equivalent(self.layout) if self._frame_n else self.layout
        self._nav_n: strapdown_n.NavStateN | None = None
        self._nav_n_of: NavState | None = None
        self._map: NDArray[np.float64] | None = None
        self._map_of: strapdown_n.NavStateN | None = None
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
        #: closed loop: the sensor errors fed back so far, in their blocks of the state
        #: (the Gauss-Markov ones decay with the model, the turn-on constants stay)
        self._fed_back = np.zeros(n)
        self._prev_dth = np.zeros(3)
        self._prev_dv = np.zeros(3)
        self._omega_ip_p = nav0.C_pe.T @ earth.OMEGA_IE_E
        self._f_p = -nav0.C_pe.T @ earth.gravity_e(nav0.r_e)
        self._f_lp = self._f_p.copy()  # low-passed specific force for F
        #: (time, tolerance) of the last accepted measurement that says "at rest"
        self._rest: tuple[float, float] | None = None
        self._pending = _Pending()
        self._grav = resolve_gravitation(config.gravitation)
        self._beta_a = 1.0 / config.imu.accel_bias_tau
        self._beta_w = 1.0 / config.imu.gyro_bias_tau
        self.last_transition: NDArray[np.float64] | None = None
        self.gate = config.make_gate()
        #: (sum |dv|, sum dt) of the first seconds given to predict, for the unit check
        self._units_probe: tuple[float, float] | None = (0.0, 0.0)
        #: the states a fading update inflates: navigation and auxiliary (receiver) blocks
        self._fade_index = np.concatenate(
            [np.arange(self.layout[b].start, self.layout[b].stop)
             for b in (*errors_n.nav_blocks(self.layout), *(a.block for a in config.aux))]
        )
        self.aux_nominal: dict[str, NDArray[np.float64]] = {
            a.block: np.array(a.nominal0, dtype=float) for a in config.aux
        }

    # --- state ---------------------------------------------------------------------

    def _state_n(self) -> strapdown_n.NavStateN:
        """Frame "n": the strapdown's state in n (converted when ``_nav`` was replaced)."""
        if self._nav_n is None or self._nav_n_of is not self._nav:
            self._nav_n = strapdown_n.NavStateN.from_e(self._nav)
            self._nav_n_of = self._nav
        return self._nav_n

    @property
    def t(self) -> float:
        """The filter's time [s]."""
        return self._nav.t

    @property
    def closed_loop(self) -> bool:
        """``config.closed_loop``."""
        return self.config.closed_loop

    @property
    def nav(self) -> NavState:
        """The strapdown's current state (closed loop: corrected; open loop: free)."""
        return self._nav

    @property
    def P(self) -> NDArray[np.float64]:
        """Error-state covariance at :attr:`t` (propagates pending data first)."""
        self.flush()
        return self._P

    @property
    def solution(self) -> NavState:
        """The best estimate of the navigation state at :attr:`t`."""
        if self.config.closed_loop:
            return self._nav
        self.flush()
        return correct_state(self._nav, self.x, self.layout)

    @property
    def accel_correction(self) -> NDArray[np.float64]:
        """Closed loop: the accelerometer error removed from the IMU data [m/s^2]."""
        return self.layout.sensor_error(self._fed_back, "accel")

    @property
    def gyro_correction(self) -> NDArray[np.float64]:
        """Closed loop: the gyro error removed from the IMU data [rad/s]."""
        return self.layout.sensor_error(self._fed_back, "gyro")

    @property
    def sensor_errors(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Estimated total accelerometer and gyro errors ``(da_p, dw_p)`` at :attr:`t`."""
        self.flush()
        lay = self.layout
        return (self.accel_correction + lay.sensor_error(self.x, "accel"),
                self.gyro_correction + lay.sensor_error(self.x, "gyro"))

    # --- prediction ------------------------------------------------------------------

    def predict(self, t: ArrayLike, dtheta_p: ArrayLike, dv_p: ArrayLike, *,
                check_units: bool = True, max_gap_s: float | None = None) -> NavSeries:
        """Integrate IMU increments from :attr:`t` to ``t[-1]``.

        Parameters
        ----------
        t : array_like, shape (n,) or ()
            End times of the intervals [s], strictly increasing, ``t[0] > self.t``.
        dtheta_p, dv_p : array_like, shape (n, 3) or (3,)
            Raw (measured) angle [rad] and velocity [m/s] increments; closed loop
            removes the running sensor-error estimates.
        check_units, max_gap_s
            Overrides of the plausibility checks of
            :func:`insgnss.strapdown.check_increments` (increments in degrees or g,
            rates passed as increments, gaps in the time stamps).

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
        check_increments(self.t, t, dth, dv, check_units=check_units, max_gap_s=max_gap_s)
        if check_units and self._units_probe is not None:
            self._probe_units(t, dv)
        return self.predict_unchecked(t, dth, dv)

    def _probe_units(self, t: NDArray, dv: NDArray) -> None:
        """The mean specific force of a stream's first seconds, however it is chunked."""
        if self._units_probe is None:
            return
        dv_sum, dt_sum = self._units_probe
        dt_sum += float(t[-1] - self.t)
        dv_sum += float(np.sqrt((dv * dv).sum(axis=1)).sum())
        self._units_probe = (dv_sum, dt_sum)
        if dt_sum < UNIT_CHECK_WINDOW_S:
            return
        self._units_probe = None
        check_mean_specific_force(dv_sum / dt_sum, dt_sum, "dv_p")

    def predict_unchecked(self, t: NDArray, dtheta_p: NDArray, dv_p: NDArray) -> NavSeries:
        """:meth:`predict` without its input checks (for data validated once, as by :meth:`run`).

        ``t`` (n,) with n >= 1, strictly increasing from above :attr:`t`;
        ``dtheta_p``, ``dv_p`` (n, 3) finite float arrays.
        """
        dt = np.diff(np.concatenate([[self.t], t]))
        if self.config.closed_loop:
            dtheta_p = dtheta_p - self.gyro_correction * dt[:, None]
            dv_p = dv_p - self.accel_correction * dt[:, None]
        if self._frame_n:
            out_n = strapdown_n.integrate_unchecked(self._state_n(), t, dtheta_p, dv_p,
                                                    self._prev_dth, self._prev_dv, self._grav)
            out = out_n.to_e()
        else:
            out = integrate_unchecked(self._nav, t, dtheta_p, dv_p, self._prev_dth,
                                      self._prev_dv, self._grav)
        self._prev_dth = dtheta_p[-1]
        self._prev_dv = dv_p[-1]
        self._omega_ip_p = dtheta_p[-1] / dt[-1]
        self._f_p = dv_p[-1] / dt[-1]
        self._nav = out.final
        if self._frame_n:
            self._nav_n, self._nav_n_of = out_n.final, self._nav
        pend = self._pending
        first = 0 if pend else 1
        if not pend:
            pend.t0 = float(out.t[0])
        pend.r_e.append(out.r_e[1 - first:])
        pend.C_pe.append(out.C_pe[1 - first:])
        if self._frame_n:
            k0 = 1 - first
            pend.n_state.append(np.column_stack([out_n.lat[k0:], out_n.lon[k0:], out_n.h[k0:],
                                                 out_n.v_n[k0:]]))
        pend.dv.append(dv_p)
        pend.dt.append(dt)
        if self.config.closed_loop:
            # the running bias estimates follow the Gauss-Markov mean, so that the
            # residual da_p, dw_p obey the model's -beta dynamics
            T = float(dt.sum())
            lay = self.layout
            for block, beta in (("da_p", self._beta_a), ("dw_p", self._beta_w)):
                if block in lay:
                    self._fed_back[lay[block]] *= np.exp(-beta * T)
        return out

    def flush(self) -> None:
        """Propagate ``P`` (and ``x``) over the IMU data integrated since the last propagation.

        Done lazily by :attr:`P`, :meth:`update` and :meth:`feedback`; call it to
        bring ``x`` and :attr:`last_transition` up to :attr:`t`.
        """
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
        f_g = np.add.reduceat(f * dt[:, None], edges[:-1], axis=0) / dt_g[:, None]
        if self._rest is not None and abs(self._rest[0] - t0) <= TIME_TOLERANCE_S:
            # at rest (an accepted measurement said so at the start of the interval) the
            # true specific force is known without sensor noise: minus gravity, in each
            # sub-step whose measured mean is that of rest (the vehicle may start to move)
            g_e = earth.gravity_e(0.5 * (r_e[edges][1:] + r_e[edges][:-1]))
            f_rest = -np.einsum("nji,nj->ni", C_pe[edges][:-1], g_e)
            still = np.linalg.norm(f_g - f_rest, axis=1) < self._rest[1]
            f_g = np.where(still[:, None], f_rest, f_g)
        r_b, C_b = r_e[edges], C_pe[edges]
        if self._frame_n:
            n_b = np.concatenate(pend.n_state)[edges]
            C_pn = strapdown_n.C_en_of(n_b[:, 0], n_b[:, 1]) @ C_b
            mid = 0.5 * (n_b[1:] + n_b[:-1])
            Phi, Qd = errors_n.transition_n_unchecked(
                self.layout, mid[:, 0], mid[:, 2], mid[:, 3:6], 0.5 * (C_pn[1:] + C_pn[:-1]),
                f_g, dt_g, cfg.imu, cfg.gravity, cfg.include_gamma,
            )
        else:
            Phi, Qd = transition_unchecked(
                self.layout, (0.5 * (r_b[1:] + r_b[:-1]))[None],
                (0.5 * (C_b[1:] + C_b[:-1]))[None], f_g[None], dt_g[None], cfg.imu,
                cfg.gravity, cfg.include_gamma,
            )
            Phi, Qd = Phi[0], Qd[0]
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

    def add_input_uncertainty(self, force_sigma_mps2: ArrayLike,
                              rate_sigma_radps: ArrayLike) -> None:
        """Grow ``P`` by an unknown constant error of the IMU input over the last propagation.

        For data that are not measurements, as when an IMU dropout was bridged
        by interpolating the specific force and rate (:func:`insgnss.runner.bridge_gaps`):
        an error ``e_f`` of the assumed specific force and ``e_w`` of the assumed
        rate (platform axes, independent, ``N(0, diag(sigma^2))``) acts on the
        navigation states as a sensor bias would over the interval, so with
        ``B`` the navigation rows of :attr:`last_transition`'s ``da_p`` and
        ``dw_p`` columns::

            P_nav += B_a diag(sigma_f^2) B_a^T + B_w diag(sigma_w^2) B_w^T

        (the error is not carried into the sensor states: it ends with the
        interval). Exact for a constant error, to the Gauss-Markov decay
        ``exp(-T / tau)`` of the bias columns.

        Parameters
        ----------
        force_sigma_mps2 : float or array_like, shape (3,)
            Sigma of the specific-force error per platform axis [m/s^2], >= 0.
        rate_sigma_radps : float or array_like, shape (3,)
            Sigma of the angular-rate error per platform axis [rad/s], >= 0.

        Raises
        ------
        ValueError
            No propagation yet, a layout without ``da_p`` and ``dw_p``, a negative sigma.
        """
        sf = positive(force_sigma_mps2, "force_sigma_mps2", allow_zero=True)
        sw = positive(rate_sigma_radps, "rate_sigma_radps", allow_zero=True)
        for name, v in (("force_sigma_mps2", sf), ("rate_sigma_radps", sw)):
            if v.shape not in ((), (3,)):
                raise ValueError(f"Expected `{name}` to be a float or of shape (3,), "
                                 f"got shape {v.shape}")
        self.flush()
        Phi = self.last_transition
        if Phi is None:
            raise ValueError("Expected a propagation (predict) before add_input_uncertainty")
        lay = self.layout
        if "da_p" not in lay or "dw_p" not in lay:
            raise ValueError(
                f"Expected a layout with the sensor blocks da_p and dw_p, got {lay.names}"
            )
        nav = np.r_[tuple(lay[b] for b in errors_n.nav_blocks(lay))]
        Ba = Phi[np.ix_(nav, np.r_[lay["da_p"]])] * sf
        Bw = Phi[np.ix_(nav, np.r_[lay["dw_p"]])] * sw
        self._P[np.ix_(nav, nav)] += Ba @ Ba.T + Bw @ Bw.T

    def reset_heading(self, yaw_rad: ArrayLike, sigma_rad: ArrayLike) -> None:
        """Replace the strapdown's heading by ``yaw_rad``, keeping roll and pitch.

        For a heading from elsewhere that the running filter should take as it
        is, not as a measurement of its own (wrong) heading: a course from GNSS
        once the car is moving, a dual-antenna or magnetic heading after a
        start with the wrong one, a restart. Pending IMU data are propagated
        and, in closed loop, the estimate in :attr:`x` fed back first.

        The attitude becomes ``C_pe = C_ne R_z(yaw) R_y(pitch) R_x(roll)`` with
        the strapdown's roll and pitch. ``P`` (and ``x``) change as the error
        state does. Write the attitude error as Euler-angle errors
        ``e = (d_roll, d_pitch, d_yaw)``: ``psi_n = -E e`` with
        ``E = [R_z R_y e_1, R_z e_2, e_3]`` the axes of the three rotations
        (``psi_n = C_ne^T psi_e``, computed minus true). Roll and pitch are
        kept, so their errors are those they had, with all their correlations;
        the new yaw's error ``w`` is that of the source, ``N(0, sigma_rad^2)``,
        independent of every other error of the filter (whatever the old
        heading was correlated with says nothing about the new one). So::

            psi_n+ = E+ diag(1, 1, 0) E-^-1 psi_n  -  e_3 w
            x+ = A x,   P+ = A P A^T + sigma^2 d d^T,   d = [0 .. C_ne e_3 .. 0]

        with ``A`` the identity but for its ``psi_e`` block
        ``C_ne E+ diag(1, 1, 0) E-^-1 C_ne^T`` (``E-``, ``E+`` at the old and the
        new heading). The yaw row of the old error is dropped, so every
        cross-covariance of the yaw (with velocity, position, the gyro biases,
        ...) goes with it, and the new yaw has exactly the variance
        ``sigma_rad^2`` and no correlation; roll and pitch keep their variances
        and cross-covariances. ``P+`` stays positive definite (``d`` is not in
        the range of the dropped-row ``A``, away from pitch +-90 deg). The turn
        of the local frame by the position error, which also moves the heading
        (1.6e-7 rad per metre, :class:`~insgnss.measurements.Heading`), is
        neglected.

        Not recorded for the RTS smoother: a run that is reset should not be
        smoothed across the reset.

        Parameters
        ----------
        yaw_rad : float
            New heading [rad] from true north towards east, within +-2 pi.
        sigma_rad : float
            Its standard deviation [rad], in (0, pi].

        Raises
        ------
        ValueError
            A heading or sigma in degrees, a non-positive sigma, a pitch within
            0.1 deg of +-90 deg (the heading is undefined there).

        Examples
        --------
        >>> from insgnss.imu import TACTICAL
        >>> nav0 = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0, roll=0.02, pitch=-0.01)
        >>> kf = ErrorStateEKF(nav0, FilterConfig(TACTICAL))
        >>> kf.reset_heading(1.0, 0.01)
        >>> np.round(kf.nav.euler, 12)
        array([ 0.02, -0.01,  1.  ])
        """
        yaw = float(angle(scalar(yaw_rad, "yaw_rad"), "yaw_rad"))
        sigma = scalar(sigma_rad, "sigma_rad")
        if not 0.0 < sigma <= np.pi:
            raise ValueError(f"Expected `sigma_rad` in (0, pi] rad, got {num(sigma)} "
                             "(degrees passed where radians are expected?)")
        self.feedback()  # propagates the pending data; closed loop: x fed back
        nav = self._nav
        roll, pitch, yaw_old = (float(a) for a in nav.euler)
        if abs(np.cos(pitch)) < np.sin(np.radians(0.1)):
            raise ValueError(
                f"Expected a pitch away from +-90 deg for a heading reset, got "
                f"{np.degrees(pitch):.3f} deg (the heading is undefined there)"
            )
        C_ne = nav.C_ne

        def axes(y: float) -> NDArray[np.float64]:
            Rz = euler_to_dcm(0.0, 0.0, y)
            return np.column_stack([Rz @ euler_to_dcm(0.0, pitch, 0.0)[:, 0], Rz[:, 1],
                                    [0.0, 0.0, 1.0]])

        A_n = axes(yaw) @ np.diag([1.0, 1.0, 0.0]) @ np.linalg.inv(axes(yaw_old))
        lay = self.layout
        psi = lay[errors_n.nav_blocks(lay)[2]]
        C_att = np.eye(3) if self._frame_n else C_ne  # phi_n is in NED already
        A = np.eye(lay.dim)
        A[psi, psi] = C_att @ A_n @ C_att.T
        d = np.zeros(lay.dim)
        d[psi] = C_att[:, 2]
        P = A @ self._P @ A.T + sigma**2 * np.outer(d, d)
        self._P = 0.5 * (P + P.T)
        self.x = A @ self.x
        self._nav = NavState.unchecked(nav.t, nav.r_e, nav.v_e,
                                       C_ne @ euler_to_dcm(roll, pitch, yaw))

    # --- update ----------------------------------------------------------------------

    def update(self, measurement: Measurement, *, feedback: bool = True) -> UpdateResult:
        """Apply one measurement at the filter's current time.

        The measurement's time must equal :attr:`t` (to
        :data:`~insgnss.measurements.TIME_TOLERANCE_S`); use :meth:`run`, or
        split the IMU interval, to reach a time between samples. The gate
        (:attr:`gate`) decides: an ordinary update, a fading update (``P``
        inflated on the navigation blocks until the measurement passes the
        gate), a rejection (nothing changes; it is reported) or a recovery
        after consistent rejections (:mod:`insgnss.gating`).

        In closed loop the estimate is fed back after the update; with
        ``feedback=False`` it stays in ``x`` (the next update's innovation is
        ``z - H x``) until :meth:`feedback` is called, which is how :meth:`run`
        processes several measurements of one epoch (one feedback per epoch).

        Returns
        -------
        UpdateResult
            A faded or recovered update reports the NIS and ``S`` of the prior
            before the inflation, and the inflation (``widening``).

        Raises
        ------
        TypeError
            ``measurement`` is not a Measurement.
        ValueError
            Its time is not the filter's time.
        """
        if not isinstance(measurement, Measurement):
            raise TypeError(
                f"Expected `measurement` to be a Measurement, got {type(measurement).__name__}"
            )
        if abs(measurement.t - self.t) > TIME_TOLERANCE_S:
            raise ValueError(
                f"Expected a measurement at the filter time {self.t!r}, got t = "
                f"{measurement.t!r}; predict to its time first"
            )
        self.flush()
        lay = self.layout
        z, H, R = measurement.linearise(self._nav, self._omega_ip_p, self._layout_e,
                                        self.aux_nominal)
        if self._frame_n:  # one h(x) for both frames: H_n = H_e T (errors_n.e_from_n)
            s = self._state_n()
            if self._map_of is not s:  # one map per epoch (feedback changes the state)
                self._map = errors_n.nav_map(s.lat, s.lon, s.h, s.v_n)
                self._map_of = s
            H = errors_n.jacobian_n(H, lay, s.lat, s.lon, s.h, s.v_n, self._map)
        nu = z - H @ self.x
        new = joseph_update(self.x, self._P, nu, H, R)
        S, nis = new.S, new.nis
        kind = measurement.kind
        whitened = _whitened(R, nu)
        action = self.gate.decide(kind, nis, whitened)
        widening = None
        if action in ("fade", "recover"):
            # the filter is overconfident: inflate the navigation blocks of P until
            # the measurement passes the gate, then apply it (docs/reliability.md)
            fade = fading_scale(
                self._P, H, R, nu, self._fade_index, self.gate.threshold(kind, len(nu)),
                lambda_max=self.config.gate_max_inflation if action == "fade" else 1e12,
            )
            if fade is None:  # no plausible inflation explains it: an outlier after all
                action = "reject"
            else:
                d = fade[1]
                faded = d[:, None] * self._P * d[None, :]
                widening = faded - self._P
                self._P = faded
                new = joseph_update(self.x, self._P, nu, H, R)
        self.gate.record(kind, measurement.t, nis, whitened, action)
        if action == "reject":
            return UpdateResult(kind, measurement.t, nu, S, nis, False, np.zeros(lay.dim),
                                action)
        self._P = new.P
        if measurement.rest_tolerance_mps2 is not None:
            self._rest = (self.t, measurement.rest_tolerance_mps2)
        self.x = new.x
        if feedback:
            self.feedback()
        # the record keeps the NIS and S of the prior before any fading
        return UpdateResult(kind, measurement.t, nu, S, nis, True, new.dx, action, widening)

    def feedback(self) -> None:
        """Closed loop: feed the estimate in ``x`` back and reset it (no-op in open loop).

        Propagates pending IMU data first, so that ``x`` is the estimate at :attr:`t`.
        """
        self.flush()
        if self.config.closed_loop and np.any(self.x):
            self._feedback(self.x)

    def _feedback(self, dx: NDArray) -> None:
        """Closed loop: correct the strapdown and the sensor corrections, reset x."""
        lay = self.layout
        if self._frame_n:  # corrected in n itself, then the e representation
            self._nav_n = errors_n.correct_nav_n(self._state_n(), dx, lay)
            self._nav = self._nav_n.to_e()
            self._nav_n_of = self._nav
        else:
            self._nav = correct_state(self._nav, dx, lay)
        for sensor in ("accel", "gyro"):
            for block in lay.sensor_blocks(sensor):
                sl = lay[block]
                self._fed_back[sl] = self._fed_back[sl] + dx[sl]
                if sensor == "gyro":
                    self._omega_ip_p = self._omega_ip_p - dx[sl]
        for block in self.aux_nominal:
            self.aux_nominal[block] = self.aux_nominal[block] - dx[lay[block]]
        self.x = np.zeros(lay.dim)
        for dg in ("dg_e", "dg_n"):
            if dg in lay.names:
                # the gravity-model error is not fed back into the strapdown's model:
                # keep its estimate in x (it is a property of the field, not the state)
                self.x[lay[dg]] = dx[lay[dg]]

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
        output_interval_s: float = 0.0,
        outages: Sequence[tuple[float, float]] = (),
        outage_kinds: Sequence[str] = ("gnss_pos", "gnss_vel", "gnss_vel_h"),
        store_smoother: bool = False,
        check_units: bool = True,
        max_gap_s: float | None = None,
        imu_gaps: str = "raise",
        gap_force_sigma_mps2: float = runner.GAP_FORCE_SIGMA_MPS2,
        gap_rate_sigma_radps: float = runner.GAP_RATE_SIGMA_RADPS,
    ) -> FilterResult:
        """Process a whole data set: :func:`insgnss.runner.run` on this filter.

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
        output_interval_s : float
            0 (default): the navigation output ``result.nav`` at IMU rate (every
            ``output_every``-th sample); > 0: only the solution at the records
            whose time since the start is a multiple of it [s] (with
            ``record_interval_s=1`` and ``output_interval_s=1``, one row a second:
            the output of a long run in bounded memory).
        outages : sequence of (start, end)
            GNSS outage windows [s]: measurements of ``outage_kinds`` inside
            them are withheld (the withheld ones are counted in the result).
        store_smoother : bool
            Keep what the RTS smoother needs (priors, posteriors, transitions).
        check_units, max_gap_s
            Overrides of the plausibility checks of the IMU data
            (:func:`insgnss.strapdown.check_increments`).
        imu_gaps : {"raise", "bridge"}
            What to do with an interval longer than the gap limit (``max_gap_s``,
            default the larger of 1 s and 50 median intervals): "raise" a
            ``ValueError``; "bridge" it, coasting on the rate and
            specific force interpolated across it (:func:`insgnss.runner.bridge_gaps`)
            and growing ``P`` by an input error per axis of
            ``hypot(floor, change / 2)``, the floors ``gap_force_sigma_mps2``
            [m/s^2] and ``gap_rate_sigma_radps`` [rad/s], ``change`` the
            difference of the rate (force) after and before the gap
            (:meth:`add_input_uncertainty`); the bridged stretches are listed in
            ``result.health.imu_gaps``.
        gap_force_sigma_mps2, gap_rate_sigma_radps : float
            Defaults :data:`insgnss.runner.GAP_FORCE_SIGMA_MPS2` (0.3 m/s^2) and
            :data:`insgnss.runner.GAP_RATE_SIGMA_RADPS` (0.02 rad/s).

        Returns
        -------
        FilterResult
            In the time base of ``t``.
        """
        return runner.run(self, t, dtheta_p, dv_p, measurements,
                          record_interval_s=record_interval_s, output_every=output_every,
                          output_interval_s=output_interval_s, outages=outages,
                          outage_kinds=outage_kinds,
                          store_smoother=store_smoother, check_units=check_units,
                          max_gap_s=max_gap_s, imu_gaps=imu_gaps,
                          gap_force_sigma_mps2=gap_force_sigma_mps2,
                          gap_rate_sigma_radps=gap_rate_sigma_radps)

    def run_chunks(self, chunks: Iterable[runner.Chunk | tuple], **options: Any
                   ) -> FilterResult:
        """:meth:`run` over data in consecutive chunks: :func:`insgnss.runner.run_chunks`.

        ``chunks`` yields ``(t, dtheta_p, dv_p[, measurements])`` in time order (each
        measurement with the chunk whose span holds it); the keywords are those of
        :meth:`run`. The result equals that of :meth:`run` on all the data at once,
        with one chunk in memory at a time.
        """
        return runner.run_chunks(self, chunks, **options)

    def stream(self, chunks: Iterable[runner.Chunk | tuple], **options: Any
               ) -> Iterator[FilterResult]:
        """:meth:`run_chunks`, yielding each chunk's records as a :class:`FilterResult`
        (:func:`insgnss.runner.stream`; :func:`insgnss.runner.concatenate` joins them)."""
        return runner.stream(self, chunks, **options)
