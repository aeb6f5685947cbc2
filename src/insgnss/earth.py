"""The Earth: WGS84 constants, geodetic <-> ECEF, the NED frame, normal gravity.

Normal gravity is computed from the closed series of the normal ellipsoid's
gravitational potential in zonal harmonics J2..J8 (Heiskanen & Moritz 1967,
eq. 2-92; Hofmann-Wellenhof & Moritz 2006, eq. 2-165); the first omitted term,
J10 = 1.2e-14, contributes below 1.5e-12 m/s^2 (1.5e-7 mGal) outside the ellipsoid.
Its gradient tensor ``Gamma_e`` is the
complex-step derivative of the same function, exact to float precision.

Conventions: ``gravitation_e`` is the attraction of the masses alone (the
``g-bar`` of Jekeli), ``gravity_e`` adds the centrifugal acceleration
``-Omega Omega r``. The gradient that enters eq. (6.1) of the seed,
``-(Omega Omega - Gamma)``, is that of *gravitation*: ``gravitation_gradient_e``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import R_MIN_M, angle, as_array, ecef_position, num
from .attitude import skew

# WGS84 defining constants (NIMA TR8350.2, 3rd ed., table 3.1)
A = 6378137.0  #: semi-major axis [m]
F_INV = 298.257223563
F = 1.0 / F_INV  #: flattening
GM = 3.986004418e14  #: geocentric gravitational constant [m^3/s^2]
OMEGA_IE = 7.292115e-5  #: Earth rotation rate [rad/s]
B = A * (1.0 - F)  #: semi-minor axis [m]
E2 = F * (2.0 - F)  #: first eccentricity squared
EP2 = E2 / (1.0 - E2)  #: second eccentricity squared

# Derived normal-gravity constants (TR8350.2 table 3.4 for the check values)
_E_LIN = np.sqrt(A * A - B * B)  # linear eccentricity
_M = OMEGA_IE**2 * A**2 * B / GM
GAMMA_E = 9.7803253359  #: normal gravity at the equator [m/s^2]
GAMMA_P = 9.8321849378  #: normal gravity at the poles [m/s^2]

OMEGA_IE_E = np.array([0.0, 0.0, OMEGA_IE])  #: Earth rotation vector in e [rad/s]


def _j2_from_constants() -> float:
    # Dynamic form factor from the defining constants (H&M 2-90, 2-61)
    ep = _E_LIN / B
    q0 = 0.5 * ((1.0 + 3.0 / ep**2) * np.arctan(ep) - 3.0 / ep)
    return E2 / 3.0 * (1.0 - 2.0 / 15.0 * _M * ep / q0)


J2 = _j2_from_constants()  #: 1.08262998905e-3


def _j2n(n: int) -> float:
    """Zonal coefficient J_{2n} of the normal ellipsoid (H&M eq. 2-92)."""
    return (-1) ** (n + 1) * 3.0 * E2**n / ((2 * n + 1) * (2 * n + 3)) * (
        1.0 - n + 5.0 * n * J2 / E2
    )


_NMAX = 4  # J2 .. J8; J10 = 1.2e-14 contributes below 1.5e-12 m/s^2 (1.5e-7 mGal)
_JN = {2 * n: _j2n(n) for n in range(1, _NMAX + 1)}

OMEGA_IE_SKEW = skew(OMEGA_IE_E)  #: [omega_ie^e x], the skew matrix Omega_ie^e


class Geodetic(NamedTuple):
    """Geodetic coordinates on the WGS84 ellipsoid (radians, metres)."""

    lat: NDArray[np.float64]
    lon: NDArray[np.float64]
    h: NDArray[np.float64]


def _check_lat(lat: NDArray[np.float64]) -> None:
    if np.any(np.abs(lat) > np.pi / 2 + 1e-12):
        bad = lat[np.abs(lat) > np.pi / 2 + 1e-12].ravel()[0]
        hint = " (degrees passed where radians are expected?)" if abs(bad) <= 90 else ""
        raise ValueError(f"Expected `lat` in [-pi/2, pi/2] rad, got {num(bad)}{hint}")


def geodetic_to_ecef(lat: ArrayLike, lon: ArrayLike, h: ArrayLike) -> NDArray[np.float64]:
    """Geodetic latitude, longitude [rad] and ellipsoidal height [m] to ECEF.

    Parameters
    ----------
    lat, lon : array_like
        Geodetic latitude in [-pi/2, pi/2] and longitude in [-2 pi, 2 pi] [rad],
        broadcastable.
    h : array_like
        Height above the WGS84 ellipsoid [m]; the point must stay at least
        6000 km from the Earth's centre (``h`` above about -357 km at the poles,
        -378 km at the equator), as :func:`ecef_to_geodetic` requires.

    Returns
    -------
    r_e : ndarray, shape (..., 3)
        ECEF position [m].

    Raises
    ------
    ValueError
        Non-finite input, a latitude or longitude beyond its range (degrees
        passed?), a height below the limit above (a depth with the wrong sign?).
    TypeError
        Text instead of numbers.

    Examples
    --------
    >>> geodetic_to_ecef(0.0, 0.0, 0.0)
    array([6378137.,       0.,       0.])
    """
    lat = as_array(lat, "lat")
    lon = angle(lon, "lon")
    h = as_array(h, "h")
    _check_lat(lat)
    sl, cl = np.sin(lat), np.cos(lat)
    n = A / np.sqrt(1.0 - E2 * sl * sl)
    x = (n + h) * cl * np.cos(lon)
    y = (n + h) * cl * np.sin(lon)
    z = (n * (1.0 - E2) + h) * sl
    r = np.stack(np.broadcast_arrays(x, y, z), axis=-1)
    rr = np.einsum("...i,...i->...", r, r)
    if np.any(rr < R_MIN_M * R_MIN_M):
        k = np.unravel_index(np.argmin(rr), rr.shape)
        bad = float(np.broadcast_to(h, rr.shape)[k])
        raise ValueError(
            f"Expected `h` to keep the point at least {R_MIN_M:.4g} m from the Earth's "
            f"centre, got h = {bad:.4g} m, {float(np.sqrt(rr[k])):.4g} m from it "
            "(a depth with the wrong sign, or km passed as m?)"
        )
    return r


def ecef_to_geodetic(r_e: ArrayLike) -> Geodetic:
    """ECEF position to geodetic latitude, longitude [rad] and height [m].

    Bowring's iteration on the parametric latitude (three passes; converged
    to below 1e-15 rad for heights between -1e4 m and 1e7 m), height by the
    formula that stays exact at the poles.

    Parameters
    ----------
    r_e : array_like, shape (..., 3)
        ECEF position [m], at least 6000 km from the Earth's centre.

    Returns
    -------
    Geodetic
        ``lat``, ``lon`` [rad], ``h`` [m], each of shape (...).

    Raises
    ------
    ValueError
        Non-finite input, or a position closer than 6000 km to the centre (the
        centre itself, positions in km).
    """
    r = ecef_position(r_e, "r_e")
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    beta = np.arctan2(z, (1.0 - F) * p)
    for _ in range(3):
        sb, cb = np.sin(beta), np.cos(beta)
        lat = np.arctan2(z + EP2 * B * sb**3, p - E2 * A * cb**3)
        beta = np.arctan2((1.0 - F) * np.sin(lat), np.cos(lat))
    sl = np.sin(lat)
    h = p * np.cos(lat) + z * sl - A * np.sqrt(1.0 - E2 * sl * sl)
    return Geodetic(lat, lon, h)


def C_ne(lat: ArrayLike, lon: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix from local NED (n) to ECEF (e): ``v_e = C_ne @ v_n``.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    lat = as_array(lat, "lat")
    lon = angle(lon, "lon")
    _check_lat(lat)
    lat, lon = np.broadcast_arrays(lat, lon)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    out = np.empty(lat.shape + (3, 3))
    out[..., 0, 0] = -sl * co
    out[..., 0, 1] = -so
    out[..., 0, 2] = -cl * co
    out[..., 1, 0] = -sl * so
    out[..., 1, 1] = co
    out[..., 1, 2] = -cl * so
    out[..., 2, 0] = cl
    out[..., 2, 1] = 0.0
    out[..., 2, 2] = -sl
    return out


def radii(lat: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Meridian radius M and prime-vertical radius N [m] at geodetic latitude [rad]."""
    lat = as_array(lat, "lat")
    _check_lat(lat)
    w2 = 1.0 - E2 * np.sin(lat) ** 2
    n = A / np.sqrt(w2)
    return n * (1.0 - E2) / w2, n


def _zonal_coefficients() -> tuple[NDArray, NDArray]:
    """Coefficients of the zonal sums as polynomials in t = (a/r)^2 and w = (z/r)^2.

    With P_2n(u) = sum_k p_nk w^k and P_2n'(u) = u sum_k q_nk w^k, the sums
    ``A(t, w) = sum_n J_2n t^n [(2n+1) P_2n + w Q_n]`` and
    ``Bq(t, w) = sum_n J_2n t^n Q_n`` give (see :func:`gravitation_xyz`)
    ``g = -GM/r^3 [(1 - A) x, (1 - A) y, (1 - A + Bq) z]``.
    Returned as ``alpha[k, n-1]``, ``beta[k, n-1]``: the coefficient of ``w^k t^n``.
    """
    from numpy.polynomial import legendre, polynomial

    a = np.zeros((_NMAX + 1, _NMAX))
    b = np.zeros((_NMAX + 1, _NMAX))
    for n in range(1, _NMAX + 1):
        c_u = legendre.leg2poly([0.0] * (2 * n) + [1.0])  # P_2n in powers of u
        d_u = polynomial.polyder(c_u)  # odd powers of u
        p_w = c_u[0::2]  # P_2n as a polynomial in w
        q_w = d_u[1::2]  # P_2n' / u as a polynomial in w
        jn = _JN[2 * n]
        a[: len(p_w), n - 1] += jn * (2 * n + 1) * p_w
        a[1 : len(q_w) + 1, n - 1] += jn * q_w
        b[: len(q_w), n - 1] = jn * q_w
    return a, b


_ALPHA, _BETA = _zonal_coefficients()


def _horner_plan(co: NDArray) -> tuple[tuple[float, ...], ...]:
    """Per power of t (highest first), the w-polynomial coefficients (highest first)."""
    plan = []
    for n in range(co.shape[1] - 1, -1, -1):
        col = co[:, n]
        nz = np.nonzero(col)[0]
        kmax = int(nz.max()) if nz.size else 0
        plan.append(tuple(float(c) for c in col[kmax::-1]))
    return tuple(plan)


def _horner2(plan: tuple[tuple[float, ...], ...], t: NDArray, w: NDArray) -> NDArray:
    """sum_{k,n} co[k, n-1] w^k t^n by nested Horner (t outer), from :func:`_horner_plan`."""
    acc = None
    for coeffs in plan:
        pk = coeffs[0] * w + coeffs[1] if len(coeffs) > 1 else coeffs[0] + 0.0 * w
        for c in coeffs[2:]:
            pk = pk * w + c
        acc = pk if acc is None else acc * t + pk
    return acc * t


_PLAN_A, _PLAN_B = _horner_plan(_ALPHA), _horner_plan(_BETA)


def gravitation_xyz(x: NDArray, y: NDArray, z: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Normal gravitation, the gradient of V = GM/r [1 - sum_n J_2n (a/r)^2n P_2n(z/r)].

    With u = z/r and d u / d x_i = (delta_i3 - u x_i / r) / r::

        dV/dx_i = -GM/r^3 [1 - sum J_n (n+1) (a/r)^n P_n - u sum J_n (a/r)^n P_n'] x_i
                  - GM/r^2 [sum J_n (a/r)^n P_n'] delta_i3

    evaluated as bivariate polynomials in t = (a/r)^2 and w = u^2. Works on real and
    complex arrays (the latter for the complex-step gradient).
    """
    rr2 = x * x + y * y + z * z
    w = z * z / rr2
    t = (A * A) / rr2
    a_sum = _horner2(_PLAN_A, t, w)
    b_sum = _horner2(_PLAN_B, t, w)
    gm_r3 = -GM / (rr2 * np.sqrt(rr2))
    c = gm_r3 * (1.0 - a_sum)
    return c * x, c * y, (c + gm_r3 * b_sum) * z


def _gravitation(r: NDArray) -> NDArray:
    """:func:`gravitation_xyz` on arrays of shape (..., 3)."""
    gx, gy, gz = gravitation_xyz(r[..., 0], r[..., 1], r[..., 2])
    return np.stack([gx, gy, gz], axis=-1)


def gravitation_e(r_e: ArrayLike) -> NDArray[np.float64]:
    """Normal gravitation (attraction only) in e at ECEF position ``r_e`` [m/s^2].

    Parameters
    ----------
    r_e : array_like, shape (..., 3)
        ECEF position [m], at least 6000 km from the Earth's centre (the series
        holds outside the masses; the centre is a singularity).

    Returns
    -------
    ndarray, shape (..., 3)
    """
    return _gravitation(ecef_position(r_e, "r_e"))


def centrifugal_e(r_e: ArrayLike) -> NDArray[np.float64]:
    """Centrifugal acceleration ``-Omega Omega r_e`` [m/s^2]."""
    r = as_array(r_e, "r_e", (-1, 3))
    out = np.zeros_like(r)
    out[..., 0] = OMEGA_IE**2 * r[..., 0]
    out[..., 1] = OMEGA_IE**2 * r[..., 1]
    return out


def gravity_e(r_e: ArrayLike) -> NDArray[np.float64]:
    """Normal gravity (gravitation plus centrifugal) in e [m/s^2].

    ``r_e`` [m], shape (..., 3), at least 6000 km from the Earth's centre
    (``ValueError`` otherwise, e.g. for positions in km).

    Examples
    --------
    >>> g = gravity_e(geodetic_to_ecef(0.0, 0.0, 0.0))
    >>> round(float(np.linalg.norm(g)), 7)
    9.7803253
    """
    r = ecef_position(r_e, "r_e")
    return _gravitation(r) + centrifugal_e(r)


def gravitation_gradient_e(r_e: ArrayLike) -> NDArray[np.float64]:
    """Gradient tensor ``Gamma_e = d gravitation_e / d r_e`` [1/s^2].

    Complex-step derivative of :func:`gravitation_e` (step 1e-20 m relative, so
    no cancellation: exact to float precision). This is the ``Gamma^e`` of
    eq. (6.1); the gradient of *gravity* is ``Gamma_e - Omega Omega``.
    ``r_e`` [m], shape (..., 3), at least 6000 km from the Earth's centre.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``out[..., i, j] = d g_i / d r_j`` (symmetric).
    """
    r = ecef_position(r_e, "r_e")
    h = 1e-20 * A
    # the three complex-step directions in one evaluation: (3, ..., 3)
    rc = np.broadcast_to(r, (3,) + r.shape).astype(np.complex128)
    for j in range(3):
        rc[j, ..., j] += 1j * h
    g = _gravitation(rc).imag / h  # g[j, ..., i] = d g_i / d r_j
    return np.moveaxis(g, 0, -1)


def gravity_gradient_e(r_e: ArrayLike) -> NDArray[np.float64]:
    """Gradient of normal *gravity* (with centrifugal): ``Gamma_e - Omega Omega``."""
    return gravitation_gradient_e(r_e) - OMEGA_IE_SKEW @ OMEGA_IE_SKEW


def somigliana(lat: ArrayLike) -> NDArray[np.float64]:
    """Normal gravity magnitude on the ellipsoid, Somigliana's closed formula [m/s^2]."""
    lat = as_array(lat, "lat")
    _check_lat(lat)
    k = B * GAMMA_P / (A * GAMMA_E) - 1.0
    s2 = np.sin(lat) ** 2
    return GAMMA_E * (1.0 + k * s2) / np.sqrt(1.0 - E2 * s2)


def offset_latlon(
    lat0: float, lon0: float, north_m: ArrayLike, east_m: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Latitude and longitude [rad] at north/east offsets [m] from ``(lat0, lon0)``.

    First order in the offsets, with the meridian and prime-vertical radii of
    :func:`radii` at ``lat0`` (good to metres over tens of kilometres).
    """
    M, N = radii(lat0)
    return (lat0 + np.asarray(north_m, dtype=float) / M,
            lon0 + np.asarray(east_m, dtype=float) / (N * np.cos(lat0)))
