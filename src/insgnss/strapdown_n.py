"""Strapdown mechanisation in the local-level frame (n = north, east, down).

The navigation state is ``(t, lat, lon, h, v_n, C_pn)``: geodetic latitude and
longitude [rad], ellipsoidal height [m], the velocity relative to the Earth in
NED [m/s] and the attitude ``C_pn`` (platform FRD to NED, ``v_n = C_pn v_p``).
The continuous equations (Groves 2013, sec. 5.4, eqs. 5.44, 5.53-5.56; Savage
2000, *Strapdown Analytics*, ch. 4 with the wander angle held at zero)::

    C_pn'  = C_pn [omega_ip_p x] - [omega_in_n x] C_pn,   omega_in = omega_ie_n + omega_en_n
    v_n'   = C_pn f_p + g_n(lat, h) - (2 omega_ie_n + omega_en_n) x v_n
    lat'   = v_N / (M + h),   lon' = v_E / ((N + h) cos lat),   h' = -v_D

with the Earth rate ``omega_ie_n = w [cos lat, 0, -sin lat]``, the transport
rate ``omega_en_n = [v_E / (N + h), -v_N / (M + h), -v_E tan(lat) / (N + h)]``
(``M``, ``N`` the meridian and prime-vertical radii) and ``g_n`` the normal
gravity (gravitation plus centrifugal) of :mod:`insgnss.earth` resolved in n.

One interval ``[t_{k-1}, t_k]`` of the algorithm (``docs/nframe.md``)::

    phi, dv'      two-sample coning and sculling (strapdown.coning_sculling)
    C_pn(k)     = Z_k C_pn(k-1) exp([phi x]),   Z_k = C_en(k) R_3(w dt) C_ne(k-1)
    dv_sf       = C_en(mid) R_3(w dt / 2) C_pe(k-1) dv'
    v_n(k)      = v_n(k-1) + dv_sf + (g_n - (2 omega_ie_n + omega_en_n) x v_n)(mid) dt
    h(k)        = h(k-1) - v_D(mid) dt
    lat(k)      = lat(k-1) + v_N(mid) / (M + h)(mid) dt
    lon(k)      = lon(k-1) + v_E(mid) / ((N + h) cos lat)(mid) dt

where ``mid`` is the mean of the two ends of the interval (so that the scheme is
an implicit midpoint/trapezoid rule, second order) and ``C_pe = C_ne C_pn``.
``Z_k`` is the rotation of the navigation frame over the interval, by the Earth
rate and the transport rate together, in closed form from the two positions
(Savage's position-matrix update; to first order it is
``I - [omega_in_n(mid) x] dt``, Groves eq. 5.44). The specific-force increment is
resolved in n at the interval's middle (Groves eq. 5.53 with Savage's
half-interval frame rotation ``(I - [zeta x] / 2)``, to second order in
``zeta = omega_in dt``).

Two APIs, one implementation: :func:`step` runs the block kernel on one
interval, :func:`integrate` on blocks of whole arrays. The recurrences are
implicit in the midpoint quantities; the kernel solves them by a fixed-point
iteration over the whole block (vectorised), stopped when the contraction bound
times the last change is below 1e-11 m/s and 1e-8 m,
so that the batch equals stepping to rounding (tested).

Polar limit: the longitude rate and the transport rate's down component grow as
``1 / cos(lat)``; this frame is not defined at the poles. States and results
beyond :data:`MAX_LATITUDE_RAD` (89.9 deg, 11 km from a pole) raise a
``ValueError``; use the e-frame mechanisation (:mod:`insgnss.strapdown`) there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import earth
from ._validate import (
    V_MAX_MPS,
    angle,
    as_array,
    increasing_times,
    norm_at_most,
    num,
    positive,
    rotation_matrix,
    scalar,
    warn,
)
from .attitude import (
    FrameRotationZ,
    dcm_to_euler,
    euler_to_dcm,
    quat_cumprod,
    quat_from_rotvec,
    quat_rotate,
    rodrigues,
)
from .strapdown import (
    MAX_RATE_RADPS,
    NavSeries,
    NavState,
    check_increments,
    coning_sculling,
    quat_of_dcm,
    resolve_gravitation,
    turned_dcm,
)

__all__ = [
    "MAX_LATITUDE_RAD",
    "NavStateN",
    "NavSeriesN",
    "step",
    "integrate",
    "integrate_unchecked",
    "gravity_n",
    "C_en_of",
]

GravityFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]

#: Largest absolute latitude [rad] of the local-level mechanisation: 89.9 deg (11 km from a
#: pole). Beyond it the longitude rate ``v_E / ((N + h) cos lat)`` changes so fast
#: that the midpoint rule of one interval loses the 1e-9 rad level (at 300 m/s and
#: 100 Hz the longitude turns by 3 m / d per interval at a distance d from the pole).
MAX_LATITUDE_RAD = float(np.radians(89.9))

_W = earth.OMEGA_IE
_W2 = _W * _W
_ZERO3 = np.zeros(3)
_ZERO0 = np.zeros(())
#: fixed-point tolerances of the block kernel: velocity [m/s] and position [m]
_TOL_V = 1e-11
_TOL_R = 1e-8
_MAX_PASSES = 30


def _check_latitude(lat: ArrayLike, name: str) -> None:
    worst = float(np.max(np.abs(lat)))
    if not worst <= MAX_LATITUDE_RAD:
        raise ValueError(
            f"Expected `{name}` within +-{np.degrees(MAX_LATITUDE_RAD):.1f} deg, the polar limit "
            f"of the local-level (NED) mechanisation, got {np.degrees(worst):.6g} deg: the "
            "north-east-down frame is not defined at a pole (use the e-frame, frame='e')"
        )


def _to_n(sL: NDArray, cL: NDArray, so: NDArray, co: NDArray, x: NDArray) -> NDArray:
    """``C_en x`` for component-first e-vectors x (3, m) at the given sines/cosines."""
    t = co * x[0] + so * x[1]
    return np.array([-sL * t + cL * x[2], -so * x[0] + co * x[1], -cL * t - sL * x[2]])


def _ecef(sL: NDArray, cL: NDArray, so: NDArray, co: NDArray, h: NDArray) -> NDArray:
    """ECEF positions (3, m) of geodetic coordinates given by sines and cosines."""
    n_rad = earth.A / np.sqrt(1.0 - earth.E2 * sL * sL)
    rc = (n_rad + h) * cL
    return np.array([rc * co, rc * so, (n_rad * (1.0 - earth.E2) + h) * sL])


def _gravity_n(grav: GravityFn | None, sL: NDArray, cL: NDArray, so: NDArray, co: NDArray,
               h: NDArray) -> NDArray:
    """Normal gravity (with centrifugal) in n, (3, m).

    The normal field is symmetric about the z axis, so it is evaluated in the
    meridian plane (longitude 0), where it has no east component.
    """
    if grav is None:
        one, zero = np.ones_like(sL), np.zeros_like(sL)
        r = _ecef(sL, cL, zero, one, h)
        gx, _, gz = earth.gravitation_xyz(r[0], r[1], r[2])
        gx = gx + _W2 * r[0]
        return np.array([-sL * gx + cL * gz, zero, -cL * gx - sL * gz])
    r = _ecef(sL, cL, so, co, h)
    g = np.asarray(grav(r.T), dtype=float).T.copy()
    g[0] += _W2 * r[0]
    g[1] += _W2 * r[1]
    return _to_n(sL, cL, so, co, g)


def gravity_n(lat: ArrayLike, lon: ArrayLike, h: ArrayLike,
              gravitation: GravityFn | None = None) -> NDArray[np.float64]:
    """Gravity (gravitation plus centrifugal) resolved in NED [m/s^2], shape (..., 3).

    Parameters
    ----------
    lat, lon : array_like
        Geodetic latitude (within :data:`MAX_LATITUDE_RAD`) and longitude [rad].
    h : array_like
        Ellipsoidal height [m].
    gravitation : callable, optional
        ``g(r_e (n,3)) -> (n,3)`` gravitation [m/s^2]; default the normal field.

    Examples
    --------
    >>> g = gravity_n(0.0, 0.0, 0.0)
    >>> round(float(g[2]), 7), float(g[1])
    (9.7803253, 0.0)
    """
    lat_a, lon_a, h_a = np.broadcast_arrays(as_array(lat, "lat"), angle(lon, "lon"),
                                            as_array(h, "h"))
    _check_latitude(lat_a, "lat")
    shape = lat_a.shape
    la, lo, hh = lat_a.ravel(), lon_a.ravel(), h_a.ravel()
    g = _gravity_n(resolve_gravitation(gravitation), np.sin(la), np.cos(la), np.sin(lo),
                   np.cos(lo), hh)
    return np.moveaxis(g, 0, -1).reshape(shape + (3,))


@dataclass(frozen=True)
class NavStateN:
    """Local-level navigation state at one instant.

    Attributes
    ----------
    t : float
        Time [s].
    lat, lon : float
        Geodetic latitude [rad] (within :data:`MAX_LATITUDE_RAD`) and longitude [rad]
        (not wrapped: it runs on continuously across the antimeridian).
    h : float
        Ellipsoidal height [m].
    v_n : ndarray, shape (3,)
        Velocity relative to the Earth, NED [m/s].
    C_pn : ndarray, shape (3, 3)
        Attitude, platform (FRD) to NED.

    Raises
    ------
    ValueError
        Non-finite values, a latitude beyond the polar limit, angles in degrees,
        ``|v_n|`` above 1e4 m/s, ``C_pn`` not a rotation.

    Examples
    --------
    >>> s = NavStateN.from_geodetic(0.0, 0.8, 0.2, 100.0, yaw=0.5)
    >>> back = NavStateN.from_e(s.to_e())
    >>> bool(abs(back.lat - s.lat) < 1e-14 and abs(back.h - s.h) < 1e-8)
    True
    """

    t: float
    lat: float
    lon: float
    h: float
    v_n: NDArray[np.float64]
    C_pn: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", scalar(self.t, "t"))
        lat = float(angle(scalar(self.lat, "lat"), "lat", limit=np.pi / 2))
        _check_latitude(lat, "lat")
        object.__setattr__(self, "lat", lat)
        object.__setattr__(self, "lon", scalar(self.lon, "lon"))
        h = scalar(self.h, "h")
        if not -1e5 < h < 1e7:
            raise ValueError(f"Expected `h` in (-1e5, 1e7) m (an ellipsoidal height), got "
                             f"{num(h)}")
        object.__setattr__(self, "h", h)
        v = as_array(self.v_n, "v_n", (3,))
        norm_at_most(v, "v_n", V_MAX_MPS, "m/s", "a velocity relative to the Earth: km/h or "
                     "mm/s passed?")
        object.__setattr__(self, "v_n", v)
        object.__setattr__(self, "C_pn", rotation_matrix(self.C_pn, "C_pn"))

    @classmethod
    def unchecked(cls, t: float, lat: float, lon: float, h: float, v_n: NDArray,
                  C_pn: NDArray) -> NavStateN:
        """Construct without validation (internal use on values already checked)."""
        obj = object.__new__(cls)
        for name, value in (("t", t), ("lat", lat), ("lon", lon), ("h", h), ("v_n", v_n),
                            ("C_pn", C_pn)):
            object.__setattr__(obj, name, value)
        return obj

    @classmethod
    def from_geodetic(cls, t: float, lat: float, lon: float, h: float,
                      v_n: ArrayLike = (0.0, 0.0, 0.0), roll: float = 0.0, pitch: float = 0.0,
                      yaw: float = 0.0) -> NavStateN:
        """State from latitude, longitude [rad], height [m], NED velocity and Euler angles [rad].

        Examples
        --------
        >>> NavStateN.from_geodetic(0.0, 0.5, 0.1, 10.0).C_pn.shape
        (3, 3)
        """
        angles = (angle(roll, "roll"), angle(pitch, "pitch"), angle(yaw, "yaw"))
        return cls(t, lat, float(angle(lon, "lon")), h, as_array(v_n, "v_n", (3,)),
                   euler_to_dcm(*angles))

    @classmethod
    def from_e(cls, state: NavState) -> NavStateN:
        """The same state from an e-frame :class:`insgnss.strapdown.NavState`.

        Examples
        --------
        >>> from insgnss.strapdown import NavState
        >>> s = NavStateN.from_e(NavState.from_geodetic(0.0, 0.5, 0.1, 10.0, v_n=[1, 2, 3]))
        >>> np.round(s.v_n, 12)
        array([1., 2., 3.])
        """
        if not isinstance(state, NavState):
            raise TypeError(f"Expected `state` to be a NavState, got {type(state).__name__}")
        g = earth.ecef_to_geodetic(state.r_e)
        _check_latitude(g.lat, "state (its latitude)")
        C_en = earth.C_ne(g.lat, g.lon).T
        return cls.unchecked(state.t, float(g.lat), float(g.lon), float(g.h),
                             C_en @ state.v_e, C_en @ state.C_pe)

    def to_e(self) -> NavState:
        """The same state in the e-frame representation (``r_e, v_e, C_pe``)."""
        sL, cL, so, co = (np.array([math.sin(self.lat)]), np.array([math.cos(self.lat)]),
                          np.array([math.sin(self.lon)]), np.array([math.cos(self.lon)]))
        C_ne = np.array([[-sL[0] * co[0], -so[0], -cL[0] * co[0]],
                         [-sL[0] * so[0], co[0], -cL[0] * so[0]],
                         [cL[0], 0.0, -sL[0]]])
        r_e = _ecef(sL, cL, so, co, np.array([self.h]))[:, 0]
        return NavState.unchecked(self.t, r_e, C_ne @ self.v_n, C_ne @ self.C_pn)

    @property
    def lon_wrapped(self) -> float:
        """Longitude wrapped to [-pi, pi) [rad]."""
        return float(np.remainder(self.lon + np.pi, 2 * np.pi) - np.pi)

    @property
    def euler(self) -> NDArray[np.float64]:
        """Roll, pitch, yaw [rad], shape (3,)."""
        return np.stack(dcm_to_euler(self.C_pn), axis=-1)


@dataclass(frozen=True)
class NavSeriesN:
    """A sequence of local-level navigation states (the batch API's result).

    Attributes
    ----------
    t, lat, lon, h : ndarray, shape (n,)
        Times [s], latitude and (continuous) longitude [rad], height [m].
    v_n : ndarray, shape (n, 3)
        NED velocity [m/s].
    C_pe : ndarray, shape (n, 3, 3)
        Attitude relative to e (what the algorithm composes, ``C_pe = R_3 C_pi``).
    C_pn : ndarray, shape (n, 3, 3)
        Attitude, platform to NED, ``C_en C_pe`` (a property, evaluated on first use).
    """

    t: NDArray[np.float64]
    lat: NDArray[np.float64]
    lon: NDArray[np.float64]
    h: NDArray[np.float64]
    v_n: NDArray[np.float64]
    C_pe: NDArray[np.float64]

    @property
    def C_pn(self) -> NDArray[np.float64]:
        """Attitude, platform to NED, shape (n, 3, 3)."""
        cached = self.__dict__.get("_C_pn")
        if cached is None:
            cached = C_en_of(self.lat, self.lon) @ self.C_pe
            object.__setattr__(self, "_C_pn", cached)
        return cached

    def __len__(self) -> int:
        return len(self.t)

    def __getitem__(self, k: int) -> NavStateN:
        C_pn = C_en_of(self.lat[k : k + 1], self.lon[k : k + 1])[0] @ self.C_pe[k]
        return NavStateN.unchecked(float(self.t[k]), float(self.lat[k]), float(self.lon[k]),
                                   float(self.h[k]), self.v_n[k], C_pn)

    @property
    def final(self) -> NavStateN:
        return self[len(self.t) - 1]

    def to_e(self) -> NavSeries:
        """The same states as an e-frame :class:`insgnss.strapdown.NavSeries`."""
        sL, cL, so, co = np.sin(self.lat), np.cos(self.lat), np.sin(self.lon), np.cos(self.lon)
        r_e = _ecef(sL, cL, so, co, self.h).T
        vN, vE, vD = self.v_n[:, 0], self.v_n[:, 1], self.v_n[:, 2]
        t = -sL * vN - cL * vD
        v_e = np.stack([co * t - so * vE, so * t + co * vE, cL * vN - sL * vD], axis=-1)
        return NavSeries(self.t, r_e, v_e, self.C_pe)

    @property
    def euler(self) -> NDArray[np.float64]:
        """Roll, pitch, yaw [rad], shape (n, 3)."""
        return np.stack(dcm_to_euler(self.C_pn), axis=-1)


def C_en_of(lat: NDArray, lon: NDArray) -> NDArray[np.float64]:
    """ECEF to NED, ``C_en = C_ne^T``, for arrays of latitudes and longitudes (n, 3, 3).

    Not validated (the hot path; :func:`insgnss.earth.C_ne` is the checked one).
    """
    sL, cL, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    out = np.empty(np.shape(lat) + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = -sL * co, -sL * so, cL
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = -so, co, 0.0
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = -cL * co, -cL * so, -sL
    return out


# --- the block kernel ---------------------------------------------------------------------


def _rates(grav: GravityFn | None, Lm: NDArray, lm: NDArray, hm: NDArray, vm: NDArray
           ) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Midpoint quantities of the recurrences: sines/cosines, g_n - (2 w_ie + w_en) x v,
    and the radii ``M + h``, ``(N + h) cos lat``."""
    sL, cL, so, co = np.sin(Lm), np.cos(Lm), np.sin(lm), np.cos(lm)
    w2 = 1.0 - earth.E2 * sL * sL
    n_rad = earth.A / np.sqrt(w2)
    RN = n_rad * (1.0 - earth.E2) / w2 + hm
    RE = n_rad + hm
    RE_cos = RE * cL
    if grav is None:  # the normal field, in the meridian plane (no east component)
        gx, _, gz = earth.gravitation_xyz(RE_cos, _ZERO0, (n_rad * (1.0 - earth.E2) + hm) * sL)
        gx = gx + _W2 * RE_cos
        gN, gE, gD = -sL * gx + cL * gz, 0.0, -cL * gx - sL * gz
    else:
        gN, gE, gD = _gravity_n(grav, sL, cL, so, co, hm)
    # 2 omega_ie + omega_en (Groves eqs. 5.41, 5.44)
    vN, vE, vD = vm[0], vm[1], vm[2]
    wN = 2.0 * _W * cL + vE / RE
    wE = -vN / RN
    wD = -2.0 * _W * sL - vE * sL / RE_cos
    a = np.empty_like(vm)
    np.subtract(gN, wE * vD - wD * vE, out=a[0])
    np.subtract(gE, wD * vN - wN * vD, out=a[1])
    np.subtract(gD, wN * vE - wE * vN, out=a[2])
    return sL, cL, so, co, a, RN, RE_cos


def _shift(x0: ArrayLike, x: NDArray) -> NDArray:
    """The values at the starts of the intervals: ``x0`` then ``x[..., :-1]``."""
    out = np.empty_like(x)
    out[..., 0] = x0
    out[..., 1:] = x[..., :-1]
    return out


def _block(grav: GravityFn | None, L0: float, l0: float, h0: float, v0: NDArray,
           u_e: NDArray, dt: NDArray, a_ref: NDArray
           ) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, int]:
    """Velocity and position recurrences of one block by a fixed-point iteration.

    ``u_e`` (3, m): the corrected specific-force increments resolved in e at each
    interval's middle (``R_3(w dt / 2) C_pe(k-1) dv'``); ``dt`` (m,). The first guess
    holds the position and the non-specific-force acceleration ``a_ref`` of the
    previous block's last interval; each pass evaluates every midpoint term from
    the last iterate and integrates the recurrences afresh (the velocity first,
    then the positions with it). The map contracts by about
    ``max(2 w T, |v| T / R, 2 g T^2 / R)`` per pass over a block of length T.

    Returns lat, lon, h (m,), v (3, m) at the interval ends, the last midpoint
    acceleration (3,) and the number of passes (-1 if not converged).
    """
    # first guess: the velocity with the NED frame and the non-specific-force
    # acceleration of the block's start, the position integrated from it
    s0, c0 = math.sin(L0), math.cos(L0)
    w2 = 1.0 - earth.E2 * s0 * s0
    n_rad = earth.A / math.sqrt(w2)
    trig = np.array([s0, c0, math.sin(l0), math.cos(l0)])
    v = v0[:, None] + np.cumsum(_to_n(trig[0], trig[1], trig[2], trig[3], u_e)
                                + a_ref[:, None] * dt, axis=1)
    vm_dt = 0.5 * (_shift(v0, v) + v) * dt
    elapsed = np.cumsum(dt)
    L = L0 + np.cumsum(vm_dt[0]) / (n_rad * (1.0 - earth.E2) / w2 + h0)
    lam = l0 + np.cumsum(vm_dt[1]) / ((n_rad + h0) * c0)
    h = h0 - np.cumsum(vm_dt[2])
    passes = -1
    a = a_ref[:, None]
    # bound on the contraction of one pass over the block (with a factor 2 of margin):
    # Coriolis 2 w T, transport rate |v| T / R, gravity gradient and frame turn 3 g T^2 / R
    T = float(elapsed[-1])
    kappa = 2.0 * (2.0 * _W * T + 2.0 * float(np.abs(v0).max()) * T / 6.3e6
                   + 3.0 * 9.9 * T * T / 6.3e6)
    for it in range(1, _MAX_PASSES + 1):
        vm = 0.5 * (_shift(v0, v) + v)
        sL, cL, so, co, a, RN, RE_cos = _rates(grav, 0.5 * (_shift(L0, L) + L),
                                               0.5 * (_shift(l0, lam) + lam),
                                               0.5 * (_shift(h0, h) + h), vm)
        v_new = v0[:, None] + np.cumsum(_to_n(sL, cL, so, co, u_e) + a * dt, axis=1)
        vm = 0.5 * (_shift(v0, v_new) + v_new)
        h_new = h0 - np.cumsum(vm[2] * dt)
        L_new = L0 + np.cumsum(vm[0] / RN * dt)
        lam_new = l0 + np.cumsum(vm[1] / RE_cos * dt)
        dv_change = float(np.abs(v_new - v).max())
        dr_change = max(float(np.abs(h_new - h).max()),
                        float(np.abs((L_new - L) * RN).max()),
                        float(np.abs((lam_new - lam) * RE_cos).max()))
        v, h, L, lam = v_new, h_new, L_new, lam_new
        # the error left after this pass is below kappa / (1 - kappa) times its change
        if kappa * dv_change <= _TOL_V and kappa * dr_change <= _TOL_R:
            passes = it
            break
    return L, lam, h, v, a[:, -1], passes


_SOMIGLIANA_K = earth.B * earth.GAMMA_P / (earth.A * earth.GAMMA_E) - 1.0
_M_GEO = earth.OMEGA_IE**2 * earth.A**2 * earth.B / earth.GM  # WGS84 m = w^2 a^2 b / GM


def _initial_acceleration(grav: GravityFn | None, s: NavStateN) -> NDArray:
    """A first guess of the non-specific-force acceleration at a state (first block).

    Only the iteration's starting point: the normal gravity by Somigliana's formula
    with its second-order height terms and the Coriolis and transport terms; the
    iteration itself evaluates the gravitation model.
    """
    sL, cL = math.sin(s.lat), math.cos(s.lat)
    w2 = 1.0 - earth.E2 * sL * sL
    n_rad = earth.A / math.sqrt(w2)
    RN = n_rad * (1.0 - earth.E2) / w2 + s.h
    RE = n_rad + s.h
    # WGS84 normal gravity at height (NIMA TR8350.2 eq. 4-3, second order in h/a) and
    # its north component (Groves 2013 eq. 2.140): within 1e-6 m/s^2 of the J2..J8 field
    g = (earth.GAMMA_E * (1.0 + _SOMIGLIANA_K * sL * sL) / math.sqrt(w2)
         * (1.0 - 2.0 / earth.A * (1.0 + earth.F + _M_GEO - 2.0 * earth.F * sL * sL) * s.h
            + 3.0 * s.h * s.h / (earth.A * earth.A)))
    g_north = -8.08e-9 * s.h * 2.0 * sL * cL
    vN, vE, vD = (float(x) for x in s.v_n)
    wN = 2.0 * _W * cL + vE / RE
    wE = -vN / RN
    wD = -2.0 * _W * sL - vE * sL / (cL * RE)
    return np.array([g_north - (wE * vD - wD * vE), -(wD * vN - wN * vD),
                     g - (wN * vE - wE * vN)])


def _check_state_and_field(state: object, gravitation: object) -> None:
    if not isinstance(state, NavStateN):
        raise TypeError(f"Expected `state` to be a NavStateN, got {type(state).__name__}")
    if gravitation is not None and not callable(gravitation):
        raise TypeError(
            "Expected `gravitation` to be None (the normal field) or a function "
            f"g(r_e (n, 3)) -> (n, 3) [m/s^2], got {type(gravitation).__name__} {gravitation!r}"
        )


def integrate_unchecked(
    state: NavStateN,
    t: NDArray,
    dth: NDArray,
    dv: NDArray,
    dthp: NDArray,
    dvp: NDArray,
    grav: GravityFn | None,
    block_seconds: float = 10.0,
) -> NavSeriesN:
    """:func:`integrate` without input checks (for the filter); ``grav`` as returned by
    :func:`insgnss.strapdown.resolve_gravitation`."""
    n = len(t)
    t_all = np.empty(n + 1)
    t_all[0] = state.t
    t_all[1:] = t
    C_ne0 = C_en_of(np.array(state.lat), np.array(state.lon)).T
    C_pe0 = C_ne0 @ state.C_pn
    if n == 0:
        return NavSeriesN(t_all, np.array([state.lat]), np.array([state.lon]),
                          np.array([state.h]), state.v_n[None], C_pe0[None])
    dt = np.diff(t_all)
    dthT = np.empty((3, n + 1))
    dthT[:, 0] = dthp
    dthT[:, 1:] = dth.T
    dvT = np.empty((3, n + 1))
    dvT[:, 0] = dvp
    dvT[:, 1:] = dv.T
    phi, dvc = coning_sculling(dthT[:, 1:], dvT[:, 1:], dthT[:, :-1], dvT[:, :-1])
    # body attitude chain in the inertial frame i = e at state.t (the e-frame's chain)
    q = np.empty((4, n + 1))
    q[:, 0] = quat_of_dcm(C_pe0)
    q[:, 1:] = quat_from_rotvec(phi)
    q = quat_cumprod(q)
    q /= np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    theta = _W * (t_all - state.t)
    # the corrected velocity increments resolved in e at each interval's middle
    u_e = FrameRotationZ(theta[:-1] + 0.5 * _W * dt).apply(quat_rotate(q[:, :-1], dvc))
    lat = np.empty(n + 1)
    lon = np.empty(n + 1)
    h = np.empty(n + 1)
    v = np.empty((3, n + 1))
    lat[0], lon[0], h[0], v[:, 0] = state.lat, state.lon, state.h, state.v_n
    a_ref = _initial_acceleration(grav, state)
    edges = np.searchsorted(t_all, np.arange(t_all[0], t_all[-1], block_seconds)[1:], "right")
    edges = np.unique(np.concatenate([[0], edges - 1, [n]]))
    for start, stop in zip(edges[:-1], edges[1:], strict=True):
        sl = slice(start, stop)
        L_b, l_b, h_b, v_b, a_ref, passes = _block(
            grav, float(lat[start]), float(lon[start]), float(h[start]), v[:, start],
            u_e[:, sl], dt[sl], a_ref)
        if passes < 0:
            warn(f"strapdown_n.integrate: the fixed point did not converge in the block "
                 f"starting at t = {t_all[start]:.3f} s; reduce `block_seconds`")
        _check_latitude(L_b, "the latitude reached")
        out = slice(start + 1, stop + 1)
        lat[out], lon[out], h[out], v[:, out] = L_b, l_b, h_b, v_b
    # attitude: C_pe(k) = R_3(theta_k) C_pi(k); C_pn(k) = C_en(k) C_pe(k), i.e. the frame
    # rotation Z_k = C_en(k) R_3(w dt) C_ne(k-1) applied interval by interval
    C_pe = turned_dcm(q, FrameRotationZ(theta))
    C_pe[0] = C_pe0
    return NavSeriesN(t_all, lat, lon, h, np.ascontiguousarray(v.T), C_pe)


def integrate(
    state: NavStateN,
    t: ArrayLike,
    dtheta_p: ArrayLike,
    dv_p: ArrayLike,
    dtheta_prev_p: ArrayLike | None = None,
    dv_prev_p: ArrayLike | None = None,
    gravitation: GravityFn | None = None,
    *,
    block_seconds: float = 10.0,
    check_units: bool = True,
    max_rate_radps: float = MAX_RATE_RADPS,
    max_gap_s: float | None = None,
) -> NavSeriesN:
    """Integrate a whole array of IMU increments in the local-level frame (batch API).

    Parameters
    ----------
    state : NavStateN
        Initial state, at ``state.t < t[0]``.
    t : array_like, shape (n,)
        End time of each interval [s], strictly increasing.
    dtheta_p, dv_p : array_like, shape (n, 3)
        Angle [rad] and velocity [m/s] increments, platform axes.
    dtheta_prev_p, dv_prev_p : array_like, shape (3,), optional
        Increments of the interval before ``t[0]`` (coning/sculling memory).
    gravitation : callable, optional
        ``g(r_e (n,3)) -> (n,3)`` gravitation [m/s^2] without centrifugal; default
        the normal field (as :func:`insgnss.strapdown.integrate`).
    block_seconds : float
        Length of the blocks of the fixed-point iteration [s], > 0.
    check_units, max_rate_radps, max_gap_s
        The plausibility checks of :func:`insgnss.strapdown.check_increments`.

    Returns
    -------
    NavSeriesN
        ``n + 1`` states: the initial one, then one at each ``t[k]``.

    Raises
    ------
    ValueError
        Bad shapes, non-finite values, times not increasing, the increment checks,
        and a latitude beyond :data:`MAX_LATITUDE_RAD` reached.
    TypeError
        ``state`` not a NavStateN, ``gravitation`` not callable.

    Examples
    --------
    >>> s0 = NavStateN.from_geodetic(0.0, 0.5, 0.1, 0.0)
    >>> out = integrate(s0, [0.01, 0.02], np.zeros((2, 3)), np.zeros((2, 3)))
    >>> out.v_n.shape
    (3, 3)
    """
    _check_state_and_field(state, gravitation)
    t = increasing_times(t, "t")
    n = len(t)
    dth = as_array(dtheta_p, "dtheta_p", (n, 3))
    dv = as_array(dv_p, "dv_p", (n, 3))
    if n and t[0] <= state.t:
        raise ValueError(f"Expected `t[0]` > state.t = {num(state.t)}, got {num(t[0])}")
    check_increments(state.t, t, dth, dv, max_rate_radps=max_rate_radps, max_gap_s=max_gap_s,
                     check_units=check_units)
    dthp = _ZERO3 if dtheta_prev_p is None else as_array(dtheta_prev_p, "dtheta_prev_p", (3,))
    dvp = _ZERO3 if dv_prev_p is None else as_array(dv_prev_p, "dv_prev_p", (3,))
    positive(block_seconds, "block_seconds")
    return integrate_unchecked(state, t, dth, dv, dthp, dvp, resolve_gravitation(gravitation),
                               float(block_seconds))


def step(
    state: NavStateN,
    t_next: float,
    dtheta_p: ArrayLike,
    dv_p: ArrayLike,
    dtheta_prev_p: ArrayLike | None = None,
    dv_prev_p: ArrayLike | None = None,
    gravitation: GravityFn | None = None,
    *,
    check_units: bool = True,
    max_rate_radps: float = MAX_RATE_RADPS,
    max_gap_s: float | None = None,
) -> NavStateN:
    """Advance the local-level state over one IMU interval (step API).

    The same recurrences as :func:`integrate` (the block kernel on one interval),
    written out for one interval: ``C_pn(k) = Z C_pn(k-1) exp([phi x])`` with the
    frame rotation ``Z = C_en(k) R_3(w dt) C_ne(k-1)``. Parameters as for
    :func:`insgnss.strapdown.step`.

    Returns
    -------
    NavStateN
        State at ``t_next``.

    Examples
    --------
    >>> s0 = NavStateN.from_geodetic(0.0, 0.5, 0.1, 0.0)
    >>> round(step(s0, 0.01, np.zeros(3), np.zeros(3)).t, 3)
    0.01
    """
    _check_state_and_field(state, gravitation)
    t_next = scalar(t_next, "t_next")
    dt = t_next - state.t
    if not dt > 0:
        raise ValueError(f"Expected `t_next` > state.t = {num(state.t)}, got {num(t_next)}")
    dth = as_array(dtheta_p, "dtheta_p", (3,))
    dv = as_array(dv_p, "dv_p", (3,))
    check_increments(state.t, np.array([t_next]), dth[None], dv[None],
                     names=("t_next", "dtheta_p", "dv_p"), max_rate_radps=max_rate_radps,
                     max_gap_s=max_gap_s, check_units=check_units)
    dthp = _ZERO3 if dtheta_prev_p is None else as_array(dtheta_prev_p, "dtheta_prev_p", (3,))
    dvp = _ZERO3 if dv_prev_p is None else as_array(dv_prev_p, "dv_prev_p", (3,))
    grav = resolve_gravitation(gravitation)
    phi, dvc = coning_sculling(dth, dv, dthp, dvp)
    C_ne0 = earth.C_ne(state.lat, state.lon_wrapped)
    u_e = FrameRotationZ(0.5 * _W * dt).apply(C_ne0 @ (state.C_pn @ dvc))
    L, lam, h, v, _, passes = _block(grav, state.lat, state.lon, state.h, state.v_n,
                                     u_e[:, None], np.array([dt]),
                                     _initial_acceleration(grav, state))
    if passes < 0:
        warn("strapdown_n.step: the fixed point did not converge")
    _check_latitude(L, "the latitude reached")
    lat1, lon1 = float(L[0]), float(lam[0])
    Z = (earth.C_ne(lat1, float(np.remainder(lon1 + np.pi, 2 * np.pi) - np.pi)).T
         @ FrameRotationZ(_W * dt).as_matrix() @ C_ne0)
    return NavStateN.unchecked(t_next, lat1, lon1, float(h[0]), v[:, 0],
                               Z @ state.C_pn @ rodrigues(phi))
