"""Measurements of the error state: innovation, H and R from the navigation state.

Each observation is compared with the strapdown solution, and the difference
is the measurement of the error state (seed, ch. 6): for a measurement function
``h`` and an observation ``y``,

    z = h(computed state) - y  ~=  H dx + e,     e ~ N(0, R),

with ``dx`` the error state (computed minus true, :mod:`insgnss.errors`). Every
``H`` here is the analytic derivative of the class's own :meth:`predict` with
respect to the error state as defined by :func:`inject_error`; the tests check
each against finite differences of ``predict``.

Measurement types (frozen dataclasses, one per kind):

- :class:`GnssPosition` - antenna position (lever arm in the body frame);
- :class:`GnssVelocity` - antenna velocity, with the ``omega x lever arm`` term;
- :class:`ZeroVelocity` - ZUPT; :class:`ZeroAngularRate` - ZARU;
- :class:`Heading` - yaw relative to true north (magnetometer with declination,
  dual antenna, known orientation), wrapped to (-pi, pi];
- :class:`KnownPoint` - a surveyed position the vehicle passes;
- :class:`NonHolonomic` - zero lateral and vertical velocity of a wheeled vehicle;
- :class:`Odometer` - wheel speed: the forward speed of the wheel's contact point,
  with a scale-factor state (block :data:`ODO_SCALE_BLOCK`, its model
  :func:`insgnss.ekf.odometer_scale_model`);
- :class:`BodyVelocity` - odometer and non-holonomic constraint in one: the
  velocity of the contact point in vehicle axes, the forward one scaled;
- :class:`GnssHorizontalVelocity` - the north and east antenna velocity only
  (course and speed, :meth:`GnssHorizontalVelocity.from_course_speed`).

docs/measurements_more.md derives the last three.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import earth
from ._validate import (
    V_MAX_MPS,
    angle,
    as_array,
    ecef_position,
    lever_arm,
    norm_at_most,
    num,
    positive,
    rotation_matrix,
    scalar,
)
from .attitude import cross, rodrigues, rotvec_to_dcm, skew
from .errors import StateLayout
from .errors_n import correct_state_n
from .strapdown import NavSeries, NavState

__all__ = [
    "TIME_TOLERANCE_S",
    "Linearised",
    "Measurement",
    "GnssPosition",
    "GnssVelocity",
    "ZeroVelocity",
    "ZeroAngularRate",
    "Heading",
    "KnownPoint",
    "NonHolonomic",
    "ODO_SCALE_BLOCK",
    "Odometer",
    "BodyVelocity",
    "GnssHorizontalVelocity",
    "inject_error",
    "correct_state",
    "wrap_angle",
]

_I3 = np.eye(3)

#: Two times closer than this [s] are the same instant: a measurement applies at the
#: filter's time, an event at an IMU sample. One microsecond: four times the float
#: resolution of GPS seconds (2.4e-7 s at 1.4e9 s), far below any IMU interval.
TIME_TOLERANCE_S = 1e-6

#: Largest accepted standard deviations, per quantity: a measurement vaguer than this
#: carries no information (leave it out), and its variance ruins the covariance
#: arithmetic long before it overflows (a sigma of 1e200 squares to inf).
SIGMA_MAX_M = 1.0e6  #: position [m]: about the Earth's radius
SIGMA_MAX_MPS = V_MAX_MPS  #: velocity [m/s]: the largest plausible speed, 1e4 m/s
SIGMA_MAX_RADPS = 1.0  #: angular rate [rad/s]: 57 deg/s; above it, deg/s were passed
SIGMA_MAX_RAD = 1.0  #: angle [rad]: 57 deg; above it, degrees were passed

#: Name of the odometer's scale-factor block of the error state (size 1): the
#: relative error ``k`` of the wheel speed, ``speed = (1 + k) true speed``. Its
#: dynamics and nominal value come from :func:`insgnss.ekf.odometer_scale_model`.
ODO_SCALE_BLOCK = "odo_scale"


class Linearised(NamedTuple):
    """A measurement linearised about the computed state.

    ``z = h(computed) - y`` (the measurement of the error state), ``H`` and ``R``.
    """

    z: NDArray[np.float64]
    H: NDArray[np.float64]
    R: NDArray[np.float64]


def wrap_angle(a: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def inject_error(nav: NavState, dx: ArrayLike, layout: StateLayout) -> NavState:
    """The computed state that has error ``dx`` relative to the true state ``nav``.

    ``r + dx_e``, ``v + dv_e``, ``C_pe = exp(-[psi_e x]) C_pe`` (the first order of
    which is the seed's ``(I - [psi x]) C_pe``). The definition every ``F`` and
    ``H`` of the library is the derivative with respect to.
    """
    dx = as_array(dx, "dx", (layout.dim,))
    return NavState(
        nav.t,
        nav.r_e + dx[layout["dx_e"]],
        nav.v_e + dx[layout["dv_e"]],
        rotvec_to_dcm(-dx[layout["psi_e"]]) @ nav.C_pe,
    )


@overload
def correct_state(nav: NavState, dx: NDArray, layout: StateLayout) -> NavState: ...


@overload
def correct_state(nav: NavSeries, dx: NDArray, layout: StateLayout) -> NavSeries: ...


def correct_state(
    nav: NavState | NavSeries, dx: NDArray, layout: StateLayout
) -> NavState | NavSeries:
    """Remove an estimated error from a computed state or series (inverse of :func:`inject_error`).

    ``r_e - dx_e``, ``v_e - dv_e``, ``C_pe = exp([psi_e x]) C_pe``. Not validated
    (the filter and the smoother call it on their own arrays).

    Parameters
    ----------
    nav : NavState or NavSeries
        The computed state, or ``n`` of them.
    dx : ndarray, shape (dim,) for a NavState, (n, dim) for a NavSeries
        Estimated error state, computed minus true (:mod:`insgnss.errors`).
    layout : StateLayout
        Layout of ``dx``; its ``dx_e``, ``dv_e`` and ``psi_e`` blocks are used.

    Returns
    -------
    NavState or NavSeries
        Of the same kind as ``nav``, at the same time(s).

    Examples
    --------
    >>> from insgnss.errors import NAV15
    >>> nav = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0)
    >>> dx = NAV15.pack(dx_e=[1.0, 0.0, 0.0], psi_e=[0.0, 0.0, 1e-3])
    >>> back = correct_state(inject_error(nav, dx, NAV15), dx, NAV15)
    >>> bool(np.allclose(back.r_e, nav.r_e) and np.allclose(back.C_pe, nav.C_pe))
    True
    """
    if "phi_n" in layout:  # an n-frame error state (insgnss.errors_n)
        return correct_state_n(nav, dx, layout)  # type: ignore[return-value]
    r_e = nav.r_e - dx[..., layout["dx_e"]]
    v_e = nav.v_e - dx[..., layout["dv_e"]]
    C_pe = rodrigues(dx[..., layout["psi_e"]]) @ nav.C_pe
    if isinstance(nav, NavState):
        return NavState.unchecked(nav.t, r_e, v_e, C_pe)
    return NavSeries(nav.t, r_e, v_e, C_pe)


def _sigma(value: ArrayLike, name: str, limit: float, unit: str, hint: str) -> float:
    """One standard deviation: a finite number in (0, limit]."""
    x = scalar(value, name)
    if not x > 0.0:
        raise ValueError(f"Expected `{name}` to be positive, got {num(x)}")
    if x > limit:
        raise ValueError(f"Expected `{name}` <= {limit:.4g} {unit}, got {num(x)} {unit} ({hint})")
    return x


_VAGUE = "a variance passed as a sigma, or a unit error? A measurement this vague carries no " \
    "information: leave it out"


def _cov(value: ArrayLike, name: str, m: int, limit: float, unit: str) -> NDArray[np.float64]:
    """A covariance (m, m) from a matrix, or from standard deviations (m,) or a scalar.

    Standard deviations (the square roots of the diagonal) must not exceed ``limit``.
    """
    c = as_array(value, name)
    if c.ndim == 0 or c.shape == (m,):
        s = np.broadcast_to(c, (m,))
        positive(s, name)
        if np.any(s > limit):
            raise ValueError(
                f"Expected the standard deviations `{name}` <= {limit:.4g} {unit}, got "
                f"{num(s.max())} {unit} ({_VAGUE})"
            )
        return np.diag(s * s)
    if c.shape != (m, m):
        raise ValueError(f"Expected `{name}` of shape (), ({m},) or ({m}, {m}), got {c.shape}")
    if np.abs(c - c.T).max() > 1e-10 * np.abs(c).max():
        raise ValueError(f"Expected `{name}` to be symmetric")
    c = 0.5 * (c + c.T)
    try:
        np.linalg.cholesky(c)
    except np.linalg.LinAlgError:
        eig = ", ".join(f"{v:.4g}" for v in np.linalg.eigvalsh(c))
        raise ValueError(
            f"Expected `{name}` to be positive definite, got eigenvalues {eig}"
        ) from None
    sd = float(np.sqrt(np.max(np.diag(c))))
    if sd > limit:
        raise ValueError(
            f"Expected `{name}` to have standard deviations <= {limit:.4g} {unit}, got "
            f"{sd:.4g} {unit} ({_VAGUE})"
        )
    return c


def _antenna_velocity_e(nav: NavState, omega_ip_p: NDArray,
                        lever_arm_p: NDArray) -> NDArray[np.float64]:
    """Velocity relative to the Earth of the body point ``lever_arm_p``, e axes:
    ``v_e + C_pe (omega_ip_p x l_p) - Omega_ie C_pe l_p``."""
    l_e = nav.C_pe @ lever_arm_p
    return nav.v_e + nav.C_pe @ cross(omega_ip_p, lever_arm_p) - earth.OMEGA_IE_SKEW @ l_e


def _antenna_velocity_jacobian(nav: NavState, omega_ip_p: NDArray, lever_arm_p: NDArray,
                               layout: StateLayout) -> NDArray[np.float64]:
    """``d v_ant_e / d dx`` (3, dim) of :func:`_antenna_velocity_e`: ``I`` on dv_e,
    ``[C_pe (w x l) x] - Omega [C_pe l x]`` on psi_e, ``-C_pe [l x]`` on each gyro block."""
    H = np.zeros((3, layout.dim))
    l_e = nav.C_pe @ lever_arm_p
    H[:, layout["dv_e"]] = _I3
    H[:, layout["psi_e"]] = (
        skew(nav.C_pe @ cross(omega_ip_p, lever_arm_p)) - earth.OMEGA_IE_SKEW @ skew(l_e)
    )
    for block in layout.sensor_blocks("gyro"):
        H[:, layout[block]] = -nav.C_pe @ skew(lever_arm_p)
    return H


def _frame_turn_per_m(nav: NavState) -> NDArray[np.float64]:
    """The turn ``dtheta_n`` of the local-level frame per metre of NED position error.

    A position error ``dx_n`` moves the computed NED frame:
    ``C_ne(computed) = C_ne exp([dtheta_n x])`` with ``dtheta_n = D dx_n``,
    ``D`` (3, 3) this matrix, columns per metre north, east, down:
    ``dtheta_n = [dE / (N + h), -dN / (M + h), -dE tan(lat) / (N + h)]``.
    """
    g = earth.ecef_to_geodetic(nav.r_e)
    M, N = earth.radii(g.lat)
    return np.array(
        [
            [0.0, 1.0 / (N + g.h), 0.0],
            [-1.0 / (M + g.h), 0.0, 0.0],
            [0.0, -np.tan(g.lat) / (N + g.h), 0.0],
        ]
    )


def _point_velocity_p(nav: NavState, omega_ip_p: NDArray,
                      lever_arm_p: NDArray) -> NDArray[np.float64]:
    """Velocity relative to the Earth of the body point ``lever_arm_p``, body axes:
    ``C_pe^T v_e + omega_ep_p x l_p``, ``omega_ep_p = omega_ip_p - C_pe^T omega_ie_e``."""
    v_p = nav.C_pe.T @ nav.v_e
    if np.any(lever_arm_p):
        w_ep = omega_ip_p - nav.C_pe.T @ earth.OMEGA_IE_E
        v_p = v_p + cross(w_ep, lever_arm_p)
    return v_p


def _point_velocity_jacobian(nav: NavState, lever_arm_p: NDArray, C_vp: NDArray,
                             layout: StateLayout) -> NDArray[np.float64]:
    """``d (C_vp v_point_p) / d dx`` (3, dim) of :func:`_point_velocity_p` in vehicle axes.

    ``C_pe(computed)^T = C_pe^T (I + [psi_e x])``, so ``C_pe^T v_e`` changes by
    ``-C_pe^T [v_e x] psi_e`` and ``omega_ep_p`` by ``-C_pe^T [omega_ie x] psi_e``
    (``- dw_p`` by a gyro error: the measured rate is true + error):
    ``C_vp (C_pe^T dv_e - (C_pe^T [v_e x] + [l x] C_pe^T [omega_ie x]) psi_e - [l x] dw_p)``.
    """
    H = np.zeros((3, layout.dim))
    M = C_vp @ nav.C_pe.T
    L = skew(lever_arm_p)
    H[:, layout["dv_e"]] = M
    H[:, layout["psi_e"]] = -M @ skew(nav.v_e) - C_vp @ L @ nav.C_pe.T @ earth.OMEGA_IE_SKEW
    for block in layout.sensor_blocks("gyro"):
        H[:, layout[block]] = -C_vp @ L
    return H


@dataclass(frozen=True)
class Measurement:
    """Base class. Subclasses define ``kind``, :meth:`predict`, :meth:`jacobian`.

    Attributes
    ----------
    t : float
        Time [s] on the filter's time axis.
    kind : str (class attribute)
        Name of the measurement type: the key of its gate probability
        (``FilterConfig.gates``) and of its innovation record.
    rest_tolerance_mps2 : float or None (class attribute)
        Set by measurements that, once accepted, say the vehicle is at rest at
        ``t`` (:class:`ZeroVelocity`). The covariance propagation that starts at
        ``t`` then builds ``F`` (its ``A_e = [C_pe f_p x]`` block) with the
        specific force of rest, minus gravity, which is known without sensor
        noise, in each sub-step whose measured mean specific force is within
        this many m/s^2 of it (the vehicle may start to move before the next
        event). None (default): ``F`` uses the measured specific force.
    """

    kind: ClassVar[str] = "measurement"
    rest_tolerance_mps2: ClassVar[float | None] = None
    t: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", scalar(self.t, "t"))

    @property
    def dim(self) -> int:
        return len(self.observed())

    def observed(self) -> NDArray[np.float64]:  # pragma: no cover - abstract
        raise NotImplementedError

    def predict(self, nav: NavState, omega_ip_p: NDArray) -> NDArray[np.float64]:
        """The measurement function ``h`` at a navigation state.

        ``omega_ip_p`` is the (corrected) angular rate at the measurement time,
        needed by the lever-arm velocity and ZARU.
        """
        raise NotImplementedError  # pragma: no cover

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout) -> NDArray:
        raise NotImplementedError  # pragma: no cover

    def covariance(self) -> NDArray[np.float64]:
        raise NotImplementedError  # pragma: no cover

    def residual(self, predicted: NDArray) -> NDArray[np.float64]:
        """``h(computed) - y``; angles are wrapped by subclasses that need it."""
        return predicted - self.observed()

    def linearise(
        self,
        nav: NavState,
        omega_ip_p: NDArray,
        layout: StateLayout,
        aux: Mapping[str, NDArray] | None = None,
    ) -> Linearised:
        """``z = h(nav) - y``, ``H``, ``R``.

        ``aux`` holds the nominal values of auxiliary state blocks (e.g. a
        receiver clock, see :class:`insgnss.ekf.AuxModel`); the measurement
        kinds here do not use it, the tightly coupled ones do.
        """
        z = self.residual(self.predict(nav, omega_ip_p))
        return Linearised(z, self.jacobian(nav, omega_ip_p, layout), self.covariance())


@dataclass(frozen=True)
class GnssPosition(Measurement):
    """GNSS antenna position in e.

    ``h = r_e + C_pe l_p``; ``dh = dx_e + [C_pe l_p x] psi_e``.

    Parameters
    ----------
    t : float
        Time [s].
    r_e : array_like, shape (3,)
        Antenna position, ECEF [m].
    cov_e : array_like, shape (3, 3), (3,) or ()
        Covariance [m^2] in e (e.g. from a receiver's sigmas and correlations),
        or standard deviations [m] per e-axis; positive, at most 1e6 m.
    lever_arm_p : array_like, shape (3,)
        From the IMU to the antenna, body axes [m], at most 100 m long.

    Raises
    ------
    ValueError
        ``r_e`` closer than 6000 km to the Earth's centre (km, the centre), a
        covariance not symmetric positive definite or beyond its bound, a lever
        arm beyond 100 m (mm or cm?), non-finite values.
    """

    kind: ClassVar[str] = "gnss_pos"
    r_e: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    cov_e: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    lever_arm_p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "r_e", ecef_position(self.r_e, "r_e", (3,)))
        object.__setattr__(self, "cov_e", _cov(self.cov_e, "cov_e", 3, SIGMA_MAX_M, "m"))
        object.__setattr__(self, "lever_arm_p", lever_arm(self.lever_arm_p, "lever_arm_p"))

    def observed(self) -> NDArray[np.float64]:
        return self.r_e

    def covariance(self) -> NDArray[np.float64]:
        return self.cov_e

    def predict(self, nav: NavState, omega_ip_p: NDArray) -> NDArray[np.float64]:
        return nav.r_e + nav.C_pe @ self.lever_arm_p

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout) -> NDArray:
        H = np.zeros((3, layout.dim))
        H[:, layout["dx_e"]] = _I3
        H[:, layout["psi_e"]] = skew(nav.C_pe @ self.lever_arm_p)
        return H


@dataclass(frozen=True)
class KnownPoint(GnssPosition):
    """A surveyed point the vehicle passes: position of the reference point ``lever_arm_p``."""

    kind: ClassVar[str] = "known_point"


@dataclass(frozen=True)
class GnssVelocity(Measurement):
    """GNSS antenna velocity relative to the Earth, in e.

    ``h = v_e + C_pe (omega_ip_p x l_p) - Omega_ie C_pe l_p`` (the antenna's
    velocity in e; ``omega_ep^p = omega_ip^p - C_pe^T omega_ie^e``).
    ``dh = dv_e + ([C_pe (w x l) x] - Omega [C_pe l x]) psi_e - C_pe [l x] dw_p``.

    Parameters
    ----------
    t : float
    v_e : array_like, shape (3,)
        Antenna velocity, ECEF axes [m/s], ``|v_e| <= 1e4`` m/s.
    cov_e : array_like
        Covariance [m^2/s^2] or standard deviations [m/s] in e; positive, at
        most 1e4 m/s.
    lever_arm_p : array_like, shape (3,)
        From the IMU to the antenna, body axes [m], at most 100 m long.
    """

    kind: ClassVar[str] = "gnss_vel"
    v_e: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    cov_e: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    lever_arm_p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        super().__post_init__()
        v = as_array(self.v_e, "v_e", (3,))
        norm_at_most(v, "v_e", V_MAX_MPS, "m/s", "a velocity relative to the Earth: km/h or "
                     "mm/s passed?")
        object.__setattr__(self, "v_e", v)
        object.__setattr__(self, "cov_e", _cov(self.cov_e, "cov_e", 3, SIGMA_MAX_MPS, "m/s"))
        object.__setattr__(self, "lever_arm_p", lever_arm(self.lever_arm_p, "lever_arm_p"))

    def observed(self) -> NDArray[np.float64]:
        return self.v_e

    def covariance(self) -> NDArray[np.float64]:
        return self.cov_e

    def predict(self, nav: NavState, omega_ip_p: NDArray) -> NDArray[np.float64]:
        return _antenna_velocity_e(nav, omega_ip_p, self.lever_arm_p)

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout) -> NDArray:
        return _antenna_velocity_jacobian(nav, omega_ip_p, self.lever_arm_p, layout)

    def jacobian_gyro(self, nav: NavState) -> NDArray:
        """``dh / d omega_ip_p`` (for the finite-difference test of the dw_p block)."""
        return -nav.C_pe @ skew(self.lever_arm_p)


@dataclass(frozen=True)
class ZeroVelocity(Measurement):
    """Zero velocity (ZUPT): ``h = v_e``, ``y = 0``; ``sigma_mps`` per e-axis
    (one number in (0, 1e4] m/s).

    Says the vehicle is at rest (:attr:`Measurement.rest_tolerance_mps2` 0.5 m/s^2).
    """

    kind: ClassVar[str] = "zupt"
    rest_tolerance_mps2: ClassVar[float | None] = 0.5
    sigma_mps: float = 0.01

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(
            self, "sigma_mps", _sigma(self.sigma_mps, "sigma_mps", SIGMA_MAX_MPS, "m/s", _VAGUE)
        )

    def observed(self) -> NDArray[np.float64]:
        return np.zeros(3)

    def covariance(self) -> NDArray[np.float64]:
        return self.sigma_mps**2 * _I3

    def predict(self, nav: NavState, omega_ip_p: NDArray) -> NDArray[np.float64]:
        return nav.v_e

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout) -> NDArray:
        H = np.zeros((3, layout.dim))
        H[:, layout["dv_e"]] = _I3
        return H


@dataclass(frozen=True)
class ZeroAngularRate(Measurement):
    """Zero angular rate relative to the Earth (ZARU), at a standstill.

    ``h = omega_ip_p - C_pe^T omega_ie^e`` (the body rate relative to e),
    ``y = 0``; ``dh = dw_p + C_pe^T [omega_ie^e x] psi_e``. ``sigma_radps``
    should cover the gyro noise averaged over the window the rate is taken over
    and any vibration; one number in (0, 1] rad/s (above 1 rad/s = 57 deg/s it
    was given in deg/s: ``ValueError``).
    """

    kind: ClassVar[str] = "zaru"
    sigma_radps: float = 1e-3

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "sigma_radps", _sigma(
            self.sigma_radps, "sigma_radps", SIGMA_MAX_RADPS, "rad/s",
            "deg/s passed where rad/s are expected?",
        ))

    def observed(self) -> NDArray[np.float64]:
        return np.zeros(3)

    def covariance(self) -> NDArray[np.float64]:
        return self.sigma_radps**2 * _I3

    def predict(self, nav: NavState, omega_ip_p: NDArray) -> NDArray[np.float64]:
        return omega_ip_p - nav.C_pe.T @ earth.OMEGA_IE_E

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout) -> NDArray:
        H = np.zeros((3, layout.dim))
        H[:, layout["psi_e"]] = nav.C_pe.T @ earth.OMEGA_IE_SKEW
        for block in layout.sensor_blocks("gyro"):
            H[:, layout[block]] = _I3
        return H


@dataclass(frozen=True)
class Heading(Measurement):
    """Yaw of the body relative to true north [rad].

    ``h = atan2(C_pn[1, 0], C_pn[0, 0])`` with ``C_pn = C_ne^T C_pe``.
    With ``psi_n = C_ne^T psi_e`` and ``D = C00^2 + C10^2``:
    ``dh = h_n . (psi_n + dtheta_n)``, ``h_n = [C00 C20 / D, C10 C20 / D, -1]``,
    where ``dtheta_n = [dE / (N + h), -dN / (M + h), -dE tan(lat) / (N + h)]`` is
    the turn of the local-level frame by the position error ``dx_n = C_ne^T dx_e``
    (about 1.6e-7 rad per metre, 9e-7 at 80 deg latitude).

    Parameters
    ----------
    t : float
    yaw_rad : float
        Observed yaw [rad] (true north; apply the magnetic declination first),
        within +-2 pi.
    sigma_rad : float
        Its standard deviation [rad], in (0, 1] (above 1 rad = 57 deg it was
        given in degrees: ``ValueError``).
    """

    kind: ClassVar[str] = "heading"
    yaw_rad: float = 0.0
    sigma_rad: float = 0.01

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "yaw_rad", float(angle(scalar(self.yaw_rad, "yaw_rad"),
                                                          "yaw_rad")))
        object.__setattr__(self, "sigma_rad", _sigma(
            self.sigma_rad, "sigma_rad", SIGMA_MAX_RAD, "rad",
            "degrees passed where radians are expected?",
        ))

    def observed(self) -> NDArray[np.float64]:
        return np.array([self.yaw_rad])

    def covariance(self) -> NDArray[np.float64]:
        return np.array([[self.sigma_rad**2]])

    def predict(self, nav: NavState, omega_ip_p: NDArray) -> NDArray[np.float64]:
        C = nav.C_pn
        return np.array([np.arctan2(C[1, 0], C[0, 0])])

    def residual(self, predicted: NDArray) -> NDArray[np.float64]:
        return wrap_angle(predicted - self.observed())

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout) -> NDArray:
        Cne = nav.C_ne
        C = Cne.T @ nav.C_pe
        D = C[0, 0] ** 2 + C[1, 0] ** 2
        h_n = np.array([C[0, 0] * C[2, 0] / D, C[1, 0] * C[2, 0] / D, -1.0])
        H = np.zeros((1, layout.dim))
        H[0, layout["psi_e"]] = h_n @ Cne.T
        H[0, layout["dx_e"]] = h_n @ _frame_turn_per_m(nav) @ Cne.T
        return H


@dataclass(frozen=True)
class NonHolonomic(Measurement):
    """Non-holonomic constraint: a wheeled vehicle does not slip sideways or jump.

    ``h = [v_v[1], v_v[2]]`` with the velocity of the constrained point (e.g. the
    rear axle's contact point) in the vehicle frame
    ``v_v = C_vp (C_pe^T v_e + omega_ep_p x l_p)``, ``omega_ep_p = omega_ip_p -
    C_pe^T omega_ie_e`` (``C_vp``: IMU body to vehicle axes, identity when the IMU is
    aligned with the vehicle; ``l_p``: IMU to that point, body axes), ``y = 0``.
    With ``M = C_vp`` rows 1, 2:
    ``dh = M C_pe^T dv_e - M (C_pe^T [v_e x] + [l x] C_pe^T [omega_ie x]) psi_e
    - M [l x] dw_p``.

    Parameters
    ----------
    t : float
    sigma_mps : float or (2,)
        Standard deviation of the lateral and vertical velocity [m/s], in (0, 1e4].
    C_vp : array_like, shape (3, 3)
        Rotation from the IMU body frame to the vehicle frame.
    lever_arm_p : array_like, shape (3,)
        From the IMU to the constrained point, body axes [m] (default zero: the
        constraint at the IMU), at most 100 m long.
    """

    kind: ClassVar[str] = "nhc"
    sigma_mps: NDArray[np.float64] = field(default_factory=lambda: np.array([0.1, 0.1]))
    C_vp: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    lever_arm_p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        super().__post_init__()
        s = as_array(self.sigma_mps, "sigma_mps")
        if s.shape not in ((), (2,)):
            raise ValueError(
                f"Expected `sigma_mps` to be a float or of shape (2,) (lateral, vertical), "
                f"got shape {s.shape}"
            )
        s = np.broadcast_to(s, (2,)).copy()
        positive(s, "sigma_mps")
        if np.any(s > SIGMA_MAX_MPS):
            raise ValueError(
                f"Expected `sigma_mps` <= {SIGMA_MAX_MPS:.4g} m/s, got {num(s.max())} m/s "
                f"({_VAGUE})"
            )
        object.__setattr__(self, "sigma_mps", s)
        object.__setattr__(self, "C_vp", rotation_matrix(self.C_vp, "C_vp"))
        object.__setattr__(self, "lever_arm_p", lever_arm(self.lever_arm_p, "lever_arm_p"))

    def observed(self) -> NDArray[np.float64]:
        return np.zeros(2)

    def covariance(self) -> NDArray[np.float64]:
        return np.diag(self.sigma_mps**2)

    def predict(self, nav: NavState, omega_ip_p: NDArray) -> NDArray[np.float64]:
        return (self.C_vp @ _point_velocity_p(nav, omega_ip_p, self.lever_arm_p))[1:]

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout) -> NDArray:
        return _point_velocity_jacobian(nav, self.lever_arm_p, self.C_vp, layout)[1:]


# --- wheel speed -----------------------------------------------------------------------


def _scale_nominal(aux: Mapping[str, NDArray] | None, block: str | None, kind: str) -> float:
    """The nominal odometer scale error ``k`` (0 without a scale-factor state)."""
    if block is None:
        return 0.0
    if aux is None or block not in aux:
        raise ValueError(
            f"An {kind} measurement with the scale-factor block {block!r} needs its nominal "
            f"value: pass aux={{{block!r}: [k]}} (the filter's `aux_nominal`, filled by "
            f"FilterConfig(aux=(insgnss.ekf.odometer_scale_model(...),))), or block=None "
            "for a wheel speed without a scale-factor state"
        )
    return float(np.asarray(aux[block], dtype=float).reshape(-1)[0])


def _scale_column(layout: StateLayout, block: str, kind: str) -> int:
    """Position of the scale-factor state in the layout."""
    if block not in layout:
        raise ValueError(
            f"Expected a layout with the {kind}'s scale-factor block {block!r} (e.g. "
            f"NAV15.extended({block!r}, 1), with insgnss.ekf.odometer_scale_model() in "
            f"FilterConfig.aux), got blocks {layout.names}; or block=None for no scale state"
        )
    sl = layout[block]
    if sl.stop - sl.start != 1:
        raise ValueError(
            f"Expected block {block!r} of size 1 (the scale error), got {sl.stop - sl.start}"
        )
    return sl.start


def _check_block(block: object) -> str | None:
    if block is not None and (not isinstance(block, str) or not block):
        raise TypeError(f"Expected `block` to be a block name (str) or None, got {block!r}")
    return block


@dataclass(frozen=True)
class Odometer(Measurement):
    """Wheel speed: the forward speed of the wheel's contact point, with a scale error.

    The wheel (or the rear axle's mid point, for the mean of two wheel speeds)
    touches the road at ``l_p`` from the IMU, body axes; that point, taken as
    fixed in the body, moves relative to the Earth with

        v_wheel_p = C_pe^T v_e + omega_ep_p x l_p,
        omega_ep_p = omega_ip_p - C_pe^T omega_ie_e

    (the body rate relative to the Earth: exact in the e-frame mechanisation,
    the Earth rate included). The odometer measures its forward component in
    vehicle axes, scaled by ``1 + k`` (``k``: the relative scale error, e.g. a
    tyre radius off by 1 % gives ``k = 0.01``)::

        h = (1 + k) e_x^T C_vp v_wheel_p,           y = speed_mps

    and with ``g = e_x^T C_vp`` and ``s = g v_wheel_p``::

        dh = (1 + k) g (C_pe^T dv_e - (C_pe^T [v_e x] + [l x] C_pe^T [omega_ie x]) psi_e
             - [l x] dw_p) + s dk

    ``k`` is the nominal of the block ``block`` (``aux[block][0]``, the filter's
    ``aux_nominal``) and ``dk`` its error state (computed minus true); with
    ``block=None`` the odometer is taken as calibrated (``k = 0``, no state).

    Approximations: the contact point is fixed in the body (suspension travel,
    tyre deflection and slip are in the noise); the speed is the instantaneous
    one at ``t`` with ``omega_ip_p`` the last IMU rate, while an odometer counts
    pulses over an interval (stamp it at the interval's middle: the speed then
    differs from the mean by ``a T^2 / 24``, 4e-4 m/s for 1 m/s^2 over 0.1 s); the
    term ``omega_ep_p x l_p`` of the contact point (up to ~0.5 m/s for a 1.5 m
    arm in a 0.3 rad/s turn) is kept in full, and so is its Earth-rate part
    (``|omega_ie| |l|``, 1e-4 m/s per metre of arm).

    Parameters
    ----------
    t : float
        Time [s].
    speed_mps : float
        Measured forward speed [m/s], signed (negative reversing: give an
        unsigned wheel speed its sign from the gear or the IMU), ``|speed| <= 1e4``.
    sigma_mps : float
        Its standard deviation [m/s], in (0, 1e4] (quantisation, slip, vibration).
    lever_arm_p : array_like, shape (3,)
        From the IMU to the wheel's contact point, body axes [m], at most 100 m.
    C_vp : array_like, shape (3, 3)
        Rotation from the IMU body frame to the vehicle frame (forward = vehicle
        x); identity (default) when the IMU is aligned with the vehicle.
    block : str or None
        Name of the scale-factor block (default :data:`ODO_SCALE_BLOCK`, size 1),
        None for no scale state.

    Examples
    --------
    >>> nav = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0, v_n=[10.0, 0.0, 0.0])
    >>> m = Odometer(0.0, speed_mps=10.1, sigma_mps=0.05)
    >>> float(m.predict(nav, np.zeros(3), {"odo_scale": [0.01]})[0])  # (1 + 0.01) 10 m/s
    10.1
    """

    kind: ClassVar[str] = "odometer"
    speed_mps: float = 0.0
    sigma_mps: float = 0.05
    lever_arm_p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    C_vp: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    block: str | None = ODO_SCALE_BLOCK

    def __post_init__(self) -> None:
        super().__post_init__()
        speed = scalar(self.speed_mps, "speed_mps")
        if abs(speed) > V_MAX_MPS:
            raise ValueError(f"Expected |`speed_mps`| <= {V_MAX_MPS:.4g} m/s, got {num(speed)} "
                             "m/s (mm/s passed?)")
        object.__setattr__(self, "speed_mps", speed)
        object.__setattr__(
            self, "sigma_mps", _sigma(self.sigma_mps, "sigma_mps", SIGMA_MAX_MPS, "m/s", _VAGUE)
        )
        object.__setattr__(self, "lever_arm_p", lever_arm(self.lever_arm_p, "lever_arm_p"))
        object.__setattr__(self, "C_vp", rotation_matrix(self.C_vp, "C_vp"))
        object.__setattr__(self, "block", _check_block(self.block))

    def observed(self) -> NDArray[np.float64]:
        return np.array([self.speed_mps])

    def covariance(self) -> NDArray[np.float64]:
        return np.array([[self.sigma_mps**2]])

    def predict(self, nav: NavState, omega_ip_p: NDArray,
                aux: Mapping[str, NDArray] | None = None) -> NDArray[np.float64]:
        """``h`` at a navigation state and the nominal scale error ``aux[block]``."""
        k = _scale_nominal(aux, self.block, self.kind)
        v = self.C_vp[0] @ _point_velocity_p(nav, omega_ip_p, self.lever_arm_p)
        return np.array([(1.0 + k) * v])

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout,
                 aux: Mapping[str, NDArray] | None = None) -> NDArray:
        k = _scale_nominal(aux, self.block, self.kind)
        H = (1.0 + k) * _point_velocity_jacobian(nav, self.lever_arm_p, self.C_vp, layout)[:1]
        if self.block is not None:
            col = _scale_column(layout, self.block, self.kind)
            H[0, col] = self.C_vp[0] @ _point_velocity_p(nav, omega_ip_p, self.lever_arm_p)
        return H

    def linearise(
        self,
        nav: NavState,
        omega_ip_p: NDArray,
        layout: StateLayout,
        aux: Mapping[str, NDArray] | None = None,
    ) -> Linearised:
        z = self.residual(self.predict(nav, omega_ip_p, aux))
        return Linearised(z, self.jacobian(nav, omega_ip_p, layout, aux), self.covariance())


@dataclass(frozen=True)
class BodyVelocity(Measurement):
    """Odometer and non-holonomic constraint in one: the contact point's velocity in vehicle axes.

    ``h = [(1 + k) v_v[0], v_v[1], v_v[2]]`` with ``v_v = C_vp v_wheel_p`` (the
    velocity of the contact point, as in :class:`Odometer`), ``y = [speed_mps,
    0, 0]``; ``dh`` is the rows of :class:`Odometer` (forward, with the scale
    column) and :class:`NonHolonomic` (lateral, vertical) at one point. One
    update of three rows instead of two, with the same information when the
    noises are independent (the ``sigma_mps`` entries).

    Parameters
    ----------
    t : float
    speed_mps : float
        Measured forward speed [m/s], signed, ``|speed| <= 1e4``.
    sigma_mps : float or array_like, shape (3,)
        Standard deviations [m/s] of the forward speed and of the lateral and
        vertical velocity (the constraint's looseness), each in (0, 1e4].
    lever_arm_p : array_like, shape (3,)
        From the IMU to the contact point, body axes [m], at most 100 m.
    C_vp : array_like, shape (3, 3)
        IMU body frame to vehicle frame (default identity).
    block : str or None
        Scale-factor block (default :data:`ODO_SCALE_BLOCK`), None for none.
    """

    kind: ClassVar[str] = "body_vel"
    speed_mps: float = 0.0
    sigma_mps: NDArray[np.float64] = field(default_factory=lambda: np.array([0.05, 0.1, 0.1]))
    lever_arm_p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    C_vp: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    block: str | None = ODO_SCALE_BLOCK

    def __post_init__(self) -> None:
        super().__post_init__()
        speed = scalar(self.speed_mps, "speed_mps")
        if abs(speed) > V_MAX_MPS:
            raise ValueError(f"Expected |`speed_mps`| <= {V_MAX_MPS:.4g} m/s, got {num(speed)} "
                             "m/s (mm/s passed?)")
        object.__setattr__(self, "speed_mps", speed)
        s = as_array(self.sigma_mps, "sigma_mps")
        if s.shape not in ((), (3,)):
            raise ValueError(
                "Expected `sigma_mps` to be a float or of shape (3,) (forward, lateral, "
                f"vertical), got shape {s.shape}"
            )
        object.__setattr__(self, "sigma_mps", np.sqrt(np.diag(
            _cov(s, "sigma_mps", 3, SIGMA_MAX_MPS, "m/s"))))
        object.__setattr__(self, "lever_arm_p", lever_arm(self.lever_arm_p, "lever_arm_p"))
        object.__setattr__(self, "C_vp", rotation_matrix(self.C_vp, "C_vp"))
        object.__setattr__(self, "block", _check_block(self.block))

    def observed(self) -> NDArray[np.float64]:
        return np.array([self.speed_mps, 0.0, 0.0])

    def covariance(self) -> NDArray[np.float64]:
        return np.diag(self.sigma_mps**2)

    def predict(self, nav: NavState, omega_ip_p: NDArray,
                aux: Mapping[str, NDArray] | None = None) -> NDArray[np.float64]:
        """``h`` at a navigation state and the nominal scale error ``aux[block]``."""
        k = _scale_nominal(aux, self.block, self.kind)
        v = self.C_vp @ _point_velocity_p(nav, omega_ip_p, self.lever_arm_p)
        v[0] *= 1.0 + k
        return v

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout,
                 aux: Mapping[str, NDArray] | None = None) -> NDArray:
        k = _scale_nominal(aux, self.block, self.kind)
        H = _point_velocity_jacobian(nav, self.lever_arm_p, self.C_vp, layout)
        H[0] *= 1.0 + k
        if self.block is not None:
            col = _scale_column(layout, self.block, self.kind)
            H[0, col] = self.C_vp[0] @ _point_velocity_p(nav, omega_ip_p, self.lever_arm_p)
        return H

    def linearise(
        self,
        nav: NavState,
        omega_ip_p: NDArray,
        layout: StateLayout,
        aux: Mapping[str, NDArray] | None = None,
    ) -> Linearised:
        z = self.residual(self.predict(nav, omega_ip_p, aux))
        return Linearised(z, self.jacobian(nav, omega_ip_p, layout, aux), self.covariance())


# --- horizontal GNSS velocity ----------------------------------------------------------

_S2 = np.eye(3)[:2]  # the north and east rows


@dataclass(frozen=True)
class GnssHorizontalVelocity(Measurement):
    """North and east antenna velocity relative to the Earth (no vertical rate).

    ``h = S C_ne^T v_ant_e`` with ``S`` the first two rows (north, east) and
    ``v_ant_e = v_e + C_pe (omega_ip_p x l_p) - Omega_ie C_pe l_p`` as in
    :class:`GnssVelocity`. ``C_ne`` is that of the computed position, which a
    position error turns (``C_ne(computed) = C_ne exp([dtheta_n x])``,
    ``dtheta_n = D C_ne^T dx_e``, D as in :class:`Heading`), so with ``v_n =
    C_ne^T v_ant_e``::

        dh = S C_ne^T dv_ant + S [v_n x] D C_ne^T dx_e

    and ``dv_ant`` the :class:`GnssVelocity` derivative (``dv_e``, ``psi_e``,
    ``dw_p``). The position term is ``|v| / R`` (3e-6 per metre at 20 m/s).

    Parameters
    ----------
    t : float
    v_n : array_like, shape (2,)
        North and east antenna velocity [m/s], ``|v| <= 1e4`` m/s.
    cov_n : array_like, shape (2, 2), (2,) or ()
        Covariance [m^2/s^2] of ``v_n``, or standard deviations [m/s], at most 1e4.
    lever_arm_p : array_like, shape (3,)
        From the IMU to the antenna, body axes [m], at most 100 m long.

    Examples
    --------
    >>> m = GnssHorizontalVelocity.from_course_speed(
    ...     0.0, course_rad=np.pi / 2, speed_mps=10.0, sigma_course_rad=0.01,
    ...     sigma_speed_mps=0.05)
    >>> np.round(m.v_n, 12), np.round(np.sqrt(np.diag(m.cov_n)), 12)  # east; 10 m/s * 0.01 rad
    (array([ 0., 10.]), array([0.1 , 0.05]))
    """

    kind: ClassVar[str] = "gnss_vel_h"
    v_n: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    cov_n: NDArray[np.float64] = field(default_factory=lambda: np.eye(2))
    lever_arm_p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        super().__post_init__()
        v = as_array(self.v_n, "v_n", (2,))
        norm_at_most(v, "v_n", V_MAX_MPS, "m/s", "a velocity relative to the Earth: km/h or "
                     "mm/s passed?")
        object.__setattr__(self, "v_n", v)
        object.__setattr__(self, "cov_n", _cov(self.cov_n, "cov_n", 2, SIGMA_MAX_MPS, "m/s"))
        object.__setattr__(self, "lever_arm_p", lever_arm(self.lever_arm_p, "lever_arm_p"))

    @classmethod
    def from_course_speed(
        cls,
        t: float,
        course_rad: float,
        speed_mps: float,
        sigma_course_rad: float,
        sigma_speed_mps: float,
        lever_arm_p: ArrayLike = (0.0, 0.0, 0.0),
    ) -> GnssHorizontalVelocity:
        """From course over ground and speed over ground, as NMEA RMC/VTG or UBX NAV-PVT give.

        ``v_n = speed [cos(course), sin(course)]``; the covariance is the
        along-track variance ``sigma_speed^2`` and the cross-track variance
        ``max(speed sigma_course, sigma_speed)^2``: the linearised
        ``(speed sigma_course)^2``, but not below the along-track one. At a low
        speed the receiver's course is made from velocity noise as large as
        the speed's, and a cross-track sigma shrinking to zero with the speed
        would turn a standing car's random course into an exact measurement.

        Parameters
        ----------
        t : float
            Time [s].
        course_rad : float
            Course over ground [rad], from true north towards east, within +-2 pi.
        speed_mps : float
            Speed over ground [m/s], in [0, 1e4].
        sigma_course_rad : float
            Standard deviation of the course [rad], in (0, 1].
        sigma_speed_mps : float
            Standard deviation of the speed [m/s], in (0, 1e4].
        lever_arm_p : array_like, shape (3,)
            From the IMU to the antenna, body axes [m].

        Raises
        ------
        ValueError
            A negative speed, a course or course sigma in degrees, a sigma out of range.
        """
        c = float(angle(scalar(course_rad, "course_rad"), "course_rad"))
        s = scalar(speed_mps, "speed_mps")
        if not 0.0 <= s <= V_MAX_MPS:
            raise ValueError(f"Expected `speed_mps` in [0, {V_MAX_MPS:.4g}] m/s (a speed over "
                             f"ground), got {num(s)}")
        sc = _sigma(sigma_course_rad, "sigma_course_rad", SIGMA_MAX_RAD, "rad",
                    "degrees passed where radians are expected?")
        ss = _sigma(sigma_speed_mps, "sigma_speed_mps", SIGMA_MAX_MPS, "m/s", _VAGUE)
        along = np.array([np.cos(c), np.sin(c)])
        across = np.array([-np.sin(c), np.cos(c)])
        cov = ss**2 * np.outer(along, along) + max(s * sc, ss) ** 2 * np.outer(across, across)
        return cls(t, v_n=s * along, cov_n=0.5 * (cov + cov.T),
                   lever_arm_p=lever_arm(lever_arm_p, "lever_arm_p"))

    def observed(self) -> NDArray[np.float64]:
        return self.v_n

    def covariance(self) -> NDArray[np.float64]:
        return self.cov_n

    def predict(self, nav: NavState, omega_ip_p: NDArray) -> NDArray[np.float64]:
        return (nav.C_ne.T @ _antenna_velocity_e(nav, omega_ip_p, self.lever_arm_p))[:2]

    def jacobian(self, nav: NavState, omega_ip_p: NDArray, layout: StateLayout) -> NDArray:
        C_en = nav.C_ne.T
        v_n = C_en @ _antenna_velocity_e(nav, omega_ip_p, self.lever_arm_p)
        H = _S2 @ C_en @ _antenna_velocity_jacobian(nav, omega_ip_p, self.lever_arm_p, layout)
        H[:, layout["dx_e"]] = _S2 @ skew(v_n) @ _frame_turn_per_m(nav) @ C_en
        return H
