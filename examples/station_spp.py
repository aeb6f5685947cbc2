"""Single-point positioning of two real GPS stations, correction by correction.

One hour of real dual-frequency observations (RINEX 2.10, 30 s, C1/P2/L1/L2) of
the GEONET stations 0759 and 3040 (GSI, Japan; shipped with the package, see
``insgnss/data/geonet_README.md``), solved epoch by epoch by weighted least
squares (:func:`insgnss.gnss.spp.single_point`, 10 deg elevation mask, sigma
0.5 m at the zenith growing as ``sqrt((1 + 1/sin^2 E) / 2)``) with the
corrections switched on one by one:

- none; broadcast Klobuchar ionosphere only; Saastamoinen troposphere only;
- Klobuchar + Saastamoinen (the single-frequency L1 solution);
- Klobuchar + Saastamoinen on carrier-smoothed code (Hatch filter, 150 s);
- ionosphere-free L1/L2 + Saastamoinen, on raw and on carrier-smoothed code (600 s).

The table gives the errors against the header positions in the local north,
east, down frame: the mean of each axis, the horizontal and the 3-D RMS over the
120 epochs, next to what RTKLIB 2.4.2 reaches on 0759 with the same data and mask.
Then the tightly coupled filter (:func:`insgnss.gnss.tight.tight_filter`, 17
states) on the same corrected pseudoranges and on range rates from the L1 phase
(the files hold no Doppler), with a simulated tactical IMU at rest at each
station (exact increments plus the errors of ``TACTICAL``) and the clock started
from the single-point solution: its position errors at the epochs after the
first 5 minutes next to the single-point ones, and its velocity error.

Two diagnostics of why raw-code iono-free stays near 3 m (``docs/real_gnss.md``):
the solution with RTKLIB 2.4.2's own models (70 % humidity, ``1 / cos z``
mapping, its variance model), which reproduces RTKLIB's figures at 0759; and the
iono-free solution with the other station's per-satellite mean residuals taken
out (the biases the two stations, 3.3 km apart, share).

The last line is ``spp_horizontal_rms_m=<number>``: station 0759 with broadcast
ionosphere and Saastamoinen on raw code.

Run: ``python examples/station_spp.py``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from insgnss.earth import C_ne, ecef_to_geodetic
from insgnss.ekf import InitialSigmas
from insgnss.errors import NAV15
from insgnss.gnss.atmosphere import IONO_FREE_GAIN_L1, IONO_FREE_GAIN_L2, iono_free
from insgnss.gnss.observables import from_rinex
from insgnss.gnss.satellites import C_LIGHT, pseudorange_model, signal_geometry
from insgnss.gnss.spp import PointSolutions, pseudorange_corrections, single_point
from insgnss.gnss.tight import TCXO, build_measurements, tight_filter
from insgnss.imu import TACTICAL
from insgnss.io.stations import GEONET_STATIONS, load_geonet
from insgnss.measurements import inject_error
from insgnss.sim.imu_errors import corrupt_imu
from insgnss.sim.trajectory import Trajectory, imu_increments

#: (label, ionosphere, troposphere, carrier smoothing [s] or None)
CASES = (
    ("none", "none", "none", None),
    ("klobuchar", "klobuchar", "none", None),
    ("saastamoinen", "none", "saastamoinen", None),
    ("klobuchar+saastamoinen", "klobuchar", "saastamoinen", None),
    ("klobuchar+saastamoinen, smoothed 150 s", "klobuchar", "saastamoinen", 150.0),
    ("iono-free+saastamoinen", "iono-free", "saastamoinen", None),
    ("iono-free+saastamoinen, smoothed 600 s", "iono-free", "saastamoinen", 600.0),
)

#: RTKLIB 2.4.2 rnx2rtkp on 0759, 10 deg mask (data README): (mean N, E, D, horiz., 3-D) [m]
RTKLIB_0759 = {
    "none": (0.76, -0.68, -14.47, 1.47, 14.63),
    "klobuchar+saastamoinen": (-0.24, -0.08, 0.59, 0.52, 1.21),
    "iono-free+saastamoinen": (-0.05, -0.40, -2.17, 1.08, 3.05),
}

SIGMA_ZENITH_M = 0.5  #: pseudorange sigma at the zenith [m]
MASK_DEG = 10.0  #: elevation mask [deg]


def _scores(sol: PointSolutions, st: Any) -> dict[str, Any]:
    geo = ecef_to_geodetic(st.reference_r_e)
    err_n = (sol.r_e - st.reference_r_e) @ C_ne(geo.lat, geo.lon)
    ok = sol.valid_r
    e = err_n[ok]
    return {
        "n_epochs": int(ok.sum()),
        "mean_ned_m": e.mean(axis=0),
        "horizontal_rms_m": float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))),
        "rms_3d_m": float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
        "n_raim_exclusions": int((sol.excluded_prn > 0).sum()),
        "mean_satellites": float(sol.n_pr[ok].mean()),
        "median_hdop": float(np.median(sol.hdop[ok])),
    }


def solve(station: str, ionosphere: str, troposphere: str, smoothing_s: float | None, *,
          mask_deg: float = MASK_DEG, weighting: str = "elevation") -> dict[str, Any]:
    """One station, one set of corrections: the error statistics against the header position.

    ``mask_deg`` and ``weighting`` (of :func:`insgnss.gnss.spp.single_point`) are
    the table's unless given (``docs/real_gnss.md`` compares others).
    """
    st = load_geonet(station)
    obs = from_rinex(st.obs, sigma_pr_m=SIGMA_ZENITH_M, smoothing_s=smoothing_s)
    sol = single_point(obs, st.ephemerides, ionosphere=ionosphere,  # type: ignore[arg-type]
                       klobuchar=st.klobuchar, troposphere=troposphere,  # type: ignore[arg-type]
                       elevation_mask_deg=mask_deg, weighting=weighting,  # type: ignore[arg-type]
                       raim=True)
    return _scores(sol, st)


def rtklib_models(station: str, ionosphere: str, *, tropo_mapping: str = "cosecant",
                  relative_humidity: float = 0.7) -> dict[str, Any]:
    """The solution with RTKLIB 2.4.2 p13's models in place of the library's defaults.

    From its source (``src/pntpos.c``, ``rtkcmn.c``): Saastamoinen at 70 %
    humidity mapped with ``1 / cos z``; no RAIM; the variance of each pseudorange
    ``100^2 (0.003^2 + 0.003^2 / sin E)`` (its b term over sin E), times 9 for
    iono-free, plus the broadcast URA's (2.4 m: every SV accuracy in these files
    is 0-2 m), the code bias term 0.3^2, the troposphere's ``(0.3 / (sin E +
    0.1))^2`` and, with Klobuchar, ``(0.5 I)^2`` [m^2]; weights recomputed from
    the elevations and delays of the previous solution (three passes).
    ``tropo_mapping`` and ``relative_humidity`` put the library's troposphere
    back in (``"black_eisner"``, 0.5) to separate the weights' share.
    """
    st = load_geonet(station)
    obs = from_rinex(st.obs, sigma_pr_m=SIGMA_ZENITH_M)
    kw: dict[str, Any] = dict(ionosphere=ionosphere, klobuchar=st.klobuchar,
                              troposphere="saastamoinen", tropo_mapping=tropo_mapping,
                              relative_humidity=relative_humidity,
                              elevation_mask_deg=MASK_DEG)
    sol = single_point(obs, st.ephemerides, weighting="elevation", **kw)
    iono_free_case = ionosphere == "iono-free"
    gain = float(np.hypot(IONO_FREE_GAIN_L1, IONO_FREE_GAIN_L2)) if iono_free_case else 1.0
    cols = np.isin(obs.prn, sol.prn)
    for _ in range(3):
        s = np.sin(sol.elevation)
        var = 100.0**2 * (0.003**2 + 0.003**2 / s) * (9.0 if iono_free_case else 1.0)
        var = var + 2.4**2 + 0.3**2 + (0.3 / (s + 0.1)) ** 2 + (0.5 * sol.iono_delay_m) ** 2
        sig = obs.sigma_pr_m.copy()
        sig[:, cols] = np.where(np.isfinite(var), np.sqrt(var), 1.0) / gain  # "given" x gain
        sol = single_point(dataclasses.replace(obs, sigma_pr_m=sig), st.ephemerides,
                           weighting="given", **kw)
    return _scores(sol, st)


def mean_residuals_at_truth(station: str) -> dict[int, float]:
    """Each satellite's mean iono-free residual at the header position over the hour [m].

    Pseudorange minus the modelled range, satellite clock and Saastamoinen delay,
    the receiver clock taken out as the weighted mean of each epoch's residuals.
    """
    st = load_geonet(station)
    obs = from_rinex(st.obs, sigma_pr_m=SIGMA_ZENITH_M)
    sol = single_point(obs, st.ephemerides, ionosphere="iono-free", troposphere="saastamoinen",
                       elevation_mask_deg=MASK_DEG, weighting="elevation",
                       r0_e=st.reference_r_e)
    r = np.broadcast_to(st.reference_r_e, (len(obs), 3))
    cols = np.isin(obs.prn, sol.prn)
    geo = signal_geometry(r, obs.tow - sol.clock_bias_m / C_LIGHT, st.ephemerides, sol.prn,
                          apply_tgd=False)
    _, tropo = pseudorange_corrections(r, geo, troposphere="saastamoinen")
    assert obs.pseudorange_l2_m is not None
    pr = iono_free(obs.pseudorange_m[:, cols], obs.pseudorange_l2_m[:, cols])
    v = pr - pseudorange_model(r, np.zeros(len(obs)), geo) - tropo
    w = np.where(sol.used, 1.0 / np.where(sol.used, sol.sigma_pr_m, 1.0) ** 2, 0.0)
    v = v - (np.nan_to_num(v) * w).sum(axis=1, keepdims=True) / w.sum(axis=1, keepdims=True)
    return {int(p): float(v[sol.used[:, j], j].mean()) for j, p in enumerate(sol.prn)
            if sol.used[:, j].any()}


def common_biases_removed(station: str, other: str) -> dict[str, Any]:
    """Iono-free at ``station`` with ``other``'s per-satellite mean residuals taken out.

    Not a single-point solution (it uses the other station's known position): a
    measurement of how much of the error the two stations share.
    """
    st = load_geonet(station)
    means = mean_residuals_at_truth(other)
    obs = from_rinex(st.obs, sigma_pr_m=SIGMA_ZENITH_M)
    bias = np.array([means.get(int(p), 0.0) for p in obs.prn])
    obs = dataclasses.replace(obs, pseudorange_m=obs.pseudorange_m - bias / IONO_FREE_GAIN_L1)
    sol = single_point(obs, st.ephemerides, ionosphere="iono-free", troposphere="saastamoinen",
                       elevation_mask_deg=MASK_DEG, weighting="elevation", raim=True)
    return _scores(sol, st)


def tight(station: str, imu_rate_hz: float = 10.0, seed: int = 1) -> dict[str, Any]:
    """The tightly coupled filter at a station with a simulated tactical IMU at rest.

    Pseudoranges as the single-point solution with Klobuchar + Saastamoinen uses
    them (mask, weights), on GPS time through its clock; range rates from the L1
    phase (sigma 2 cm/s); the IMU level to 0.014 deg and 1 deg off in heading at
    the start, the position at the first single-point fix.
    """
    st = load_geonet(station)
    o = st.obs
    corr = dict(ionosphere="klobuchar", klobuchar=st.klobuchar, troposphere="saastamoinen")
    t_rel = o.t_gps - o.t_gps[0]
    raw = from_rinex(o, sigma_pr_m=SIGMA_ZENITH_M, sigma_rr_mps=0.02, range_rate="phase",
                     t=t_rel)
    sol = single_point(raw, st.ephemerides, elevation_mask_deg=MASK_DEG,
                       weighting="elevation", **corr)  # type: ignore[arg-type]
    obs = dataclasses.replace(
        raw, pseudorange_m=np.where(sol.used, raw.pseudorange_m, np.nan),
        sigma_pr_m=np.where(sol.used, sol.sigma_pr_m, np.nan),
    ).with_gps_time(sol.clock_bias_m)
    tm = build_measurements(obs, st.ephemerides, sol.r_e, elevation_mask_deg=MASK_DEG,
                            **corr)  # type: ignore[arg-type]
    geo = ecef_to_geodetic(st.reference_r_e)
    C = C_ne(geo.lat, geo.lon)
    traj = Trajectory.stationary(float(geo.lat), float(geo.lon), float(geo.h),
                                 float(t_rel[-1]) + 1.0, yaw=np.radians(30.0))
    t_imu = np.arange(0.0, t_rel[-1] + 1.0 / imu_rate_hz + 1e-9, 1.0 / imu_rate_hz)
    inc = imu_increments(traj, t_imu)
    imu = corrupt_imu(inc.dtheta, inc.dv, t_imu, TACTICAL, rng=seed)
    dx = NAV15.pack(dx_e=sol.r_e[0] - st.reference_r_e,
                    psi_e=C @ np.radians([0.014, -0.014, 1.0]))
    nav0 = inject_error(traj.state(0.0), dx, NAV15)
    drift0 = (sol.clock_bias_m[1] - sol.clock_bias_m[0]) / (t_rel[1] - t_rel[0])
    kf = tight_filter(nav0, TACTICAL, [], clock=TCXO, layout=NAV15,
                      initial=InitialSigmas(position_m=2.0, velocity_mps=0.05,
                                            tilt_rad=np.radians(0.02), yaw_rad=np.radians(2.0)),
                      clock_init=(float(sol.clock_bias_m[0]), float(drift0), 2.0, 0.5))
    res = kf.run(t_imu[1:], imu.dtheta_p, imu.dv_p, tm.flat(1), record_interval_s=0.0)
    nav = res.solution_epoch
    at = np.flatnonzero(np.isin(nav.t, t_rel))
    k = np.searchsorted(t_rel, nav.t[at])
    after = nav.t[at] >= 300.0
    e = ((nav.r_e[at] - traj.states(nav.t[at]).r_e) @ C)[after]
    e_spp = ((sol.r_e[k] - st.reference_r_e) @ C)[after]
    sig = res.sigma_ned[at][after, :3]
    return {
        "mean_ned_m": e.mean(axis=0),
        "horizontal_rms_m": float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))),
        "rms_3d_m": float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
        "spp_rms_3d_m": float(np.sqrt(np.mean(np.sum(e_spp**2, axis=1)))),
        "max_error_over_sigma": float(np.max(np.abs(e) / sig)),
        "velocity_rms_mps": float(np.sqrt(np.mean(np.sum(nav.v_e[at][after] ** 2, axis=1)))),
        "drift_increment_rms_mps": float(np.sqrt(np.mean(np.diff(res.aux["clk"][at, 1]) ** 2))),
    }


def main(verbose: bool = True) -> dict[str, Any]:
    """Solve both stations with every set of corrections; print the table; return the numbers.

    Returns
    -------
    dict
        ``results[station][label]`` (the statistics of :func:`solve`), ``rtklib_0759``,
        ``rtklib_models[(station, ionosphere)]`` (:func:`rtklib_models`),
        ``common_biases_removed[station]`` (:func:`common_biases_removed`), ``tight``,
        and ``spp_horizontal_rms_m`` (0759, Klobuchar + Saastamoinen, raw code).
    """
    results: dict[str, dict[str, dict[str, Any]]] = {}
    for station in GEONET_STATIONS:
        results[station] = {label: solve(station, iono, tropo, sm)
                            for label, iono, tropo, sm in CASES}
    h = results["0759"]["klobuchar+saastamoinen"]["horizontal_rms_m"]
    tight_results = {station: tight(station) for station in GEONET_STATIONS}
    rtk = {(station, iono): rtklib_models(station, iono) for station in GEONET_STATIONS
           for iono in ("klobuchar", "iono-free")}
    shared = {"0759": common_biases_removed("0759", "3040"),
              "3040": common_biases_removed("3040", "0759")}
    if verbose:
        print(f"Single-point positioning, {MASK_DEG:g} deg mask, elevation weights "
              f"({SIGMA_ZENITH_M:g} m at the zenith), RAIM on; errors against the header "
              "positions [m]")
        head = (f"{'station':7s} {'corrections':40s} {'mean N':>7s} {'mean E':>7s} "
                f"{'mean D':>7s} {'horiz.':>7s} {'3-D':>7s} {'excl.':>5s}")
        print(head)
        print("-" * len(head))
        for station, rows in results.items():
            for label, r in rows.items():
                n, e, d = r["mean_ned_m"]
                print(f"{station:7s} {label:40s} {n:7.2f} {e:7.2f} {d:7.2f} "
                      f"{r['horizontal_rms_m']:7.3f} {r['rms_3d_m']:7.3f} "
                      f"{r['n_raim_exclusions']:5d}")
        for label, (n, e, d, hr, d3) in RTKLIB_0759.items():
            print(f"{'RTKLIB':7s} {'0759 ' + label:40s} {n:7.2f} {e:7.2f} {d:7.2f} "
                  f"{hr:7.3f} {d3:7.3f}")
        for (station, iono), r in rtk.items():
            n, e, d = r["mean_ned_m"]
            label = f"{iono}+saastamoinen, RTKLIB's models"
            print(f"{station:7s} {label:40s} {n:7.2f} {e:7.2f} {d:7.2f} "
                  f"{r['horizontal_rms_m']:7.3f} {r['rms_3d_m']:7.3f}")
        for station, r in shared.items():
            n, e, d = r["mean_ned_m"]
            other = "3040" if station == "0759" else "0759"
            label = f"iono-free, {other}'s satellite biases out"
            print(f"{station:7s} {label:40s} {n:7.2f} {e:7.2f} {d:7.2f} "
                  f"{r['horizontal_rms_m']:7.3f} {r['rms_3d_m']:7.3f}")
        print()
        print("Tightly coupled (tactical IMU simulated at rest, Klobuchar + Saastamoinen, range "
              "rates from the L1 phase), epochs after the first 5 min [m, m/s]")
        print(f"{'station':7s} {'mean N':>7s} {'mean E':>7s} {'mean D':>7s} {'horiz.':>7s} "
              f"{'3-D':>7s} {'SPP 3-D':>7s} {'|e|/sig':>7s} {'vel.':>7s} {'d drift':>7s}")
        for station, r in tight_results.items():
            n, e, d = r["mean_ned_m"]
            print(f"{station:7s} {n:7.2f} {e:7.2f} {d:7.2f} {r['horizontal_rms_m']:7.3f} "
                  f"{r['rms_3d_m']:7.3f} {r['spp_rms_3d_m']:7.3f} "
                  f"{r['max_error_over_sigma']:7.2f} {r['velocity_rms_mps']:7.3f} "
                  f"{r['drift_increment_rms_mps']:7.3f}")
        print(f"spp_horizontal_rms_m={h:.3f}")
    return {"results": results, "tight": tight_results, "rtklib_0759": RTKLIB_0759,
            "rtklib_models": rtk, "common_biases_removed": shared,
            "spp_horizontal_rms_m": h}


if __name__ == "__main__":
    main()
