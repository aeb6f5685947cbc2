"""Gravity disturbance fields that are exact gradients of a potential.

A simulated gravity disturbance must be *physically consistent*: its three
components must be the gradient of one harmonic potential, otherwise the
horizontal components (deflections of the vertical) and the vertical one tell
different stories and a filter that couples them through the attitude would
be tested against an impossible truth. The sources here are Newtonian bodies;
their attraction is the closed-form gradient of their closed-form potential,
so it is curl-free everywhere and divergence-free outside the bodies.

- :class:`PointMasses`: buried point masses (or spheres, whose outside field
  is the same), ``V = G sum_j m_j / |r - r_j|``, ``a = grad V``.
- :class:`Prisms`: right rectangular prisms of constant density, axis-aligned
  in a local North-East-Down frame (closed form of Nagy, Papp and Benedek
  2000, *J. Geodesy* 74, 552-560, eqs. (7) and (11)).

Each field is a callable ``field(r_e) -> dg_e`` of shape (n, 3) [m/s^2], the
*true minus normal* gravity in ECEF axes, which is what
:meth:`insgnss.sim.trajectory.Trajectory.from_segments` takes as
``gravity_disturbance``. Masses may be negative (density contrasts against
the normal Earth), so a field's mean can be near zero.

Frames: e = ECEF; the prisms' local frame is NED at an origin given in
geodetic coordinates (:func:`insgnss.earth.C_ne`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import earth
from .._validate import as_array, positive

__all__ = [
    "G_NEWTON",
    "DisturbanceField",
    "PointMasses",
    "Prisms",
    "FieldSum",
    "disturbance_ned",
    "random_point_masses",
    "FieldStatistics",
    "field_statistics",
]


#: Newtonian constant of gravitation [m^3 kg^-1 s^-2] (CODATA 2018).
G_NEWTON = 6.67430e-11


_CHUNK = 200_000  # evaluation points per vectorised pass


#: A gravity disturbance field: ``dg_e(r_e (n, 3)) -> (n, 3)``, true minus normal [m/s^2].
DisturbanceField = Callable[[NDArray[np.float64]], NDArray[np.float64]]


def _points(r_e: ArrayLike) -> NDArray[np.float64]:
    r = as_array(r_e, "r_e", (-1, 3))
    if r.shape[0] and np.min(np.linalg.norm(r, axis=1)) < 6.0e6:
        raise ValueError("Expected `r_e` in ECEF metres (|r| > 6000 km)")
    return r


@dataclass(frozen=True)
class PointMasses:
    """A set of point masses: ``V(r) = G sum_j m_j / |r - r_j|``, attraction ``grad V``.

    Parameters
    ----------
    r_e : array_like, shape (m, 3)
        ECEF positions of the masses [m].
    mass : array_like, shape (m,)
        Masses [kg]; negative for a mass deficit (density contrast).

    Examples
    --------
    >>> pm = PointMasses.from_geodetic([0.8], [0.2], [5000.0], [1e14])
    >>> r = earth.geodetic_to_ecef(0.8, 0.2, 0.0)[None]
    >>> down = disturbance_ned(pm, r)[0, 2]  # pulls down, G m / d^2
    >>> round(float(down / 1e-5), 3)  # mGal
    26.697
    """

    r_e: NDArray[np.float64]
    mass: NDArray[np.float64]

    def __post_init__(self) -> None:
        r = as_array(self.r_e, "r_e", (-1, 3))
        m = as_array(self.mass, "mass", (r.shape[0],))
        object.__setattr__(self, "r_e", r)
        object.__setattr__(self, "mass", m)

    @classmethod
    def from_geodetic(
        cls, lat: ArrayLike, lon: ArrayLike, depth_m: ArrayLike, mass_kg: ArrayLike
    ) -> PointMasses:
        """Masses below the ellipsoid: latitude, longitude [rad], depth [m] (> 0 below)."""
        lat = np.atleast_1d(as_array(lat, "lat"))
        lon = np.atleast_1d(as_array(lon, "lon"))
        depth = np.atleast_1d(as_array(depth_m, "depth_m"))
        mass = np.atleast_1d(as_array(mass_kg, "mass_kg"))
        if np.any(np.abs(lat) > np.pi / 2):
            raise ValueError("Expected `lat` in radians (degrees passed?)")
        return cls(earth.geodetic_to_ecef(lat, lon, -depth), mass)

    def _pairs(self, r: NDArray):
        for j in range(len(self.mass)):
            d = r - self.r_e[j]
            yield j, d, np.sqrt(np.einsum("ni,ni->n", d, d))

    def potential(self, r_e: ArrayLike) -> NDArray[np.float64]:
        """Potential ``V`` at ``r_e`` (n, 3) [m^2/s^2], shape (n,)."""
        r = _points(r_e)
        out = np.zeros(len(r))
        for j, _, dist in self._pairs(r):
            out += G_NEWTON * self.mass[j] / dist
        return out

    def attraction(self, r_e: ArrayLike) -> NDArray[np.float64]:
        """``grad V = -G sum m_j (r - r_j) / |r - r_j|^3`` at ``r_e`` (n, 3) [m/s^2], ECEF."""
        r = _points(r_e)
        out = np.zeros_like(r)
        for j, d, dist in self._pairs(r):
            out -= (G_NEWTON * self.mass[j] / dist**3)[:, None] * d
        return out

    def gradient(self, r_e: ArrayLike) -> NDArray[np.float64]:
        """Gravity gradient tensor ``d a / d r`` (n, 3, 3) [1/s^2] (symmetric, trace 0)."""
        r = _points(r_e)
        out = np.zeros((len(r), 3, 3))
        for j, d, dist in self._pairs(r):
            gm = G_NEWTON * self.mass[j]
            out += gm * (3.0 * d[:, :, None] * d[:, None, :] / dist[:, None, None] ** 5
                         - np.eye(3) / dist[:, None, None] ** 3)
        return out

    def __call__(self, r_e: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.attraction(r_e)


def _log_plus(a: NDArray, r: NDArray, rest2: NDArray) -> NDArray:
    """``log(a + r)`` with ``r = sqrt(a^2 + rest2)``, without cancellation for ``a < 0``."""
    return np.where(a >= 0.0, np.log(a + r), np.log(rest2 / (r - a)))


def _prism_kernels(x: NDArray, y: NDArray, z: NDArray):
    """Per-corner terms of the prism potential and of its x, y, z derivatives.

    ``x, y, z``: corner minus observation point, with ``z > 0`` (the body
    below the point in a down-pointing axis). Returns ``F`` (potential kernel)
    and ``dF/dx, dF/dy, dF/dz`` (Nagy et al. 2000, eqs. (7), (11)).
    """
    r = np.sqrt(x * x + y * y + z * z)
    with np.errstate(divide="ignore", invalid="ignore"):
        lx = _log_plus(x, r, y * y + z * z)
        ly = _log_plus(y, r, z * z + x * x)
        lz = _log_plus(z, r, x * x + y * y)
        ax = np.where(x != 0.0, np.arctan(y * z / (x * r)), 0.0)
        ay = np.where(y != 0.0, np.arctan(z * x / (y * r)), 0.0)
        az = np.arctan(x * y / (z * r))
    F = x * y * lz + y * z * lx + z * x * ly - 0.5 * (x * x * ax + y * y * ay + z * z * az)
    Fx = y * lz + z * ly - x * ax
    Fy = z * lx + x * lz - y * ay
    Fz = x * ly + y * lx - z * az
    return F, Fx, Fy, Fz


@dataclass(frozen=True)
class Prisms:
    """Right rectangular prisms of constant density in a local NED frame.

    Each prism spans ``[n1, n2] x [e1, e2] x [d1, d2]`` metres in the NED frame
    at the geodetic ``origin`` (axes of :func:`insgnss.earth.C_ne` there; ``d``
    positive down from the origin's ellipsoid point). The potential is
    ``V = G rho int 1/|r - r'| dV'`` in closed form; the attraction is its
    exact gradient. Valid above the prisms' tops (``d`` of every evaluation
    point smaller than every prism's ``d1``: airborne surveys).

    Parameters
    ----------
    origin : sequence of float
        ``(lat, lon, h)`` of the local frame's origin [rad, rad, m].
    bounds_ned : array_like, shape (m, 6)
        ``(n1, n2, e1, e2, d1, d2)`` of each prism [m], ``n1 < n2`` etc.
    density : array_like, shape (m,)
        Density contrast [kg/m^3] (negative for a deficit).
    """

    origin: tuple[float, float, float]
    bounds_ned: NDArray[np.float64]
    density: NDArray[np.float64]

    def __post_init__(self) -> None:
        o = as_array(self.origin, "origin", (3,))
        if abs(o[0]) > np.pi / 2:
            raise ValueError("Expected `origin` latitude in radians (degrees passed?)")
        b = as_array(self.bounds_ned, "bounds_ned", (-1, 6))
        if np.any(b[:, 1] <= b[:, 0]) or np.any(b[:, 3] <= b[:, 2]) or np.any(b[:, 5] <= b[:, 4]):
            raise ValueError("Expected `bounds_ned` rows (n1, n2, e1, e2, d1, d2) with n1 < n2, "
                             "e1 < e2, d1 < d2")
        rho = as_array(self.density, "density", (b.shape[0],))
        object.__setattr__(self, "origin", tuple(float(v) for v in o))
        object.__setattr__(self, "bounds_ned", b)
        object.__setattr__(self, "density", rho)

    @property
    def _frame(self) -> tuple[NDArray, NDArray]:
        lat, lon, h = self.origin
        return earth.geodetic_to_ecef(lat, lon, h), earth.C_ne(lat, lon)

    def _local(self, r_e: ArrayLike) -> NDArray:
        r0, Cne = self._frame
        p = (_points(r_e) - r0) @ Cne  # NED coordinates, (n, 3)
        if len(p) and np.max(p[:, 2]) >= np.min(self.bounds_ned[:, 4]):
            raise ValueError("Expected evaluation points above the tops of all prisms")
        return p

    def _evaluate(self, p: NDArray) -> tuple[NDArray, NDArray]:
        V = np.zeros(len(p))
        g = np.zeros((len(p), 3))
        for b, rho in zip(self.bounds_ned, self.density, strict=True):
            for i, sx in ((0, -1.0), (1, 1.0)):
                x = b[i] - p[:, 0]
                for j, sy in ((2, -1.0), (3, 1.0)):
                    y = b[j] - p[:, 1]
                    for k, sz in ((4, -1.0), (5, 1.0)):
                        z = b[k] - p[:, 2]
                        F, Fx, Fy, Fz = _prism_kernels(x, y, z)
                        s = G_NEWTON * rho * sx * sy * sz
                        V += s * F
                        # the kernel's arguments are corner minus point: d/dp = -d/dx
                        g[:, 0] -= s * Fx
                        g[:, 1] -= s * Fy
                        g[:, 2] -= s * Fz
        return V, g

    def potential(self, r_e: ArrayLike) -> NDArray[np.float64]:
        """Potential ``V`` at ``r_e`` (n, 3) [m^2/s^2], shape (n,)."""
        return self._evaluate(self._local(r_e))[0]

    def attraction(self, r_e: ArrayLike) -> NDArray[np.float64]:
        """Attraction ``grad V`` at ``r_e`` (n, 3) [m/s^2], ECEF axes."""
        p = self._local(r_e)
        out = np.empty_like(p)
        Cne = self._frame[1]
        for a in range(0, len(p), _CHUNK):
            out[a:a + _CHUNK] = self._evaluate(p[a:a + _CHUNK])[1] @ Cne.T
        return out

    def __call__(self, r_e: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.attraction(r_e)


@dataclass(frozen=True)
class FieldSum:
    """The sum of several fields (each a callable ``r_e -> (n, 3)``)."""

    parts: tuple[PointMasses | Prisms, ...]

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError("Expected `parts` to hold at least one field, got none")
        for j, p in enumerate(self.parts):
            if not isinstance(p, (PointMasses, Prisms)):
                raise TypeError(f"Expected `parts[{j}]` to be PointMasses or Prisms, "
                                f"got {type(p).__name__}")

    def potential(self, r_e: ArrayLike) -> NDArray[np.float64]:
        out = self.parts[0].potential(r_e)
        for p in self.parts[1:]:
            out = out + p.potential(r_e)
        return out

    def attraction(self, r_e: ArrayLike) -> NDArray[np.float64]:
        out = self.parts[0].attraction(r_e)
        for p in self.parts[1:]:
            out = out + p.attraction(r_e)
        return out

    def __call__(self, r_e: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.attraction(r_e)


def disturbance_ned(field: DisturbanceField, r_e: ArrayLike) -> NDArray[np.float64]:
    """A field's disturbance in local NED at ``r_e`` (n, 3): north, east, down [m/s^2].

    The down component is positive where true gravity pulls harder than normal
    gravity; the deflections of the vertical are ``xi = -north / gamma``,
    ``eta = -east / gamma``.
    """
    r = _points(r_e)
    g = earth.ecef_to_geodetic(r)
    Cne = earth.C_ne(g.lat, g.lon)
    return np.einsum("nji,nj->ni", Cne, field(r))


def random_point_masses(
    lat0: float,
    lon0: float,
    *,
    extent_m: float = 60e3,
    n: int = 60,
    depth_range_m: Sequence[float] = (0.5e3, 12e3),
    rms_mgal: float = 20.0,
    height_m: float = 2500.0,
    rng: np.random.Generator | int | None = None,
) -> PointMasses:
    """Random point masses under a square survey area, scaled to an RMS at flight height.

    ``n`` masses at uniform random north/east offsets within ``+-extent_m / 2``
    (plus a 30 % margin, so the area's edges see sources outside too) and
    log-uniform depths in ``depth_range_m``, with random signs. The masses are
    then scaled so that the down component of the disturbance, with its mean
    over the area removed, has the RMS ``rms_mgal`` on a 41 x 41 grid at
    ``height_m``. A source at depth ``d`` seen from height ``h`` gives an
    anomaly of half-width ``~0.77 (d + h)``: the defaults give half-widths of
    about 2 to 11 km at 2.5 km flight height (and shorter ones on the ground;
    upward continuation damps a wavelength ``L`` by ``exp(-2 pi h / L)``).

    Parameters
    ----------
    lat0, lon0 : float
        Centre of the area [rad].
    extent_m : float
        Side of the square area [m].
    n : int
        Number of masses.
    depth_range_m : (float, float)
        Depth range [m] below the ellipsoid.
    rms_mgal : float
        Target RMS of the down component [mGal].
    height_m : float
        Flight height of the scaling grid [m].
    rng : numpy.random.Generator or int or None

    Returns
    -------
    PointMasses
    """
    positive(extent_m, "extent_m")
    positive(rms_mgal, "rms_mgal")
    d0, d1 = (float(v) for v in depth_range_m)
    if not 0.0 < d0 <= d1:
        raise ValueError(f"Expected 0 < depth_range_m[0] <= depth_range_m[1], got {depth_range_m}")
    if n < 1:
        raise ValueError(f"Expected `n` >= 1, got {n!r}")
    rng = np.random.default_rng(rng)
    half = 0.65 * extent_m
    north = rng.uniform(-half, half, n)
    east = rng.uniform(-half, half, n)
    depth = np.exp(rng.uniform(np.log(d0), np.log(d1), n))
    sign = rng.choice([-1.0, 1.0], n)
    # unit masses scaled so that each gives ~1 at its own distance; then scale globally
    mass = sign * depth**2 * rng.uniform(0.5, 1.5, n)
    lat, lon = earth.offset_latlon(lat0, lon0, north, east)
    pm = PointMasses.from_geodetic(lat, lon, depth, mass)
    grid = np.linspace(-extent_m / 2, extent_m / 2, 41)
    gn, ge = np.meshgrid(grid, grid, indexing="ij")
    glat, glon = earth.offset_latlon(lat0, lon0, gn.ravel(), ge.ravel())
    r = earth.geodetic_to_ecef(glat, glon, np.full(glat.shape, float(height_m)))
    down = disturbance_ned(pm, r)[:, 2]
    scale = rms_mgal * 1e-5 / np.std(down)
    return PointMasses(pm.r_e, pm.mass * scale)


class FieldStatistics(NamedTuple):
    """Statistics of a disturbance field at flight height (the basis of the GM model).

    Attributes
    ----------
    sigma_down, sigma_north, sigma_east : float
        Standard deviations of the components about their means [m/s^2].
    mean_down : float
        Mean of the down component [m/s^2].
    corr_distance_m : float
        Distance at which the along-line autocorrelation of the down component
        falls to 1/e (the correlation distance of an exponential covariance).
    lags_m : ndarray
        Lags of the empirical autocorrelation [m].
    autocorrelation : ndarray
        The empirical autocorrelation of the down component at ``lags_m``.
    """

    sigma_down: float
    sigma_north: float
    sigma_east: float
    mean_down: float
    corr_distance_m: float
    lags_m: NDArray[np.float64]
    autocorrelation: NDArray[np.float64]


def field_statistics(
    field: DisturbanceField,
    lat0: float,
    lon0: float,
    *,
    extent_m: float = 60e3,
    height_m: float = 2500.0,
    spacing_m: float = 250.0,
) -> FieldStatistics:
    """Standard deviations and correlation distance of a field on a grid at flight height.

    The field is sampled on a square grid of side ``extent_m`` centred on
    ``(lat0, lon0)`` at ``height_m``. The autocorrelation of the down
    component (means removed) is averaged along the north and the east grid
    lines; its first fall below ``1/e`` is the correlation distance of the
    first-order Gauss-Markov model (``exp(-d / D)`` covariance) that
    :func:`insgnss.sim.airborne.gravity_spec_from_field` makes of it.

    Examples
    --------
    >>> pm = random_point_masses(0.83, 0.2, rng=0)
    >>> st = field_statistics(pm, 0.83, 0.2, spacing_m=1000.0)
    >>> round(st.sigma_down / 1e-5)  # mGal
    20
    """
    positive(extent_m, "extent_m")
    positive(spacing_m, "spacing_m")
    m = int(round(extent_m / spacing_m)) + 1
    grid = np.linspace(-extent_m / 2, extent_m / 2, m)
    gn, ge = np.meshgrid(grid, grid, indexing="ij")
    lat, lon = earth.offset_latlon(lat0, lon0, gn.ravel(), ge.ravel())
    r = earth.geodetic_to_ecef(lat, lon, np.full(lat.shape, float(height_m)))
    ned = disturbance_ned(field, r).reshape(m, m, 3)
    down = ned[..., 2] - ned[..., 2].mean()
    max_lag = m // 2
    ac = np.empty(max_lag)
    var = np.mean(down**2)
    for k in range(max_lag):
        a = np.mean(down[k:, :] * down[: m - k, :])  # along north lines
        b = np.mean(down[:, k:] * down[:, : m - k])  # along east lines
        ac[k] = 0.5 * (a + b) / var
    lags = np.arange(max_lag) * (grid[1] - grid[0])
    below = np.flatnonzero(ac < np.exp(-1.0))
    if len(below) == 0:
        corr = float(lags[-1])
    else:
        k = int(below[0])
        # linear interpolation of the 1/e crossing
        f = (ac[k - 1] - np.exp(-1.0)) / (ac[k - 1] - ac[k])
        corr = float(lags[k - 1] + f * (lags[k] - lags[k - 1]))
    return FieldStatistics(
        sigma_down=float(np.std(ned[..., 2])),
        sigma_north=float(np.std(ned[..., 0])),
        sigma_east=float(np.std(ned[..., 1])),
        mean_down=float(np.mean(ned[..., 2])),
        corr_distance_m=corr,
        lags_m=lags,
        autocorrelation=ac,
    )
