"""Single-point positioning: the least-squares receiver solution per epoch.

:func:`single_point` solves position, clock bias, velocity and clock drift
from pseudoranges and range rates (iterated, Sagnac-corrected geometry of
:func:`insgnss.gnss.satellites.signal_geometry`), with the atmospheric
corrections of :mod:`insgnss.gnss.atmosphere` switchable one by one
(ionosphere: none, broadcast Klobuchar or the L1/L2 ionosphere-free
combination; troposphere: none or Saastamoinen), an elevation mask, weights by
elevation or C/N0, the post-fit residuals, the dilutions of precision and a
RAIM-style fault test that excludes one satellite; :func:`point_measurements`
turns the solutions into loosely coupled GNSS position and velocity
measurements. ``docs/real_gnss.md`` has the models and what they reach on two
real stations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import chi2

from .. import earth
from .._validate import as_array, num
from ..measurements import GnssPosition, GnssVelocity, Measurement
from .atmosphere import (
    IONO_FREE_GAIN_L1,
    IONO_FREE_GAIN_L2,
    Klobuchar,
    TropoMapping,
    iono_free,
    klobuchar_delay_m,
    tropo_delay_m,
)
from .observables import GnssObservables, sigma_from_cn0, usable_columns
from .satellites import (
    C_LIGHT,
    EphemerisLike,
    EphemerisTable,
    Geometry,
    SatelliteStates,
    StateSource,
    as_satellite_source,
    satellite_states,
    signal_geometry,
)

__all__ = [
    "Ionosphere",
    "Troposphere",
    "Weighting",
    "PointSolutions",
    "pseudorange_corrections",
    "single_point",
    "point_measurements",
]


Ionosphere = Literal["none", "klobuchar", "iono-free"]


Troposphere = Literal["none", "saastamoinen"]


Weighting = Literal["given", "elevation", "cn0"]


#: Sigma of the ionosphere-free combination over that of each of its two pseudoranges.
_IF_NOISE_GAIN = float(np.hypot(IONO_FREE_GAIN_L1, IONO_FREE_GAIN_L2))


@dataclass(frozen=True)
class PointSolutions:
    """Weighted least-squares receiver solutions, one per epoch (NaN where none).

    Shapes: (n,) per epoch, (n, m) per epoch and satellite (columns ``prn``).

    Attributes
    ----------
    t, tow : ndarray, shape (n,)
        Times of the observables [s].
    r_e, v_e : ndarray, shape (n, 3)
        Antenna position [m] and velocity [m/s], ECEF.
    clock_bias_m, clock_drift_mps : ndarray, shape (n,)
        Receiver clock bias [m] and drift [m/s] times c.
    cov_r_e, cov_v_e : ndarray, shape (n, 3, 3)
        Their covariances ``(G^T W G)^-1`` (position / velocity block) [m^2], [m^2/s^2].
    sigma_clock_bias_m, sigma_clock_drift_mps : ndarray, shape (n,)
    n_pr, n_rr : ndarray of int, shape (n,)
        Pseudoranges / range rates used.
    valid_r, valid_v : ndarray of bool, shape (n,)
        A position (velocity) solution exists: at least ``min_sats`` observations.
    pdop : ndarray, shape (n,)
        Position dilution of precision (unweighted, satellites used).
    residual_rms_m : ndarray, shape (n,)
        RMS pseudorange residual [m].
    prn : ndarray of int, shape (m,)
        Satellites of the columns.
    residual_m : ndarray, shape (n, m)
        Post-fit pseudorange residuals, observed minus modelled [m] (NaN where
        not used).
    used : ndarray of bool, shape (n, m)
        Pseudoranges in the solution (observed, above the mask, not excluded).
    sigma_pr_m : ndarray, shape (n, m)
        The standard deviation each pseudorange was weighted with [m].
    elevation, azimuth : ndarray, shape (n, m)
        Satellite directions at the solution [rad] (NaN where not observed).
    iono_delay_m, tropo_delay_m : ndarray, shape (n, m)
        The modelled delays removed from the pseudoranges [m] (0 where the
        model is off).
    gdop, hdop, vdop, tdop : ndarray, shape (n,)
        Geometric, horizontal, vertical and time dilutions of precision.
    raim_statistic : ndarray, shape (n,)
        ``sum (residual / sigma)^2`` of the solution, chi-square with
        ``n_pr - 4`` degrees of freedom when the sigmas hold.
    raim_threshold : ndarray, shape (n,)
        Its chi-square bound at the false-alarm probability (NaN with fewer
        than 5 pseudoranges: no test).
    raim_ok : ndarray of bool, shape (n,)
        The statistic is inside its bound (False also where no test is possible).
    excluded_prn : ndarray of int, shape (n,)
        The satellite RAIM excluded (0: none).
    settings : dict of str to str
        The corrections used: ionosphere, troposphere, weighting, mask, time tag.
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
    prn: NDArray[np.int64]
    residual_m: NDArray[np.float64]
    used: NDArray[np.bool_]
    sigma_pr_m: NDArray[np.float64]
    elevation: NDArray[np.float64]
    azimuth: NDArray[np.float64]
    iono_delay_m: NDArray[np.float64]
    tropo_delay_m: NDArray[np.float64]
    gdop: NDArray[np.float64]
    hdop: NDArray[np.float64]
    vdop: NDArray[np.float64]
    tdop: NDArray[np.float64]
    raim_statistic: NDArray[np.float64]
    raim_threshold: NDArray[np.float64]
    raim_ok: NDArray[np.bool_]
    excluded_prn: NDArray[np.int64]
    settings: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.size)

    def __repr__(self) -> str:
        n_ex = int((self.excluded_prn > 0).sum())
        return (f"PointSolutions({len(self)} epochs, {int(self.valid_r.sum())} positions, "
                f"{int(self.valid_v.sum())} velocities, {n_ex} RAIM exclusions, "
                f"{self.settings})")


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


def _states_at(source: EphemerisTable | StateSource, prn: NDArray, t: NDArray,
               apply_tgd: bool) -> SatelliteStates:
    """Satellite states from broadcast records or from a state source, prn and t broadcast."""
    if callable(source):
        shape = np.broadcast_shapes(np.shape(prn), np.shape(t))
        return source(np.broadcast_to(prn, shape).copy(), np.broadcast_to(t, shape).copy())
    return satellite_states(source, prn, t, apply_tgd=apply_tgd)


@dataclass
class _Setup:
    """What the position solver needs besides the epoch rows."""

    table: EphemerisTable | StateSource
    prn: NDArray[np.int64]
    apply_tgd: bool
    ionosphere: str
    klobuchar: Klobuchar | None
    troposphere: str
    mapping: TropoMapping
    humidity: float
    mask_rad: float
    weighting: str
    receiver_time: bool
    min_sats: int
    max_iter: int
    tol_m: float


@dataclass
class _Fix:
    """Position solutions of a batch of epoch rows (arrays of the batch)."""

    r: NDArray
    b: NDArray
    cov: NDArray
    geo: Geometry
    used: NDArray
    sigma: NDArray
    res: NDArray
    iono: NDArray
    tropo: NDArray
    valid: NDArray
    G: NDArray

    def statistic(self) -> NDArray:
        z = np.where(self.used, self.res / np.where(self.used, self.sigma, 1.0), 0.0)
        return (z**2).sum(axis=1)


def _sigma(s: _Setup, sig0: NDArray, el: NDArray, cn0: NDArray) -> NDArray:
    if s.weighting == "elevation":
        sin_el = np.sin(np.maximum(el, np.radians(1.0)))
        sig = sig0 * np.sqrt(0.5 * (1.0 + 1.0 / sin_el**2))
    elif s.weighting == "cn0":
        sig = sigma_from_cn0(sig0, np.where(np.isfinite(cn0), cn0, 45.0))
    else:
        sig = sig0
    return sig * _IF_NOISE_GAIN if s.ionosphere == "iono-free" else sig


def _position(s: _Setup, tow: NDArray, pr: NDArray, have: NDArray, sig0: NDArray,
              cn0: NDArray, r: NDArray, b: NDArray, coarse: bool) -> _Fix:
    """Gauss-Newton position and clock for a batch of rows (epochs or RAIM candidates)."""
    pr0 = np.nan_to_num(pr)
    r_guess = r.copy()
    if coarse:
        # stage 1: satellites 75 ms before the tags, no corrections and no mask
        st = _states_at(s.table, s.prn[None, :], tow[:, None] - 0.075, s.apply_tgd)
        w = np.where(have, 1.0 / np.where(have, sig0, 1.0) ** 2, 0.0)
        valid = have.sum(axis=1) >= s.min_sats
        for _ in range(s.max_iter):
            d = st.r_e - r[:, None, :]
            rho = np.linalg.norm(d, axis=-1)
            y = np.where(have, pr0 - (rho + b[:, None] - C_LIGHT * st.clock_bias_s), 0.0)
            G = np.concatenate([-d / rho[..., None], np.ones(rho.shape + (1,))], axis=-1)
            dx, _ = _batched_wls(G, w, y, valid)
            dx[~valid] = 0.0
            r, b = r + dx[:, :3], b + dx[:, 3]
            if np.all(np.abs(dx) < s.tol_m):
                break
    # stage 2: light-time and Sagnac geometry, corrections and mask at each iterate
    for k in range(s.max_iter + 1):
        plausible = np.linalg.norm(r, axis=1) > 6.0e6
        r_geo = np.where(plausible[:, None], r, r_guess)
        t_rx = tow - b / C_LIGHT if s.receiver_time else tow
        geo = signal_geometry(r_geo, t_rx, s.table, s.prn, elevation_mask_deg=-90.0,
                              apply_tgd=s.apply_tgd)
        el = geo.elevation
        iono, tropo = _delays(r_geo, geo, s.ionosphere, s.klobuchar, s.troposphere, s.mapping,
                              s.humidity)
        used = have & (el >= s.mask_rad)
        sigma = np.where(used, _sigma(s, sig0, el, cn0), np.nan)
        w = np.where(used, 1.0 / np.where(used, sigma, 1.0) ** 2, 0.0)
        valid = used.sum(axis=1) >= s.min_sats
        d = geo.r_sat_e - r[:, None, :]
        rho = np.linalg.norm(d, axis=-1)
        model = rho + b[:, None] - C_LIGHT * geo.clock_bias_s + iono + tropo
        res = np.where(used, pr0 - model, 0.0)
        G = np.concatenate([-d / rho[..., None], np.ones(rho.shape + (1,))], axis=-1)
        dx, cov = _batched_wls(G, w, res, valid)
        dx[~valid] = 0.0
        r, b = r + dx[:, :3], b + dx[:, 3]
        if k == s.max_iter or np.all(np.abs(dx) < s.tol_m):
            # the last step is below the tolerance: post-fit residuals of the linearisation
            res = np.where(used, res - np.einsum("nmi,ni->nm", G, dx), 0.0)
            break
    return _Fix(r=r, b=b, cov=cov, geo=geo, used=used, sigma=sigma,
                res=np.where(used, res, np.nan), iono=iono, tropo=tropo, valid=valid, G=G)


def _delays(r_rx: NDArray, geo: Geometry, ionosphere: str, klobuchar: Klobuchar | None,
            troposphere: str, mapping: TropoMapping, humidity: float = 0.5
            ) -> tuple[NDArray, NDArray]:
    lla = earth.ecef_to_geodetic(r_rx)
    lat, lon = lla.lat[..., None], lla.lon[..., None]
    el, az = geo.elevation, geo.azimuth
    iono = np.zeros_like(el)
    tropo = np.zeros_like(el)
    if ionosphere == "klobuchar":
        assert klobuchar is not None
        iono = klobuchar_delay_m(klobuchar, lat, lon, el, az, geo.t_rx[..., None])
    if troposphere == "saastamoinen":
        h = np.clip(lla.h, -500.0, 11000.0)[..., None]
        tropo = tropo_delay_m(lat, h, el, mapping=mapping, relative_humidity=humidity)
    return iono, tropo


def pseudorange_corrections(
    r_rx_e: ArrayLike,
    geometry: Geometry,
    *,
    ionosphere: Literal["none", "klobuchar"] = "none",
    klobuchar: Klobuchar | None = None,
    troposphere: Troposphere = "none",
    tropo_mapping: TropoMapping = "black_eisner",
    relative_humidity: float = 0.5,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The atmospheric delays :func:`single_point` adds to the pseudorange model [m].

    The corrected model is ``pseudorange_model(r, b, geometry) + iono + tropo``
    (:func:`insgnss.gnss.satellites.pseudorange_model`). The Klobuchar delay
    is taken at the geometry's reception time ``geometry.t_rx`` and its
    elevations and azimuths; the troposphere at the receiver's geodetic
    latitude and height (held within [-500, 11000] m).

    Parameters
    ----------
    r_rx_e : array_like, shape (..., 3)
        Receiver ECEF position [m], the one ``geometry`` was computed for.
    geometry : Geometry
        From :func:`insgnss.gnss.satellites.signal_geometry`.
    ionosphere : {"none", "klobuchar"}
    klobuchar : Klobuchar, optional
        Needed for ``"klobuchar"``.
    troposphere : {"none", "saastamoinen"}
    tropo_mapping : {"black_eisner", "cosecant"}
    relative_humidity : float
        Of the standard atmosphere the Saastamoinen delay is computed in, in
        [0, 1] (:func:`insgnss.gnss.atmosphere.standard_atmosphere`).

    Returns
    -------
    iono, tropo : ndarray, shape (..., m)
        Ionospheric (L1) and tropospheric delays [m], zero where a model is off.
    """
    if not isinstance(geometry, Geometry):
        raise TypeError(f"Expected `geometry` to be a Geometry, got {type(geometry).__name__}")
    if ionosphere not in ("none", "klobuchar"):
        raise ValueError(f"Expected `ionosphere` 'none' or 'klobuchar', got {ionosphere!r}")
    if troposphere not in ("none", "saastamoinen"):
        raise ValueError(f"Expected `troposphere` 'none' or 'saastamoinen', got {troposphere!r}")
    if ionosphere == "klobuchar" and not isinstance(klobuchar, Klobuchar):
        raise TypeError(f"Expected `klobuchar` to be a Klobuchar with ionosphere='klobuchar', "
                        f"got {type(klobuchar).__name__}")
    r = as_array(r_rx_e, "r_rx_e", (-1, 3))
    return _delays(r, geometry, ionosphere, klobuchar, troposphere, tropo_mapping,
                   _humidity(relative_humidity))


def _humidity(relative_humidity: float) -> float:
    rh = float(relative_humidity)
    if not 0.0 <= rh <= 1.0:
        raise ValueError(f"Expected `relative_humidity` in [0, 1], got {num(rh)}")
    return rh


def _dops(fix: _Fix) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    Gu = fix.G * fix.used[..., None]
    N0 = np.einsum("nmi,nmj->nij", Gu, Gu)
    N0[~fix.valid] = np.eye(4)
    Q = np.linalg.inv(N0)
    lla = earth.ecef_to_geodetic(np.where(fix.valid[:, None], fix.r, [[earth.A, 0.0, 0.0]]))
    C = earth.C_ne(lla.lat, lla.lon)
    Qn = np.einsum("nji,njk,nkl->nil", C, Q[:, :3, :3], C)
    gdop = np.sqrt(np.trace(Q, axis1=1, axis2=2))
    pdop = np.sqrt(np.trace(Q[:, :3, :3], axis1=1, axis2=2))
    hdop = np.sqrt(Qn[:, 0, 0] + Qn[:, 1, 1])
    return gdop, pdop, hdop, np.sqrt(Qn[:, 2, 2]), np.sqrt(Q[:, 3, 3])


def _raim(s: _Setup, fix: _Fix, tow: NDArray, pr: NDArray, have: NDArray, sig0: NDArray,
          cn0: NDArray, alpha: float) -> tuple[_Fix, NDArray, NDArray, NDArray, NDArray]:
    """Chi-square test of each epoch; exclude the one satellite that makes a failed epoch pass."""
    n_used = fix.used.sum(axis=1)
    dof = n_used - 4
    thr = np.where(dof >= 1, chi2.isf(alpha, np.maximum(dof, 1)), np.nan)
    stat = fix.statistic()
    failed = fix.valid & (dof >= 1) & (stat > thr)
    excluded = np.zeros(len(tow), dtype=np.int64)
    rows, cols = [], []
    for i in np.flatnonzero(failed & (n_used >= 6)):
        for j in np.flatnonzero(fix.used[i]):
            rows.append(i)
            cols.append(j)
    if rows:
        ri, cj = np.array(rows), np.array(cols)
        h = have[ri].copy()
        h[np.arange(ri.size), cj] = False
        cand = _position(s, tow[ri], pr[ri], h, sig0[ri], cn0[ri], fix.r[ri].copy(),
                         fix.b[ri].copy(), coarse=False)
        c_stat = cand.statistic()
        c_dof = cand.used.sum(axis=1) - 4
        c_thr = chi2.isf(alpha, np.maximum(c_dof, 1))
        for i in np.unique(ri):
            k = np.flatnonzero(ri == i)
            best = k[np.argmin(c_stat[k])]
            if cand.valid[best] and c_dof[best] >= 1 and c_stat[best] <= c_thr[best]:
                for name in ("r", "b", "cov", "used", "sigma", "res", "iono", "tropo", "valid",
                             "G"):
                    getattr(fix, name)[i] = getattr(cand, name)[best]
                for name in ("r_sat_e", "v_sat_e", "clock_bias_s", "clock_drift_s_per_s",
                             "elevation", "azimuth", "los_e", "range_m", "tau_s", "t_tx"):
                    getattr(fix.geo, name)[i] = getattr(cand.geo, name)[best]
                excluded[i] = int(s.prn[cj[best]])
                stat[i], thr[i] = c_stat[best], c_thr[best]
    ok = fix.valid & np.isfinite(thr) & (stat <= np.where(np.isfinite(thr), thr, -1.0))
    return fix, np.where(fix.valid, stat, np.nan), thr, ok, excluded


def single_point(
    obs: GnssObservables,
    ephemerides: EphemerisLike | StateSource,
    *,
    r0_e: ArrayLike | None = None,
    min_sats: int = 4,
    max_iter: int = 10,
    tol_m: float = 1e-4,
    on_missing_ephemeris: Literal["raise", "skip"] = "raise",
    apply_tgd: bool | None = None,
    ionosphere: Ionosphere = "none",
    klobuchar: Klobuchar | None = None,
    troposphere: Troposphere = "none",
    tropo_mapping: TropoMapping = "black_eisner",
    relative_humidity: float = 0.5,
    elevation_mask_deg: float | None = None,
    weighting: Weighting = "given",
    raim: bool = False,
    raim_false_alarm: float = 1e-3,
) -> PointSolutions:
    """Weighted least-squares position, velocity and clock of the antenna at each epoch.

    Position and clock bias by Gauss-Newton on the pseudorange model::

        P = |r_sat - r| + b - c dt_sv + I + T

    (weights ``1 / sigma^2``), first with the satellites at ``tow - 75 ms``
    from a start under the satellites' centroid (or ``r0_e``) without
    corrections, then with the light-time and Sagnac geometry of
    :func:`insgnss.gnss.satellites.signal_geometry` recomputed at each iterate
    together with the elevations, the mask, the weights and the delays ``I``
    (ionosphere) and ``T`` (troposphere). For observables on the receiver's
    time tags (``obs.time_tag == "receiver"``, as RINEX gives them) the
    reception time is ``tow - b / c`` (a receiver clock error of 1 ms would
    otherwise move each satellite by up to 0.8 m along its line of sight).
    Velocity and drift by linear weighted least squares on the range rates at
    the solution (the model of :func:`insgnss.gnss.satellites.range_rate_model`).
    Epochs with fewer than ``min_sats`` usable pseudoranges get no solution
    (NaN, ``valid_*`` False); they are not extrapolated.

    Parameters
    ----------
    obs : GnssObservables
    ephemerides : Ephemeris sequence, EphemerisTable, or StateSource
        Broadcast records, or satellite states from elsewhere
        (:data:`insgnss.gnss.satellites.StateSource`, on ``obs.tow``'s axis);
        a source is asked for every observed satellite, ``apply_tgd`` does not
        apply to it.
    r0_e : array_like, shape (3,) or (n, 3), optional
        Starting position [m].
    min_sats : int
        At least 4 (three position coordinates and the clock).
    max_iter, tol_m
        Gauss-Newton iterations per stage and convergence threshold [m].
    on_missing_ephemeris : {"raise", "skip"}
        See :func:`insgnss.gnss.tight.build_measurements`.
    apply_tgd : bool, optional
        Subtract T_GD from the satellite clock (IS-GPS-200 20.3.3.3.3.2).
        Default: True for the single-frequency L1 pseudorange, False for the
        ionosphere-free combination, which must not take it.
    ionosphere : {"none", "klobuchar", "iono-free"}
        ``"klobuchar"``: the broadcast model
        (:func:`insgnss.gnss.atmosphere.klobuchar_delay_m`) with the
        coefficients ``klobuchar``; ``"iono-free"``: the combination of the L1
        and L2 pseudoranges (``obs.pseudorange_l2_m`` needed,
        :func:`insgnss.gnss.atmosphere.iono_free`), its sigma 2.98 times that
        of one pseudorange.
    klobuchar : Klobuchar, optional
        The broadcast coefficients (e.g. ``read_rinex_header(nav).klobuchar``).
    troposphere : {"none", "saastamoinen"}
        ``"saastamoinen"``: :func:`insgnss.gnss.atmosphere.tropo_delay_m` at
        the iterate's latitude and height.
    tropo_mapping : {"black_eisner", "cosecant"}
        Mapping function of the troposphere.
    relative_humidity : float
        Relative humidity of the standard atmosphere of the troposphere
        model, in [0, 1] (0.5; RTKLIB 2.4.2 takes 0.7).
    elevation_mask_deg : float, optional
        Pseudoranges of satellites below it are not used [deg] (default: all).
    weighting : {"given", "elevation", "cn0"}
        ``"given"``: ``obs.sigma_pr_m``; ``"elevation"``: ``sigma_pr_m
        sqrt((1 + 1 / sin^2 E) / 2)``, the ``a^2 + b^2 / sin^2 E`` variance
        model with ``a = b`` (``sigma_pr_m`` at the zenith, 4.1 times it at 10
        deg); ``"cn0"``: :func:`insgnss.gnss.observables.sigma_from_cn0`
        (``sigma_pr_m`` at 45 dB-Hz; needs ``obs.cn0_dbhz``).
    raim : bool
        Test each epoch's weighted residuals ``sum (v / sigma)^2`` against
        the chi-square bound with ``n - 4`` degrees of freedom; where it fails
        and at least 6 pseudoranges are used, re-solve without each satellite
        in turn and keep the solution without the one that leaves the smallest
        statistic, if that passes (``excluded_prn``). The test is as good as
        the sigmas are.
    raim_false_alarm : float
        Probability of the bound, in (0, 0.5).

    Returns
    -------
    PointSolutions

    Raises
    ------
    ValueError
        An option that is not one of those listed, ``"klobuchar"`` without
        coefficients, ``"iono-free"`` without L2 pseudoranges or with
        ``apply_tgd=True``, ``"cn0"`` weighting without C/N0, a humidity
        outside [0, 1], a mask outside [-90, 90] deg.
    TypeError
        ``obs`` that is not GnssObservables, ``klobuchar`` that is not a
        Klobuchar.
    """
    if not isinstance(obs, GnssObservables):
        raise TypeError(f"Expected `obs` to be GnssObservables, got {type(obs).__name__}")
    if int(min_sats) != min_sats or min_sats < 4:
        raise ValueError(f"Expected `min_sats` to be an integer >= 4, got {min_sats!r}")
    for arg, value, options in (("ionosphere", ionosphere, ("none", "klobuchar", "iono-free")),
                                ("troposphere", troposphere, ("none", "saastamoinen")),
                                ("tropo_mapping", tropo_mapping, ("black_eisner", "cosecant")),
                                ("weighting", weighting, ("given", "elevation", "cn0"))):
        if value not in options:
            raise ValueError(f"Expected `{arg}` one of {list(options)}, got {value!r}")
    if ionosphere == "klobuchar":
        if klobuchar is None:
            raise ValueError("ionosphere='klobuchar' needs the broadcast coefficients: pass "
                             "`klobuchar` (e.g. read_rinex_header(nav_file).klobuchar)")
        if not isinstance(klobuchar, Klobuchar):
            raise TypeError(f"Expected `klobuchar` to be a Klobuchar, got "
                            f"{type(klobuchar).__name__}")
    if ionosphere == "iono-free":
        if obs.pseudorange_l2_m is None:
            raise ValueError("ionosphere='iono-free' needs L2 pseudoranges: "
                             "`obs.pseudorange_l2_m` is None")
        if apply_tgd:
            raise ValueError("Expected `apply_tgd` False or None with ionosphere='iono-free': "
                             "T_GD is the single-frequency L1 user's term (IS-GPS-200 "
                             "20.3.3.3.3.2); the broadcast clock refers to the L1/L2 "
                             "ionosphere-free combination already")
    tgd = (ionosphere != "iono-free") if apply_tgd is None else bool(apply_tgd)
    mask = -90.0 if elevation_mask_deg is None else float(elevation_mask_deg)
    if not np.isfinite(mask) or abs(mask) > 90.0:
        raise ValueError(f"Expected `elevation_mask_deg` in [-90, 90] deg, got {num(mask)}")
    alpha = float(raim_false_alarm)
    if not 0.0 < alpha < 0.5:
        raise ValueError(f"Expected `raim_false_alarm` in (0, 0.5), got {num(alpha)}")

    n = len(obs)
    table = as_satellite_source(ephemerides)
    have_eph, _, _ = usable_columns(obs, table, on_missing_ephemeris)
    prn = obs.prn[have_eph]
    pr = obs.pseudorange_m[:, have_eph]
    if ionosphere == "iono-free":
        assert obs.pseudorange_l2_m is not None
        pr = iono_free(pr, obs.pseudorange_l2_m[:, have_eph])
    rr = obs.range_rate_mps[:, have_eph]
    have = np.isfinite(pr)
    sig0 = np.where(have, obs.sigma_pr_m[:, have_eph], 1.0)
    cn0 = obs.cn0_dbhz[:, have_eph]
    if weighting == "cn0" and not np.all(np.isfinite(cn0[have])):
        raise ValueError("weighting='cn0' needs the C/N0 of every pseudorange: "
                         "`obs.cn0_dbhz` is NaN where a pseudorange is given")
    w_rr = np.where(np.isfinite(rr), 1.0 / np.where(np.isfinite(rr), obs.sigma_rr_mps[:, have_eph],
                                                    1.0) ** 2, 0.0)
    rr0 = np.nan_to_num(rr)
    m = len(prn)
    setup = _Setup(table=table, prn=prn, apply_tgd=tgd, ionosphere=ionosphere,
                   klobuchar=klobuchar, troposphere=troposphere, mapping=tropo_mapping,
                   humidity=_humidity(relative_humidity),
                   mask_rad=float(np.radians(mask)), weighting=weighting,
                   receiver_time=obs.time_tag == "receiver", min_sats=int(min_sats),
                   max_iter=int(max_iter), tol_m=float(tol_m))
    settings = {"ionosphere": ionosphere, "troposphere": troposphere,
                "tropo_mapping": tropo_mapping if troposphere != "none" else "",
                "relative_humidity": f"{relative_humidity:g}" if troposphere != "none" else "",
                "weighting": weighting, "elevation_mask_deg": f"{mask:g}",
                "apply_tgd": str(tgd), "time_tag": obs.time_tag, "raim": str(bool(raim))}

    nan, nan3 = np.nan, np.full((n, 3), np.nan)
    if not m:
        zeros_nm = np.zeros((n, 0))
        nan_n = np.full(n, np.nan)
        return PointSolutions(
            t=obs.t, tow=obs.tow, r_e=nan3, v_e=nan3.copy(), clock_bias_m=nan_n,
            clock_drift_mps=nan_n.copy(), cov_r_e=np.full((n, 3, 3), nan),
            cov_v_e=np.full((n, 3, 3), nan), sigma_clock_bias_m=nan_n.copy(),
            sigma_clock_drift_mps=nan_n.copy(), n_pr=np.zeros(n, dtype=np.int64),
            n_rr=np.zeros(n, dtype=np.int64), valid_r=np.zeros(n, bool),
            valid_v=np.zeros(n, bool), pdop=nan_n.copy(), residual_rms_m=nan_n.copy(),
            prn=prn, residual_m=zeros_nm, used=zeros_nm.astype(bool), sigma_pr_m=zeros_nm,
            elevation=zeros_nm, azimuth=zeros_nm, iono_delay_m=zeros_nm,
            tropo_delay_m=zeros_nm, gdop=nan_n.copy(), hdop=nan_n.copy(), vdop=nan_n.copy(),
            tdop=nan_n.copy(), raim_statistic=nan_n.copy(), raim_threshold=nan_n.copy(),
            raim_ok=np.zeros(n, bool), excluded_prn=np.zeros(n, dtype=np.int64),
            settings=settings,
        )

    # starting point: under the centroid of the satellites observed at each epoch
    if r0_e is None:
        st = _states_at(table, prn[None, :], obs.tow[:, None] - 0.075, tgd)
        cen = np.einsum("nm,nmi->ni", have.astype(float), st.r_e)
        norm = np.linalg.norm(cen, axis=1, keepdims=True)
        r = np.where(norm > 0, cen / np.where(norm > 0, norm, 1.0), [[1.0, 0.0, 0.0]]) * earth.A
    else:
        r = np.array(np.broadcast_to(as_array(r0_e, "r0_e"), (n, 3)), dtype=float)
    fix = _position(setup, obs.tow, pr, have, sig0, cn0, r, np.zeros(n), coarse=True)
    if raim:
        fix, stat, thr, raim_ok, excluded = _raim(setup, fix, obs.tow, pr, have, sig0, cn0,
                                                  alpha)
    else:
        n_used = fix.used.sum(axis=1)
        thr = np.where(n_used >= 5, chi2.isf(alpha, np.maximum(n_used - 4, 1)), np.nan)
        stat = np.where(fix.valid, fix.statistic(), np.nan)
        raim_ok = fix.valid & np.isfinite(thr) & (np.nan_to_num(stat) <= np.nan_to_num(thr))
        excluded = np.zeros(n, dtype=np.int64)
    valid_r = fix.valid
    n_pr = fix.used.sum(axis=1)
    r, b, cov, geo = fix.r, fix.b, fix.cov, fix.geo
    res = fix.res
    res_rms = np.sqrt(np.nansum(res**2, axis=1) / np.maximum(n_pr, 1))
    gdop, pdop, hdop, vdop, tdop = _dops(fix)

    # velocity and drift: linear in (v, d) at the position solution
    w_rr = np.where(fix.geo.elevation >= setup.mask_rad, w_rr, 0.0)
    n_rr = (w_rr > 0).sum(axis=1)
    valid_v = valid_r & (n_rr >= min_sats)
    d = geo.r_sat_e - r[:, None, :]
    rho = np.linalg.norm(d, axis=-1)
    u = d / rho[..., None]
    k = 1.0 + np.sum(u * geo.v_sat_inertial_e, axis=-1) / C_LIGHT
    s = C_LIGHT * geo.clock_drift_s_per_s
    f = 1.0 + s / C_LIGHT
    y_v = np.where(w_rr > 0, rr0 - (f * np.sum(u * geo.v_sat_e, axis=-1) / k - s), 0.0)
    Gv = np.concatenate([-(f / k)[..., None] * u, np.ones(k.shape + (1,))], axis=-1)
    xv, cov_v4 = _batched_wls(Gv, w_rr, y_v, valid_v)
    v, dclk = xv[:, :3], xv[:, 3]

    observed = np.isfinite(pr)
    vr = valid_r[:, None]
    return PointSolutions(
        t=obs.t, tow=obs.tow,
        r_e=np.where(vr, r, nan),
        v_e=np.where(valid_v[:, None], v, nan),
        clock_bias_m=np.where(valid_r, b, nan),
        clock_drift_mps=np.where(valid_v, dclk, nan),
        cov_r_e=np.where(valid_r[:, None, None], cov[:, :3, :3], nan),
        cov_v_e=np.where(valid_v[:, None, None], cov_v4[:, :3, :3], nan),
        sigma_clock_bias_m=np.where(valid_r, np.sqrt(cov[:, 3, 3]), nan),
        sigma_clock_drift_mps=np.where(valid_v, np.sqrt(cov_v4[:, 3, 3]), nan),
        n_pr=n_pr, n_rr=n_rr, valid_r=valid_r, valid_v=valid_v,
        pdop=np.where(valid_r, pdop, nan), residual_rms_m=np.where(valid_r, res_rms, nan),
        prn=prn,
        residual_m=np.where(vr & fix.used, res, nan),
        used=fix.used & vr,
        sigma_pr_m=np.where(vr & fix.used, fix.sigma, nan),
        elevation=np.where(observed, geo.elevation, nan),
        azimuth=np.where(observed, geo.azimuth, nan),
        iono_delay_m=np.where(observed, fix.iono, nan),
        tropo_delay_m=np.where(observed, fix.tropo, nan),
        gdop=np.where(valid_r, gdop, nan), hdop=np.where(valid_r, hdop, nan),
        vdop=np.where(valid_r, vdop, nan), tdop=np.where(valid_r, tdop, nan),
        raim_statistic=stat, raim_threshold=thr, raim_ok=raim_ok & valid_r,
        excluded_prn=excluded, settings=settings,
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
