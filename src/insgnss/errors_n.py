"""Linear error dynamics of the local-level (NED) strapdown: the phi-angle model.

The n-frame counterpart of :mod:`insgnss.errors`, for the mechanisation of
:mod:`insgnss.strapdown_n`, with the same sensor and gravity blocks, the same
discretisation (:func:`insgnss.errors.discretize`, series of order 5, midpoint
``F`` per sub-interval, composed by :func:`insgnss.errors.propagate`) and the
linear map to the e-frame psi-angle error state through which every measurement
of :mod:`insgnss.measurements` serves both frames. ``docs/nframe.md`` derives
every block.

Conventions (computed minus true, as in the e-frame)::

    dr_n  = C_en (r_e(computed) - r_e(true))             NED position error [m]
    dv_n  = v_n(computed) - v_n(true)                    [m/s]
    C_pn(computed) = (I - [phi_n x]) C_pn(true)          phi-angle [rad]
    da_p, dw_p, da0_p, dw0_p                             as in insgnss.errors
    dg_n  = g_n(model) - g_n(true)                       [m/s^2]

The position error is kept in NED metres, not as latitude/longitude/height
errors: the three components have one unit and one scale (a covariance of
metres squared is as well conditioned as the e-frame's), the longitude error
does not blow up as ``1 / cos(lat)`` towards the poles, the GNSS and
lever-arm Jacobians are those of metres, and the map to ``dx_e`` is one
rotation. Curvilinear errors (Groves eq. 14.63's ``dL, dlambda, dh``) are
``dL = dr_N / (M + h)``, ``dlambda = dr_E / ((N + h) cos L)``, ``dh = -dr_D``.

Error dynamics (Groves 2013, sec. 14.2.4, eqs. 14.64 and 14.67 for attitude and
velocity, rewritten for this attitude sign (``phi = -delta psi`` of Groves) and
for the NED-metre position; eq. 14.63's position rows replaced by their metre
form)::

    dr_n'  = -([omega_en x] + [v_n x] Theta) dr_n + dv_n
    dv_n'  = (G_n + [v_n x] (2 W_ie + W_en)) dr_n
             - ([(2 omega_ie + omega_en) x] - [v_n x] Theta) dv_n
             + [a_n x] phi_n + C_pn (da_p + da0_p) + dg_n + C_pn w_a
    phi_n' = (W_ie + W_en) dr_n + Theta dv_n - [omega_in x] phi_n
             - C_pn (dw_p + dw0_p) - C_pn w_w

with ``a_n = C_pn f_p``; ``Theta = d omega_en / d v_n`` =
``[[0, 1/(N+h), 0], [-1/(M+h), 0, 0], [0, -tan L/(N+h), 0]]``, which is also the
turn of the NED frame per metre of position error (``theta = Theta dr_n``);
``W_ie = d omega_ie_n / d dr_n`` and ``W_en = d omega_en_n / d dr_n`` (velocity
held) through ``dL = dr_N / (M + h)`` and ``dh = -dr_D``, the radii's own
latitude dependence included; and the gravity's change with the position,
*resolved in the computed frame*,
``G_n = C_en (Gamma_e - Omega Omega) C_ne + [g_n x] Theta`` (its horizontal part
nearly cancels; the vertical is ``2 g / r``). The sensor and gravity blocks are
those of :mod:`insgnss.errors` (first-order Gauss-Markov, ``-beta``, random walk
for ``tau = inf``, turn-on constants with ``F = 0``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import earth
from ._validate import as_array
from .attitude import rodrigues
from .errors import (
    Discrete,
    GravitySpec,
    NoiseInput,
    StateLayout,
    gravity_gradient_unchecked,
    propagate,
    series_transition,
    with_turn_on,
)
from .imu import ImuSpec
from .strapdown import NavSeries, NavState
from .strapdown_n import NavStateN

__all__ = [
    "N_BLOCKS",
    "E_NAMES",
    "NAV15_N",
    "GRAV18_N",
    "NAV21_N",
    "is_n_layout",
    "nav_blocks",
    "e_equivalent",
    "n_equivalent",
    "Theta",
    "F_matrix_n",
    "noise_input_n",
    "transition_n",
    "transition_n_unchecked",
    "transition_from_e",
    "e_from_n",
    "n_from_e",
    "covariance_e_from_n",
    "nav_map",
    "jacobian_n",
    "ned_sigmas",
    "inject_error_n",
    "correct_state_n",
    "correct_nav_n",
]

_I3 = np.eye(3)
_W = earth.OMEGA_IE
_SOMIGLIANA_K = earth.B * earth.GAMMA_P / (earth.A * earth.GAMMA_E) - 1.0
_G_THETA = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # [e_D x]

#: The n-frame navigation and gravity blocks, with their sizes.
N_BLOCKS: Mapping[str, int] = MappingProxyType({"dr_n": 3, "dv_n": 3, "phi_n": 3, "dg_n": 3})
#: Each n-frame block and the e-frame block it maps to (:func:`e_from_n`).
E_NAMES: Mapping[str, str] = MappingProxyType(
    {"dr_n": "dx_e", "dv_n": "dv_e", "phi_n": "psi_e", "dg_n": "dg_e"}
)
_N_NAMES = {e: n for n, e in E_NAMES.items()}

#: The 15-state n-frame layout: NED position, velocity, phi-angle, sensor errors.
NAV15_N = StateLayout((("dr_n", 3), ("dv_n", 3), ("phi_n", 3), ("da_p", 3), ("dw_p", 3)))
#: NAV15_N plus the gravity-model error ``dg_n`` (18 states).
GRAV18_N = NAV15_N.extended("dg_n", 3)
#: NAV15_N with turn-on bias states (21 states).
NAV21_N = with_turn_on(NAV15_N)


def is_n_layout(layout: StateLayout) -> bool:
    """Whether ``layout`` is an n-frame layout (it has ``phi_n`` or ``dr_n``).

    Examples
    --------
    >>> is_n_layout(NAV15_N), is_n_layout(e_equivalent(NAV15_N))
    (True, False)
    """
    return "phi_n" in layout or "dr_n" in layout


def nav_blocks(layout: StateLayout) -> tuple[str, str, str]:
    """The position, velocity and attitude block names of a layout of either frame.

    Examples
    --------
    >>> nav_blocks(NAV15_N)
    ('dr_n', 'dv_n', 'phi_n')
    """
    return ("dr_n", "dv_n", "phi_n") if is_n_layout(layout) else ("dx_e", "dv_e", "psi_e")


def e_equivalent(layout: StateLayout) -> StateLayout:
    """The e-frame layout with the same positions: ``dr_n -> dx_e``, ``phi_n -> psi_e``, ...

    The measurements of :mod:`insgnss.measurements` build ``H`` on this layout;
    ``H_n = H_e e_from_n(...)`` (:func:`jacobian_n`).

    Examples
    --------
    >>> e_equivalent(GRAV18_N).names
    ('dx_e', 'dv_e', 'psi_e', 'da_p', 'dw_p', 'dg_e')
    """
    return StateLayout(tuple((E_NAMES.get(n, n), s) for n, s in layout.blocks))


def n_equivalent(layout: StateLayout) -> StateLayout:
    """The n-frame layout with the same positions as an e-frame one (inverse of the above).

    Examples
    --------
    >>> from insgnss.errors import NAV21
    >>> n_equivalent(NAV21) == NAV21_N
    True
    """
    return StateLayout(tuple((_N_NAMES.get(n, n), s) for n, s in layout.blocks))


# --- geometry ---------------------------------------------------------------------------


def _radii(sL: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Meridian and prime-vertical radii M, N and their latitude derivatives."""
    w2 = 1.0 - earth.E2 * sL * sL
    N = earth.A / np.sqrt(w2)
    M = N * (1.0 - earth.E2) / w2
    cL_sL = sL * np.sqrt(1.0 - sL * sL)  # sin L cos L (cos L >= 0)
    dN = N * earth.E2 * cL_sL / w2
    dM = 3.0 * M * earth.E2 * cL_sL / w2
    return M, N, dM, dN


def Theta(lat: ArrayLike, h: ArrayLike) -> NDArray[np.float64]:
    """``Theta = d omega_en_n / d v_n``, the NED frame's turn per metre of position error.

    Parameters
    ----------
    lat : array_like
        Geodetic latitude [rad].
    h : array_like
        Ellipsoidal height [m].

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``[[0, 1/(N+h), 0], [-1/(M+h), 0, 0], [0, -tan(lat)/(N+h), 0]]`` [1/m].

    Examples
    --------
    >>> round(float(Theta(0.0, 0.0)[0, 1] * earth.A), 12)
    1.0
    """
    lat_a = np.asarray(lat, dtype=float)
    h_a = np.asarray(h, dtype=float)
    return _theta(np.sin(lat_a), np.cos(lat_a), h_a)


def _theta(sL: NDArray, cL: NDArray, h: NDArray, radii: tuple[NDArray, NDArray] | None = None
           ) -> NDArray:
    M, N = _radii(sL)[:2] if radii is None else radii
    sL, cL, h, M, N = np.broadcast_arrays(sL, cL, h, M, N)
    out = np.zeros(sL.shape + (3, 3))
    out[..., 0, 1] = 1.0 / (N + h)
    out[..., 1, 0] = -1.0 / (M + h)
    out[..., 2, 1] = -sL / (cL * (N + h))
    return out


def _skew(v: NDArray) -> NDArray:
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _C_ne(sL: NDArray, cL: NDArray, so: NDArray, co: NDArray) -> NDArray:
    out = np.empty(np.broadcast_shapes(sL.shape, so.shape) + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = -sL * co, -so, -cL * co
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = -sL * so, co, -cL * so
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = cL, 0.0, -sL
    return out


def _gravity_gradient_n(sL: NDArray, cL: NDArray, h: NDArray, N: NDArray | None = None
                        ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """``C_en (Gamma_e - Omega Omega) C_ne`` of the normal field, its non-zero elements
    ``(NN, ND, DD, EE)`` (the tensor is symmetric; NE and ED vanish).

    The field is symmetric about z, so the tensor is evaluated at longitude 0, where
    ``Gamma_e = [[a, 0, b], [0, d, 0], [b, 0, c]]`` and the north and down axes are
    ``(-sin L, 0, cos L)`` and ``(-cos L, 0, -sin L)``.
    """
    if N is None:
        N = _radii(sL)[1]
    r_e = np.zeros(sL.shape + (3,))
    r_e[..., 0] = (N + h) * cL
    r_e[..., 2] = (N * (1.0 - earth.E2) + h) * sL
    G = gravity_gradient_unchecked(r_e)
    a, b, c, d = G[..., 0, 0], G[..., 0, 2], G[..., 2, 2], G[..., 1, 1]
    s2, c2, sc = sL * sL, cL * cL, sL * cL
    return (s2 * a - 2.0 * sc * b + c2 * c, sc * (a - c) + (s2 - c2) * b,
            c2 * a + 2.0 * sc * b + s2 * c, d)


def _F_n(layout: StateLayout, lat: NDArray, h: NDArray, v_n: NDArray, C_pn: NDArray,
         f_p: NDArray, betas: tuple[float, float, float], include_gamma: bool) -> NDArray:
    """F of the phi-angle model (module docstring) on validated arrays, broadcast.

    The navigation blocks are written out element by element (the products of
    the skew matrices with ``Theta`` and with ``W_ie``, ``W_en``, whose only non-zero
    columns are north and down), which keeps the number of array operations small
    for the filter's short stacks of sub-steps.
    """
    batch = np.broadcast_shapes(lat.shape, h.shape, v_n.shape[:-1], C_pn.shape[:-2],
                                f_p.shape[:-1])
    F = np.zeros(batch + (layout.dim, layout.dim))
    s = layout.slices
    r, v, p = s.get("dr_n"), s.get("dv_n"), s.get("phi_n")
    a, w, g = s.get("da_p"), s.get("dw_p"), s.get("dg_n")
    a0, w0 = s.get("da0_p"), s.get("dw0_p")
    beta_a, beta_w, beta_g = betas
    sL, cL = np.sin(lat), np.cos(lat)
    M, N, dM, dN = _radii(sL)
    iRN, iRE = 1.0 / (M + h), 1.0 / (N + h)
    tanL = sL / cL
    tE = tanL * iRE
    vN, vE, vD = v_n[..., 0], v_n[..., 1], v_n[..., 2]
    # omega_en (transport rate) and omega_ie in n
    enN, enE, enD = vE * iRE, -vN * iRN, -vE * tE
    ieN, ieD = _W * cL, -_W * sL
    # VT = [v x] Theta (its third column is zero, as is its (1, 0) element)
    VT00, VT01 = vD * iRN, -vE * tE
    VT11 = vD * iRE + vN * tE
    VT20, VT21 = -vN * iRN, -vE * iRE
    # north (c0) and down (c2) columns of W_ie and W_en (d / d dr_n, velocity held)
    wie0 = (-_W * sL * iRN, 0.0, -_W * cL * iRN)
    wen0 = (-vE * dN * iRE * iRE * iRN, vN * dM * iRN * iRN * iRN,
            -vE * (iRE / (cL * cL) - tanL * dN * iRE * iRE) * iRN)
    wen2 = (vE * iRE * iRE, -vN * iRN * iRN, -vE * tanL * iRE * iRE)

    def put(rows: slice, cols: slice, M3: Any) -> None:
        for i in range(3):
            for j in range(3):
                val = M3[i][j]
                if val is not None:
                    F[..., rows.start + i, cols.start + j] = val

    if r is not None:
        put(r, r, ((-VT00, enD - VT01, -enE), (-enD, -VT11, enN),
                   (enE - VT20, -enN - VT21, None)))
        if v is not None:
            F[..., r, v] = _I3
    if v is not None:
        if r is not None:
            u0 = [2.0 * wie0[k] + wen0[k] for k in range(3)]  # column N of 2 W_ie + W_en
            u2 = wen2  # column D (W_ie has none)
            x0 = (vE * u0[2] - vD * u0[1], vD * u0[0] - vN * u0[2], vN * u0[1] - vE * u0[0])
            x2 = (vE * u2[2] - vD * u2[1], vD * u2[0] - vN * u2[2], vN * u2[1] - vE * u2[0])
            put(v, r,
                ((x0[0], None, x2[0]), (x0[1], None, x2[1]), (x0[2], None, x2[2])))
            if include_gamma:
                # G_n = C_en (Gamma_e - Omega Omega) C_ne + [g_n x] Theta, g_n = [0, 0, g]:
                # [e_D x] Theta = diag(1/(M+h), 1/(N+h), 0). The normal gravity's north
                # component (1e-6 g per km of height) and the free-air model's error
                # (1e-6 g) enter below 1e-11 s^-2
                s2 = sL * sL
                g_d = (earth.GAMMA_E * (1.0 + _SOMIGLIANA_K * s2) / np.sqrt(1.0 - earth.E2 * s2)
                       * (1.0 - 2.0 * h / earth.A))
                gNN, gND, gDD, gEE = _gravity_gradient_n(sL, cL, h, N)
                i, j = v.start, r.start
                F[..., i, j] += gNN + g_d * iRN
                F[..., i, j + 2] += gND
                F[..., i + 2, j] += gND
                F[..., i + 2, j + 2] += gDD
                F[..., i + 1, j + 1] += gEE + g_d * iRE
        wN, wE, wD = 2.0 * ieN + enN, enE, 2.0 * ieD + enD
        put(v, v, ((VT00, wD + VT01, -wE), (-wD, VT11, wN), (wE + VT20, -wN + VT21, None)))
        if p is not None:
            an = np.einsum("...ij,...j->...i", C_pn, f_p)
            put(v, p, ((None, -an[..., 2], an[..., 1]), (an[..., 2], None, -an[..., 0]),
                       (-an[..., 1], an[..., 0], None)))
        if a is not None:
            F[..., v, a] = C_pn
        if a0 is not None:
            F[..., v, a0] = C_pn
        if g is not None:
            F[..., v, g] = _I3
    if p is not None:
        if r is not None:
            put(p, r, ((wie0[0] + wen0[0], None, wen2[0]), (wen0[1], None, wen2[1]),
                       (wie0[2] + wen0[2], None, wen2[2])))
        if v is not None:
            put(p, v, ((None, iRE, None), (-iRN, None, None), (None, -tE, None)))
        oN, oE, oD = ieN + enN, enE, ieD + enD
        put(p, p, ((None, oD, -oE), (-oD, None, oN), (oE, -oN, None)))
        if w is not None:
            F[..., p, w] = -C_pn
        if w0 is not None:
            F[..., p, w0] = -C_pn
    if a is not None:
        F[..., a, a] = -beta_a * _I3
    if w is not None:
        F[..., w, w] = -beta_w * _I3
    if g is not None:
        F[..., g, g] = -beta_g * _I3
    return F


def _betas(imu: ImuSpec | None, gravity: GravitySpec | None) -> tuple[float, float, float]:
    def beta(tau: float) -> float:
        return 0.0 if math.isinf(tau) else 1.0 / tau

    return (beta(imu.accel_bias_tau) if imu is not None else 0.0,
            beta(imu.gyro_bias_tau) if imu is not None else 0.0,
            gravity.beta if gravity is not None else 0.0)


def _check(layout: object, imu: object, gravity: object) -> None:
    if not isinstance(layout, StateLayout):
        raise TypeError(f"Expected `layout` to be a StateLayout, got {type(layout).__name__}")
    if not is_n_layout(layout):
        raise ValueError(f"Expected an n-frame layout (with dr_n, dv_n, phi_n), got "
                         f"{layout.names}; for the e-frame use insgnss.errors")
    if imu is not None and not isinstance(imu, ImuSpec):
        raise TypeError(f"Expected `imu` to be an ImuSpec, got {type(imu).__name__}")
    if imu is None and ("da_p" in layout or "dw_p" in layout):
        raise ValueError(f"Expected `imu` to be an ImuSpec for a layout with {layout.names}, "
                         "got None")
    if gravity is None and "dg_n" in layout:
        raise ValueError("Expected `gravity` to be a GravitySpec for a layout with 'dg_n', "
                         "got None")
    if gravity is not None and not isinstance(gravity, GravitySpec):
        raise TypeError(f"Expected `gravity` to be a GravitySpec, got {type(gravity).__name__}")


def _state(lat: ArrayLike, h: ArrayLike, v_n: ArrayLike, C_pn: ArrayLike, f_p: ArrayLike
           ) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    la = as_array(lat, "lat")
    if np.any(np.abs(la) >= np.pi / 2):
        raise ValueError(f"Expected `lat` in radians within (-pi/2, pi/2), got "
                         f"{la[np.abs(la) >= np.pi / 2].ravel()[0]!r} (degrees passed?)")
    hh = as_array(h, "h")
    v = as_array(v_n, "v_n", (-1, 3))
    C = as_array(C_pn, "C_pn", (-1, 3, 3))
    f = as_array(f_p, "f_p", (-1, 3))
    err = float(np.abs(C @ np.swapaxes(C, -1, -2) - _I3).max()) if C.size else 0.0
    if err > 1e-3:
        raise ValueError(f"Expected `C_pn` to be a rotation matrix, got |C C^T - I| = "
                         f"{err:.3g}")
    return la, hh, v, C, f


def F_matrix_n(
    layout: StateLayout,
    lat: ArrayLike,
    h: ArrayLike,
    v_n: ArrayLike,
    C_pn: ArrayLike,
    f_p: ArrayLike,
    imu: ImuSpec | None,
    gravity: GravitySpec | None = None,
    include_gamma: bool = True,
) -> NDArray[np.float64]:
    """Dynamics matrix ``F`` of the n-frame phi-angle error state (module docstring).

    Parameters
    ----------
    layout : StateLayout
        An n-frame layout (:data:`NAV15_N`, :data:`GRAV18_N`, ``with_turn_on(...)``).
    lat : array_like, shape (...)
        Geodetic latitude [rad].
    h : array_like, shape (...)
        Ellipsoidal height [m].
    v_n : array_like, shape (..., 3)
        NED velocity [m/s].
    C_pn : array_like, shape (..., 3, 3)
        Attitude, platform to NED (a mean of two rotations is accepted).
    f_p : array_like, shape (..., 3)
        Specific force, platform axes [m/s^2].
    imu : ImuSpec
        Supplies the sensor-bias ``beta``.
    gravity : GravitySpec, optional
        Required with ``dg_n``.
    include_gamma : bool
        Keep the gravity's change with position ``G_n`` (default; ``False`` drops it,
        the analogue of the seed's (6.5) without ``Gamma``).

    Returns
    -------
    ndarray, shape (..., dim, dim)

    Examples
    --------
    >>> from insgnss.imu import TACTICAL
    >>> F = F_matrix_n(NAV15_N, 0.8, 100.0, [10.0, 0.0, 0.0], np.eye(3),
    ...                [0.0, 0.0, -9.81], TACTICAL)
    >>> F.shape, float(F[NAV15_N.index("dr_n", 0), NAV15_N.index("dv_n", 0)])
    ((15, 15), 1.0)
    """
    _check(layout, imu, gravity)
    la, hh, v, C, f = _state(lat, h, v_n, C_pn, f_p)
    return _F_n(layout, la, hh, v, C, f, _betas(imu, gravity), bool(include_gamma))


def _noise_n(layout: StateLayout, C_pn: NDArray, imu: ImuSpec | None,
             gravity: GravitySpec | None) -> NoiseInput:
    s = layout.slices
    cols: list[tuple[slice, NDArray, float]] = []
    if imu is not None:
        if "dv_n" in s:
            cols.append((s["dv_n"], C_pn, imu.accel_vrw**2))
        if "phi_n" in s:
            cols.append((s["phi_n"], -C_pn, imu.gyro_arw**2))
        if "da_p" in s:
            cols.append((s["da_p"], _I3, imu.accel_bias_psd))
        if "dw_p" in s:
            cols.append((s["dw_p"], _I3, imu.gyro_bias_psd))
    if gravity is not None and "dg_n" in s:
        cols.append((s["dg_n"], _I3, gravity.psd))
    G = np.zeros(C_pn.shape[:-2] + (layout.dim, 3 * len(cols)))
    for k, (rows, M, _) in enumerate(cols):
        G[..., rows, 3 * k : 3 * k + 3] = M
    Qc = np.repeat(np.array([psd for _, _, psd in cols], dtype=float), 3)
    return NoiseInput(G, Qc)


def noise_input_n(layout: StateLayout, C_pn: ArrayLike, imu: ImuSpec | None,
                  gravity: GravitySpec | None = None) -> NoiseInput:
    """Noise input ``G`` and PSDs ``Qc`` of the n-frame model.

    The blocks of :func:`insgnss.errors.noise_input` with ``C_pn`` for ``C_pe``:
    ``C_pn`` into ``dv_n`` (velocity random walk), ``-C_pn`` into ``phi_n`` (angle
    random walk), ``I`` into ``da_p``, ``dw_p``, ``dg_n``.

    Examples
    --------
    >>> from insgnss.imu import TACTICAL
    >>> G, Qc = noise_input_n(NAV15_N, np.eye(3), TACTICAL)
    >>> G.shape, Qc.shape
    ((15, 12), (12,))
    """
    _check(layout, imu, gravity)
    C = as_array(C_pn, "C_pn", (-1, 3, 3))
    return _noise_n(layout, C, imu, gravity)


#: sub-intervals discretised per vectorised pass (as insgnss.errors)
_CHUNK = 256


def transition_n(
    layout: StateLayout,
    lat: NDArray,
    h: NDArray,
    v_n: NDArray,
    C_pn: NDArray,
    f_p: NDArray,
    dt: NDArray,
    imu: ImuSpec | None,
    gravity: GravitySpec | None = None,
    include_gamma: bool = True,
    order: int = 5,
) -> Discrete:
    """``Phi`` and ``Qd`` over ``m`` sub-intervals given by their midpoint states.

    The discretisation of :func:`insgnss.errors.transition_unchecked`: per
    sub-interval ``F, G`` at its midpoint, the series of
    :func:`insgnss.errors.discretize` to ``dt^order``, composed by
    :func:`insgnss.errors.propagate`.

    Parameters
    ----------
    layout : StateLayout
        An n-frame layout.
    lat, h : ndarray, shape (m,)
        Midpoint latitudes [rad] and heights [m].
    v_n : ndarray, shape (m, 3)
    C_pn : ndarray, shape (m, 3, 3)
    f_p : ndarray, shape (m, 3)
        Mean specific force of each sub-interval [m/s^2].
    dt : ndarray, shape (m,)
        Sub-interval lengths [s], > 0.
    imu, gravity, include_gamma, order
        As for :func:`F_matrix_n` and :func:`insgnss.errors.discretize`.

    Returns
    -------
    Discrete
        ``Phi``, ``Qd`` (dim, dim) over the whole interval.

    Examples
    --------
    >>> from insgnss.imu import TACTICAL
    >>> m = 4
    >>> Phi, Qd = transition_n(NAV15_N, np.full(m, 0.8), np.zeros(m), np.zeros((m, 3)),
    ...                        np.tile(np.eye(3), (m, 1, 1)), np.tile([0, 0, -9.81], (m, 1)),
    ...                        np.full(m, 0.25), TACTICAL)
    >>> round(float(Phi[NAV15_N.index("dr_n", 0), NAV15_N.index("dv_n", 0)]), 6)
    1.0
    """
    _check(layout, imu, gravity)
    la, hh, v, C, f = _state(lat, h, v_n, C_pn, f_p)
    dt_a = as_array(dt, "dt", (len(la),))
    if np.any(dt_a <= 0):
        raise ValueError(f"Expected `dt` > 0 [s], got {dt_a[dt_a <= 0][0]!r}")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"Expected `order` to be an int >= 1, got {order!r}")
    return transition_n_unchecked(layout, la, hh, v, C, f, dt_a, imu, gravity,
                                  bool(include_gamma), int(order))


def transition_n_unchecked(
    layout: StateLayout,
    lat: NDArray,
    h: NDArray,
    v_n: NDArray,
    C_pn: NDArray,
    f_p: NDArray,
    dt: NDArray,
    imu: ImuSpec | None,
    gravity: GravitySpec | None = None,
    include_gamma: bool = True,
    order: int = 5,
) -> Discrete:
    """The kernel of :func:`transition_n`, without its input checks (for the filter).

    The arrays as for :func:`transition_n`, already valid (the midpoint attitudes
    may be means of two rotations); an ``imu`` and ``gravity`` as the layout needs.
    """
    betas = _betas(imu, gravity)
    m = len(dt)
    parts = []
    for k in range(0, m, _CHUNK):
        sl = slice(k, k + _CHUNK)
        F = _F_n(layout, lat[sl], h[sl], v_n[sl], C_pn[sl], f_p[sl], betas, include_gamma)
        G, Qc = _noise_n(layout, C_pn[sl], imu, gravity)
        parts.append(series_transition(F, (G * Qc) @ np.swapaxes(G, -1, -2), dt[sl], order))
    if len(parts) == 1:
        return parts[0]
    return propagate(np.stack([p.Phi for p in parts]), np.stack([p.Qd for p in parts]))


def transition_from_e(
    layout: StateLayout,
    r_e: NDArray,
    v_e: NDArray,
    C_pe: NDArray,
    f_p: NDArray,
    dt: NDArray,
    imu: ImuSpec | None,
    gravity: GravitySpec | None = None,
    include_gamma: bool = True,
) -> Discrete:
    """:func:`transition_n` at midpoint states given in the e-frame representation.

    Without input checks (the filter's own arrays; the midpoint attitudes are
    means of two rotations, not orthonormal).

    For the filter, whose strapdown states are kept as ``r_e, v_e, C_pe``
    (:class:`insgnss.strapdown.NavSeries`, the same physical states):
    ``lat, h`` from ``r_e``, ``v_n = C_en v_e``, ``C_pn = C_en C_pe``.

    Parameters
    ----------
    r_e, v_e : ndarray, shape (m, 3)
    C_pe : ndarray, shape (m, 3, 3)
    f_p : ndarray, shape (m, 3)
    dt : ndarray, shape (m,)
    layout, imu, gravity, include_gamma
        As for :func:`transition_n`.

    Returns
    -------
    Discrete
    """
    g = earth.ecef_to_geodetic(r_e)
    C_en = np.swapaxes(_C_ne(np.sin(g.lat), np.cos(g.lat), np.sin(g.lon), np.cos(g.lon)), -1, -2)
    return transition_n_unchecked(layout, g.lat, g.h, np.einsum("mij,mj->mi", C_en, v_e),
                                  C_en @ C_pe, f_p, dt, imu, gravity, include_gamma)


# --- the map between the e-frame (psi) and n-frame (phi) error states -------------------


def _nav_map(lat: float, lon: float, h: float, v_n: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    sL, cL, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    C = _C_ne(np.asarray(sL), np.asarray(cL), np.asarray(so), np.asarray(co))
    Th = _theta(np.asarray(sL), np.asarray(cL), np.asarray(h))
    return C, Th, _skew(np.asarray(v_n, dtype=float))


def e_from_n(layout: StateLayout, lat: float, lon: float, h: float, v_n: ArrayLike
             ) -> NDArray[np.float64]:
    """The linear map ``T`` with ``x_e = T x_n`` (n-frame to e-frame error state).

    With ``theta = Theta dr_n`` the turn of the NED frame by the position error
    (``C_ne(computed) = C_ne (I + [theta x])``)::

        dx_e  = C_ne dr_n
        dv_e  = C_ne (dv_n - [v_n x] Theta dr_n)
        psi_e = C_ne (phi_n - Theta dr_n)
        dg_e  = C_ne dg_n

    and the identity on every other block (sensors, aux). ``x_e`` is on
    :func:`e_equivalent` (layout), whose blocks are in the same positions; a
    covariance maps as ``P_e = T P_n T^T``.

    Parameters
    ----------
    layout : StateLayout
        An n-frame layout.
    lat, lon : float
        Geodetic latitude, longitude [rad] of the state.
    h : float
        Ellipsoidal height [m].
    v_n : array_like, shape (3,)
        NED velocity [m/s].

    Returns
    -------
    ndarray, shape (dim, dim)

    Examples
    --------
    >>> T = e_from_n(NAV15_N, 0.0, 0.0, 0.0, [0.0, 0.0, 0.0])
    >>> T[:3, :3] + 0.0  # at lat = lon = 0: north = z, east = y, down = -x
    array([[ 0.,  0., -1.],
           [ 0.,  1.,  0.],
           [ 1.,  0.,  0.]])
    """
    C, Th, vx = _nav_map(lat, lon, h, as_array(v_n, "v_n", (3,)))
    T = np.eye(layout.dim)
    r, v, p = layout["dr_n"], layout["dv_n"], layout["phi_n"]
    T[r, r] = C
    T[v, v] = C
    T[v, r] = -C @ vx @ Th
    T[p, p] = C
    T[p, r] = -C @ Th
    if "dg_n" in layout:
        g = layout["dg_n"]
        T[g, g] = C
    return T


def n_from_e(layout: StateLayout, lat: float, lon: float, h: float, v_n: ArrayLike
             ) -> NDArray[np.float64]:
    """The inverse map, ``x_n = T^-1 x_e`` (closed form).

    ``dr_n = C_en dx_e``, ``phi_n = C_en psi_e + Theta dr_n``,
    ``dv_n = C_en dv_e + [v_n x] Theta dr_n``, ``dg_n = C_en dg_e``.

    Examples
    --------
    >>> T = e_from_n(NAV15_N, 0.7, 0.1, 50.0, [10.0, 5.0, 0.0])
    >>> bool(np.allclose(n_from_e(NAV15_N, 0.7, 0.1, 50.0, [10.0, 5.0, 0.0]) @ T, np.eye(15)))
    True
    """
    C, Th, vx = _nav_map(lat, lon, h, as_array(v_n, "v_n", (3,)))
    Ct = C.T
    Ti = np.eye(layout.dim)
    r, v, p = layout["dr_n"], layout["dv_n"], layout["phi_n"]
    Ti[r, r] = Ct
    Ti[v, v] = Ct
    Ti[v, r] = vx @ Th @ Ct
    Ti[p, p] = Ct
    Ti[p, r] = Th @ Ct
    if "dg_n" in layout:
        g = layout["dg_n"]
        Ti[g, g] = Ct
    return Ti


def covariance_e_from_n(P_n: ArrayLike, layout: StateLayout, lat: float, lon: float, h: float,
                        v_n: ArrayLike) -> NDArray[np.float64]:
    """The e-frame (psi) covariance of an n-frame (phi) one: ``P_e = T P_n T^T``.

    Examples
    --------
    >>> P = covariance_e_from_n(np.eye(15), NAV15_N, 0.7, 0.1, 0.0, [0.0, 0.0, 0.0])
    >>> bool(np.allclose(P[:3, :3], np.eye(3)))
    True
    """
    T = e_from_n(layout, lat, lon, h, v_n)
    P = as_array(P_n, "P_n", (layout.dim, layout.dim))
    out = T @ P @ T.T
    return 0.5 * (out + out.T)


def nav_map(lat: float, lon: float, h: float, v_n: NDArray) -> NDArray[np.float64]:
    """The navigation and gravity part of :func:`e_from_n`, (4, 3, 3): ``C_ne``,
    ``-C_ne [v_n x] Theta`` (dv_e from dr_n), ``-C_ne Theta`` (psi_e from dr_n), ``C_ne``
    (dg). Not validated; float arithmetic (the filter's hot path)."""
    sL, cL, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    w2 = 1.0 - earth.E2 * sL * sL
    N = earth.A / math.sqrt(w2)
    RE, RN = N + h, N * (1.0 - earth.E2) / w2 + h
    C = np.array([[-sL * co, -so, -cL * co], [-sL * so, co, -cL * so], [cL, 0.0, -sL]])
    Th = np.array([[0.0, 1.0 / RE, 0.0], [-1.0 / RN, 0.0, 0.0], [0.0, -sL / (cL * RE), 0.0]])
    vN, vE, vD = float(v_n[0]), float(v_n[1]), float(v_n[2])
    vx = np.array([[0.0, -vD, vE], [vD, 0.0, -vN], [-vE, vN, 0.0]])
    CTh = C @ Th
    return np.stack([C, -C @ vx @ Th, -CTh, C])


def jacobian_n(H_e: NDArray, layout: StateLayout, lat: float, lon: float, h: float,
               v_n: NDArray, maps: NDArray | None = None) -> NDArray[np.float64]:
    """``H_n = H_e T``: a measurement's Jacobian for the n-frame error state.

    ``H_e`` is the Jacobian of :mod:`insgnss.measurements` on
    :func:`e_equivalent` (layout); only its navigation and gravity columns change.
    ``maps`` is :func:`nav_map` at the state, if the caller has it. Not validated
    (the filter's hot path).
    """
    C, A_v, A_p, _ = nav_map(lat, lon, h, v_n) if maps is None else maps
    H = H_e.copy()
    r, v, p = layout["dr_n"], layout["dv_n"], layout["phi_n"]
    Hr, Hv, Hp = H_e[:, r], H_e[:, v], H_e[:, p]
    H[:, r] = Hr @ C + Hv @ A_v + Hp @ A_p
    H[:, v] = Hv @ C
    H[:, p] = Hp @ C
    if "dg_n" in layout:
        g = layout["dg_n"]
        H[:, g] = H_e[:, g] @ C
    return H


def ned_sigmas(P: NDArray, layout: StateLayout, C_ne: NDArray) -> NDArray[np.float64]:
    """Sigmas of position [m], velocity [m/s] and attitude [rad] along north, east, down (9,).

    For an e-frame layout the blocks are turned into NED (``C_ne^T P C_ne``), for an
    n-frame one they are NED already. Not validated.
    """
    if is_n_layout(layout):
        return np.concatenate([np.sqrt(np.diag(P[layout[b], layout[b]]))
                               for b in nav_blocks(layout)])
    return np.concatenate([np.sqrt(np.diag(C_ne.T @ P[layout[b], layout[b]] @ C_ne))
                           for b in nav_blocks(layout)])


# --- injecting and removing an error -----------------------------------------------------


def _apply(nav_lat: NDArray, nav_lon: NDArray, nav_h: NDArray, v_n: NDArray, C_pn: NDArray,
           dx: NDArray, layout: StateLayout, sign: float
           ) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Add (sign +1) or remove (-1) an n-frame error, to first order in the position
    (curvilinear increments of the NED metres at the state's own radii)."""
    dr = sign * dx[..., layout["dr_n"]]
    sL = np.sin(nav_lat)
    M, N, _, _ = _radii(sL)
    lat = nav_lat + dr[..., 0] / (M + nav_h)
    lon = nav_lon + dr[..., 1] / ((N + nav_h) * np.cos(nav_lat))
    h = nav_h - dr[..., 2]
    v = v_n + sign * dx[..., layout["dv_n"]]
    C = rodrigues(-sign * dx[..., layout["phi_n"]]) @ C_pn
    return lat, lon, h, v, C


def inject_error_n(nav: NavStateN, dx: NDArray, layout: StateLayout) -> NavStateN:
    """A computed state from a true one and an n-frame error (first order in ``dr_n``).

    ``nav`` a :class:`insgnss.strapdown_n.NavStateN`; ``C_pn <- exp(-[phi x]) C_pn``,
    ``v_n + dv_n``, the position moved by ``dr_n`` NED metres.
    """
    if not isinstance(nav, NavStateN):
        raise TypeError(f"Expected `nav` to be a NavStateN, got {type(nav).__name__}")
    lat, lon, h, v, C = _apply(np.asarray(nav.lat), np.asarray(nav.lon), np.asarray(nav.h),
                               nav.v_n, nav.C_pn, np.asarray(dx, dtype=float), layout, 1.0)
    return NavStateN.unchecked(nav.t, float(lat), float(lon), float(h), v, C)


def correct_state_n(nav: object, dx: NDArray, layout: StateLayout) -> object:
    """Remove an estimated n-frame error from a computed state or series (e representation).

    The feedback of the n-frame filter: the state (a
    :class:`insgnss.strapdown.NavState` or ``NavSeries``) is taken to n, corrected
    there (``lat - dr_N / (M + h)``, ``lon - dr_E / ((N + h) cos lat)``,
    ``h + dr_D``, ``v_n - dv_n``, ``C_pn <- exp([phi_n x]) C_pn``) and returned in
    the e representation, of the same kind. Not validated.
    """
    if not isinstance(nav, (NavState, NavSeries)):
        raise TypeError(f"Expected a NavState or NavSeries, got {type(nav).__name__}")
    g = earth.ecef_to_geodetic(nav.r_e)
    sL, cL, so, co = np.sin(g.lat), np.cos(g.lat), np.sin(g.lon), np.cos(g.lon)
    C_ne = _C_ne(sL, cL, so, co)
    C_en = np.swapaxes(C_ne, -1, -2)
    v_n = np.einsum("...ij,...j->...i", C_en, nav.v_e)
    lat, lon, h, v, C_pn = _apply(g.lat, g.lon, g.h, v_n, C_en @ nav.C_pe, dx, layout, -1.0)
    sL, cL, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    C_ne1 = _C_ne(sL, cL, so, co)
    N = earth.A / np.sqrt(1.0 - earth.E2 * sL * sL)
    r_e = np.stack([(N + h) * cL * co, (N + h) * cL * so, (N * (1.0 - earth.E2) + h) * sL],
                   axis=-1)
    v_e = np.einsum("...ij,...j->...i", C_ne1, v)
    C_pe = C_ne1 @ C_pn
    if isinstance(nav, NavState):
        return NavState.unchecked(nav.t, r_e, v_e, C_pe)
    return NavSeries(nav.t, r_e, v_e, C_pe)


def correct_nav_n(nav: NavStateN, dx: NDArray, layout: StateLayout) -> NavStateN:
    """Remove an estimated n-frame error from a :class:`insgnss.strapdown_n.NavStateN`.

    The n-frame filter's feedback, in the frame itself (the corrections of
    :func:`correct_state_n`, inverse of :func:`inject_error_n`). Not validated.

    Examples
    --------
    >>> s = NavStateN.from_geodetic(0.0, 0.8, 0.2, 100.0)
    >>> dx = NAV15_N.pack(dr_n=[0.0, 0.0, 2.0], phi_n=[0.0, 0.0, 1e-3])
    >>> back = correct_nav_n(inject_error_n(s, dx, NAV15_N), dx, NAV15_N)
    >>> round(back.h, 9), bool(np.allclose(back.C_pn, s.C_pn))
    (100.0, True)
    """
    dr = dx[layout["dr_n"]]
    sL = math.sin(nav.lat)
    w2 = 1.0 - earth.E2 * sL * sL
    N = earth.A / math.sqrt(w2)
    M = N * (1.0 - earth.E2) / w2
    return NavStateN.unchecked(
        nav.t, nav.lat - float(dr[0]) / (M + nav.h),
        nav.lon - float(dr[1]) / ((N + nav.h) * math.cos(nav.lat)), nav.h + float(dr[2]),
        nav.v_n - dx[layout["dv_n"]], rodrigues(dx[layout["phi_n"]]) @ nav.C_pn)
