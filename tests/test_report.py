"""Tests of insgnss.analysis.report on synthetic inputs with known answers.

A reference series is displaced by known NED position / velocity offsets and a
known psi-angle, and the scoring must give them back: to float precision on
ECEF coordinates (|r| ~ 6.4e6 m, eps * |r| ~ 1.4e-9 m, so 1e-8 m) and to
1e-12 rad for the attitude. The NED sigmas of the report and of the error plot
are checked against a short filter run's full covariance.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from insgnss import earth
from insgnss.analysis.report import (
    NavigationErrors,
    bias_estimates,
    navigation_errors,
    outage_drift,
    sigma_ned,
)
from insgnss.attitude import euler_to_dcm, rotvec_to_dcm
from insgnss.ekf import ErrorStateEKF, FilterConfig
from insgnss.errors import NAV15
from insgnss.sim.scenarios import car_drive
from insgnss.strapdown import NavSeries

RNG = np.random.default_rng(7)
N = 25


def _truth(n: int = N) -> NavSeries:
    """A reference at scattered places (poles excluded), moving, with any attitude."""
    lat = RNG.uniform(-1.4, 1.4, n)
    lon = RNG.uniform(-np.pi, np.pi, n)
    h = RNG.uniform(-100.0, 5000.0, n)
    C_ne = earth.C_ne(lat, lon)
    r = earth.geodetic_to_ecef(lat, lon, h)
    v_n = RNG.normal(0.0, 20.0, (n, 3))
    eul = RNG.uniform(-np.pi, np.pi, (n, 3)) * [1.0, 0.45, 1.0]
    C_pn = euler_to_dcm(eul[:, 0], eul[:, 1], eul[:, 2])
    return NavSeries(np.arange(n, dtype=float), r, np.einsum("nij,nj->ni", C_ne, v_n),
                     C_ne @ C_pn)


def _displace(ref: NavSeries, dx_n, dv_n, psi_n) -> NavSeries:
    C = ref.C_ne
    r = ref.r_e + np.einsum("nij,nj->ni", C, dx_n)
    v = ref.v_e + np.einsum("nij,nj->ni", C, dv_n)
    psi_e = np.einsum("nij,nj->ni", C, psi_n)
    return NavSeries(ref.t, r, v, rotvec_to_dcm(-psi_e) @ ref.C_pe)


def test_errors_recover_known_offsets():
    ref = _truth()
    dx_n = RNG.normal(0.0, 3.0, (N, 3))
    dv_n = RNG.normal(0.0, 0.2, (N, 3))
    psi_n = RNG.normal(0.0, 0.02, (N, 3))
    e = navigation_errors(_displace(ref, dx_n, dv_n, psi_n), ref)
    np.testing.assert_allclose(e.pos_err_n, dx_n, rtol=0, atol=1e-8)
    np.testing.assert_allclose(e.vel_err_n, dv_n, rtol=0, atol=1e-10)
    np.testing.assert_allclose(e.att_err_n, psi_n, rtol=0, atol=1e-12)
    np.testing.assert_allclose(e.horizontal, np.hypot(dx_n[:, 0], dx_n[:, 1]), atol=1e-8)


def test_attitude_sign_against_euler():
    # level, north-facing: psi_n = -(roll, pitch, yaw) errors to first order
    lat, lon = 0.7, 0.3
    C_ne = earth.C_ne(lat, lon)
    r = earth.geodetic_to_ecef(lat, lon, 10.0)
    true = NavSeries(np.zeros(1), r[None], np.zeros((1, 3)), (C_ne @ np.eye(3))[None])
    d = 1e-4
    for axis in range(3):
        ang = np.zeros(3)
        ang[axis] = d
        comp = NavSeries(np.zeros(1), r[None], np.zeros((1, 3)),
                         (C_ne @ euler_to_dcm(*ang))[None])
        e = navigation_errors(comp, true)
        np.testing.assert_allclose(e.att_err_n[0], -ang, atol=d**2)
        np.testing.assert_allclose(e.euler_err[0], ang, atol=1e-15)


def test_euler_error_wraps_yaw():
    lat, lon = 0.2, -1.0
    C_ne = earth.C_ne(lat, lon)
    r = earth.geodetic_to_ecef(lat, lon, 0.0)[None]
    y_true, y_comp = np.radians(179.9), np.radians(-179.9)
    true = NavSeries(np.zeros(1), r, np.zeros((1, 3)), (C_ne @ euler_to_dcm(0, 0, y_true))[None])
    comp = NavSeries(np.zeros(1), r, np.zeros((1, 3)), (C_ne @ euler_to_dcm(0, 0, y_comp))[None])
    e = navigation_errors(comp, true)
    assert e.euler_err[0, 2] == pytest.approx(np.radians(0.2), abs=1e-12)
    assert e.att_err_n[0, 2] == pytest.approx(-np.radians(0.2), abs=1e-12)


def test_reference_from_callable_and_scenario_like():
    ref = _truth()
    comp = _displace(ref, np.ones((N, 3)), np.zeros((N, 3)), np.zeros((N, 3)))
    by_fn = navigation_errors(comp, lambda t: ref)
    scenario_like = SimpleNamespace(truth=lambda t: ref)
    by_obj = navigation_errors(SimpleNamespace(nav=comp), scenario_like)
    np.testing.assert_allclose(by_fn.pos_err_n, 1.0, atol=1e-8)
    np.testing.assert_array_equal(by_fn.pos_err_n, by_obj.pos_err_n)


def test_bad_inputs():
    ref = _truth()
    with pytest.raises(TypeError, match="NavSeries or a FilterResult"):
        navigation_errors(np.zeros(3), ref)
    with pytest.raises(TypeError, match="truth"):
        navigation_errors(ref, 42)
    shifted = NavSeries(ref.t + 0.5, ref.r_e, ref.v_e, ref.C_pe)
    with pytest.raises(ValueError, match="times"):
        navigation_errors(ref, shifted)


def _synthetic(t, pos):
    z = np.zeros((len(t), 3))
    return NavigationErrors(np.asarray(t, float), np.asarray(pos, float), z + 0.1,
                                   z, z, np.tile(np.eye(3), (len(t), 1, 1)))


def test_summary_rms_max_and_windows():
    t = np.arange(6.0)
    pos = np.zeros((6, 3))
    pos[:, 0] = [3.0, -4.0, 0.0, 0.0, 12.0, 0.0]
    pos[:, 1] = [4.0, 3.0, 0.0, 0.0, 5.0, 0.0]
    e = _synthetic(t, pos)
    s = e.summary()
    assert s.n == 6
    assert s.pos_rms_n[0] == pytest.approx(np.sqrt((9 + 16 + 144) / 6))
    assert s.pos_max_n[0] == 12.0 and s.pos_max_n[1] == 5.0
    assert s.horizontal_max == pytest.approx(13.0)
    assert s.horizontal_rms == pytest.approx(np.sqrt((25 + 25 + 169) / 6))
    np.testing.assert_allclose(s.vel_rms_n, 0.1)
    # excluding the window around the 13 m sample, and a time range
    s2 = e.summary(exclude=[(3.5, 4.5)])
    assert s2.n == 5 and s2.horizontal_max == pytest.approx(5.0)
    s3 = e.summary(t0=1.0, t1=2.0)
    assert s3.n == 2 and s3.pos_max_n[0] == 4.0
    with pytest.raises(ValueError, match="none"):
        e.summary(t0=10.0)


def test_outage_drift_ramp():
    # error grows as 2 m/s north inside the outage [3, 6.5], then resets
    t = np.arange(10.0)
    pos = np.zeros((10, 3))
    pos[3:7, 0] = 2.0 * (t[3:7] - 3.0)
    pos[3:7, 2] = -0.5 * (t[3:7] - 3.0)
    d = outage_drift(_synthetic(t, pos), [(3.0, 6.5), (0.0, 1.0)])
    assert d[0].t_end_sample == 6.0
    assert d[0].end_horizontal == pytest.approx(6.0)
    assert d[0].max_horizontal == pytest.approx(6.0)
    assert d[0].max_vertical == pytest.approx(1.5)
    np.testing.assert_allclose(d[0].end_pos_err_n, [6.0, 0.0, -1.5])
    assert d[0].duration == 3.5
    assert d[1].max_horizontal == 0.0
    with pytest.raises(ValueError, match="no|none"):
        outage_drift(_synthetic(t, pos), [(20.0, 30.0)])
    with pytest.raises(ValueError, match="end > start"):
        outage_drift(_synthetic(t, pos), [(5.0, 4.0)])


def _fake_result(t_epoch, accel, gyro, sig):
    return SimpleNamespace(
        t_epoch=t_epoch, accel_error=accel, gyro_error=gyro, layout=NAV15,
        sigma=sig, block_sigma=lambda name: sig[:, NAV15[name]],
        accel_error_sigma=sig[:, NAV15["da_p"]], gyro_error_sigma=sig[:, NAV15["dw_p"]],
    )


def test_bias_estimates_window_and_interpolation():
    te = np.arange(0.0, 11.0)
    accel = np.tile([1e-3, 2e-3, 3e-3], (11, 1))
    gyro = np.tile([1e-5, 0.0, -1e-5], (11, 1))
    sig = np.full((11, 15), 1e-4)
    sig[:, NAV15["dw_p"]] = 1e-6
    # truth on a finer grid, a ramp: mean over t in [6, 10] of 1e-4 * t = 8e-4
    tt = np.linspace(0.0, 10.0, 101)
    errs = SimpleNamespace(t=tt, accel_bias=np.outer(1e-4 * tt, [1.0, 1.0, 1.0]),
                           gyro_bias=np.zeros((101, 3)))
    b = bias_estimates(_fake_result(te, accel, gyro, sig), errs, 6.0, 10.0)
    assert (b.t0, b.t1) == (6.0, 10.0)
    np.testing.assert_allclose(b.accel_true, 8e-4, rtol=1e-12)
    np.testing.assert_allclose(b.accel_est, [1e-3, 2e-3, 3e-3])
    np.testing.assert_allclose(b.accel_normalised, (np.array([1e-3, 2e-3, 3e-3]) - 8e-4) / 1e-4)
    np.testing.assert_allclose(b.gyro_normalised, [10.0, 0.0, -10.0])
    with pytest.raises(ValueError, match="records"):
        bias_estimates(_fake_result(te, accel, gyro, sig), errs, 20.0, 30.0)


@pytest.fixture(scope="module")
def short_run():
    """60 s of the simulated car drive through the filter (GNSS every second)."""
    sc = car_drive(60.0, rng=3)
    kf = ErrorStateEKF(sc.truth0, FilterConfig(imu=sc.imu))
    return sc, kf, kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements)


def test_sigma_ned_is_the_exact_rotation_of_the_covariance(short_run):
    """report.sigma_ned gives the filter's record; at the last record (the filter's
    final state) it is sqrt(diag(C_ne^T P C_ne)) of the full 3x3 blocks (the same
    arithmetic: rtol 1e-12). The rotation of the e-frame sigmas without their
    correlations, which it used to fall back to, is more than 30 % off here."""
    _, kf, res = short_run
    t, sp, sv, sa = sigma_ned(res)
    np.testing.assert_array_equal(t, res.t_epoch)
    np.testing.assert_array_equal(np.hstack([sp, sv, sa]), res.sigma_ned)
    C, P, lay = kf.solution.C_ne, kf.P, kf.layout
    assert t[-1] == kf.t
    for s, block in zip((sp, sv, sa), ("dx_e", "dv_e", "psi_e"), strict=True):
        exact = np.sqrt(np.diag(C.T @ P[lay[block], lay[block]] @ C))
        np.testing.assert_allclose(s[-1], exact, rtol=1e-12)
    C_ne = res.solution_epoch.C_ne
    dropped = np.sqrt(np.einsum("nji,nj->ni", C_ne**2, res.block_sigma("dx_e") ** 2))
    assert np.abs(dropped / sp - 1.0).max() > 0.3


def test_sigma_ned_needs_the_filters_values():
    """No fallback: e-frame sigmas alone are refused."""
    with pytest.raises(TypeError, match="sigma_ned"):
        sigma_ned(SimpleNamespace(t_epoch=np.zeros(3), sigma=np.ones((3, 15)), layout=NAV15))
    with pytest.raises(ValueError, match="shape"):
        sigma_ned(SimpleNamespace(t_epoch=np.zeros(3), sigma_ned=np.ones((3, 6))))


def test_plot_errors_draws_the_exact_envelopes(short_run):
    """Every panel's +-3 sigma band is drawn at exactly 3 sigma_ned (degrees for psi)."""
    import matplotlib  # noqa: F401

    from insgnss.analysis.plots import plot_errors

    sc, _, res = short_run
    fig = plot_errors(res, sc.truth)
    _, *blocks = sigma_ned(res)
    for i, (s, scale) in enumerate(zip(blocks, (1.0, 1.0, np.degrees(1.0)), strict=True)):
        for j in range(3):
            band = fig.axes[3 * i + j].collections[0].get_paths()[0].vertices[:, 1]
            np.testing.assert_allclose(np.unique(np.abs(band)), np.unique(3.0 * scale * s[:, j]),
                                       rtol=1e-15)
