"""Error-state EKF: Monte Carlo consistency (through insgnss.workflows.montecarlo), bias
recovery, outages, modes, ZUPT, outliers, step == batch, bad input."""

from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from typing import ClassVar

import numpy as np
import pytest
from scipy.stats import chi2

from _mc import OUTAGE, make_case, study
from insgnss import earth, ekf
from insgnss.attitude import dcm_to_rotvec
from insgnss.errors import NAV15, NAV21
from insgnss.gating import DEFAULT_GATES, Gate, GateWarning, fading_scale, known_kinds
from insgnss.imu import CONSUMER_MEMS, TACTICAL
from insgnss.measurements import (
    GnssPosition,
    GnssVelocity,
    Heading,
    Measurement,
    ZeroAngularRate,
    ZeroVelocity,
    inject_error,
)
from insgnss.sim.gnss import simulate_gnss
from insgnss.sim.imu_errors import corrupt_imu
from insgnss.sim.scenarios import car_drive
from insgnss.sim.trajectory import Trajectory, accelerate, cruise, imu_increments, turn
from insgnss.strapdown import NavState
from insgnss.workflows import montecarlo

# The Monte Carlo truth IMU is TACTICAL with its turn-on biases, and the filter carries
# them as random constants (NAV21 = NAV15 + da0_p, dw0_p), so that its model is the
# truth's model. With NAV15 the single Gauss-Markov state lets the turn-on constant
# decay; over the same 30 runs that measured ANEES dv 3.39, psi 3.33, just above the
# interval: a modelling mismatch, documented in docs/filter.md.
IMU = TACTICAL
LAYOUT = NAV21
N_RUNS = 30


def _scaled(spec, q):
    r = np.sqrt(q)
    return dataclasses.replace(spec, gyro_arw=spec.gyro_arw * r, accel_vrw=spec.accel_vrw * r,
                               gyro_bias_sigma=spec.gyro_bias_sigma * r,
                               accel_bias_sigma=spec.accel_bias_sigma * r)


@pytest.fixture(scope="module")
def pool():
    """Two worker processes for the studies (the numbers do not depend on where runs
    run: tests/test_montecarlo.py compares serial, process and dask runs bit for bit)."""
    with ProcessPoolExecutor(2) as ex:
        yield ex


@pytest.fixture(scope="module")
def mc(pool):
    """The 30-run study through the public workflow, runs seeded default_rng(0..29)."""
    return study(N_RUNS, executor=pool, imu=IMU, layout="NAV21")


@pytest.mark.slow
def test_monte_carlo_consistency(mc):
    """ANEES of position, velocity, attitude in the two-sided 95 % chi-square interval
    (30 runs x 5 checkpoints 60 s apart); RMS(error/sigma) of each of the 15 states in
    [0.7, 1.3]. And the NEES of all 15 scored states together, cross-covariances
    included, in its interval (measured 15.71 in [14.14, 15.89]): the sign convention
    of the scores (sensor errors true minus estimated) is the filter's; with the
    opposite sign one run measured 67."""
    assert not mc.failures, [str(f) for f in mc.failures]
    c = mc.consistency(check_every_s=60.0)
    assert c.check_times.tolist() == [60.0, 120.0, 180.0, 240.0, 300.0]
    for b in ("dx_e", "dv_e", "psi_e"):
        lo, hi = c.interval[b]
        assert lo <= c.anees[b] <= hi, (b, c.anees[b], (lo, hi))
    assert np.all((c.rms_ratio >= 0.7) & (c.rms_ratio <= 1.3)), c.rms_ratio
    assert c.consistent
    assert c.inside("all"), (c.anees["all"], c.interval["all"])


@pytest.mark.parametrize(
    "kind, kwargs",
    [
        ("Q x 10", {"filter_imu": _scaled(IMU, 10.0)}),
        ("Q / 10", {"filter_imu": _scaled(IMU, 0.1)}),
        ("R x 10", {"r_scale": 10.0}),
        ("R / 10", {"r_scale": 0.1}),
    ],
)
@pytest.mark.slow
def test_consistency_check_fails_for_mistuned_filter(pool, kind, kwargs):
    """The check above has teeth: a filter whose Q or R is off by 10 fails it
    (measured ANEES 0.5-2.5 or 6-80 against the interval [2.6, 3.4])."""
    res = study(10, executor=pool, imu=IMU, layout="NAV21", **kwargs)
    assert len(res.runs) == 10
    assert not res.consistency(check_every_s=60.0).consistent, kind


@pytest.mark.slow
def test_biases_recovered(mc):
    """Final bias errors within 3 sigma (at least 95 % of runs x axes), and the sigma
    shrinks below a fraction of the prior: accelerometers 0.3, horizontal gyros 0.5,
    vertical gyro 0.75 (measured with NAV21, sigma of the total bias: 0.12/0.12/0.03 and
    0.31/0.28/0.56 in this 300 s drive: the vertical gyro bias is seen only through the
    heading's effect on the horizontal accelerations)."""
    lay = mc.layout  # the scored states, NAV15 order
    assert lay == NAV15
    sensors = np.r_[lay["da_p"], lay["dw_p"]]
    err, sig = mc.stacked("err"), mc.stacked("sigma")
    z = err[:, -1, sensors] / sig[:, -1, sensors]
    assert np.mean(np.abs(z) < 3.0) >= 0.95
    for s in sig[:5]:
        ratio = s[-1] / s[0]
        assert np.all(ratio[lay["da_p"]] < 0.3), ratio
        assert np.all(ratio[lay["dw_p"]][:2] < 0.5), ratio
        assert ratio[lay["dw_p"]][2] < 0.75, ratio


@pytest.mark.slow
def test_outage_inside_three_sigma(mc):
    """During the 60 s outage the NED position error stays inside +-3 sigma (every
    epoch, every axis) in at least 95 % of the runs."""
    env = mc.envelope(OUTAGE, "dx_e", frame="ned")
    assert env.t[0] == OUTAGE[0] and env.t[-1] == OUTAGE[1]
    assert env.runs[2] >= 0.95, env.runs
    # and the outage is a real test: sigma grows well beyond the GNSS level
    sel = (mc.t >= OUTAGE[0]) & (mc.t <= OUTAGE[1])
    sig_x = mc.stacked("sigma")[0, sel, NAV15.index("dx_e", 0)]
    assert sig_x[-1] > 3 * sig_x[0]


@pytest.mark.slow
def test_innovations_consistent(mc):
    """NIS of the position and velocity updates average to their dimension (3)."""
    for k in ("gnss_pos", "gnss_vel"):
        v = mc.nis(k)
        assert v.size == 30 * 239  # 300 epochs, 61 of them (150 ... 210 s) in the outage
        # mean of ~7000 chi2(3) samples (correlated in time): +-0.15 is > 4 sigma
        assert abs(v.mean() - 3.0) < 0.3, (k, v.mean())


def test_open_and_closed_loop_agree_on_small_errors():
    """60 s, tactical IMU, small initial errors: both modes linearise about states
    within 1 m and 0.1 deg of the truth, where the neglected second-order terms
    (|psi| |dv|, |psi|^2 |f| / 2 ~ 1e-5 m/s^2) change the estimate by far less than
    its sigma. Tolerance: 5 % of the position sigma (~2.5 cm) and of the velocity sigma."""
    traj = Trajectory.from_segments(
        np.radians(48.0), np.radians(11.0), 500.0, 10.0, 0.5,
        [cruise(10.0), turn(20.0, 1.0), accelerate(15.0, 5.0), cruise(15.0)])
    t = np.arange(0, 60.0 + 1e-9, 0.01)
    exact = imu_increments(traj, t)
    meas_imu = corrupt_imu(exact.dtheta, exact.dv, t, IMU, 3)
    gnss = simulate_gnss(traj, np.arange(1.0, 60.01, 1.0), sigma_r_n=0.5, sigma_v_n=0.03,
                             rng=4)
    meas = [GnssPosition(a, b, c) for a, b, c in zip(gnss.t, gnss.r_e, gnss.cov_r_e, strict=True)]
    meas += [GnssVelocity(a, b, c) for a, b, c in zip(gnss.t, gnss.v_e, gnss.cov_v_e, strict=True)]
    truth0 = traj.state(0.0)
    dx0 = NAV15.pack(dx_e=[0.5, -0.3, 0.2], dv_e=[0.02, 0.0, -0.01], psi_e=[3e-4, -2e-4, 1e-3])
    nav0 = inject_error(truth0, dx0, NAV15)
    out = {}
    for closed in (True, False):
        cfg = ekf.FilterConfig(IMU, closed_loop=closed,
                               initial=ekf.InitialSigmas(1.0, 0.05, 1e-3, 3e-3))
        out[closed] = ekf.ErrorStateEKF(nav0, cfg).run(t[1:], meas_imu.dtheta_p, meas_imu.dv_p,
                                                       meas)
    a, b = out[True], out[False]
    np.testing.assert_allclose(a.t_epoch, b.t_epoch)
    sig_r = a.block_sigma("dx_e")
    sig_v = a.block_sigma("dv_e")
    assert np.all(np.abs(a.solution_epoch.r_e - b.solution_epoch.r_e) < 0.05 * sig_r)
    assert np.all(np.abs(a.solution_epoch.v_e - b.solution_epoch.v_e) < 0.05 * sig_v)
    # the covariances are linearised about slightly different states: within 1 %
    np.testing.assert_allclose(a.sigma, b.sigma, rtol=0.01)


@pytest.mark.slow
def test_static_mems_with_zupt():
    """10 min at rest, consumer MEMS, ZUPT (1 cm/s, 10 Hz) and ZARU (1 Hz): velocity
    error below 1 cm/s (posterior sigma ~2.5 mm), roll and pitch within 3 sigma; the yaw
    sigma does not shrink without
    heading updates (MEMS gyros cannot see the Earth rate through their bias) and does
    with them."""
    lat, lon, h = np.radians(52.0), np.radians(13.0), 40.0
    traj = Trajectory.stationary(lat, lon, h, 600.0, roll=0.02, pitch=-0.01, yaw=1.0)
    t = np.arange(0, 600.0 + 1e-9, 0.02)  # 50 Hz
    exact = imu_increments(traj, t)
    m = corrupt_imu(exact.dtheta, exact.dv, t, CONSUMER_MEMS, 11)
    truth0 = traj.state(0.0)
    rng = np.random.default_rng(12)
    stamps = np.arange(1.0, 600.01, 1.0)
    zupt_t = np.arange(0.1, 600.01, 0.1)
    base = [ZeroVelocity(s, 0.01) for s in zupt_t] + [ZeroAngularRate(s, 0.01) for s in stamps]
    yaw_true = 1.0
    heads = [Heading(s, yaw_true + rng.normal(0, np.radians(1.0)), np.radians(1.0))
             for s in stamps[::10]]
    nav0 = inject_error(truth0, NAV21.pack(psi_e=earth.C_ne(lat, lon) @ [0.005, -0.004, 0.05]),
                        NAV21)
    # NAV21: the turn-on gyro bias (100 deg/h) is a constant; a decaying Gauss-Markov
    # state would let the filter "see" the heading through the assumed decay
    cfg = ekf.FilterConfig(CONSUMER_MEMS, layout=NAV21, initial=ekf.InitialSigmas(
        position_m=1.0, velocity_mps=0.05, tilt_rad=np.radians(1.0), yaw_rad=np.radians(10.0)))
    res = {}
    for name, meas in (("zupt", base), ("zupt+heading", base + heads)):
        res[name] = ekf.ErrorStateEKF(nav0, cfg).run(t[1:], m.dtheta_p, m.dv_p, meas,
                                                      store_smoother=True)
    r = res["zupt"]
    truth = traj.states(r.t_epoch)
    v_err = np.einsum("nji,nj->ni", truth.C_ne, r.solution_epoch.v_e - truth.v_e)
    assert np.abs(v_err[600:]).max() < 0.01
    # roll/pitch: psi_n north/east components against 3 sigma of the NED-rotated P

    psi_e = -dcm_to_rotvec(r.solution_epoch.C_pe @ np.swapaxes(truth.C_pe, 1, 2))
    psi_n = np.einsum("nji,nj->ni", truth.C_ne, psi_e)
    Cne = earth.C_ne(lat, lon)

    def sig_ned(res):  # attitude sigmas in NED from the full covariance
        psi = NAV21["psi_e"]
        P = res.smoother.P_post[:, psi, psi]
        return np.sqrt(np.diagonal(Cne.T @ P @ Cne, axis1=1, axis2=2))

    sig_n = sig_ned(r)
    assert np.all(np.abs(psi_n[600:, :2]) <= 3.0 * sig_n[600:, :2])
    yaw_sig = {k: sig_ned(v)[:, 2] for k, v in res.items()}
    assert yaw_sig["zupt"][-1] >= 0.95 * yaw_sig["zupt"][0]
    assert yaw_sig["zupt+heading"][-1] < 0.2 * yaw_sig["zupt"][-1]


@pytest.mark.slow
def test_outliers_rejected():
    """5 % of GNSS position epochs displaced by 50 m: all rejected by the gate, and the
    position RMS stays within 10 % of the clean run."""
    rng = np.random.default_rng(21)
    _, clean = montecarlo.one_run(partial(make_case, imu=IMU, outage=False, layout="NAV21"), 5,
                                  keep_result=True)
    # rebuild the same run with outliers: reuse one_run's machinery via its measurements
    from _mc import INITIAL, LEVER, SIG_R, SIG_V, trajectory_and_exact

    traj, t_imu, exact = trajectory_and_exact()
    r2 = np.random.default_rng(5)
    meas_imu = corrupt_imu(exact.dtheta, exact.dv, t_imu, IMU, r2)
    gnss = simulate_gnss(traj, np.arange(1.0, t_imu[-1] + 1e-9, 1.0), lever_arm_p=LEVER,
                             sigma_r_n=SIG_R, sigma_v_n=SIG_V, rng=r2)
    n = len(gnss.t)
    bad = rng.choice(n, size=n // 20, replace=False)
    r_meas = gnss.r_e.copy()
    dirs = rng.normal(size=(len(bad), 3))
    r_meas[bad] += 50.0 * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)

    def meas(rr):
        out = [GnssPosition(a, b, c, LEVER)
               for a, b, c in zip(gnss.t, rr, gnss.cov_r_e, strict=True)]
        out += [GnssVelocity(a, b, c, LEVER)
                for a, b, c in zip(gnss.t, gnss.v_e, gnss.cov_v_e, strict=True)]
        return out

    cfg = ekf.FilterConfig(IMU, initial=INITIAL, layout=LAYOUT)
    truth0 = traj.state(0.0)
    P0 = ekf.initial_covariance(truth0, cfg)
    draw = np.linalg.cholesky(P0) @ r2.standard_normal(LAYOUT.dim)
    dx0 = LAYOUT.pack(**{b: draw[LAYOUT[b]] for b in ("dx_e", "dv_e", "psi_e")})
    nav0 = inject_error(truth0, dx0, LAYOUT)
    runs = {}
    for name, rr in (("clean", gnss.r_e), ("outliers", r_meas)):
        runs[name] = ekf.ErrorStateEKF(nav0, cfg, P0).run(t_imu[1:], meas_imu.dtheta_p,
                                                          meas_imu.dv_p, meas(rr))
    rej = runs["outliers"].innovations["gnss_pos"]
    rejected_t = set(np.round(rej.t[~rej.accepted], 6))
    assert rejected_t == set(np.round(gnss.t[bad], 6))
    assert runs["clean"].n_rejected() <= 1  # 0.01 % gate: ~0.06 false alarms expected

    def rms(res):
        tr = traj.states(res.t_epoch)
        return np.sqrt(np.mean(np.sum((res.solution_epoch.r_e - tr.r_e) ** 2, axis=1)))

    assert rms(runs["outliers"]) <= 1.1 * rms(runs["clean"])
    assert clean.n_rejected() <= 1


def test_step_api_equals_run():
    """predict/update by hand gives what run() gives (same code path)."""
    traj = Trajectory.from_segments(np.radians(45.0), 0.1, 100.0, 5.0, 0.3,
                                        [cruise(5.0), turn(5.0, 0.5)])
    t = np.arange(0, 10.0 + 1e-9, 0.01)
    exact = imu_increments(traj, t)
    m = corrupt_imu(exact.dtheta, exact.dv, t, IMU, 1)
    gnss = simulate_gnss(traj, np.arange(1.0, 10.01, 1.0), rng=2)
    meas = [GnssPosition(a, b, c) for a, b, c in zip(gnss.t, gnss.r_e, gnss.cov_r_e, strict=True)]
    cfg = ekf.FilterConfig(IMU)
    nav0 = traj.state(0.0)
    res = ekf.ErrorStateEKF(nav0, cfg).run(t[1:], m.dtheta_p, m.dv_p, meas,
                                           record_interval_s=0.0)
    kf = ekf.ErrorStateEKF(nav0, cfg)
    k0 = 0
    for mm in meas:
        k1 = int(np.searchsorted(t, mm.t)) + 1
        kf.predict(t[k0 + 1:k1], m.dtheta_p[k0:k1 - 1], m.dv_p[k0:k1 - 1])
        kf.update(mm)
        k0 = k1 - 1
    np.testing.assert_allclose(kf.nav.r_e, res.solution_epoch.r_e[-1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.sqrt(np.diag(kf.P)), res.sigma[-1], rtol=1e-9)


def test_measurement_between_imu_samples_is_applied_at_its_time():
    """A fix at t = 0.505 s (between 100 Hz samples) splits the interval: the filter's
    record is at exactly that time and matches stepping with the split increments."""
    nav0 = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0)
    f_p = -nav0.C_pe.T @ earth.gravity_e(nav0.r_e)
    w_p = nav0.C_pe.T @ earth.OMEGA_IE_E
    t = np.arange(1, 101) * 0.01
    dth = np.tile(w_p * 0.01, (100, 1))
    dv = np.tile(f_p * 0.01, (100, 1))
    fix = GnssPosition(0.505, nav0.r_e + [1.0, 0, 0], 1.0)
    res = ekf.ErrorStateEKF(nav0, ekf.FilterConfig(IMU)).run(t, dth, dv, [fix],
                                                            record_interval_s=0.0)
    assert 0.505 in np.round(res.t_epoch, 9)
    assert np.any(np.isclose(res.nav.t, 0.505))


def test_bad_input():
    nav0 = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0)
    cfg = ekf.FilterConfig(IMU)
    z = np.zeros((3, 3))
    kf = ekf.ErrorStateEKF(nav0, cfg)
    with pytest.raises(ValueError, match="increase"):
        kf.run([0.01, 0.01, 0.02], z, z)
    with pytest.raises(ValueError, match="increase"):
        kf.run([0.02, 0.01, 0.03], z, z)
    bad = z.copy()
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="dv_p.*finite"):
        kf.run([0.01, 0.02, 0.03], z, bad)
    with pytest.raises(ValueError, match="IMU span"):
        kf.run([0.01, 0.02, 0.03], z, z, [GnssPosition(5.0, nav0.r_e, 1.0)])
    with pytest.raises(ValueError, match="sigma_mps"):
        ZeroVelocity(1.0, sigma_mps=0.0)
    with pytest.raises(ValueError, match="cov_e"):
        GnssPosition(1.0, nav0.r_e, -1.0)
    with pytest.raises(ValueError, match="filter time"):
        kf.predict([0.0], np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="filter time"):
        kf.update(GnssPosition(3.0, nav0.r_e, 1.0))
    with pytest.raises(ValueError, match="P0"):
        ekf.ErrorStateEKF(nav0, cfg, -np.eye(15))
    with pytest.raises(ValueError, match="gate"):
        ekf.FilterConfig(IMU, gates={"gnss_pos": 1.5})
    with pytest.raises(ValueError, match="radians"):
        ekf.InitialSigmas(tilt_rad=5.0)
    with pytest.raises(ValueError, match="gravity"):
        from insgnss.errors import GRAV18

        ekf.FilterConfig(IMU, layout=GRAV18)


def test_recovery_breaks_a_lock_out():
    """GNSS fixes 30 m away from a confident filter (a datum jump): with recovery off
    all 20 are rejected (and a GateWarning says so); by default the first two are
    rejected, the third agrees with them and is recovered, and every later fix is an
    ordinary update: the filter has moved to them."""
    nav0 = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0)
    f_p = -nav0.C_pe.T @ earth.gravity_e(nav0.r_e)
    w_p = nav0.C_pe.T @ earth.OMEGA_IE_E
    t = np.arange(1, 2001) * 0.01
    dth = np.tile(w_p * 0.01, (2000, 1))
    dv = np.tile(f_p * 0.01, (2000, 1))
    east = nav0.C_ne[:, 1]
    fixes = [GnssPosition(s, nav0.r_e + 30.0 * east, 0.5) for s in np.arange(1.0, 20.01, 1.0)]
    init = ekf.InitialSigmas(position_m=0.5, velocity_mps=0.01, tilt_rad=1e-4, yaw_rad=1e-3)
    cfg = ekf.FilterConfig(IMU, initial=init, gate_recover_after=0)
    with pytest.warns(GateWarning, match="gnss_pos: 10 rejected in a row"):
        locked = ekf.ErrorStateEKF(nav0, cfg).run(t, dth, dv, fixes)
    assert locked.n_rejected("gnss_pos") == 20
    assert locked.health.kinds["gnss_pos"].rejected == 20
    res = ekf.ErrorStateEKF(nav0, ekf.FilterConfig(IMU, initial=init)).run(t, dth, dv, fixes)
    rec = res.innovations["gnss_pos"]
    assert list(rec.action[:4]) == ["reject", "reject", "recover", "update"]
    assert rec.accepted[2:].all() and rec.count("recover") == 1
    h = res.health.kinds["gnss_pos"]
    assert (h.n, h.rejected, h.recovered, h.used) == (20, 2, 1, 18)
    moved = (res.solution_epoch.r_e[-1] - nav0.r_e) @ east
    assert abs(moved - 30.0) < 1.0  # within 2 sigma of the fixes (0.5 m each, 18 of them)


def _rest_data(n=1000, dt=0.01):
    nav0 = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0)
    f_p = -nav0.C_pe.T @ earth.gravity_e(nav0.r_e)
    w_p = nav0.C_pe.T @ earth.OMEGA_IE_E
    t = np.arange(1, n + 1) * dt
    return nav0, t, np.tile(w_p * dt, (n, 1)), np.tile(f_p * dt, (n, 1))


def test_output_decimation_stays_on_the_imu_grid():
    """output_every=10 on 100 Hz data gives every 10th IMU sample, 0.1 s apart, even
    with a measurement between samples (its split sample is not counted)."""
    nav0, t, dth, dv = _rest_data()
    fix = GnssPosition(3.0043, nav0.r_e, 1.0)
    res = ekf.ErrorStateEKF(nav0, ekf.FilterConfig(IMU)).run(t, dth, dv, [fix],
                                                            output_every=10)
    np.testing.assert_allclose(np.diff(res.nav.t), 0.1, atol=1e-9)
    assert len(res.nav.t) == 101


def test_feedback_after_predict_uses_the_propagated_estimate():
    """update(feedback=False), predict 10 s, feedback(): the 0.3 m/s velocity
    estimate has become a 3 m position correction by then."""
    nav0, t, dth, dv = _rest_data()
    cfg = ekf.FilterConfig(IMU, initial=ekf.InitialSigmas(velocity_mps=1.0, tilt_rad=1e-5,
                                                          yaw_rad=1e-4))
    north = nav0.C_ne[:, 0]
    fix = GnssVelocity(0.0, -0.3 * north, 1e-3)  # the computed state moves 0.3 m/s north
    kf = ekf.ErrorStateEKF(nav0, cfg)
    kf.update(fix, feedback=False)
    kf.predict(t, dth, dv)
    kf.feedback()
    moved = (kf.nav.r_e - nav0.r_e) @ north
    assert abs(moved - (-3.0)) < 0.05  # v = -0.3 m/s north for 10 s (tilt held tiny)


def test_a_recovered_update_reports_the_failing_nis():
    nav0, t, dth, dv = _rest_data(500)
    east = nav0.C_ne[:, 1]
    fixes = [GnssPosition(s, nav0.r_e + 200.0 * east, 0.5) for s in (1.0, 2.0, 3.0)]
    cfg = ekf.FilterConfig(IMU, initial=ekf.InitialSigmas(position_m=0.5, tilt_rad=1e-4))
    res = ekf.ErrorStateEKF(nav0, cfg).run(t, dth, dv, fixes)
    rec = res.innovations["gnss_pos"]
    assert rec.action[2] == "recover" and rec.nis[2] > 1e3  # the NIS of the prior


def test_gps_seconds_give_the_same_run_as_seconds_from_zero():
    """The same 30 s drive with every time shifted by 1.4e9 s (GPS seconds): the same
    records and output samples, and the same solution to what the rounding of the
    shifted time stamps allows. A stamp near 1.4e9 s is rounded by up to
    eps = 2^-23 s = 1.2e-7 s; that moves a fix along the track by |v| eps (|v| < 20 m/s)
    and an interval by 2 eps, hence the integrated gravity by 2 g eps in velocity and,
    over the 1 s between fixes, 2 g eps * 1 s in position; the process noise changes
    by at most 2 eps / 0.1 s relative (the record grid). The record grid (0.1 s) and
    the velocity fixes (3.3 ms before an IMU sample) do not fall exactly on the
    shifted samples: the run's own time axis and TIME_TOLERANCE_S make them."""
    sc = car_drive(30.0, IMU, rng=0)
    meas = [dataclasses.replace(m, t=m.t - 0.0033) if m.kind == "gnss_vel" else m
            for m in sc.measurements]
    shift = 1.4e9
    eps = np.spacing(shift) / 2
    res = {}
    for t0 in (0.0, shift):
        n0 = sc.truth0
        nav0 = NavState(n0.t + t0, n0.r_e, n0.v_e, n0.C_pe)
        moved = [dataclasses.replace(m, t=m.t + t0) for m in meas]
        res[t0] = ekf.ErrorStateEKF(nav0, ekf.FilterConfig(IMU)).run(
            sc.t + t0, sc.dtheta_p, sc.dv_p, moved, record_interval_s=0.1, output_every=7)
    a, b = res[0.0], res[shift]
    assert len(a.t_epoch) == len(b.t_epoch) == 300 + 30  # grid, plus the velocity fixes
    assert len(a.nav.t) == len(b.nav.t)
    np.testing.assert_allclose(b.t_epoch - shift, a.t_epoch, rtol=0, atol=2 * eps)
    np.testing.assert_allclose(b.nav.t - shift, a.nav.t, rtol=0, atol=2 * eps)
    g = 9.81
    np.testing.assert_allclose(b.nav.r_e, a.nav.r_e, rtol=0, atol=(20.0 + 2 * g * 1.0) * eps)
    np.testing.assert_allclose(b.solution_epoch.v_e, a.solution_epoch.v_e, rtol=0,
                               atol=2 * g * eps + 5.0 * eps)  # and |a| eps, |a| < 5 m/s^2
    np.testing.assert_allclose(b.sigma, a.sigma, rtol=2 * eps / 0.1)
    assert {k: r.accepted.sum() for k, r in a.innovations.items()} == \
        {k: r.accepted.sum() for k, r in b.innovations.items()}


def test_gate_zones_and_recovery():
    """NIS up to the gate quantile: update; up to the outlier bound: fade; beyond:
    reject, unless the last recover_after rejections agree with this one (recover);
    outliers that point anywhere never recover."""
    gate = Gate({"gnss_pos": 0.99}, outlier_tail=1e-6, recover_after=2)
    k_g, k_o = chi2.ppf(0.99, 3), chi2.isf(1e-6, 3)
    assert gate.threshold("gnss_pos", 3) == pytest.approx(k_g)
    assert gate.outlier_bound("gnss_pos", 3) == pytest.approx(k_o)
    assert gate.threshold("unknown", 2) == np.inf  # kinds without a probability: no gate
    assert gate.probabilities["zupt"] == DEFAULT_GATES["zupt"]
    e = np.array([1.0, 0.0, 0.0])
    assert gate.decide("gnss_pos", 0.99 * k_g, e) == "update"
    assert gate.decide("gnss_pos", 0.5 * (k_g + k_o), e) == "fade"
    big = np.array([100.0, 5.0, 0.0])
    verdicts = []
    for shift in (0.0, 1.0, 2.0):
        a = gate.decide("gnss_pos", 1e4, big + shift)
        gate.record("gnss_pos", shift, 1e4, big + shift, a)
        verdicts.append(a)
    assert verdicts == ["reject", "reject", "recover"]
    assert gate.rejections("gnss_pos") == 0 and gate.rejections("gnss_vel") == 0
    for k in range(20):  # outliers of alternating sign never agree
        v = (-1.0) ** k * big
        a = gate.decide("gnss_vel", 1e4, v)
        gate.record("gnss_vel", float(k), 1e4, v, a)
        assert a == "reject"
    h = gate.health()
    assert (h["gnss_pos"].rejected, h["gnss_pos"].recovered) == (2, 1)
    assert h["gnss_vel"].rejected == 20
    # three outliers in random directions of equal size agree by chance in 0.30 % of
    # cases with the default persistence 0.25 (a 2e5-draw simulation); 3000 triples
    # give a binomial sigma of 0.1 %, so the fraction stays below 0.8 %
    rng = np.random.default_rng(7)
    n_rec = 0
    for _ in range(3000):
        g3 = Gate()
        v = rng.standard_normal((3, 3))
        v *= 100.0 / np.linalg.norm(v, axis=1, keepdims=True)
        for e in v[:2]:
            g3.record("gnss_pos", 0.0, 1e4, e, g3.decide("gnss_pos", 1e4, e))
        n_rec += g3.decide("gnss_pos", 1e4, v[2]) == "recover"
    assert n_rec / 3000 < 0.008
    for bad in ({"outlier_tail": 0.0}, {"recover_after": -1}, {"recover_after": 1.5},
                {"persistence": 0.0}):
        with pytest.raises(ValueError, match="gate_"):
            Gate(**bad)


def test_fading_scale_reaches_the_gate():
    """lambda solves nu^T (H D P D H^T + R)^-1 nu = target, D scaling the chosen states
    only; None when the measurement does not see them."""
    rng = np.random.default_rng(3)
    A = rng.standard_normal((6, 6))
    P = A @ A.T * 1e-2 + np.eye(6) * 1e-3
    H = rng.standard_normal((2, 6))
    R = np.diag([0.1, 0.2])
    nu = np.array([3.0, -2.0])
    lam, d = fading_scale(P, H, R, nu, [0, 1, 2], 5.99)
    Pf = d[:, None] * P * d[None, :]
    nis = nu @ np.linalg.solve(H @ Pf @ H.T + R, nu)
    assert 5.99 * (1 - 1e-2) < nis <= 5.99  # bisection on log lambda to 1e-3
    assert np.all(np.linalg.eigvalsh(Pf) > 0) and lam > 1.0
    np.testing.assert_array_equal(d[3:], 1.0)
    H_blind = np.zeros((1, 6))
    H_blind[0, 4] = 1.0
    assert fading_scale(P, H_blind, np.eye(1) * 1e-4, np.array([1.0]), [0, 1, 2], 3.84) is None


def test_the_filter_asks_the_measurement_whether_it_is_at_rest():
    """A ZUPT under another kind name builds F exactly as a ZUPT does (the filter does
    not know kinds); without the at-rest hint the covariance differs."""

    @dataclasses.dataclass(frozen=True)
    class Standstill(ZeroVelocity):
        kind: ClassVar[str] = "standstill"

    @dataclasses.dataclass(frozen=True)
    class PlainVelocity(ZeroVelocity):
        kind: ClassVar[str] = "standstill"
        rest_tolerance_mps2: ClassVar[float | None] = None

    nav0, t, dth, dv = _rest_data(500)
    dv = dv + np.random.default_rng(3).normal(0.0, 0.02 * 0.01, dv.shape)  # noisy f
    cfg = ekf.FilterConfig(IMU, gates={"standstill": DEFAULT_GATES["zupt"]})
    out = {}
    for cls in (ZeroVelocity, Standstill, PlainVelocity):
        zupts = [cls(s, 0.01) for s in t[9::10]]
        out[cls] = ekf.ErrorStateEKF(nav0, cfg).run(t, dth, dv, zupts, record_interval_s=0.0)
    np.testing.assert_array_equal(out[Standstill].sigma, out[ZeroVelocity].sigma)
    assert np.abs(out[PlainVelocity].sigma - out[ZeroVelocity].sigma).max() > 0.0


def test_known_kinds_are_the_subclasses_and_the_gated_defaults():
    """A kind becomes known when its Measurement subclass is defined; the default
    gates' kinds are known before gnss.tight is imported; 'measurement' is not a kind."""

    @dataclasses.dataclass(frozen=True)
    class Odometer(ZeroVelocity):
        kind = "odometer_test_kind"

    kinds = known_kinds()
    assert "odometer_test_kind" in kinds and set(DEFAULT_GATES) <= kinds
    assert "measurement" not in kinds
    ekf.FilterConfig(IMU, gates={"odometer_test_kind": 0.99})  # accepted once defined
    with pytest.raises(ValueError, match="odometer_tset"):
        ekf.FilterConfig(IMU, gates={"odometer_tset": 0.99})


def _rest(n, gap_after=None, gap_s=2.0):
    """n samples at rest at 100 Hz (exact increments of a level platform, the Earth's
    rotation neglected), optionally with a dropout of ``gap_s`` after sample ``gap_after``."""
    nav0 = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0)
    f_p = -nav0.C_pe.T @ earth.gravity_e(nav0.r_e)
    t = 0.01 * np.arange(1, n + 1)
    if gap_after is not None:
        t[gap_after:] += gap_s
    return nav0, t, np.zeros((n, 3)), np.tile(0.01 * f_p, (n, 1))


def test_bridging_a_gap_in_run_equals_the_step_api():
    """run(imu_gaps="bridge") is bridge_gaps, predict over the held interval,
    add_input_uncertainty with the floors, and predict on: the same P to rounding."""
    from insgnss.runner import GAP_FORCE_SIGMA_MPS2, GAP_RATE_SIGMA_RADPS, bridge_gaps

    nav0, t, dth, dv = _rest(300, gap_after=100)
    cfg = ekf.FilterConfig(TACTICAL)
    batch = ekf.ErrorStateEKF(nav0, cfg)
    res = batch.run(t, dth, dv, imu_gaps="bridge", record_interval_s=0.0)
    b = bridge_gaps(0.0, t, dth, dv)
    assert b.gaps == [(pytest.approx(1.0), pytest.approx(3.0))]
    np.testing.assert_array_equal(b.rate_change_radps, 0.0)  # at rest nothing changes
    step = ekf.ErrorStateEKF(nav0, cfg)
    step.predict(b.t[:100], b.dtheta_p[:100], b.dv_p[:100])
    step.flush()  # the held interval is propagated on its own, as run does
    step.predict(b.t[100:101], b.dtheta_p[100:101], b.dv_p[100:101], max_gap_s=np.inf)
    lay = step.layout
    P0 = step.P.copy()
    step.add_input_uncertainty(GAP_FORCE_SIGMA_MPS2, 0.0)
    P1 = step.P.copy()
    step.add_input_uncertainty(0.0, GAP_RATE_SIGMA_RADPS)  # the two parts add up
    # 2 s of an unknown 0.3 m/s^2: velocity sigma 0.3 * 2, position 0.3 * 2^2 / 2 per
    # axis (the Gauss-Markov decay over 2 s, exp(-2 / tau), is below 1e-3);
    # of an unknown 0.02 rad/s: attitude sigma 0.02 * 2
    g_a, g_w = np.diag(P1 - P0), np.diag(step.P - P1)
    np.testing.assert_allclose(g_a[lay["dv_e"]], (0.3 * 2.0) ** 2, rtol=2e-3)
    np.testing.assert_allclose(g_a[lay["dx_e"]], (0.3 * 2.0**2 / 2) ** 2, rtol=2e-3)
    np.testing.assert_allclose(g_w[lay["psi_e"]], (0.02 * 2.0) ** 2, rtol=2e-3)
    step.predict(b.t[101:], b.dtheta_p[101:], b.dv_p[101:])
    np.testing.assert_allclose(step.P, batch.P, rtol=1e-9, atol=1e-18)
    assert res.health.imu_gaps == ((pytest.approx(1.0), pytest.approx(3.0)),)


def test_gap_policy_arguments_are_checked():
    nav0, t, dth, dv = _rest(300, gap_after=100)
    kf = ekf.ErrorStateEKF(nav0, ekf.FilterConfig(TACTICAL))
    with pytest.raises(ValueError, match="`imu_gaps` to be 'raise' or 'bridge', got 'coast'"):
        kf.run(t, dth, dv, imu_gaps="coast")
    with pytest.raises(ValueError, match="`gap_rate_sigma_radps` to be non-negative"):
        kf.run(t, dth, dv, imu_gaps="bridge", gap_rate_sigma_radps=-1.0)
    with pytest.raises(ValueError, match="a propagation"):
        kf.add_input_uncertainty(0.1, 0.01)
    kf.predict(t[:10], dth[:10], dv[:10])
    with pytest.raises(ValueError, match=r"`force_sigma_mps2` to be a float or of shape \(3,\)"):
        kf.add_input_uncertainty([0.1, 0.2], 0.01)


def test_every_measurement_kind_has_a_default_gate():
    """A new measurement class without a gate would be applied ungated by default."""
    import insgnss.gnss.tight  # noqa: F401  (its kinds)
    import insgnss.workflows.deep  # noqa: F401
    import insgnss.workflows.realdata  # noqa: F401

    classes, todo = set(), [Measurement]
    while todo:
        cls = todo.pop()
        todo.extend(cls.__subclasses__())
        if cls.__module__.startswith("insgnss.") and cls is not Measurement:
            classes.add(cls.kind)
    assert classes == set(DEFAULT_GATES)
