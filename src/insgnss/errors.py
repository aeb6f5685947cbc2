"""Linear error dynamics of the e-frame strapdown: state layouts, F, G, Qc, Phi, Qd.

This module implements eqs. (6.1)-(6.5) of the seed lecture (Hobiger,
*Inertialnavigation*, ch. 6 "Integrierte Navigation") with the misprints of the
printed matrices resolved; ``docs/error_model.md`` derives every block and says
which misprint each line of code avoids. Every filter of the library
propagates its covariance with the functions here.

Conventions (errors are *computed minus true*, sensor errors *measured minus
true*, model errors *model minus true*)::

    dx_e  = r_e(computed)  - r_e(true)                      [m]
    dv_e  = v_e(computed)  - v_e(true)                      [m/s]
    C_pe(computed) = (I - [psi_e x]) C_pe(true)             [rad]
    da_p  = f_p(measured)  - f_p(true)                      [m/s^2]
    dw_p  = omega_ip_p(measured) - omega_ip_p(true)         [rad/s]
    dg_e  = g_e(model)     - g_e(true)                      [m/s^2]

so ``dg_e`` is *minus* the gravity disturbance (true minus normal gravitation).

Error dynamics, with ``a_e = C_pe f_p``, ``Omega = [omega_ie^e x]`` and the
gravitation gradient ``Gamma = d g_e / d r_e`` (without centrifugal)::

    dx_e'  = dv_e
    dv_e'  = -(Omega Omega - Gamma) dx_e - 2 Omega dv_e + [a_e x] psi_e
             + C_pe da_p + dg_e + C_pe w_a                        (6.1)
    psi_e' = -Omega psi_e - C_pe dw_p - C_pe w_w                  (6.1)
    da_p'  = -beta_a da_p + w_ba,   E[w_ba w_ba^T] = 2 beta_a sigma_a^2 delta(t)   (6.3)
    dw_p'  = -beta_w dw_p + w_bw,   likewise
    dg_e'  = -beta_g dg_e + w_g,    likewise

``w_a``, ``w_w`` are the white sensor noises (velocity and angle random walk,
PSD ``accel_vrw^2`` and ``gyro_arw^2``). The ``-Omega Omega`` of the position
row comes from the centrifugal term, ``Gamma`` from the gravitation; the seed's
15-state model (6.5) drops ``Gamma`` (``include_gamma=False``).

A random-walk sensor bias (``ImuSpec.*_bias_tau = inf``) is the limit ``beta = 0``
of (6.3), driven by the rate random walk instead of ``2 beta sigma^2``
(``ImuSpec.*_bias_psd`` is the PSD either way): its block of ``F`` is zero, and
both discretisations below are exact for it as they are for a finite ``tau``
(:func:`first_order_discrete` is the closed form of the bias block alone).

The API is pure functions on arrays; a :class:`StateLayout` names the blocks of
the state vector and every builder indexes through it.

- :func:`F_matrix`, :func:`noise_input`: the continuous model ``x' = F x + G w``,
  ``E[w w^T] = diag(Qc) delta(t)``;
- :func:`discretize`: ``Phi`` and ``Qd`` over one interval (Van Loan or series);
- :func:`first_order_discrete`: the closed form for one first-order bias state;
- :func:`propagate`: the product of sub-interval transitions, ``Qd`` accumulated;
- :func:`transition_over`: all three along a trajectory, vectorised
  (:func:`transition_unchecked`: its kernel without input checks, for the filter).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from filterpy.common import van_loan_discretization
from numpy.typing import ArrayLike, NDArray

from . import earth
from ._validate import as_array, positive, warn
from .attitude import skew
from .imu import MGAL, ImuSpec

__all__ = [
    "KNOWN_BLOCKS",
    "SENSOR_BLOCKS",
    "StateLayout",
    "NAV15",
    "GRAV18",
    "NAV21",
    "with_turn_on",
    "GravitySpec",
    "Discrete",
    "NoiseInput",
    "F_matrix",
    "noise_input",
    "discretize",
    "first_order_discrete",
    "propagate",
    "series_transition",
    "gravity_gradient_unchecked",
    "transition_over",
    "transition_unchecked",
]

_I3 = np.eye(3)
_OMEGA = earth.OMEGA_IE_SKEW
_OMEGA2 = _OMEGA @ _OMEGA

#: Blocks the builders know, with their sizes. Other blocks (receiver clock,
#: scale factors, ...) may be added to a layout; the builders leave their rows
#: and columns zero, and the module that introduces them fills them in.
KNOWN_BLOCKS: Mapping[str, int] = MappingProxyType(
    {"dx_e": 3, "dv_e": 3, "psi_e": 3, "da_p": 3, "dw_p": 3, "dg_e": 3, "da0_p": 3, "dw0_p": 3}
)

#: The blocks whose sum is the total error of each sensor triad: the Gauss-Markov
#: state of (6.3) and the random-constant turn-on state of :func:`with_turn_on`.
SENSOR_BLOCKS: Mapping[str, tuple[str, str]] = MappingProxyType(
    {"accel": ("da_p", "da0_p"), "gyro": ("dw_p", "dw0_p")}
)


# --- the state vector -------------------------------------------------------------


@dataclass(frozen=True)
class StateLayout:
    """Names and positions of the blocks of an error-state vector.

    Parameters
    ----------
    blocks : sequence of (str, int)
        Block names and sizes, in state order. The names in
        :data:`KNOWN_BLOCKS` must have their known size (3).

    Examples
    --------
    >>> NAV15.dim, NAV15["psi_e"]
    (15, slice(6, 9, None))
    >>> H = np.zeros((3, NAV15.dim))
    >>> H[:, NAV15["dx_e"]] = np.eye(3)
    >>> NAV15.extended("clk", 2).labels[-2:]
    ('clk[0]', 'clk[1]')
    """

    blocks: tuple[tuple[str, int], ...]
    _slices: Mapping[str, slice] = field(init=False, repr=False, compare=False)
    _dim: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            blocks = tuple((name, size) for name, size in self.blocks)
        except (TypeError, ValueError) as exc:
            raise TypeError(
                f"Expected `blocks` to be a sequence of (name, size) pairs, got {self.blocks!r}"
            ) from exc
        slices: dict[str, slice] = {}
        start = 0
        for name, size in blocks:
            if not isinstance(name, str) or not name:
                raise TypeError(f"Expected a block name to be a non-empty str, got {name!r}")
            if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
                raise ValueError(f"Expected the size of block {name!r} to be an int >= 1, "
                                 f"got {size!r}")
            if name in slices:
                raise ValueError(f"Expected unique block names, got {name!r} twice")
            if name in KNOWN_BLOCKS and size != KNOWN_BLOCKS[name]:
                raise ValueError(
                    f"Expected block {name!r} to have size {KNOWN_BLOCKS[name]}, got {size}"
                )
            slices[name] = slice(start, start + int(size))
            start += int(size)
        if not slices:
            raise ValueError("Expected at least one block, got none")
        object.__setattr__(self, "blocks", tuple((n, int(s)) for n, s in blocks))
        object.__setattr__(self, "_slices", MappingProxyType(slices))
        object.__setattr__(self, "_dim", start)

    @property
    def dim(self) -> int:
        """Number of scalar states."""
        return self._dim

    @property
    def names(self) -> tuple[str, ...]:
        """Block names in state order."""
        return tuple(name for name, _ in self.blocks)

    @property
    def slices(self) -> Mapping[str, slice]:
        """Read-only mapping block name -> slice into the state vector."""
        return self._slices

    @property
    def labels(self) -> tuple[str, ...]:
        """One label per scalar state, e.g. ``'dx_e[0]'``."""
        return tuple(f"{name}[{k}]" for name, size in self.blocks for k in range(size))

    def __getitem__(self, name: str) -> slice:
        try:
            return self._slices[name]
        except KeyError:
            raise KeyError(
                f"Expected a block name of this layout {self.names}, got {name!r}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._slices

    def index(self, name: str, k: int = 0) -> int:
        """Position of element ``k`` of block ``name`` in the state vector."""
        sl = self[name]
        size = sl.stop - sl.start
        if not 0 <= k < size:
            raise IndexError(f"Expected 0 <= k < {size} for block {name!r}, got {k}")
        return sl.start + k

    def extended(self, name: str, size: int) -> StateLayout:
        """A new layout with block ``name`` of ``size`` states appended."""
        return StateLayout(self.blocks + ((name, size),))

    def block(self, M: NDArray, row: str, col: str | None = None) -> NDArray:
        """View of the ``(row, col)`` block of a matrix ``M`` (..., dim, dim).

        With ``col=None``, the rows of block ``row`` of a vector or of a
        matrix whose last axis is the state, ``M[..., row]``.
        Assigning to the view writes into ``M``.
        """
        if col is None:
            return M[..., self[row]]
        return M[..., self[row], self[col]]

    def pack(self, **values: ArrayLike) -> NDArray[np.float64]:
        """A state vector (dim,) from named blocks; blocks not given are zero.

        Examples
        --------
        >>> NAV15.pack(dv_e=[0.1, 0.0, 0.0])[3:6]
        array([0.1, 0. , 0. ])
        """
        x = np.zeros(self.dim)
        for name, value in values.items():
            sl = self[name]
            x[sl] = as_array(value, name, (sl.stop - sl.start,))
        return x

    def unpack(self, x: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Split ``x`` (..., dim) into a dict of its blocks (..., size)."""
        arr = as_array(x, "x", (-1, self.dim), finite=False)
        return {name: arr[..., sl] for name, sl in self._slices.items()}

    def sensor_blocks(self, sensor: str) -> tuple[str, ...]:
        """The blocks of this layout that make up the total error of a sensor triad.

        Parameters
        ----------
        sensor : {"accel", "gyro"}

        Returns
        -------
        tuple of str
            Those of :data:`SENSOR_BLOCKS` ``[sensor]`` present, in that order
            (``("da_p",)`` for NAV15, ``("da_p", "da0_p")`` with turn-on states).

        Examples
        --------
        >>> NAV21.sensor_blocks("gyro")
        ('dw_p', 'dw0_p')
        """
        try:
            blocks = SENSOR_BLOCKS[sensor]
        except KeyError:
            raise ValueError(
                f"Expected `sensor` to be one of {tuple(SENSOR_BLOCKS)}, got {sensor!r}"
            ) from None
        return tuple(b for b in blocks if b in self._slices)

    def sensor_sum(self, sensor: str) -> NDArray[np.float64]:
        """Selection matrix ``T`` (3, dim) of a sensor's total error.

        ``T @ x`` is the total error (e.g. ``da_p + da0_p``) and ``T P T^T`` its
        covariance, correlations of the blocks included. Zero if the layout has
        none of the sensor's blocks.

        Examples
        --------
        >>> T = NAV21.sensor_sum("accel")
        >>> T.shape, float(T.sum())
        ((3, 21), 6.0)
        """
        T = np.zeros((3, self.dim))
        for b in self.sensor_blocks(sensor):
            T[:, self[b]] = _I3
        return T

    def sensor_error(self, x: NDArray, sensor: str) -> NDArray[np.float64]:
        """The total error of a sensor triad in a state ``x`` (..., dim): (..., 3).

        The sum of the blocks of :meth:`sensor_blocks` (the same as
        ``x @ sensor_sum(sensor).T``, by slices); zero if there are none.

        Examples
        --------
        >>> x = NAV21.pack(dw_p=[1.0, 0.0, 0.0], dw0_p=[0.5, 0.0, 0.0])
        >>> NAV21.sensor_error(x, "gyro")
        array([1.5, 0. , 0. ])
        """
        total = np.zeros(x.shape[:-1] + (3,))
        for b in self.sensor_blocks(sensor):
            total = total + x[..., self[b]]
        return total


#: The 15-state navigation layout of (6.5): position, velocity, attitude error,
#: accelerometer and gyro errors.
NAV15 = StateLayout(
    (("dx_e", 3), ("dv_e", 3), ("psi_e", 3), ("da_p", 3), ("dw_p", 3))
)
#: The 18-state layout of (6.4): NAV15 plus the gravity-model error ``dg_e``.
GRAV18 = NAV15.extended("dg_e", 3)


def with_turn_on(layout: StateLayout) -> StateLayout:
    """``layout`` plus random-constant turn-on biases ``da0_p``, ``dw0_p``.

    The seed models each sensor error as one first-order Gauss-Markov process
    (6.3). A real sensor's bias is a turn-on constant plus an in-run process
    (the ImuSpec's model); one Gauss-Markov state with a finite ``tau`` lets the
    constant decay, which both biases the estimate and makes the filter believe
    in observability it does not have (e.g. of heading at a standstill, through
    the assumed decay of the gyro bias). The extra blocks enter like the
    Gauss-Markov ones (``+C_pe`` into ``dv_e``, ``-C_pe`` into ``psi_e``) with
    ``F = 0`` and no noise.

    Examples
    --------
    >>> with_turn_on(NAV15).dim
    21
    """
    return layout.extended("da0_p", 3).extended("dw0_p", 3)


#: NAV15 with turn-on bias states (21 states).
NAV21 = with_turn_on(NAV15)


# --- the gravity-model error -------------------------------------------------------


@dataclass(frozen=True)
class GravitySpec:
    """First-order Gauss-Markov model of the gravity-model error ``dg_e``, (6.3).

    Each e-axis component is an independent process with the same steady-state
    sigma and correlation time. An isotropic model is invariant under rotation,
    so it means the same thing wherever on the Earth the e-axes point.

    Prefer :meth:`from_mgal`, whose argument names carry the survey units.

    Attributes
    ----------
    sigma : float
        Steady-state standard deviation per component [m/s^2], > 0.
    tau : float
        Correlation time [s], > 0 (a correlation distance divided by the speed).
    """

    sigma: float
    tau: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", float(positive(self.sigma, "sigma")))
        object.__setattr__(self, "tau", float(positive(self.tau, "tau")))
        if self.sigma > 1e-2:
            raise ValueError(
                f"Expected `sigma` in m/s^2 (1 mGal = 1e-5 m/s^2), got {self.sigma!r} "
                "(mGal passed where m/s^2 are expected? use GravitySpec.from_mgal)"
            )

    @classmethod
    def from_mgal(
        cls,
        sigma_mgal: float,
        *,
        corr_time_s: float | None = None,
        corr_distance_m: float | None = None,
        speed_m_per_s: float | None = None,
    ) -> GravitySpec:
        """Build a spec from a sigma in mGal and a correlation time or distance.

        Give either ``corr_time_s``, or ``corr_distance_m`` together with the
        vehicle's ``speed_m_per_s`` (then ``tau = distance / speed``).

        Examples
        --------
        >>> g = GravitySpec.from_mgal(20.0, corr_distance_m=20e3, speed_m_per_s=100.0)
        >>> g.sigma, g.tau
        (0.0002, 200.0)
        """
        if corr_time_s is not None:
            if corr_distance_m is not None or speed_m_per_s is not None:
                raise ValueError(
                    "Expected either `corr_time_s` or `corr_distance_m` with `speed_m_per_s`, "
                    "got both"
                )
            tau = float(positive(corr_time_s, "corr_time_s"))
        else:
            if corr_distance_m is None or speed_m_per_s is None:
                raise ValueError(
                    "Expected `corr_time_s`, or `corr_distance_m` together with "
                    f"`speed_m_per_s`, got corr_distance_m={corr_distance_m!r}, "
                    f"speed_m_per_s={speed_m_per_s!r}"
                )
            tau = float(positive(corr_distance_m, "corr_distance_m")) / float(
                positive(speed_m_per_s, "speed_m_per_s")
            )
        return cls(float(positive(sigma_mgal, "sigma_mgal")) * MGAL, tau)

    @property
    def beta(self) -> float:
        """``1 / tau`` [1/s]."""
        return 1.0 / self.tau

    @property
    def psd(self) -> float:
        """Driving-noise PSD ``2 beta sigma^2`` [(m/s^2)^2/s] (steady state ``sigma^2``)."""
        return 2.0 * self.sigma**2 / self.tau


# --- results ---------------------------------------------------------------------


class NoiseInput(NamedTuple):
    """Continuous process noise ``G w``, ``E[w(t) w(s)^T] = diag(Qc) delta(t - s)``."""

    G: NDArray[np.float64]  #: (..., dim, q) noise input matrix
    Qc: NDArray[np.float64]  #: (q,) power spectral densities, SI units


class Discrete(NamedTuple):
    """Discrete model ``x_k = Phi x_{k-1} + w_k``, ``E[w_k w_k^T] = Qd``."""

    Phi: NDArray[np.float64]  #: (..., dim, dim) state transition matrix
    Qd: NDArray[np.float64]  #: (..., dim, dim) discrete process noise covariance


# --- validation helpers -------------------------------------------------------------


def _check_layout(layout: object) -> StateLayout:
    if not isinstance(layout, StateLayout):
        raise TypeError(f"Expected `layout` to be a StateLayout, got {type(layout).__name__}")
    return layout


def _check_imu(layout: StateLayout, imu: object) -> ImuSpec | None:
    if imu is None:
        if "da_p" in layout or "dw_p" in layout or "dv_e" in layout or "psi_e" in layout:
            raise ValueError(
                f"Expected `imu` to be an ImuSpec for a layout with {layout.names}, got None"
            )
        return None
    if not isinstance(imu, ImuSpec):
        raise TypeError(f"Expected `imu` to be an ImuSpec, got {type(imu).__name__}")
    return imu


def _check_gravity(layout: StateLayout, gravity: object) -> GravitySpec | None:
    if gravity is None:
        if "dg_e" in layout:
            raise ValueError(
                "Expected `gravity` to be a GravitySpec for a layout with 'dg_e', got None"
            )
        return None
    if not isinstance(gravity, GravitySpec):
        raise TypeError(f"Expected `gravity` to be a GravitySpec, got {type(gravity).__name__}")
    return gravity


def _check_position(r: NDArray) -> None:
    norm = np.sqrt(np.einsum("...i,...i->...", r, r))
    if np.any(norm < 1e6):
        raise ValueError(
            f"Expected `r_e` to be an ECEF position [m], got |r_e| = {norm.min():.4g} m "
            "(geodetic or local coordinates passed?)"
        )


def _check_rotation(C: NDArray, name: str = "C_pe", tol: float = 1e-3) -> None:
    err = np.abs(C @ np.swapaxes(C, -1, -2) - _I3).max() if C.size else 0.0
    if err > tol:
        raise ValueError(
            f"Expected `{name}` to be a rotation matrix, got |C C^T - I| = {err:.3g}"
        )


def _check_dt(dt: ArrayLike, name: str = "dt") -> NDArray[np.float64]:
    arr = as_array(dt, name)
    if np.any(arr <= 0):
        raise ValueError(f"Expected `{name}` > 0 [s], got {arr[arr <= 0].ravel()[0]!r}")
    return arr


def _check_square(F: ArrayLike, name: str = "F") -> NDArray[np.float64]:
    arr = as_array(F, name, (-1, None, None))
    if arr.shape[-1] != arr.shape[-2]:
        raise ValueError(f"Expected `{name}` to have shape (..., n, n), got {arr.shape}")
    return arr


# --- the continuous model -----------------------------------------------------------


def _beta(tau: float) -> float:
    """``1 / tau``; exactly 0 for a random walk (``tau = inf``)."""
    return 0.0 if math.isinf(tau) else 1.0 / tau


def _betas(imu: ImuSpec | None, gravity: GravitySpec | None) -> tuple[float, float, float]:
    beta_a = _beta(imu.accel_bias_tau) if imu is not None else 0.0
    beta_w = _beta(imu.gyro_bias_tau) if imu is not None else 0.0
    beta_g = gravity.beta if gravity is not None else 0.0
    return beta_a, beta_w, beta_g


def _F(
    layout: StateLayout,
    r_e: NDArray,
    C_pe: NDArray,
    f_p: NDArray,
    betas: tuple[float, float, float],
    include_gamma: bool,
    gradient: NDArray | None = None,
) -> NDArray:
    """F of (6.1)-(6.4) on validated arrays, broadcast over the leading axes.

    ``gradient``, if given, is ``earth.gravity_gradient_e(r_e)``, precomputed.
    """
    batch = np.broadcast_shapes(r_e.shape[:-1], C_pe.shape[:-2], f_p.shape[:-1])
    F = np.zeros(batch + (layout.dim, layout.dim))
    s = layout.slices
    x, v, p = s.get("dx_e"), s.get("dv_e"), s.get("psi_e")
    a, w, g = s.get("da_p"), s.get("dw_p"), s.get("dg_e")
    a0, w0 = s.get("da0_p"), s.get("dw0_p")
    beta_a, beta_w, beta_g = betas
    if x is not None and v is not None:
        F[..., x, v] = _I3
    if v is not None:
        if x is not None:
            # -(Omega Omega - Gamma): the gradient of gravitation plus centrifugal
            if not include_gamma:
                F[..., v, x] = -_OMEGA2
            else:
                F[..., v, x] = earth.gravity_gradient_e(r_e) if gradient is None else gradient
        F[..., v, v] = -2.0 * _OMEGA
        if p is not None:
            a_e = np.einsum("...ij,...j->...i", C_pe, f_p)
            F[..., v, p] = skew(a_e)  # A_e = [a_e x]
        if a is not None:
            F[..., v, a] = C_pe
        if g is not None:
            F[..., v, g] = _I3
        if a0 is not None:
            F[..., v, a0] = C_pe  # turn-on accelerometer bias: a random constant
    if p is not None:
        F[..., p, p] = -_OMEGA
        if w is not None:
            F[..., p, w] = -C_pe
        if w0 is not None:
            F[..., p, w0] = -C_pe  # turn-on gyro bias: a random constant
    if a is not None:
        F[..., a, a] = -beta_a * _I3
    if w is not None:
        F[..., w, w] = -beta_w * _I3
    if g is not None:
        F[..., g, g] = -beta_g * _I3
    return F


def _validated_state(
    r_e: ArrayLike, C_pe: ArrayLike, f_p: ArrayLike
) -> tuple[NDArray, NDArray, NDArray]:
    r = as_array(r_e, "r_e", (-1, 3))
    C = as_array(C_pe, "C_pe", (-1, 3, 3))
    f = as_array(f_p, "f_p", (-1, 3))
    try:
        np.broadcast_shapes(r.shape[:-1], C.shape[:-2], f.shape[:-1])
    except ValueError:
        raise ValueError(
            "Expected the leading dimensions of `r_e` (..., 3), `C_pe` (..., 3, 3) and "
            f"`f_p` (..., 3) to broadcast, got {r.shape}, {C.shape}, {f.shape}"
        ) from None
    _check_position(r)
    _check_rotation(C)
    return r, C, f


def F_matrix(
    layout: StateLayout,
    r_e: ArrayLike,
    C_pe: ArrayLike,
    f_p: ArrayLike,
    imu: ImuSpec | None,
    gravity: GravitySpec | None = None,
    include_gamma: bool = True,
) -> NDArray[np.float64]:
    """Dynamics matrix ``F`` of the error state, eqs. (6.1)-(6.4) (seed, ch. 6).

    Blocks (rows = derivative of, columns = state), where present in ``layout``::

        dx_e'  : dv_e  I
        dv_e'  : dx_e  -(Omega Omega - Gamma)   dv_e -2 Omega   psi_e A_e = [a_e x]
                 da_p  C_pe                     dg_e  I
        psi_e' : psi_e -Omega                   dw_p  -C_pe
        da_p'  : da_p  -beta_a I   dw_p' : dw_p -beta_w I   dg_e' : dg_e -beta_g I

    with ``a_e = C_pe f_p`` and ``Gamma = earth.gravitation_gradient_e(r_e)``.
    The diagonal sensor blocks carry the minus sign of (6.3) and sit in their
    own rows (the printed (6.4)/(6.5) swap ``F_a``/``F_omega`` and drop the sign).
    Blocks of names outside :data:`KNOWN_BLOCKS` are left zero.

    Parameters
    ----------
    layout : StateLayout
        State layout, e.g. :data:`NAV15` or :data:`GRAV18`.
    r_e : array_like, shape (..., 3)
        ECEF position [m] at which ``Gamma`` is evaluated.
    C_pe : array_like, shape (..., 3, 3)
        Attitude, platform to e (orthonormal to 1e-3; an average of two
        attitudes is accepted, ``F`` is linear in ``C_pe``).
    f_p : array_like, shape (..., 3)
        Specific force, platform axes [m/s^2] (e.g. ``dv_p / dt``).
    imu : ImuSpec
        Supplies ``beta_a = 1 / accel_bias_tau`` and ``beta_w = 1 / gyro_bias_tau``
        (0 for a random-walk bias, ``tau = inf``).
    gravity : GravitySpec, optional
        Supplies ``beta_g``; required if ``'dg_e'`` is in ``layout``, else ignored.
    include_gamma : bool
        ``True`` (default): keep ``Gamma dx_e`` as in (6.1)/(6.4) (Schuler
        feedback, vertical-channel instability). ``False``: the seed's (6.5)
        literally, ``-Omega Omega`` only.

    Returns
    -------
    ndarray, shape (..., dim, dim)
        Leading dimensions broadcast from those of ``r_e``, ``C_pe``, ``f_p``.

    Examples
    --------
    >>> from insgnss.imu import TACTICAL
    >>> r = earth.geodetic_to_ecef(0.0, 0.0, 0.0)
    >>> F = F_matrix(NAV15, r, earth.C_ne(0.0, 0.0), [0.0, 0.0, -9.78], TACTICAL)
    >>> F.shape, float(F[NAV15.index("dx_e", 0), NAV15.index("dv_e", 0)])
    ((15, 15), 1.0)
    """
    layout = _check_layout(layout)
    imu = _check_imu(layout, imu)
    gravity = _check_gravity(layout, gravity)
    r, C, f = _validated_state(r_e, C_pe, f_p)
    return _F(layout, r, C, f, _betas(imu, gravity), bool(include_gamma))


def _noise(
    layout: StateLayout, C_pe: NDArray, imu: ImuSpec | None, gravity: GravitySpec | None
) -> NoiseInput:
    s = layout.slices
    cols: list[tuple[slice, NDArray, float]] = []  # (rows, matrix, psd)
    if imu is not None:
        if "dv_e" in s:
            cols.append((s["dv_e"], C_pe, imu.accel_vrw**2))
        if "psi_e" in s:
            cols.append((s["psi_e"], -C_pe, imu.gyro_arw**2))
        if "da_p" in s:
            cols.append((s["da_p"], _I3, imu.accel_bias_psd))
        if "dw_p" in s:
            cols.append((s["dw_p"], _I3, imu.gyro_bias_psd))
    if gravity is not None and "dg_e" in s:
        cols.append((s["dg_e"], _I3, gravity.psd))
    G = np.zeros(C_pe.shape[:-2] + (layout.dim, 3 * len(cols)))
    for k, (rows, M, _) in enumerate(cols):
        G[..., rows, 3 * k : 3 * k + 3] = M
    Qc = np.repeat(np.array([psd for _, _, psd in cols], dtype=float), 3)
    return NoiseInput(G, Qc)


def noise_input(
    layout: StateLayout,
    C_pe: ArrayLike,
    imu: ImuSpec | None,
    gravity: GravitySpec | None = None,
) -> NoiseInput:
    """Noise input matrix ``G`` and power spectral densities ``Qc`` of (6.3)-(6.4).

    The continuous process noise covariance is ``G diag(Qc) G^T``. The noise
    vector ``w`` has these 3-blocks, in this order, each only if its target
    block is in ``layout``:

    ========  ===========  ===================  ==================================
    noise     into         G block              PSD (each axis)
    ========  ===========  ===================  ==================================
    ``w_a``   ``dv_e``     ``C_pe``             ``accel_vrw^2``  [m^2/s^3]
    ``w_w``   ``psi_e``    ``-C_pe``            ``gyro_arw^2``   [rad^2/s]
    ``w_ba``  ``da_p``     ``I``                ``2 sigma_a^2 / tau_a``
                                                or ``accel_rrw^2``
    ``w_bw``  ``dw_p``     ``I``                ``2 sigma_w^2 / tau_w``
                                                or ``gyro_rrw^2``
    ``w_g``   ``dg_e``     ``I``                ``2 sigma_g^2 / tau_g``
    ========  ===========  ===================  ==================================

    The printed (6.4)/(6.5) omit the white sensor noises and scale the
    Gauss-Markov noises by ``sqrt(beta sigma^2)``, which gives a steady-state
    variance ``sigma^2 / 2``; ``2 beta sigma^2`` gives ``sigma^2``. The
    Gauss-Markov sigma is the in-run ``*_bias_sigma`` of the ImuSpec; the
    turn-on part belongs in the initial covariance (``*_bias_total_sigma``). A
    random-walk bias (``tau = inf``) is driven by its rate random walk
    (``ImuSpec.*_bias_psd``).

    Parameters
    ----------
    layout : StateLayout
    C_pe : array_like, shape (..., 3, 3)
        Attitude, platform to e.
    imu : ImuSpec
    gravity : GravitySpec, optional
        Required if ``'dg_e'`` is in ``layout``, else ignored.

    Returns
    -------
    NoiseInput
        ``G`` of shape (..., dim, q) and ``Qc`` of shape (q,).

    Examples
    --------
    >>> from insgnss.imu import TACTICAL
    >>> G, Qc = noise_input(NAV15, np.eye(3), TACTICAL)
    >>> G.shape, Qc.shape
    ((15, 12), (12,))
    """
    layout = _check_layout(layout)
    imu = _check_imu(layout, imu)
    gravity = _check_gravity(layout, gravity)
    C = as_array(C_pe, "C_pe", (-1, 3, 3))
    _check_rotation(C)
    return _noise(layout, C, imu, gravity)


# --- discretisation ---------------------------------------------------------------


def _add_identity(A: NDArray) -> NDArray:
    """``A += I`` in place on a C-contiguous stack of square matrices; returns A."""
    n = A.shape[-1]
    A.reshape(A.shape[:-2] + (n * n,))[..., :: n + 1] += 1.0
    return A


def _series(F: NDArray, Q: NDArray, dt: NDArray, order: int) -> Discrete:
    """Truncated series of Phi and Qd, batched: local error O(dt^(order+1)).

    Both by Horner's scheme, with ``Fd = F dt`` and ``L(X) = Fd X + X Fd^T``::

        Phi = I + Fd (I + Fd/2 (I + ... (I + Fd/K)))
        Qd  = dt H_0,  H_{K-1} = Q,  H_j = Q + L(H_{j+1}) / (j + 2)

    which equal the sums of :func:`discretize` (``L^k(Q)`` is the binomial sum).
    """
    shape = np.broadcast_shapes(F.shape[:-2], Q.shape[:-2], dt.shape) + F.shape[-2:]
    Fd = np.empty(shape)
    np.multiply(F, dt[..., None, None], out=Fd)
    # a few preallocated buffers: fresh large temporaries cost page faults
    Phi, buf = np.empty(shape), np.empty(shape)
    np.multiply(Fd, 1.0 / order, out=Phi)
    _add_identity(Phi)
    for k in range(order - 1, 0, -1):
        np.matmul(Fd, Phi, out=buf)
        if k > 1:
            buf *= 1.0 / k
        Phi, buf = _add_identity(buf), Phi
    Q_half = np.empty(shape)
    np.multiply(Q, 0.5, out=Q_half)
    H = np.empty(shape)
    H[...] = Q
    for j in range(order - 2, -1, -1):
        np.matmul(Fd, H, out=buf)
        buf *= 1.0 / (j + 2)
        buf += Q_half  # S + S^T = L(H) / (j + 2) + Q for S = Fd H / (j + 2) + Q / 2
        np.add(buf, np.swapaxes(buf, -1, -2), out=H)
    H *= dt[..., None, None]
    return Discrete(Phi, H)


def _van_loan(F: NDArray, Gw: NDArray, dt: NDArray) -> Discrete:
    """filterpy's Van Loan discretisation, one matrix at a time over the leading axes."""
    batch = np.broadcast_shapes(F.shape[:-2], Gw.shape[:-2], dt.shape)
    F = np.broadcast_to(F, batch + F.shape[-2:])
    Gw = np.broadcast_to(Gw, batch + Gw.shape[-2:])
    dt = np.broadcast_to(dt, batch)
    Phi = np.empty(F.shape)
    Qd = np.empty(F.shape)
    for idx in np.ndindex(batch):
        Phi[idx], Qd[idx] = van_loan_discretization(F[idx], Gw[idx], float(dt[idx]))
    return Discrete(Phi, 0.5 * (Qd + np.swapaxes(Qd, -1, -2)))


def discretize(
    F: ArrayLike,
    G: ArrayLike,
    Qc: ArrayLike,
    dt: ArrayLike,
    method: str = "van_loan",
    order: int = 5,
) -> Discrete:
    """Transition matrix ``Phi`` and process noise ``Qd`` over an interval ``dt``.

    For ``x' = F x + G w``, ``E[w w^T] = diag(Qc) delta``, with ``F`` constant
    over the interval::

        Phi = expm(F dt),   Qd = int_0^dt expm(F s) G diag(Qc) G^T expm(F^T s) ds

    ``method="van_loan"`` evaluates both exactly (to float precision) by the
    matrix exponential of Van Loan's block matrix (Van Loan 1978, IEEE TAC
    23(3); Brown & Hwang 2012, pp. 126-127), through
    :func:`filterpy.common.van_loan_discretization`, which expects unit-PSD
    noise and so receives ``G sqrt(Qc)``. It works one matrix at a time
    (a Python loop over leading axes) and forms ``expm(-F dt)``; for
    ``beta dt`` beyond about 10 (a correlation time much shorter than ``dt``)
    that exponential grows like ``exp(beta dt)`` and precision is lost; a
    :class:`~insgnss._validate.NumericalWarning` says so.

    ``method="series"`` truncates both series after the ``dt^K`` term,
    ``K = order`` (vectorised over leading axes; for short intervals)::

        Phi = I + F dt + (F dt)^2 / 2 + ... + (F dt)^K / K!
        Qd  = Q dt + (F Q + Q F^T) dt^2 / 2! + (F^2 Q + 2 F Q F^T + Q F^T^2) dt^3 / 3! + ...
            = dt sum_{k<K} M_k / (k+1)!,   M_0 = Q,  M_k = F dt M_{k-1} + M_{k-1} F^T dt

    with ``Q = G diag(Qc) G^T`` (``M_k`` is the binomial sum of
    ``F^j Q F^T^(k-j)``). The error of both is ``O(dt^(K+1))`` per interval
    (tested: halving ``dt`` divides it by ``2^(K+1)``), ``O(dt^K)`` over a
    fixed span. The default ``K = 5`` is chosen for the navigation model:
    ``Qd`` of the position block needs the ``dt^5`` term (angle random walk
    reaches ``dx`` through ``psi -> dv -> dx``, ``F^2 Q F^T^2 dt^5 / 20``);
    with ``K = 3`` that block is wrong by ``~2 %`` at ``dt = 1 s``
    (``docs/error_model.md`` gives the measured accuracy against Van Loan).
    Correlation times of a few seconds need shorter intervals (the terms
    grow with ``beta dt``).

    Parameters
    ----------
    F : array_like, shape (..., n, n)
    G : array_like, shape (..., n, q)
    Qc : array_like, shape (q,) or (..., q)
        Power spectral densities of ``w``, >= 0.
    dt : float or array_like, shape (...)
        Interval length(s) [s], > 0.
    method : {"van_loan", "series"}
    order : int
        Highest power ``K`` of ``dt`` in the series (``method="series"`` only), >= 1.

    Returns
    -------
    Discrete
        ``Phi``, ``Qd`` of shape (..., n, n), ``Qd`` symmetric.

    Examples
    --------
    >>> F = np.array([[0.0, 1.0], [0.0, 0.0]]); G = np.array([[0.0], [1.0]])
    >>> Phi, Qd = discretize(F, G, [2.0], 0.5)
    >>> float(Phi[0, 1]), round(float(Qd[0, 0]), 12)
    (0.5, 0.083333333333)
    """
    F = _check_square(F)
    n = F.shape[-1]
    G = as_array(G, "G", (-1, n, None))
    q = G.shape[-1]
    Qc = as_array(Qc, "Qc", (-1, q))
    if np.any(Qc < 0):
        raise ValueError(f"Expected `Qc` >= 0, got {Qc[Qc < 0].ravel()[0]!r}")
    dt = _check_dt(dt)
    try:
        np.broadcast_shapes(F.shape[:-2], G.shape[:-2], Qc.shape[:-1], dt.shape)
    except ValueError:
        raise ValueError(
            f"Expected the leading dimensions of `F` {F.shape}, `G` {G.shape}, `Qc` "
            f"{Qc.shape} and `dt` {dt.shape} to broadcast"
        ) from None
    if method == "van_loan":
        stiff = float(np.max(-np.diagonal(F, axis1=-2, axis2=-1) * dt[..., None]))
        if stiff > 10.0:
            warn(
                f"discretize: beta dt = {stiff:.3g} > 10, Van Loan's expm(-F dt) loses "
                "precision; use shorter intervals"
            )
        return _van_loan(F, G * np.sqrt(Qc)[..., None, :], dt)
    if method == "series":
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
            raise ValueError(f"Expected `order` to be an int >= 1, got {order!r}")
        Q = (G * Qc[..., None, :]) @ np.swapaxes(G, -1, -2)
        return _series(F, Q, np.asarray(dt), int(order))
    raise ValueError(f"Expected `method` to be 'van_loan' or 'series', got {method!r}")


def first_order_discrete(
    tau_s: ArrayLike, psd: ArrayLike, dt: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact ``Phi`` and ``Qd`` of one first-order bias state over ``dt``, closed form.

    For ``b' = -b / tau + w``, ``E[w(t) w(s)] = psd delta(t - s)``::

        Phi = exp(-dt / tau)
        Qd  = psd tau / 2 (1 - exp(-2 dt / tau))       (Gauss-Markov, finite tau)
        Phi = 1,   Qd = psd dt                          (random walk, tau = inf)

    the second the limit of the first (evaluated with ``expm1``, so a large finite
    ``tau`` approaches it without cancellation). For a Gauss-Markov bias of
    steady-state sigma, ``psd = 2 sigma^2 / tau`` and ``Qd = sigma^2 (1 - Phi^2)``.
    This is the bias block of :func:`discretize`'s ``Phi`` and ``Qd`` (the bias
    state is driven by nothing else), to which both of its methods agree.

    Parameters
    ----------
    tau_s : float or array_like
        Correlation time(s) [s], > 0, ``inf`` for a random walk.
    psd : float or array_like
        Driving-noise PSD, >= 0 (e.g. ``ImuSpec.gyro_bias_psd``).
    dt : float or array_like
        Interval length(s) [s], > 0.

    Returns
    -------
    Phi, Qd : ndarray
        Broadcast shape of the inputs.

    Examples
    --------
    >>> Phi, Qd = first_order_discrete(np.inf, 4.0, 0.5)
    >>> float(Phi), float(Qd)
    (1.0, 2.0)
    >>> Phi, Qd = first_order_discrete(1e12, 4.0, 0.5)  # the limit, to 5e-13
    >>> round(float(Qd), 9)
    2.0
    """
    tau = as_array(tau_s, "tau_s", finite=False)
    if np.any(np.isnan(tau)) or np.any(tau <= 0):
        raise ValueError(f"Expected `tau_s` > 0 (inf for a random walk), got {tau!r}")
    q = as_array(psd, "psd")
    if np.any(q < 0):
        raise ValueError(f"Expected `psd` >= 0, got {q[q < 0].ravel()[0]!r}")
    h = _check_dt(dt)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = h / tau  # 0 for tau = inf
        Qd = np.where(np.isinf(tau), q * h, -0.5 * q * tau * np.expm1(-2.0 * r))
    return np.asarray(np.exp(-r), dtype=np.float64), np.asarray(Qd, dtype=np.float64)


def _compose(Phi: NDArray, Qd: NDArray) -> Discrete:
    """Accumulate along axis -3 by pairwise reduction (log2(m) vectorised passes).

    The composition ``(Phi_b, Qd_b) o (Phi_a, Qd_a) = (Phi_b Phi_a,
    Phi_b Qd_a Phi_b^T + Qd_b)`` is associative, so pairs of neighbours are
    combined in parallel until one is left.
    """
    while Phi.shape[-3] > 1:
        m = Phi.shape[-3]
        half = m // 2
        Pa, Pb = Phi[..., 0 : 2 * half : 2, :, :], Phi[..., 1 : 2 * half : 2, :, :]
        Qa, Qb = Qd[..., 0 : 2 * half : 2, :, :], Qd[..., 1 : 2 * half : 2, :, :]
        P = Pb @ Pa
        Q = Pb @ Qa @ np.swapaxes(Pb, -1, -2) + Qb
        if m % 2:
            P = np.concatenate([P, Phi[..., -1:, :, :]], axis=-3)
            Q = np.concatenate([Q, Qd[..., -1:, :, :]], axis=-3)
        Phi, Qd = P, Q
    Phi, Qd = Phi[..., 0, :, :], Qd[..., 0, :, :]
    return Discrete(Phi, 0.5 * (Qd + np.swapaxes(Qd, -1, -2)))


def series_transition(F: NDArray, Q: NDArray, dt: NDArray, order: int = 5) -> Discrete:
    """The series discretisation of each sub-interval, composed: the kernel of the filters.

    ``F`` (..., m, n, n), ``Q = G diag(Qc) G^T`` (..., m, n, n) and ``dt`` (..., m)
    of ``m`` sub-intervals, discretised by the series of :func:`discretize`
    (``method="series"``) and composed along ``m`` as by :func:`propagate`.
    Without input checks, for callers that built valid ``F`` and ``Q`` themselves
    (:func:`transition_unchecked`, and :mod:`insgnss.errors_n` for the n-frame model).

    Examples
    --------
    >>> F = np.zeros((2, 1, 1)); Q = np.ones((2, 1, 1))
    >>> series_transition(F, Q, np.array([0.5, 0.5])).Qd
    array([[1.]])
    """
    return _compose(*_series(F, Q, dt, order))


def propagate(
    Phi: ArrayLike | Sequence[ArrayLike], Qd: ArrayLike | Sequence[ArrayLike]
) -> Discrete:
    """Accumulate sub-interval transitions into one over the whole interval.

    For sub-intervals ``k = 0 .. m-1`` in time order::

        Phi_total = Phi_{m-1} ... Phi_1 Phi_0
        Qd_total  = sum_k (Phi_{m-1} ... Phi_{k+1}) Qd_k (Phi_{m-1} ... Phi_{k+1})^T

    i.e. the recursion ``Qd <- Phi_k Qd Phi_k^T + Qd_k``, evaluated by
    associative pairwise reduction (exact algebra, no approximation; the
    rounding differs from the sequential recursion by a few ulp per level).

    Parameters
    ----------
    Phi, Qd : array_like, shape (..., m, n, n), or sequences of m (n, n) arrays

    Returns
    -------
    Discrete
        ``Phi``, ``Qd`` of shape (..., n, n), ``Qd`` symmetric.

    Examples
    --------
    >>> Phi = np.array([[[0.5]], [[0.5]]]); Qd = np.array([[[1.0]], [[1.0]]])
    >>> propagate(Phi, Qd)
    Discrete(Phi=array([[0.25]]), Qd=array([[1.25]]))
    """
    P = as_array(np.asarray(Phi), "Phi", (-1, None, None, None))
    Q = as_array(np.asarray(Qd), "Qd", (-1, None, None, None))
    if P.shape != Q.shape or P.shape[-1] != P.shape[-2] or P.shape[-3] < 1:
        raise ValueError(
            f"Expected `Phi` and `Qd` of the same shape (..., m, n, n) with m >= 1, "
            f"got {P.shape} and {Q.shape}"
        )
    return _compose(P, Q)


def transition_over(
    layout: StateLayout,
    r_e: ArrayLike,
    C_pe: ArrayLike,
    f_p: ArrayLike,
    dt: ArrayLike,
    imu: ImuSpec | None,
    gravity: GravitySpec | None = None,
    include_gamma: bool = True,
    order: int = 5,
) -> Discrete:
    """``Phi`` and ``Qd`` over an interval along which ``F`` changes.

    The interval is cut into ``m`` sub-intervals (e.g. the IMU intervals, or a
    handful of groups of them). On each, ``F`` and ``G`` are those of the
    state at the sub-interval's midpoint, discretised by the series of
    :func:`discretize` up to ``dt^order`` (vectorised over all sub-intervals
    at once, in chunks of a few hundred), then accumulated by
    :func:`propagate`. The midpoint makes the product of
    constant-``F`` transitions a second-order (``O(dt^2)`` over a fixed span)
    approximation of the time-ordered exponential; the start of each
    sub-interval would give first order only.

    States may be passed in either of two ways:

    - ``m + 1`` boundary states (e.g. a slice of a NavSeries): the mean of
      each consecutive pair is used. ``F`` and ``G`` are linear in
      ``C_pe``, so this equals the trapezoidal rule, second order like the
      midpoint (the means need not be orthonormal).
    - ``m`` states, used as given (pass the midpoints).

    Parameters
    ----------
    layout : StateLayout
    r_e : array_like, shape (..., m + 1, 3) or (..., m, 3)
        ECEF positions [m].
    C_pe : array_like, shape (..., m + 1, 3, 3) or (..., m, 3, 3)
        Attitudes, platform to e.
    f_p : array_like, shape (..., m, 3)
        Mean specific force of each sub-interval, platform axes [m/s^2]
        (``dv_p / dt`` for an IMU interval).
    dt : float or array_like, shape (..., m)
        Sub-interval lengths [s], > 0.
    imu : ImuSpec
    gravity : GravitySpec, optional
        Required if ``'dg_e'`` is in ``layout``.
    include_gamma : bool
        See :func:`F_matrix`.
    order : int
        Series order ``K`` (see :func:`discretize`).

    Returns
    -------
    Discrete
        ``Phi``, ``Qd`` of shape (..., dim, dim) over the whole interval.

    Examples
    --------
    >>> from insgnss.imu import TACTICAL
    >>> r = np.tile(earth.geodetic_to_ecef(0.8, 0.2, 100.0), (11, 1))
    >>> C = np.tile(earth.C_ne(0.8, 0.2), (11, 1, 1))
    >>> Phi, Qd = transition_over(NAV15, r, C, np.tile([0.0, 0.0, -9.81], (10, 1)),
    ...                           0.1, TACTICAL)
    >>> Phi.shape, round(float(Phi[NAV15.index("dx_e", 0), NAV15.index("dv_e", 0)]), 6)
    ((15, 15), 1.0)
    """
    layout = _check_layout(layout)
    imu = _check_imu(layout, imu)
    gravity = _check_gravity(layout, gravity)
    f = as_array(f_p, "f_p", (-1, None, 3))
    m = f.shape[-2]
    r = as_array(r_e, "r_e", (-1, None, 3))
    C = as_array(C_pe, "C_pe", (-1, None, 3, 3))
    if m < 1 or r.shape[-2] not in (m, m + 1) or C.shape[-3] != r.shape[-2]:
        raise ValueError(
            f"Expected `r_e` (..., m + 1 or m, 3) and `C_pe` of as many states as `r_e`, "
            f"for `f_p` (..., m, 3) with m >= 1, got {r.shape}, {C.shape}, {f.shape}"
        )
    _check_position(r)
    _check_rotation(C)
    if r.shape[-2] == m + 1:
        r = 0.5 * (r[..., 1:, :] + r[..., :-1, :])
        C = 0.5 * (C[..., 1:, :, :] + C[..., :-1, :, :])
    dt = _check_dt(dt)
    if dt.ndim == 0:
        dt = np.broadcast_to(dt, f.shape[:-1])
    elif dt.shape[-1:] != (m,):
        raise ValueError(f"Expected `dt` to be a float or of shape (..., {m}), got {dt.shape}")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"Expected `order` to be an int >= 1, got {order!r}")
    lead = np.broadcast_shapes(r.shape[:-2], C.shape[:-3], f.shape[:-2], dt.shape[:-1])
    n_batch = math.prod(lead)
    r = np.broadcast_to(r, lead + (m, 3)).reshape(n_batch, m, 3)
    C = np.broadcast_to(C, lead + (m, 3, 3)).reshape(n_batch, m, 3, 3)
    f = np.broadcast_to(f, lead + (m, 3)).reshape(n_batch, m, 3)
    dt = np.broadcast_to(dt, lead + (m,)).reshape(n_batch, m)
    Phi, Qd = transition_unchecked(layout, r, C, f, dt, imu, gravity, bool(include_gamma),
                                   int(order))
    return Discrete(Phi.reshape(lead + Phi.shape[-2:]), Qd.reshape(lead + Qd.shape[-2:]))


def gravity_gradient_unchecked(r_e: NDArray) -> NDArray[np.float64]:
    """:func:`insgnss.earth.gravity_gradient_e` of valid positions (..., 3) without its
    input checks: the kernel of the filters' ``F`` (this module's and
    :mod:`insgnss.errors_n`'s).

    Examples
    --------
    >>> G = gravity_gradient_unchecked(earth.geodetic_to_ecef(0.8, 0.2, 0.0))
    >>> bool(np.allclose(G, earth.gravity_gradient_e(earth.geodetic_to_ecef(0.8, 0.2, 0.0))))
    True
    """
    return _gravity_gradient(r_e)


def _gravity_gradient(r_e: NDArray) -> NDArray:
    """:func:`insgnss.earth.gravity_gradient_e` of valid positions (..., 3), without its
    input checks: the complex-step derivative of :func:`insgnss.earth.gravitation_xyz`
    in the three directions at once, minus ``Omega Omega``."""
    h = 1e-20 * earth.A
    rc = np.empty((3,) + r_e.shape, dtype=np.complex128)
    rc[:] = r_e
    for j in range(3):
        rc[j, ..., j] += 1j * h
    g = earth.gravitation_xyz(rc[..., 0], rc[..., 1], rc[..., 2])  # g[i][j, ...]
    out = np.empty(r_e.shape + (3,))
    for i in range(3):
        out[..., i, :] = np.moveaxis(g[i].imag, 0, -1)
    out /= h
    out -= _OMEGA2
    return out


#: Sub-intervals discretised per vectorised pass: larger stacks of 15 x 15
#: matrices fall out of the CPU caches and get slower per matrix.
_CHUNK = 256


def transition_unchecked(
    layout: StateLayout,
    r_e: NDArray,
    C_pe: NDArray,
    f_p: NDArray,
    dt: NDArray,
    imu: ImuSpec | None,
    gravity: GravitySpec | None = None,
    include_gamma: bool = True,
    order: int = 5,
) -> Discrete:
    """The kernel of :func:`transition_over`, without its input checks.

    For callers that made the states themselves (the filter): ``B`` intervals
    of ``m`` sub-intervals each, given by their *midpoint* states, already
    valid (ECEF positions, rotation matrices, ``dt > 0``, ``order >= 1``, an
    ``imu`` and ``gravity`` as the layout requires). Each sub-interval is
    discretised by the series of :func:`discretize` (in chunks of about
    ``_CHUNK`` sub-intervals at once) and the sub-intervals of each interval
    are composed as by :func:`propagate`.

    Parameters
    ----------
    layout : StateLayout
    r_e : ndarray, shape (B, m, 3)
        Midpoint ECEF positions [m].
    C_pe : ndarray, shape (B, m, 3, 3)
        Midpoint attitudes, platform to e (means of two rotations are fine).
    f_p : ndarray, shape (B, m, 3)
        Mean specific force of each sub-interval, platform axes [m/s^2].
    dt : ndarray, shape (B, m)
        Sub-interval lengths [s].
    imu, gravity, include_gamma, order
        As for :func:`transition_over`.

    Returns
    -------
    Discrete
        ``Phi``, ``Qd`` of shape (B, dim, dim).
    """
    n_batch, m = f_p.shape[:2]
    betas = _betas(imu, gravity)
    gradient = None
    if include_gamma and "dx_e" in layout and "dv_e" in layout:
        gradient = _gravity_gradient(r_e)  # one call for all: its cost is per call

    def piece(b: slice, k: slice) -> Discrete:
        G, Qc = _noise(layout, C_pe[b, k], imu, gravity)
        F = _F(layout, r_e[b, k], C_pe[b, k], f_p[b, k], betas, include_gamma,
               None if gradient is None else gradient[b, k])
        return _compose(*_series(F, (G * Qc) @ np.swapaxes(G, -1, -2), dt[b, k], order))

    everything = slice(None)
    if n_batch * m <= _CHUNK:
        return piece(everything, everything)
    if m <= _CHUNK:
        step = max(1, _CHUNK // m)
        parts = [piece(slice(b, b + step), everything) for b in range(0, n_batch, step)]
        return Discrete(np.concatenate([p.Phi for p in parts]),
                        np.concatenate([p.Qd for p in parts]))
    parts = [piece(everything, slice(k, k + _CHUNK)) for k in range(0, m, _CHUNK)]
    return _compose(np.stack([p.Phi for p in parts], axis=-3),
                    np.stack([p.Qd for p in parts], axis=-3))
