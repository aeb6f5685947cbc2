"""Strapdown mechanisation in the Earth-fixed frame (e = ECEF).

The navigation state is ``(t, r_e, v_e, C_pe)``. IMU data enter as increments
over each interval ``[t_{k-1}, t_k]``: ``dtheta_p = int omega_ip^p dt`` [rad] and
``dv_p = int f^p dt`` [m/s] (use :func:`increments_from_rates` for rate
samples). One interval of the algorithm (Savage 1998, Groves 2013 sec. 5.5 and
5.7, Jekeli 2001 sec. 4.2.3)::

    phi      = dtheta + dtheta_prev x dtheta / 12                 two-sample coning
    dv'      = dv + dtheta x dv / 2 + dtheta x (dtheta x dv) / 6   rotation
               + (dtheta_prev x dv + dv_prev x dtheta) / 12        sculling
    C_pi(k)  = C_pi(k-1) exp([phi x])
    dv_i     = C_pi(k-1) dv'
    v_i(k)   = v_i(k-1) + dv_i + gbar_i(r_mid) dt
    r_mid    = r_i(k-1) + v_i(k-1) dt/2 + (dv_i + gbar_i(r_mid) dt) dt/8   implicit midpoint
    r_i(k)   = r_i(k-1) + (v_i(k-1) + v_i(k)) dt / 2               trapezoid, 2nd order

carried out in an inertial frame ``i`` that coincides with e at the start of the
interval (step API) or of the batch (batch API), and mapped back with the exact
Earth rotation ``C_ei(t) = R_3(omega_ie (t - t_i))``
(:class:`insgnss.attitude.FrameRotationZ`)::

    r_e = C_ei r_i,   v_e = C_ei (v_i - omega_ie x r_i),   C_pe = C_ei C_pi.

This is the e-frame mechanisation with its Earth-rate, Coriolis and centrifugal
terms applied in closed form instead of to first order in ``omega_ie dt``: the
``-2 Omega v_e`` and ``-Omega Omega r_e`` of ``v_e' = C_pe f + g_e - 2 Omega v_e``
come out of the frame rotation exactly, and the attitude's Earth-rate term
``-Omega C_pe`` is the ``R_3`` factor. Gravitation ``gbar`` is the normal field of
:mod:`insgnss.earth` (or a user function).

Two APIs, one implementation of the math:

- :func:`step` (one interval; for filters and streaming),
- :func:`integrate` (whole arrays). The attitude chain is an associative
  product (:func:`insgnss.attitude.quat_cumprod`); the velocity and position
  recurrences are evaluated in blocks by a fixed-point (Picard) iteration on
  the gravitation, converged to float precision, so that the batch equals
  stepping up to rounding (tested).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import earth
from ._validate import as_array, increasing_times, positive, warn
from .attitude import (
    FrameRotationZ,
    cross,
    dcm_to_euler,
    dcm_to_quat,
    euler_to_dcm,
    quat_cumprod,
    quat_from_rotvec,
    quat_mul,
    quat_rotate,
    quat_to_dcm,
    rodrigues,
)

GravityFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]

_W = earth.OMEGA_IE
_W_E = earth.OMEGA_IE_E
_ZERO3 = np.zeros(3)
_NO_TURN = FrameRotationZ(0.0)


class _NavGeometry:
    """Derived quantities shared by :class:`NavState` and :class:`NavSeries`
    (every expression broadcasts over a leading series axis)."""

    r_e: NDArray[np.float64]
    v_e: NDArray[np.float64]
    C_pe: NDArray[np.float64]

    @property
    def geodetic(self) -> earth.Geodetic:
        """Latitude, longitude [rad] and ellipsoidal height [m]."""
        return earth.ecef_to_geodetic(self.r_e)

    @property
    def C_ne(self) -> NDArray[np.float64]:
        """NED to ECEF at the position(s)."""
        g = self.geodetic
        return earth.C_ne(g.lat, g.lon)

    @property
    def v_n(self) -> NDArray[np.float64]:
        """NED velocity [m/s], shape (3,) or (n, 3)."""
        return np.einsum("...ji,...j->...i", self.C_ne, self.v_e)

    @property
    def C_pn(self) -> NDArray[np.float64]:
        """Attitude relative to local NED, ``C_pn = C_ne^T C_pe``."""
        return np.swapaxes(self.C_ne, -1, -2) @ self.C_pe

    @property
    def euler(self) -> NDArray[np.float64]:
        """Roll, pitch, yaw [rad] relative to local NED, shape (3,) or (n, 3)."""
        return np.stack(dcm_to_euler(self.C_pn), axis=-1)


@dataclass(frozen=True)
class NavState(_NavGeometry):
    """Navigation state at one instant.

    Attributes
    ----------
    t : float
        Time [s].
    r_e : ndarray, shape (3,)
        ECEF position [m].
    v_e : ndarray, shape (3,)
        Velocity relative to the Earth, ECEF coordinates [m/s].
    C_pe : ndarray, shape (3, 3)
        Attitude: rotation from platform (body FRD) to e, ``v_e = C_pe @ v_p``.
    """

    t: float
    r_e: NDArray[np.float64]
    v_e: NDArray[np.float64]
    C_pe: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", float(as_array(self.t, "t", ())))
        object.__setattr__(self, "r_e", as_array(self.r_e, "r_e", (3,)))
        object.__setattr__(self, "v_e", as_array(self.v_e, "v_e", (3,)))
        C = as_array(self.C_pe, "C_pe", (3, 3))
        err = np.abs(C @ C.T - np.eye(3)).max()
        if err > 1e-6:
            raise ValueError(
                f"Expected `C_pe` to be a rotation matrix, got |C C^T - I| = {err:.3g}"
            )
        object.__setattr__(self, "C_pe", C)

    @classmethod
    def unchecked(cls, t: float, r_e: NDArray, v_e: NDArray, C_pe: NDArray) -> NavState:
        """Construct without validation (internal use on values already checked)."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "t", t)
        object.__setattr__(obj, "r_e", r_e)
        object.__setattr__(obj, "v_e", v_e)
        object.__setattr__(obj, "C_pe", C_pe)
        return obj

    @classmethod
    def from_geodetic(
        cls,
        t: float,
        lat: float,
        lon: float,
        h: float,
        v_n: ArrayLike = (0.0, 0.0, 0.0),
        roll: float = 0.0,
        pitch: float = 0.0,
        yaw: float = 0.0,
    ) -> NavState:
        """State from latitude, longitude [rad], height [m], NED velocity, roll/pitch/yaw [rad].

        Examples
        --------
        >>> s = NavState.from_geodetic(0.0, np.radians(45.0), 0.0, 100.0, yaw=np.radians(90))
        >>> bool(np.allclose(np.degrees(s.euler), [0.0, 0.0, 90.0], rtol=0.0, atol=1e-9))
        True
        """
        Cne = earth.C_ne(lat, lon)
        r = earth.geodetic_to_ecef(lat, lon, h)
        v = Cne @ as_array(v_n, "v_n", (3,))
        return cls(t, r, v, Cne @ euler_to_dcm(roll, pitch, yaw))


@dataclass(frozen=True)
class NavSeries(_NavGeometry):
    """A sequence of navigation states (the batch API's result).

    Attributes
    ----------
    t : ndarray, shape (n,)
    r_e, v_e : ndarray, shape (n, 3)
    C_pe : ndarray, shape (n, 3, 3)
    """

    t: NDArray[np.float64]
    r_e: NDArray[np.float64]
    v_e: NDArray[np.float64]
    C_pe: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.t)

    def __getitem__(self, k: int) -> NavState:
        return NavState.unchecked(float(self.t[k]), self.r_e[k], self.v_e[k], self.C_pe[k])

    @property
    def final(self) -> NavState:
        return self[len(self.t) - 1]


def increments_from_rates(
    t: ArrayLike, omega_ip_p: ArrayLike, f_p: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Convert rate samples to increments by the trapezoidal rule.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], strictly increasing.
    omega_ip_p : array_like, shape (n, 3)
        Angular rate [rad/s].
    f_p : array_like, shape (n, 3)
        Specific force [m/s^2].

    Returns
    -------
    t_end : ndarray, shape (n - 1,)
        End time of each interval (``t[1:]``).
    dtheta_p, dv_p : ndarray, shape (n - 1, 3)
        ``(omega[k-1] + omega[k]) / 2 * dt`` and likewise for ``f``.
    """
    t = increasing_times(t, "t")
    w = as_array(omega_ip_p, "omega_ip_p", (len(t), 3))
    f = as_array(f_p, "f_p", (len(t), 3))
    _check_radians(w, "omega_ip_p")
    dt = np.diff(t)[:, None]
    return t[1:], 0.5 * (w[1:] + w[:-1]) * dt, 0.5 * (f[1:] + f[:-1]) * dt


def _check_radians(w: NDArray, name: str) -> None:
    # 30 rad/s is ~1700 deg/s, beyond the range of nearly every navigation gyro
    if w.size and np.abs(w).max() > 30.0:
        raise ValueError(
            f"Expected `{name}` in rad/s, got |value| up to {np.abs(w).max():.4g} "
            "(degrees per second passed where radians are expected?)"
        )


def _corrected(
    dtheta: NDArray, dv: NDArray, dtheta_prev: NDArray, dv_prev: NDArray
) -> tuple[NDArray, NDArray]:
    """Coning-corrected rotation vector and rotation/sculling-corrected dv, (3, ...)."""
    phi = dtheta + cross(dtheta_prev, dtheta) / 12.0
    th_x_dv = cross(dtheta, dv)
    dvc = (
        dv
        + 0.5 * th_x_dv
        + cross(dtheta, th_x_dv) / 6.0
        + (cross(dtheta_prev, dv) + cross(dv_prev, dtheta)) / 12.0
    )
    return phi, dvc


def _gravity_i(gravitation: GravityFn | None, r_i: NDArray, C_ei: FrameRotationZ) -> NDArray:
    """Gravitation at i-frame positions ``r_i`` (3, m), with e = ``C_ei`` i; (3, m).

    ``gravitation=None`` is the normal field, which is symmetric about the z axis,
    so that ``R_3^T g(R_3 r) = g(r)`` and no rotation is needed.
    """
    if gravitation is None:
        return np.array(earth.gravitation_xyz(r_i[0], r_i[1], r_i[2]))
    g_e = np.asarray(gravitation(C_ei.apply(r_i.T, axis=-1)), dtype=float)
    return C_ei.inverse().apply(g_e.T)


def resolve_gravitation(gravitation: GravityFn | None) -> GravityFn | None:
    """``None`` for the normal field (the fast symmetric path), else the model itself."""
    return None if gravitation is None or gravitation is earth.gravitation_e else gravitation


def step(
    state: NavState,
    t_next: float,
    dtheta_p: ArrayLike,
    dv_p: ArrayLike,
    dtheta_prev_p: ArrayLike | None = None,
    dv_prev_p: ArrayLike | None = None,
    gravitation: GravityFn | None = None,
) -> NavState:
    """Advance the navigation state over one IMU interval.

    Parameters
    ----------
    state : NavState
        State at the start of the interval.
    t_next : float
        End time of the interval [s], ``> state.t``.
    dtheta_p, dv_p : array_like, shape (3,)
        Angle [rad] and velocity [m/s] increments over the interval, platform axes.
    dtheta_prev_p, dv_prev_p : array_like, shape (3,), optional
        The previous interval's increments, for the coning and sculling
        corrections (zero if not given, e.g. at the first sample).
    gravitation : callable, optional
        ``g(r_e (n,3)) -> (n,3)`` gravitation [m/s^2] without centrifugal;
        default the normal field :func:`insgnss.earth.gravitation_e`.

    Returns
    -------
    NavState
        State at ``t_next``.

    Examples
    --------
    >>> s0 = NavState.from_geodetic(0.0, 0.5, 0.1, 0.0)
    >>> s1 = step(s0, 0.01, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    >>> round(float(s1.t), 3)
    0.01
    """
    dt = float(t_next) - state.t
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"Expected `t_next` > state.t = {state.t!r}, got {t_next!r}")
    dth = as_array(dtheta_p, "dtheta_p", (3,))
    dv = as_array(dv_p, "dv_p", (3,))
    dthp = _ZERO3 if dtheta_prev_p is None else as_array(dtheta_prev_p, "dtheta_prev_p", (3,))
    dvp = _ZERO3 if dv_prev_p is None else as_array(dv_prev_p, "dv_prev_p", (3,))
    grav = resolve_gravitation(gravitation)
    phi, dvc = _corrected(dth, dv, dthp, dvp)
    r_i = state.r_e
    v_i = state.v_e + cross(_W_E, state.r_e)
    dv_i = state.C_pe @ dvc
    # implicit midpoint r_mid = r + v dt/2 + (dv_i + g(r_mid) dt) dt/8: two fixed-point
    # passes leave an error ~ Gamma^2 dt^4 |r_mid| / 64, below 1e-20 m/s^2
    r_mid0 = r_i + v_i * (0.5 * dt) + dv_i * (dt / 8.0)
    # the normal field is symmetric about z: any rotation serves it, the identity is free
    C_ei_mid = _NO_TURN if grav is None else FrameRotationZ(0.5 * _W * dt)
    g_i = _gravity_i(grav, r_mid0[:, None], C_ei_mid)[:, 0]
    g_i = _gravity_i(grav, (r_mid0 + g_i * (dt * dt / 8.0))[:, None], C_ei_mid)[:, 0]
    v_i1 = v_i + dv_i + g_i * dt
    r_i1 = r_i + 0.5 * (v_i + v_i1) * dt
    C_ei = FrameRotationZ(_W * dt).as_matrix()
    return NavState.unchecked(
        float(t_next),
        C_ei @ r_i1,
        C_ei @ (v_i1 - cross(_W_E, r_i1)),
        C_ei @ (state.C_pe @ rodrigues(phi)),
    )


_GM_SAFE = 1.1 * earth.GM  # bound on |Gamma| r^3, J2 included with margin
_G_TOL = 1e-12  # m/s^2: gravitation fixed-point tolerance (1e-7 mGal; <1e-5 m in 1 h)
#: |c| <= sqrt(3) max_i |c_i| for c in R^3: the largest per-sample component of a
#: change of the gravitation, times this, bounds the norm of that change
_NORM_PER_MAX_COMPONENT = np.sqrt(3.0)


def _point_mass_gradient(r: NDArray) -> NDArray:
    rr = float(np.sqrt(r @ r))
    u = r / rr
    return earth.GM / rr**3 * (3.0 * np.outer(u, u) - np.eye(3))


def _picard_block(
    gravitation: GravityFn | None,
    r0: NDArray,
    v0: NDArray,
    dv_i: NDArray,
    dt: NDArray,
    C_ei_mid: FrameRotationZ,
    g_ref: NDArray,
    r_ref: NDArray,
    C_ei_ref: FrameRotationZ,
) -> tuple[NDArray, NDArray, NDArray, NDArray, int]:
    """Velocity and position recurrences of one block, a fixed point in the gravitation.

    Arrays are (3, m); ``C_ei_mid`` turns i into e at the m interval midpoints. The
    recurrences are linear in the gravitation ``g``, so
    ``v = V0 + Vg(g)`` and ``r = R0 + Rg(g)``, where ``V0, R0`` (no gravitation)
    are computed once. The first guess of ``g`` is made in e, where the field does
    not move: ``g_ref`` (at ``r_ref``, both i-frame, e = ``C_ei_ref`` i there) turned
    with the Earth, plus the point-mass gradient times the displacement from
    ``r_ref`` in e (in i the Earth rotation alone carries a point 7 km in 20 s,
    too far for a linearisation there); then ``g <- gbar(r_mid(g))``
    until the change ``c`` satisfies ``kappa c < 1e-12 m/s^2``, where
    ``kappa = 1.1 GM / r^3 T^2`` bounds the contraction of the map over a block
    of length T (so the remaining error is below 1e-12 m/s^2).

    Returns r, v (3, m), the last midpoint gravitation and position (3,), and the
    number of gravitation evaluations (-1 if not converged in 30).
    """
    half_dt = 0.5 * dt
    dt2_8 = dt * dt / 8.0
    V0 = v0[:, None] + np.cumsum(dv_i, axis=1)
    V0p = np.concatenate([v0[:, None], V0[:, :-1]], axis=1)
    R0 = r0[:, None] + np.cumsum((V0p + V0) * half_dt, axis=1)
    Rmid0 = np.concatenate([r0[:, None], R0[:, :-1]], axis=1) + V0p * half_dt + dv_i * (dt / 8.0)

    def gravity_part(g: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        Vg = np.cumsum(g * dt, axis=1)
        Vgp = np.concatenate([np.zeros((3, 1)), Vg[:, :-1]], axis=1)
        Rg = np.cumsum((Vgp + Vg) * half_dt, axis=1)
        Rgp = np.concatenate([np.zeros((3, 1)), Rg[:, :-1]], axis=1)
        return Vg, Rg, Rmid0 + Rgp + Vgp * half_dt + g * dt2_8

    T = float(dt.sum())
    kappa = _GM_SAFE / float(r0 @ r0) ** 1.5 * T * T
    # first guess, in e: g_ref turned with the Earth, then linearised about r_ref
    g_ref_e = C_ei_ref.apply(g_ref)
    r_ref_e = C_ei_ref.apply(r_ref)
    C_ie_mid = C_ei_mid.inverse()
    _, _, r_mid = gravity_part(C_ie_mid.apply(g_ref_e[:, None]))
    r_mid_e = C_ei_mid.apply(r_mid)
    g = C_ie_mid.apply(
        g_ref_e[:, None] + _point_mass_gradient(r_ref_e) @ (r_mid_e - r_ref_e[:, None])
    )
    iters = -1
    for it in range(1, 31):
        _, _, r_mid = gravity_part(g)
        g_new = _gravity_i(gravitation, r_mid, C_ei_mid)
        change = float(np.abs(g_new - g).max()) * _NORM_PER_MAX_COMPONENT
        g = g_new
        if kappa * change <= _G_TOL:
            iters = it
            break
    Vg, Rg, _ = gravity_part(g)
    return R0 + Rg, V0 + Vg, g[:, -1], r_mid[:, -1], iters


def integrate(
    state: NavState,
    t: ArrayLike,
    dtheta_p: ArrayLike,
    dv_p: ArrayLike,
    dtheta_prev_p: ArrayLike | None = None,
    dv_prev_p: ArrayLike | None = None,
    gravitation: GravityFn | None = None,
    *,
    block_seconds: float = 20.0,
) -> NavSeries:
    """Integrate a whole array of IMU increments (batch API).

    Parameters
    ----------
    state : NavState
        Initial state, at ``state.t < t[0]``.
    t : array_like, shape (n,)
        End time of each interval [s], strictly increasing; the first interval
        is ``[state.t, t[0]]``.
    dtheta_p, dv_p : array_like, shape (n, 3)
        Angle [rad] and velocity [m/s] increments, platform axes.
    dtheta_prev_p, dv_prev_p : array_like, shape (3,), optional
        Increments of the interval before ``t[0]`` (coning/sculling memory).
    gravitation : callable, optional
        As in :func:`step`.
    block_seconds : float
        Length ``T`` of the blocks of the fixed-point iteration on the
        gravitation [s], > 0. The iteration contracts by about ``GM/r^3 T^2``
        per pass (6e-4 for 20 s), so longer blocks need more passes and shorter
        ones more Python steps (``docs/strapdown.md`` has the timings). A block
        that does not converge in 30 passes issues an
        :class:`insgnss.NumericalWarning`.

    Returns
    -------
    NavSeries
        ``n + 1`` states: the initial one, then one at each ``t[k]``.

    Examples
    --------
    >>> s0 = NavState.from_geodetic(0.0, 0.5, 0.1, 0.0)
    >>> out = integrate(s0, [0.01, 0.02], np.zeros((2, 3)), np.zeros((2, 3)))
    >>> out.r_e.shape
    (3, 3)
    """
    t = increasing_times(t, "t")
    n = len(t)
    dth = as_array(dtheta_p, "dtheta_p", (n, 3))
    dv = as_array(dv_p, "dv_p", (n, 3))
    if n and t[0] <= state.t:
        raise ValueError(f"Expected `t[0]` > state.t = {state.t!r}, got {t[0]!r}")
    dthp = _ZERO3 if dtheta_prev_p is None else as_array(dtheta_prev_p, "dtheta_prev_p", (3,))
    dvp = _ZERO3 if dv_prev_p is None else as_array(dv_prev_p, "dv_prev_p", (3,))
    positive(block_seconds, "block_seconds")
    return integrate_unchecked(state, t, dth, dv, dthp, dvp, resolve_gravitation(gravitation),
                               float(block_seconds))


def integrate_unchecked(
    state: NavState,
    t: NDArray,
    dth: NDArray,
    dv: NDArray,
    dthp: NDArray,
    dvp: NDArray,
    grav: GravityFn | None,
    block_seconds: float = 20.0,
) -> NavSeries:
    """:func:`integrate` without input checks, for callers that validated already
    (the filter); ``grav`` as returned by :func:`resolve_gravitation`."""
    n = len(t)
    t_all = np.empty(n + 1)
    t_all[0] = state.t
    t_all[1:] = t
    if n == 0:
        return NavSeries(t_all, state.r_e[None], state.v_e[None], state.C_pe[None])
    dt = np.diff(t_all)
    # component-first (3, n) arrays from here on: contiguous rows
    dthT = np.empty((3, n + 1))
    dthT[:, 0] = dthp
    dthT[:, 1:] = dth.T
    dvT = np.empty((3, n + 1))
    dvT[:, 0] = dvp
    dvT[:, 1:] = dv.T
    phi, dvc = _corrected(dthT[:, 1:], dvT[:, 1:], dthT[:, :-1], dvT[:, :-1])

    # attitude chain in the batch's inertial frame (i = e at state.t)
    q = np.empty((4, n + 1))
    q[:, 0] = dcm_to_quat(state.C_pe)
    q[:, 1:] = quat_from_rotvec(phi)
    q = quat_cumprod(q)
    q /= np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    dv_i = quat_rotate(q[:, :-1], dvc)  # (3, n)

    theta = _W * (t_all - state.t)
    theta_mid = theta[:-1] + 0.5 * _W * dt
    r_i = np.empty((3, n + 1))
    v_i = np.empty((3, n + 1))
    r_i[:, 0] = state.r_e
    v_i[:, 0] = state.v_e + cross(_W_E, state.r_e)
    r_ref = r_i[:, 0].copy()
    C_ei_ref = FrameRotationZ(theta[0])
    g_ref = _gravity_i(grav, r_ref[:, None], C_ei_ref)[:, 0]
    edges = np.searchsorted(t_all, np.arange(t_all[0], t_all[-1], block_seconds)[1:], "right")
    edges = np.unique(np.concatenate([[0], edges - 1, [n]]))
    for start, stop in zip(edges[:-1], edges[1:], strict=True):
        sl = slice(start, stop)
        r_b, v_b, g_ref, r_ref, iters = _picard_block(
            grav, r_i[:, start], v_i[:, start], dv_i[:, sl], dt[sl],
            FrameRotationZ(theta_mid[sl]), g_ref, r_ref, C_ei_ref,
        )
        C_ei_ref = FrameRotationZ(theta_mid[stop - 1])
        if iters < 0:
            warn(
                f"strapdown.integrate: gravitation fixed point did not converge in the block "
                f"starting at t = {t_all[start]:.3f} s; reduce `block_seconds`"
            )
        r_i[:, start + 1 : stop + 1] = r_b
        v_i[:, start + 1 : stop + 1] = v_b

    # back to e: r_e = C_ei r_i, v_e = C_ei (v_i - w x r_i), q_pe = q(C_ei) * q_pi
    C_ei = FrameRotationZ(theta)
    v_i -= cross(_W_E, r_i)
    r_e = C_ei.apply(r_i.T, axis=-1)
    v_e = C_ei.apply(v_i.T, axis=-1)
    C_pe = quat_to_dcm(quat_mul(C_ei.as_quat(), q).T)
    C_pe[0] = state.C_pe
    return NavSeries(t_all, r_e, v_e, C_pe)
