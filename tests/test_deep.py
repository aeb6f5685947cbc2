"""Deep coupling workflow: signal model and its Jacobians, the batch measurement in the
library's tight filter, the kinematic filter, NEES consistency, threshold ordering.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from insgnss import ekf
from insgnss.errors import NAV15
from insgnss.gnss.satellites import (
    C_LIGHT,
    EphemerisTable,
    pseudorange_model,
    range_rate_model,
    signal_geometry,
)
from insgnss.gnss.tight import TCXO, TIGHT17, Pseudorange, RangeRate, tight_filter
from insgnss.gnss.tracking import CA_CHIP_M
from insgnss.imu import TACTICAL
from insgnss.measurements import inject_error
from insgnss.sim.gnss import nominal_constellation
from insgnss.strapdown import NavState
from insgnss.workflows.deep import (
    TRACKING_TCXO,
    DiscriminatorMeasurements,
    InsTrackingFilter,
    KinematicFilter,
    lock_loss_cn0,
    make_scenario,
    run_tracking,
    signal_model,
)

PRNS = np.array([3, 7, 12, 17, 21])


@pytest.fixture(scope="module")
def geometry():
    nav = NavState.from_geodetic(0.0, np.radians(48.78), np.radians(9.18), 300.0,
                                 v_n=[10.0, -5.0, 0.5])
    table = EphemerisTable.from_records(nominal_constellation(2300, 345600.0, 31))
    geo = signal_geometry(nav.r_e[None], np.array([356400.0]), table, PRNS,
                          elevation_mask_deg=-90.0)
    sats = (geo.r_sat_e[0], geo.v_sat_e[0], C_LIGHT * geo.clock_bias_s[0],
            C_LIGHT * geo.clock_drift_s_per_s[0])
    return nav, geo, sats


def test_signal_model_is_the_library_models(geometry) -> None:
    nav, geo, sats = geometry
    rho, rate, *_ = signal_model(nav.r_e, nav.v_e, 123.0, 4.5, *sats)
    np.testing.assert_allclose(rho, pseudorange_model(nav.r_e[None], [123.0], geo)[0],
                               rtol=0, atol=1e-7)
    np.testing.assert_allclose(rate, range_rate_model(nav.r_e[None], nav.v_e[None], [4.5],
                                                      geo)[0], rtol=0, atol=1e-9)


def test_signal_model_jacobians_against_finite_differences(geometry) -> None:
    nav, _, sats = geometry
    r, v = nav.r_e, nav.v_e
    _, _, dr, rr, rv = signal_model(r, v, 0.0, 0.0, *sats, jacobians=True)
    h = 1.0
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        p1, q1, *_ = signal_model(r + e, v, 0.0, 0.0, *sats)
        p0, q0, *_ = signal_model(r - e, v, 0.0, 0.0, *sats)
        np.testing.assert_allclose((p1 - p0) / (2 * h), dr[:, i], atol=1e-7)
        np.testing.assert_allclose((q1 - q0) / (2 * h), rr[:, i], atol=1e-10)
        p1, q1, *_ = signal_model(r, v + e, 0.0, 0.0, *sats)
        p0, q0, *_ = signal_model(r, v - e, 0.0, 0.0, *sats)
        np.testing.assert_allclose((q1 - q0) / (2 * h), rv[:, i], atol=1e-9)


def test_batch_measurement_equals_the_tight_modules_measurements(geometry) -> None:
    nav, _, sats = geometry
    r_sat, v_sat, clk, drift = sats
    aux = {"clk": np.array([50.0, 2.0])}
    rho, rate, *_ = signal_model(nav.r_e, nav.v_e, 50.0, 2.0, *sats)
    y_rho = rho + np.array([1.0, -2.0, 0.5, 3.0, -1.0])
    y_rate = rate + np.array([0.1, -0.05, 0.0, 0.02, 0.03])
    y_rho[1] = np.nan  # one satellite without a code measurement
    meas = DiscriminatorMeasurements(0.0, rho_m=y_rho, sigma_rho_m=np.full(5, 3.0),
                                     rate_mps=y_rate, sigma_rate_mps=np.full(5, 0.2),
                                     r_sat_e=r_sat, v_sat_e=v_sat, sat_clock_m=clk,
                                     sat_drift_mps=drift)
    w = nav.C_pe.T @ np.array([0.0, 0.0, 7.292115e-5])
    lin = meas.linearise(nav, w, TIGHT17, aux)
    singles = [Pseudorange(0.0, prn=int(p), rho_m=y_rho[j], sigma_m=3.0, r_sat_e=r_sat[j],
                           sat_clock_m=clk[j]) for j, p in enumerate(PRNS) if j != 1]
    singles += [RangeRate(0.0, prn=int(p), rate_mps=y_rate[j], sigma_mps=0.2,
                          r_sat_e=r_sat[j], v_sat_e=v_sat[j], sat_drift_mps=drift[j])
                for j, p in enumerate(PRNS)]
    lins = [m.linearise(nav, w, TIGHT17, aux) for m in singles]
    np.testing.assert_allclose(lin.z, np.concatenate([x.z for x in lins]), atol=1e-7)
    np.testing.assert_allclose(lin.H, np.concatenate([x.H for x in lins]), atol=1e-9)
    np.testing.assert_allclose(np.diag(lin.R), [9.0] * 4 + [0.04] * 5)
    # H against finite differences of predict() through the library's error definition
    H = meas.jacobian(nav, w, TIGHT17)
    for k in list(range(6)) + [15, 16]:
        dx = np.zeros(TIGHT17.dim)
        dx[k] = 1e-2 if k < 6 else 0.0
        a = dict(aux)
        if k >= 15:
            a = {"clk": aux["clk"] + 1e-2 * (np.arange(2) == k - 15)}
        h1 = meas.predict(inject_error(nav, dx, TIGHT17), w, a)
        h0 = meas.predict(nav, w, aux)
        np.testing.assert_allclose((h1 - h0) / 1e-2, H[:, k], atol=2e-6)


def test_batch_update_in_the_library_filter_equals_sequential_updates(geometry) -> None:
    nav, _, sats = geometry
    r_sat, v_sat, clk, drift = sats
    rho, rate, *_ = signal_model(nav.r_e, nav.v_e, 50.0, 2.0, *sats)
    y_rho = rho + np.array([1.0, -2.0, 0.5, 3.0, -1.0])
    y_rate = rate + np.array([0.1, -0.05, 0.0, 0.02, 0.03])
    batch = DiscriminatorMeasurements(0.0, rho_m=y_rho, sigma_rho_m=np.full(5, 3.0),
                                      rate_mps=y_rate, sigma_rate_mps=np.full(5, 0.2),
                                      r_sat_e=r_sat, v_sat_e=v_sat, sat_clock_m=clk,
                                      sat_drift_mps=drift)
    singles = [Pseudorange(0.0, prn=int(p), rho_m=y_rho[j], sigma_m=3.0, r_sat_e=r_sat[j],
                           sat_clock_m=clk[j]) for j, p in enumerate(PRNS)]
    singles += [RangeRate(0.0, prn=int(p), rate_mps=y_rate[j], sigma_mps=0.2, r_sat_e=r_sat[j],
                          v_sat_e=v_sat[j], sat_drift_mps=drift[j]) for j, p in enumerate(PRNS)]
    kw = dict(clock=TCXO, layout=NAV15, clock_init=(50.0, 2.0, 10.0, 1.0))
    a = tight_filter(nav, TACTICAL, [], **kw)
    b = tight_filter(nav, TACTICAL, [], **kw)
    a.update(batch, feedback=False)
    for m in singles:
        b.update(m, feedback=False)
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    np.testing.assert_allclose(a.P, b.P, atol=1e-9)


def test_kinematic_filter_propagates_constant_acceleration_exactly() -> None:
    kf = KinematicFilter(np.array([6.4e6, 0.0, 0.0]), np.array([1.0, 2.0, 3.0]), 10.0, 0.5,
                         (1.0, 0.1, 0.1, 1.0, 0.1), 1.0, TCXO)
    kf.x[6:9] = [0.5, -0.2, 0.1]
    for _ in range(100):
        kf.predict(0.01)
    np.testing.assert_allclose(kf.x[0:3] - [6.4e6, 0.0, 0.0],
                               np.array([1.0, 2.0, 3.0]) + 0.5 * np.array([0.5, -0.2, 0.1]),
                               atol=1e-9)
    np.testing.assert_allclose(kf.x[9:], [10.5, 0.5], atol=1e-12)
    # white jerk: the acceleration variance grows by q T
    assert kf.P[6, 6] == pytest.approx(0.1**2 + 1.0 * 1.0, rel=1e-9)


def test_make_scenario_checks_its_arguments() -> None:
    with pytest.raises(ValueError, match="kind"):
        make_scenario("spiral")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="imu_rate_hz"):
        make_scenario("constant", duration_s=1.0, imu_rate_hz=75.0)


@pytest.mark.slow
def test_deep_filter_is_consistent_at_high_cn0() -> None:
    # NEES of position and velocity (6 dof) at the end of 6 independent 6 s runs at
    # 45 dB-Hz: the sum is chi-square with 36 dof; 99 % interval
    nees = []
    for seed in range(6):
        sc = make_scenario("constant", duration_s=6.0, cn0_dbhz=45.0, rng=seed)
        run = run_tracking(sc, "deep", rng=100 + seed)
        nees.append(run.nees[-1])
        assert run.code_lock.all()
    lo, hi = stats.chi2.ppf([0.005, 0.995], 6 * len(nees))
    assert lo < np.sum(nees) < hi
    # the last 1 s of the last run: 10 satellites, code noise ~5 m per 20 ms: sub-metre
    assert np.sqrt(np.mean(np.sum(run.pos_error_e[-50:] ** 2, axis=1))) < 1.5


@pytest.mark.slow
def test_threshold_ordering_scalar_tight_deep_on_fixed_seeds() -> None:
    # C/N0 ramp at 1 dB/s from 40 dB-Hz; the receiver criterion (aligned and declared
    # locked). Measured (examples/deeply_coupled.py, 10 seeds at 0.5 dB/s): scalar
    # 18.4 +- 0.2, tight 18.2 +- 0.3, deep 15.4 +- 0.1 dB-Hz (bootstrap errors of the
    # median). Scalar vs tight (0.2 +- 0.4 dB) is not resolved by 10 runs: that part of
    # the ordering is a fixed-seed regression check (a 1.5 dB/s ramp reverses it);
    # deep vs scalar (3.0 +- 0.2 dB) is.
    thr = {m: [] for m in ("scalar", "tight", "deep")}
    for seed in (1, 2):
        sc = make_scenario("ramp", cn0_start_dbhz=40.0, ramp_start_s=5.0, ramp_db_per_s=1.0,
                           cn0_end_dbhz=10.0, rng=seed)
        for method in thr:
            run = run_tracking(sc, method, rng=50 + seed)  # type: ignore[arg-type]
            thr[method].append(lock_loss_cn0(run))
    s, t, d = (float(np.mean(thr[m])) for m in ("scalar", "tight", "deep"))
    assert s > t > d
    assert s - d > 2.0  # deep at least 2 dB below scalar (measured 3.0 +- 0.2 dB)


@pytest.mark.slow
def test_scalar_loss_of_lock_is_declared_by_the_detectors() -> None:
    # ramp 35 -> 5 dB-Hz at 2 dB/s: every scalar channel fails (frequency error beyond
    # the discriminator's +-25 Hz or code error beyond 0.5 chip) and its detector (C/N0
    # estimate over 1 s below 15 dB-Hz) declares it within 2.5 time constants of the
    # failure; above 22 dB-Hz (a 1 s estimate scatters by ~0.5 dB there) none is declared
    sc = make_scenario("ramp", cn0_start_dbhz=35.0, ramp_start_s=3.0, ramp_db_per_s=2.0,
                       cn0_end_dbhz=5.0, rng=3)
    run = run_tracking(sc, "scalar", rng=4)
    fail = (np.abs(run.freq_error_hz) > 25.0) | (np.abs(run.code_error_m) > 0.5 * CA_CHIP_M)
    lost = ~run.detector_lock
    assert lost[-1].all() and fail.any(axis=0).all()
    t_fail = run.t[np.argmax(fail, axis=0)]
    t_lost = run.t[np.argmax(lost, axis=0)]
    assert np.all(np.abs(t_lost - t_fail) < 2.5)
    assert not lost[run.cn0_dbhz.mean(axis=1) > 22.0].any()


@pytest.mark.slow
def test_ins_tracking_filter_is_the_library_tight_filter() -> None:
    # the same IMU data, initial state and discriminator measurements (every 20 ms, 2 s)
    # through insgnss.ekf.ErrorStateEKF (tight_filter, feedback at every update) and
    # through InsTrackingFilter (strapdown and Phi per 1 s chunk, x carried in between):
    # the estimates agree to a small fraction of their sigmas
    sc = make_scenario("constant", duration_s=2.0, cn0_dbhz=40.0, rng=5)
    tr = sc.truth
    rng = np.random.default_rng(6)
    init = ekf.InitialSigmas(position_m=3.0, velocity_mps=0.1, tilt_rad=np.radians(0.1),
                             yaw_rad=np.radians(0.5))
    b0, d0 = tr.clock_bias_m[0] + 2.0, tr.clock_drift_mps[0] - 0.05
    nav0 = inject_error(sc.truth0, np.r_[1.0, -2.0, 1.5, 0.05, 0.02, -0.03, np.zeros(9)], NAV15)
    lib = tight_filter(nav0, TACTICAL, [], clock=TRACKING_TCXO, layout=NAV15, initial=init,
                       clock_init=(b0, d0, 3.0, 0.1))
    ins = InsTrackingFilter(nav0, lib.P, (b0, d0), TACTICAL, TRACKING_TCXO, sc.imu_t,
                            sc.dtheta_p, sc.dv_p, sc.T_s / 2)
    mid = [0.5 * (a[1:] + a[:-1]) for a in (tr.r_sat_e, tr.v_sat_e, tr.sat_clock_m,
                                            tr.sat_drift_mps, tr.pseudorange_m,
                                            tr.range_rate_mps)]
    m = len(tr.prn)
    for k in range(sc.n_epochs):
        sats = tuple(a[k] for a in mid[:4])
        y_rho = mid[4][k] + rng.normal(0.0, 3.0, m)
        y_rate = mid[5][k] + rng.normal(0.0, 0.1, m)
        j = 2 * k
        lib.predict_unchecked(sc.imu_t[j:j + 1], sc.dtheta_p[j:j + 1], sc.dv_p[j:j + 1])
        lib.update(DiscriminatorMeasurements(float(sc.imu_t[j]), rho_m=y_rho,
                                             sigma_rho_m=np.full(m, 3.0), rate_mps=y_rate,
                                             sigma_rate_mps=np.full(m, 0.1),
                                             r_sat_e=sats[0], v_sat_e=sats[1],
                                             sat_clock_m=sats[2], sat_drift_mps=sats[3]))
        lib.predict_unchecked(sc.imu_t[j + 1:j + 2], sc.dtheta_p[j + 1:j + 2],
                              sc.dv_p[j + 1:j + 2])
        ins.step()
        rho_p, rate_p, dr, rr, rv = ins.signals(sats, True)
        Hr, Hv = ins.h_rows(dr, rr, rv)
        ins.update(np.r_[y_rho - rho_p, y_rate - rate_p], np.vstack([Hr, Hv]),
                   np.r_[np.full(m, 9.0), np.full(m, 0.01)])
        ins.step()
    r, v, b, d = ins.estimate()
    P_lib = lib.P
    s_r = np.sqrt(np.diag(P_lib)[0:3])
    s_v = np.sqrt(np.diag(P_lib)[3:6])
    assert np.all(np.abs(r - lib.nav.r_e) < 0.05 * s_r)
    assert np.all(np.abs(v - lib.nav.v_e) < 0.05 * s_v)
    assert abs(b - lib.aux_nominal["clk"][0]) < 0.05 * np.sqrt(P_lib[15, 15])
    np.testing.assert_allclose(np.diag(ins.P)[:6], np.diag(P_lib)[:6], rtol=0.05)


def test_bad_input_names_the_argument(geometry) -> None:
    _, _, sats = geometry
    r_sat, v_sat, clk, drift = sats
    with pytest.raises(ValueError, match="sigma_rho_m"):
        DiscriminatorMeasurements(0.0, rho_m=np.full(5, 2e7), sigma_rho_m=np.zeros(5),
                                  rate_mps=np.zeros(5), sigma_rate_mps=np.ones(5),
                                  r_sat_e=r_sat, v_sat_e=v_sat, sat_clock_m=clk,
                                  sat_drift_mps=drift)
    with pytest.raises(ValueError, match="r_sat_e"):
        DiscriminatorMeasurements(0.0, rho_m=np.full(5, 2e7), sigma_rho_m=np.ones(5),
                                  rate_mps=np.zeros(5), sigma_rate_mps=np.ones(5),
                                  r_sat_e=r_sat[:3], v_sat_e=v_sat, sat_clock_m=clk,
                                  sat_drift_mps=drift)
    with pytest.raises(ValueError, match="duration_s"):
        make_scenario("constant", duration_s=0.2)
    sc = make_scenario("constant", duration_s=1.0, rng=0)
    with pytest.raises(ValueError, match="method"):
        run_tracking(sc, "ultra")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="criterion"):
        lock_loss_cn0(run_tracking(sc, "scalar", rng=0), criterion="truth")  # type: ignore[arg-type]
