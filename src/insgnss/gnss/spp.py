"""Single-point positioning: the least-squares receiver solution per epoch.

:func:`single_point` solves position, clock bias, velocity and clock drift
from pseudoranges and range rates (iterated, Sagnac-corrected geometry of
:func:`insgnss.gnss.satellites.signal_geometry`); :func:`point_measurements`
turns the solutions into loosely coupled GNSS position and velocity measurements.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import earth
from .._validate import as_array
from ..measurements import GnssPosition, GnssVelocity, Measurement
from .observables import GnssObservables, usable_columns
from .satellites import (
    C_LIGHT,
    EphemerisLike,
    Geometry,
    as_ephemeris_table,
    satellite_states,
    signal_geometry,
)

__all__ = [
    "PointSolutions",
    "single_point",
    "point_measurements",
]


@dataclass(frozen=True)
class PointSolutions:
    """Weighted least-squares receiver solutions, one per epoch (NaN where none).

    Attributes
    ----------
    t, tow : ndarray, shape (n,)
    r_e, v_e : ndarray, shape (n, 3)
        Antenna position [m] and velocity [m/s], ECEF.
    clock_bias_m, clock_drift_mps : ndarray, shape (n,)
    cov_r_e, cov_v_e : ndarray, shape (n, 3, 3)
        Their covariances ``(G^T W G)^-1`` (position / velocity block) [m^2], [m^2/s^2].
    sigma_clock_bias_m, sigma_clock_drift_mps : ndarray, shape (n,)
    n_pr, n_rr : ndarray of int, shape (n,)
        Pseudoranges / range rates used.
    valid_r, valid_v : ndarray of bool, shape (n,)
        A position (velocity) solution exists: at least ``min_sats`` observations.
    pdop : ndarray, shape (n,)
        Position dilution of precision (unweighted).
    residual_rms_m : ndarray, shape (n,)
        RMS pseudorange residual [m].
    """

    t: NDArray[np.float64]
    tow: NDArray[np.float64]
    r_e: NDArray[np.float64]
    v_e: NDArray[np.float64]
    clock_bias_m: NDArray[np.float64]
    clock_drift_mps: NDArray[np.float64]
    cov_r_e: NDArray[np.float64]
    cov_v_e: NDArray[np.float64]
    sigma_clock_bias_m: NDArray[np.float64]
    sigma_clock_drift_mps: NDArray[np.float64]
    n_pr: NDArray[np.int64]
    n_rr: NDArray[np.int64]
    valid_r: NDArray[np.bool_]
    valid_v: NDArray[np.bool_]
    pdop: NDArray[np.float64]
    residual_rms_m: NDArray[np.float64]


def _batched_wls(G: NDArray, w: NDArray, y: NDArray, valid: NDArray
                 ) -> tuple[NDArray, NDArray]:
    """Solve ``min sum w (y - G x)^2`` per epoch; returns x (n, p) and (G^T W G)^-1."""
    p = G.shape[-1]
    N = np.einsum("nmi,nm,nmj->nij", G, w, G)
    N[~valid] = np.eye(p)
    rhs = np.einsum("nmi,nm,nm->ni", G, w, y)
    cov = np.linalg.inv(N)
    x = np.einsum("nij,nj->ni", cov, rhs)
    return x, cov


def single_point(
    obs: GnssObservables,
    ephemerides: EphemerisLike,
    *,
    r0_e: ArrayLike | None = None,
    min_sats: int = 4,
    max_iter: int = 10,
    tol_m: float = 1e-4,
    on_missing_ephemeris: Literal["raise", "skip"] = "raise",
    apply_tgd: bool = True,
) -> PointSolutions:
    """Weighted least-squares position, velocity and clock of the antenna at each epoch.

    Position and clock bias by Gauss-Newton on ``rho = |r_sat - r| + b - c dt_sv``
    (weights ``1 / sigma_pr^2``), first with the satellites at ``tow - 75 ms``
    from a start under the satellites' centroid (or ``r0_e``), then again with
    the light-time and Sagnac geometry of :func:`insgnss.gnss.satellites.signal_geometry`
    at that solution. Velocity and drift by linear weighted least squares on
    the range rates of :class:`RangeRate`'s model at the solution. Epochs with
    fewer than ``min_sats`` observations get no solution (NaN, ``valid_*``
    False); they are not extrapolated.

    Parameters
    ----------
    obs : GnssObservables
    ephemerides : Ephemeris sequence or EphemerisTable
    r0_e : array_like, shape (3,) or (n, 3), optional
        Starting position [m].
    min_sats : int
        At least 4 (three position coordinates and the clock).
    max_iter, tol_m
        Gauss-Newton iterations per stage and convergence threshold [m].
    on_missing_ephemeris : {"raise", "skip"}
        See :func:`build_measurements`.
    apply_tgd : bool

    Returns
    -------
    PointSolutions
    """
    if not isinstance(obs, GnssObservables):
        raise TypeError(f"Expected `obs` to be GnssObservables, got {type(obs).__name__}")
    if int(min_sats) != min_sats or min_sats < 4:
        raise ValueError(f"Expected `min_sats` to be an integer >= 4, got {min_sats!r}")
    n = len(obs)
    table = as_ephemeris_table(ephemerides)
    have, _, _ = usable_columns(obs, table, on_missing_ephemeris)
    prn = obs.prn[have]
    pr = obs.pseudorange_m[:, have]
    rr = obs.range_rate_mps[:, have]
    w_pr = np.where(np.isfinite(pr), 1.0 / np.where(np.isfinite(pr), obs.sigma_pr_m[:, have],
                                                    1.0) ** 2, 0.0)
    w_rr = np.where(np.isfinite(rr), 1.0 / np.where(np.isfinite(rr), obs.sigma_rr_mps[:, have],
                                                    1.0) ** 2, 0.0)
    pr0 = np.nan_to_num(pr)
    rr0 = np.nan_to_num(rr)
    n_pr = (w_pr > 0).sum(axis=1)
    n_rr = (w_rr > 0).sum(axis=1)
    valid_r = n_pr >= min_sats
    valid_v = valid_r & (n_rr >= min_sats)

    m = len(prn)
    if m:
        st = satellite_states(table, prn[None, :], obs.tow[:, None] - 0.075,
                              apply_tgd=apply_tgd)
        r_sat, sat_clk = st.r_e, C_LIGHT * st.clock_bias_s
    if r0_e is None:
        if m:
            cen = np.einsum("nm,nmi->ni", (w_pr > 0).astype(float), r_sat)
            norm = np.linalg.norm(cen, axis=1, keepdims=True)
            r = np.where(norm > 0, cen / np.where(norm > 0, norm, 1.0), [[1.0, 0.0, 0.0]])
            r = r * earth.A
        else:
            r = np.tile([earth.A, 0.0, 0.0], (n, 1))
    else:
        r = np.array(np.broadcast_to(as_array(r0_e, "r0_e"), (n, 3)), dtype=float)
    r_guess = r.copy()
    b = np.zeros(n)

    def gauss_newton(r: NDArray, b: NDArray, r_sat: NDArray, sat_clk: NDArray):
        cov = np.tile(np.eye(4), (n, 1, 1))
        for _ in range(int(max_iter)):
            d = r_sat - r[:, None, :]
            rho = np.linalg.norm(d, axis=-1)
            u = d / rho[..., None]
            y = np.where(w_pr > 0, pr0 - (rho + b[:, None] - sat_clk), 0.0)
            G = np.concatenate([-u, np.ones(rho.shape + (1,))], axis=-1)
            dx, cov = _batched_wls(G, w_pr, y, valid_r)
            dx[~valid_r] = 0.0
            r = r + dx[:, :3]
            b = b + dx[:, 3]
            if np.all(np.abs(dx) < tol_m):
                break
        return r, b, cov, G

    nan3 = np.full((n, 3), np.nan)
    if m:
        r, b, cov, G = gauss_newton(r, b, r_sat, sat_clk)
        ok = valid_r & (np.linalg.norm(r, axis=1) > 6.0e6)
        r_geo = np.where(ok[:, None], r, r_guess)
        geo: Geometry = signal_geometry(r_geo, obs.tow, table, prn, elevation_mask_deg=-90.0,
                                        apply_tgd=apply_tgd)
        sat_clk = C_LIGHT * geo.clock_bias_s
        r, b, cov, G = gauss_newton(r_geo, b, geo.r_sat_e, sat_clk)
        d = geo.r_sat_e - r[:, None, :]
        rho = np.linalg.norm(d, axis=-1)
        res = np.where(w_pr > 0, pr0 - (rho + b[:, None] - sat_clk), 0.0)
        res_rms = np.sqrt((res**2).sum(axis=1) / np.maximum(n_pr, 1))
        Gu = G * (w_pr > 0)[..., None]
        N0 = np.einsum("nmi,nmj->nij", Gu, Gu)
        N0[~valid_r] = np.eye(4)
        pdop = np.sqrt(np.trace(np.linalg.inv(N0)[:, :3, :3], axis1=1, axis2=2))
        # velocity and drift: linear in (v, d) at the position solution
        u = d / rho[..., None]
        k = 1.0 + np.sum(u * geo.v_sat_inertial_e, axis=-1) / C_LIGHT
        s = C_LIGHT * geo.clock_drift_s_per_s
        f = 1.0 + s / C_LIGHT
        y_v = np.where(w_rr > 0, rr0 - (f * np.sum(u * geo.v_sat_e, axis=-1) / k - s), 0.0)
        Gv = np.concatenate([-(f / k)[..., None] * u, np.ones(k.shape + (1,))], axis=-1)
        xv, cov_v4 = _batched_wls(Gv, w_rr, y_v, valid_v)
        v, dclk = xv[:, :3], xv[:, 3]
    else:
        cov = cov_v4 = np.tile(np.eye(4), (n, 1, 1))
        v, dclk, pdop, res_rms = nan3, np.full(n, np.nan), np.full(n, np.nan), np.zeros(n)
    nan = np.nan
    return PointSolutions(
        t=obs.t, tow=obs.tow,
        r_e=np.where(valid_r[:, None], r, nan),
        v_e=np.where(valid_v[:, None], v, nan),
        clock_bias_m=np.where(valid_r, b, nan),
        clock_drift_mps=np.where(valid_v, dclk, nan),
        cov_r_e=np.where(valid_r[:, None, None], cov[:, :3, :3], nan),
        cov_v_e=np.where(valid_v[:, None, None], cov_v4[:, :3, :3], nan),
        sigma_clock_bias_m=np.where(valid_r, np.sqrt(cov[:, 3, 3]), nan),
        sigma_clock_drift_mps=np.where(valid_v, np.sqrt(cov_v4[:, 3, 3]), nan),
        n_pr=n_pr, n_rr=n_rr, valid_r=valid_r, valid_v=valid_v,
        pdop=np.where(valid_r, pdop, nan), residual_rms_m=np.where(valid_r, res_rms, nan),
    )


def point_measurements(
    sol: PointSolutions,
    lever_arm_p: ArrayLike = (0.0, 0.0, 0.0),
    *,
    velocity: bool = True,
    start: int = 0,
) -> list[Measurement]:
    """Loosely coupled measurements from single-point solutions.

    One :class:`~insgnss.measurements.GnssPosition` (and
    :class:`~insgnss.measurements.GnssVelocity`) with its least-squares
    covariance per epoch from ``start`` on that has a solution; epochs with
    fewer than four satellites give none.
    """
    lever = as_array(lever_arm_p, "lever_arm_p", (3,))
    out: list[Measurement] = []
    for k in range(int(start), len(sol.t)):
        if sol.valid_r[k]:
            out.append(GnssPosition(sol.t[k], sol.r_e[k], sol.cov_r_e[k], lever))
        if velocity and sol.valid_v[k]:
            out.append(GnssVelocity(sol.t[k], sol.v_e[k], sol.cov_v_e[k], lever))
    return out
