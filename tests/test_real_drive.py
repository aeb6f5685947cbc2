"""The real car drive (rtklibexplorer, consumer MEMS + RTK) through insgnss.workflows.realdata.

Unit tests of the pieces (GNSS covariances, outage schedule, scoring, the
windowed ZARU, the standstill detector) and three runs of ``examples/real_drive.py``:
the whole drive without outages (the filter against the RTK fixes and against
coarse levelling at the stops), and shortened windows with outages (the
statistics, and the script's output). Tolerances are derived in each test.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from insgnss import earth
from insgnss.align import level, standstill_intervals  # noqa: E402
from insgnss.analysis.outages import outage_schedule, score_outages
from insgnss.ekf import ErrorStateEKF, FilterConfig  # noqa: E402
from insgnss.imu import CONSUMER_MEMS  # noqa: E402
from insgnss.io.datasets import load_rtklibexplorer_drive
from insgnss.io.pos import Q_FIX, Q_FLOAT
from insgnss.measurements import GnssPosition, GnssVelocity  # noqa: E402
from insgnss.strapdown import NavSeries, NavState  # noqa: E402
from insgnss.workflows.realdata import (
    ICM45686,
    IDLING_VEHICLE,
    gnss_measurements,
    icm45686_spec,
    prepare_imu,
    velocity_latency,
    zaru_measurements,
)

pytestmark = pytest.mark.slow  # runs the examples / the real drive: minutes

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DEG = np.pi / 180.0


def _load_example():
    spec = importlib.util.spec_from_file_location("example_real_drive", EXAMPLES / "real_drive.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve their module
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def example():
    return _load_example()


@pytest.fixture(scope="module")
def drive():
    return load_rtklibexplorer_drive()


@pytest.fixture(scope="module")
def no_outage_run(example):
    """The whole drive with GNSS throughout (about 5-10 s), ungated: the residual tests
    below check the filter's model against every RTK fix. (With the default gate, 4 of
    the 2184 position fixes are rejected, at 44.5 s and 496.5 s, and the third of each
    pair is recovered: docs/reliability.md.)"""
    return example.run(example.DriveSetup(with_outages=False, gnss_gate=1.0))


@pytest.fixture(scope="module")
def outage_run(example):
    """The first 250 s: four 15 s outages, ZUPT and NHC on (about 3 s)."""
    return example.run(example.DriveSetup(until_s=250.0))


# --- pieces ---------------------------------------------------------------------------


def test_gnss_measurements_keep_the_receiver_covariance(drive):
    _, gnss, mounting = drive
    lever = mounting.antenna_lever_arm_p
    m = gnss_measurements(gnss, lever, sigma_floor_m=0.0, sigma_floor_mps=0.0)
    pos = [x for x in m if isinstance(x, GnssPosition)]
    vel = [x for x in m if isinstance(x, GnssVelocity)]
    # every fixed and float epoch, one position and one velocity each
    assert len(pos) == len(vel) == int(np.isin(gnss.q, [Q_FIX, Q_FLOAT]).sum())
    k = np.flatnonzero(gnss.q == Q_FIX)[100]
    j = int(np.searchsorted([p.t for p in pos], gnss.t_gps[k]))
    np.testing.assert_allclose(pos[j].cov_e, gnss.cov_r_e[k], rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(vel[j].cov_e, gnss.cov_v_e[k], rtol=1e-12, atol=1e-18)
    np.testing.assert_array_equal(pos[j].lever_arm_p, lever)
    # the scale multiplies the standard deviations; the floor raises each NED axis
    m2 = gnss_measurements(gnss, lever, velocity=False, sigma_scale=2.0,
                                    sigma_floor_m=0.0)
    np.testing.assert_allclose(m2[j].cov_e, 4.0 * gnss.cov_r_e[k], rtol=1e-12)
    m3 = gnss_measurements(gnss, lever, velocity=False, sigma_floor_m=0.05)
    Cne = earth.C_ne(gnss.lat[k], gnss.lon[k])
    np.testing.assert_allclose(np.sqrt(np.diag(Cne.T @ m3[j].cov_e @ Cne)), 0.05, rtol=1e-9)
    # float epochs get the quality factor (default 3)
    kf = np.flatnonzero(gnss.q == Q_FLOAT)[0]
    jf = int(np.searchsorted([p.t for p in pos], gnss.t_gps[kf]))
    c = gnss_measurements(gnss, lever, velocity=False, sigma_floor_m=0.0)[jf].cov_e
    np.testing.assert_allclose(c, 9.0 * gnss.cov_r_e[kf], rtol=1e-12)
    # velocity time shift and the time range
    t0 = gnss.t_gps[10]
    m4 = gnss_measurements(gnss, lever, position=False, velocity_time_offset_s=-0.11,
                                    t_range=(t0, gnss.t_gps[-1]))
    assert m4[0].t == pytest.approx(gnss.t_gps[11] - 0.11)
    with pytest.raises(ValueError, match="sigma_scale"):
        gnss_measurements(gnss, lever, sigma_scale=0.0)


def test_outage_schedule_follows_the_protocol():
    # the drive's GNSS span is 549 s: 11 outages of 15 s, and 6 of 30 s (the last cut)
    o15 = outage_schedule(100.0, 649.0, 15.0, 30.0)
    assert len(o15) == 11
    assert o15[0] == (140.0, 155.0) and o15[1][0] - o15[0][1] == 30.0
    assert o15[-1][1] <= 649.0 - 30.0
    o30 = outage_schedule(100.0, 649.0, 30.0, 60.0)
    assert len(o30) == 6 and o30[-1] == (590.0, 619.0)
    with pytest.raises(ValueError):
        outage_schedule(10.0, 5.0, 15.0, 30.0)


def test_score_outages_in_local_ned(drive):
    """A navigation series offset from the fixes by a known NED vector scores that vector."""
    _, gnss, _ = drive
    lever = np.array([0.3, -0.2, -0.5])
    k = slice(100, 400)
    t = gnss.t_gps[k]
    Cne = earth.C_ne(gnss.lat[k], gnss.lon[k])
    yaw = np.linspace(0.0, 3.0, len(t))  # turning, so that the lever arm matters
    C_nb = np.stack([np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0],
                               [0, 0, 1]]) for y in yaw])
    C_pe = Cne @ C_nb
    offset_n = np.array([1.0, -2.0, 0.5])
    r_imu = gnss.r_e[k] - np.einsum("nij,j->ni", C_pe, lever) + Cne @ offset_n
    nav = NavSeries(t, r_imu, np.zeros_like(r_imu), C_pe)
    windows = [(t[20], t[60]), (t[100], t[140])]
    s = score_outages(nav, gnss, windows, lever)
    assert len(s.outages) == 2
    for o in s.outages:
        np.testing.assert_allclose(o.error_n, np.tile(offset_n, (len(o.t), 1)), atol=1e-6)
        assert o.max_horizontal_m == pytest.approx(np.hypot(1.0, 2.0), abs=1e-6)
        assert o.vertical_end_m == pytest.approx(0.5, abs=1e-6)
    assert s.horizontal_rms_m == pytest.approx(np.hypot(1.0, 2.0), abs=1e-6)
    # the wrong lever arm sign is visible: 2 x lever, rotating with the yaw
    s_bad = score_outages(nav, gnss, windows, -lever)
    assert s_bad.horizontal_max_m > np.hypot(1.0, 2.0) + 0.3


def test_windowed_zaru_observes_the_mean_rate():
    """h - y of the windowed ZARU is the window-mean rate minus the Earth rate."""
    nav0 = NavState.from_geodetic(0.0, 0.7, -1.8, 1600.0)
    n = 200
    t = np.arange(1, n + 1) * 0.01
    rng = np.random.default_rng(0)
    omega_ie_p = nav0.C_pe.T @ earth.OMEGA_IE_E
    bias = np.array([1e-3, -2e-3, 3e-3])
    w = omega_ie_p + bias + 0.03 * rng.standard_normal((n + 1, 3))  # "vibration"
    f = np.tile(-nav0.C_pe.T @ earth.gravity_e(nav0.r_e), (n + 1, 1))
    from insgnss.imu_data import ImuData

    imu = prepare_imu(ImuData.from_point_rates(np.r_[0.0, t], w, f, frame="p"))
    z = zaru_measurements(imu, [(0.5, 1.5)], rate_hz=1.0, window_s=1.0)
    assert len(z) == 2
    kf = ErrorStateEKF(nav0, FilterConfig(CONSUMER_MEMS))
    m = z[0]
    k = int(np.searchsorted(imu.t, m.t))
    kf.predict(imu.t[: k + 1], imu.dtheta[: k + 1], imu.dv[: k + 1])
    u = kf.update(m)
    sel = (imu.t >= 0.5) & (imu.t <= min(1.5, m.t + 0.5))
    mean = (imu.dtheta[sel]).sum(0) / imu.dt[sel].sum()
    # nu = z - H x with x = 0 (closed loop); z = mean - C_pe^T omega_ie (no bias estimate yet)
    np.testing.assert_allclose(u.nu, mean - kf.nav.C_pe.T @ earth.OMEGA_IE_E, atol=1e-9)
    # the noise of the window mean is 0.03 / sqrt(100): 3e-3, so the bias shows
    np.testing.assert_allclose(u.nu, bias, atol=4 * 0.03 / 10)


def test_standstills_are_stops(drive):
    """Every detected standstill is a stop by the GNSS speed; the long stops are all found."""
    imu, gnss, mounting = drive
    body = mounting.apply(imu)
    stills = standstill_intervals(body.t, body.f, body.omega, IDLING_VEHICLE)
    speed = np.hypot(gnss.v_n[:, 0], gnss.v_n[:, 1])
    for a, b in stills:
        s = (gnss.t_gps >= a) & (gnss.t_gps <= b)
        # RTK velocity sigma about 0.04 m/s: 0.05 m/s is rest, anything slower too
        assert speed[s].max() < 0.05, (a - gnss.t_gps[0], b - gnss.t_gps[0])
    # GNSS stops of 3 s or more: [0, 37.5], [200.25, 209.0], [264.25, 267.5], [530.25, end]
    t0 = gnss.t_gps[0]
    for a, b in [(3.3, 37.5), (200.25, 209.0), (264.25, 267.5), (530.25, 549.0)]:
        covered = sum(max(0.0, min(b, y - t0) - max(a, x - t0)) for x, y in stills)
        assert covered > 0.5 * (b - a), (a, b)


def test_accel_scale_from_the_first_standstill(no_outage_run, drive):
    r = no_outage_run
    # the README: 9.930 m/s^2 at rest against 9.797: 1.4 % high
    assert r.accel_scale == pytest.approx(9.797 / 9.930, abs=0.001)
    # after scaling, |f| at the later stops is normal gravity to the bias level
    g = float(np.linalg.norm(earth.gravity_e(drive.gnss.r_e[0])))
    for a, b in r.standstills[3:]:
        s = (r.imu.t >= a) & (r.imu.t <= b)
        assert np.linalg.norm(r.imu.f[s].mean(0)) == pytest.approx(g, rel=0.003)


# --- the filter on the drive ------------------------------------------------------------


def test_without_outages_the_filter_follows_the_rtk_fixes(no_outage_run):
    """Posterior antenna position at every fix epoch against the fix.

    The posterior residual of a consistent filter has covariance R - H P H^T <= R,
    so each NED component lies inside 3 sigma_R (sigma_R: the receiver sigma raised to
    the 1 cm floor) for 99.7 % of the epochs if the residuals were Gaussian; RTK errors
    are correlated in time, so 99 % is asked horizontally, and none beyond 6 sigma_R.
    The receiver gives the same 1 cm for up as for north and east, where RTK height
    errors are typically 1.5-2 times the horizontal ones: vertically 98 % inside
    3 sigma_R and none beyond 10 (measured: 98.7 %, largest 5.5).
    """
    r = no_outage_run
    g, res = r.gnss, r.result
    sol, te = res.solution_epoch, res.t_epoch
    k = np.clip(np.searchsorted(g.t_gps, te), 0, g.n_epochs - 1)
    at_fix = (np.abs(g.t_gps[k] - te) < 1e-6) & (g.q[k] == Q_FIX)
    kk = k[at_fix]
    ant = sol.r_e[at_fix] + np.einsum("nij,j->ni", sol.C_pe[at_fix], r.lever_arm_p)
    Cne = earth.C_ne(g.lat[kk], g.lon[kk])
    err_n = np.einsum("nji,nj->ni", Cne, ant - g.r_e[kk])
    sigma = np.maximum(np.sqrt(np.einsum("nii->ni", g.cov_r_n[kk])), r.setup.gnss_sigma_floor_m)
    z = np.abs(err_n / sigma)
    assert at_fix.sum() > 2000
    inside = np.mean(z < 3.0, axis=0)
    assert np.all(inside[:2] > 0.99) and inside[2] > 0.98, inside
    assert z[:, :2].max() < 6.0 and z[:, 2].max() < 10.0
    assert res.withheld == 0 and res.n_rejected("gnss_pos") == 0


def test_levelling_agrees_with_the_filter_at_the_stops(no_outage_run):
    """Coarse levelling at each standstill against the filter's roll and pitch there.

    From the second standstill on (the first initialises the filter). Levelling
    uses the mounted, scale-corrected specific force; it cannot tell a tilt from
    a horizontal accelerometer bias: ``level(f)`` is off by ``b_h / g``. The
    drive's accelerometer x bias is about 0.065 m/s^2 (6.6 mg, measured without
    the filter from the GNSS flight-path angle, docs/real_data.md), i.e. 0.38 deg
    of pitch, which leaves raw levelling within 0.5 deg at most stops but not
    all. So the test is done twice:

    - levelling of ``f - b_a`` (the filter's bias estimate removed) agrees to 0.5 deg
      at every stop, in roll and pitch;
    - raw levelling agrees in roll to 0.5 deg, and in pitch to 0.5 deg plus the
      bias term ``|b_x| / g`` of the filter's own estimate.
    """
    r = no_outage_run
    imu, nav, res = r.imu, r.result.nav, r.result
    assert len(r.standstills) >= 5
    for a, b in r.standstills[1:]:
        s = (imu.t >= a) & (imu.t <= b)
        sn = (nav.t >= a) & (nav.t <= b)
        se = (res.t_epoch >= a) & (res.t_epoch <= b)
        rpy = nav.euler[sn].mean(axis=0)
        b_a = res.accel_error[se].mean(axis=0)
        roll_c, pitch_c = level(imu.f[s].mean(axis=0) - b_a)
        assert abs(roll_c - rpy[0]) < 0.5 * DEG, (a, np.degrees(roll_c - rpy[0]))
        assert abs(pitch_c - rpy[1]) < 0.5 * DEG, (a, np.degrees(pitch_c - rpy[1]))
        roll, pitch = level(imu.f[s].mean(axis=0))
        assert abs(roll - rpy[0]) < 0.5 * DEG
        assert abs(pitch - rpy[1]) < 0.5 * DEG + abs(b_a[0]) / 9.8


def _free_inertial_bound(spec, T: float, speed: float, yaw_sigma: float) -> float:
    """3-sigma horizontal drift of a free-running IMU of this grade over T seconds.

    The short-time free-inertial error growth (Schuler period >> T): accelerometer
    bias b T^2/2; the tilt that levelling leaves (b / g) the same again; gyro bias
    g w T^3/6; VRW q T^1.5/sqrt(3); ARW g q T^2.5/sqrt(20); and the heading error
    times the distance driven. Independent, root-sum-squared, times 3.
    """
    g = 9.8
    b, w = spec.accel_bias_total_sigma, spec.gyro_bias_total_sigma
    terms = [b * T**2 / 2, b * T**2 / 2, g * w * T**3 / 6,
             spec.accel_vrw * T**1.5 / np.sqrt(3), g * spec.gyro_arw * T**2.5 / np.sqrt(20),
             yaw_sigma * speed * T]
    return 3.0 * float(np.sqrt(np.sum(np.square(terms))))


def test_outage_statistics_are_bounded_by_the_imu_grade(outage_run):
    """Per-outage errors below the free-inertial bound of a consumer MEMS IMU.

    The bound uses the library's CONSUMER_MEMS grade (2 mg, 100 deg/h turn-on), the
    drive's top speed (16.3 m/s) and a 1 deg heading error: 18 m for 15 s. With
    ZUPT and NHC the filter must do better than free inertial; the RMS of the
    per-outage maxima must also stay below the issue's target (3.5 m, half the peer's 7.2 m).
    """
    r = outage_run
    s = r.summary
    bound = _free_inertial_bound(CONSUMER_MEMS, 15.0, 16.3, 1.0 * DEG)
    assert 15.0 < bound < 20.0
    assert len(s.outages) == 4
    g = r.gnss
    for o in s.outages:
        assert np.all(np.isfinite(o.error_n))
        # every RTK-fixed epoch inside is a reference (4 Hz; the first outage holds 8 float)
        n_fix = int(((g.t_gps >= o.start) & (g.t_gps <= o.end) & (g.q == Q_FIX)).sum())
        assert len(o.t) == n_fix > 50
        assert o.max_horizontal_m < bound
        assert abs(o.vertical_end_m) < bound
    assert np.isfinite(s.horizontal_rms_m) and s.horizontal_rms_m < 3.5
    assert s.horizontal_mean_m <= s.horizontal_rms_m <= s.horizontal_max_m
    # withheld: every position and velocity (fixed or float) inside the windows
    used = np.isin(g.q, [Q_FIX, Q_FLOAT])
    tv = g.t_gps + r.setup.gnss_velocity_time_offset_s
    expected = sum(int((used & (t >= a) & (t <= b)).sum())
                   for a, b in r.outages for t in (g.t_gps, tv))
    assert r.result.withheld == expected
    assert r.result.n_rejected("gnss_pos") == 0


def test_velocity_latency_is_removed(no_outage_run):
    """After the -0.11 s shift the velocity innovations show no latency left.

    The slope's own sigma is optimistic (correlated residuals); 0.02 s is a
    fifth of the latency found before the shift (0.11 s).
    """
    c, sigma = velocity_latency(no_outage_run.result, no_outage_run.gnss)
    assert abs(c) < 0.02
    assert sigma < 0.01


def test_icm45686_spec_units():
    s = icm45686_spec()
    assert s.gyro_arw == pytest.approx(0.0038 * DEG)  # deg/s/sqrt(Hz) -> rad/sqrt(s)
    assert s.accel_vrw == pytest.approx(70e-6 * 9.80665)
    # Gauss-Markov with the upstream random-walk driving noise: 2 sigma^2 / tau = q^2
    q_g = 3.8e-5 * DEG
    assert 2 * s.gyro_bias_sigma**2 / s.gyro_bias_tau == pytest.approx(q_g**2)
    assert ICM45686.gyro_arw == pytest.approx(30 * s.gyro_arw)
    with pytest.raises(ValueError):
        icm45686_spec(noise_factor_gyro=0.0)


def test_example_prints_the_table_and_the_last_line(example, tmp_path, capsys):
    out = example.main(plot=True, out_dir=tmp_path, until_s=160.0)
    text = capsys.readouterr().out.strip().splitlines()
    assert text[-1] == f"outage_max_horizontal_rms_m={out['horizontal_rms_m']:.3f}"
    assert any(line.startswith("max horizontal per outage: RMS") for line in text)
    assert out["n_outages"] == 2.0  # 40-55 and 85-100 fit before 160 - 30
    assert out["files"][0].stat().st_size > 10_000


def test_noise_from_the_data_scores_within_15_percent_of_the_hand_tuning(example):
    """The white noise set by workflows.tuning.tune_noise (Allan deviation at the
    stops, level from the position innovations while moving) instead of the hand
    factors 30x / 10x: the 15 s outages within 15 % of the hand tuning's 2.873 m
    (the issue's criterion for keeping the procedure; measured 3.172 m, and 6.104 m
    against 8.040 m for 30 s outages: docs/own_data.md)."""
    r = example.run(example.DriveSetup(noise_from_data=True))
    tn = r.tuning
    assert tn is not None and tn.converged and tn.start_from == "standstills"
    assert abs(tn.steps[-1].ratio["gnss_pos"] - 1.0) <= 0.05
    # the densities are the data's, not the hand factors': at rest the engine already
    # shakes the gyros 2-9 times the datasheet (docs/real_data.md), moving more
    datasheet = icm45686_spec()
    assert 2.0 < tn.start.gyro_arw / datasheet.gyro_arw < 10.0
    assert 2.0 < tn.start.accel_vrw / datasheet.accel_vrw < 10.0
    assert tn.spec.gyro_arw != ICM45686.gyro_arw
    assert r.summary.horizontal_rms_m <= 1.15 * 2.873
