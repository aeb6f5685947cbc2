"""Strapdown: physics at rest, batch == step, input checks."""

import numpy as np
import pytest

from insgnss import earth, strapdown
from insgnss.strapdown import NavState

LAT, LON, H = np.radians(45.0), np.radians(9.0), 250.0


def rest_readings(lat=LAT, lon=LON, h=H):
    """Exact specific force and angular rate of a level, north-facing IMU at rest."""
    r = earth.geodetic_to_ecef(lat, lon, h)
    C_pe = earth.C_ne(lat, lon)  # body = NED
    f_p = -C_pe.T @ earth.gravity_e(r)
    w_p = C_pe.T @ earth.OMEGA_IE_E
    return r, C_pe, f_p, w_p


def test_sign_convention_level_imu_at_rest():
    # on the ellipsoid (h = 0) normal gravity is exactly along the ellipsoid normal
    _, _, f_p, w_p = rest_readings(h=0.0)
    g = np.linalg.norm(f_p)
    # f_p = [0, 0, -g]: the accelerometers feel the reaction upward (minus down)
    np.testing.assert_allclose(f_p, [0, 0, -g], atol=1e-9 * g)
    assert 9.80 < g < 9.81
    # Earth rate: north component W cos(lat), down component -W sin(lat)
    W = earth.OMEGA_IE
    np.testing.assert_allclose(w_p, [W * np.cos(LAT), 0, -W * np.sin(LAT)], atol=1e-20)


def test_one_hour_at_rest_batch():
    r, C_pe, f_p, w_p = rest_readings()
    dt, n = 0.01, 360_000
    s0 = NavState(0.0, r, np.zeros(3), C_pe)
    t = dt * np.arange(1, n + 1)
    out = strapdown.integrate(s0, t, np.tile(w_p * dt, (n, 1)), np.tile(f_p * dt, (n, 1)))
    # issue: within 1 mm and 1e-8 rad after 1 h
    assert np.abs(out.r_e - r).max() < 1e-3
    assert np.abs(out.v_e).max() < 1e-6
    dC = out.C_pe[-1] @ C_pe.T - np.eye(3)
    assert np.abs(dC).max() < 1e-8


def _dynamic_increments(n, dt, seed=0):
    rng = np.random.default_rng(seed)
    t = dt * np.arange(1, n + 1)
    w = 0.05 * np.stack([np.sin(0.7 * t), np.cos(0.3 * t), np.sin(0.11 * t)], axis=1)
    f = np.stack([2.0 * np.sin(0.2 * t), 1.0 * np.cos(0.13 * t), -9.81 + 0.1 * np.sin(t)], 1)
    return t, (w + 1e-3 * rng.standard_normal((n, 3))) * dt, (f + 1e-2 * rng.standard_normal(
        (n, 3))) * dt


@pytest.mark.parametrize("block_seconds", [10.0, 2.5, 40.0])
def test_batch_equals_step(block_seconds):
    n, dt = 6000, 0.005
    t, dth, dv = _dynamic_increments(n, dt)
    s0 = NavState.from_geodetic(0.0, LAT, LON, H, v_n=[30.0, -5.0, 1.0], roll=0.1, pitch=-0.05,
                                yaw=2.0)
    prev = (np.array([1e-4, 0, 0]), np.array([0, 0, -0.049]))
    out = strapdown.integrate(s0, t, dth, dv, *prev, block_seconds=block_seconds)
    s = s0
    for k in range(n):
        p = prev if k == 0 else (dth[k - 1], dv[k - 1])
        s = strapdown.step(s, t[k], dth[k], dv[k], *p)
        if k in (0, 99, n - 1):
            o = out[k + 1]
            # float precision: the step API re-rotates |r| ~ 6.4e6 m every step, so its
            # rounding accumulates ~ k * ulp(6.4e6 m) = k * 1e-9 m
            assert np.abs(o.r_e - s.r_e).max() < 2e-9 * (k + 1)
            assert np.abs(o.v_e - s.v_e).max() < 1e-11 * (k + 1)
            assert np.abs(o.C_pe - s.C_pe).max() < 1e-14 * (k + 1)
            assert o.t == s.t


def test_batch_split_equals_whole():
    n, dt = 3000, 0.01
    t, dth, dv = _dynamic_increments(n, dt, seed=3)
    s0 = NavState.from_geodetic(0.0, LAT, LON, H, v_n=[10.0, 0.0, 0.0])
    whole = strapdown.integrate(s0, t, dth, dv)
    first = strapdown.integrate(s0, t[:1234], dth[:1234], dv[:1234])
    second = strapdown.integrate(first.final, t[1234:], dth[1234:], dv[1234:], dth[1233],
                                 dv[1233])
    np.testing.assert_allclose(second.r_e[-1], whole.r_e[-1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(second.C_pe[-1], whole.C_pe[-1], rtol=0, atol=1e-13)


def test_vertical_drop_free_fall():
    # No specific force: free fall from rest. After 1 s the drop is g/2 (1 + small) m.
    r, C_pe, _, _ = rest_readings()
    s0 = NavState(0.0, r, np.zeros(3), C_pe)
    n, dt = 100, 0.01
    out = strapdown.integrate(s0, dt * np.arange(1, n + 1), np.zeros((n, 3)), np.zeros((n, 3)))
    g = np.linalg.norm(earth.gravity_e(r))
    drop = (out.final.C_ne.T @ (r - out.r_e[-1]))[2]  # NED: r - r_end has -down... sign
    # Coriolis and gradient change the drop by < 1e-5 m over 1 s
    assert abs(abs(drop) - 0.5 * g) < 1e-4
    v_n = out.v_n[-1]
    assert abs(v_n[2] - g) < 1e-4  # falling: positive down velocity


def test_navstate_conversions():
    s = NavState.from_geodetic(5.0, np.radians(-33.9), np.radians(151.2), 50.0,
                               v_n=[1.0, 2.0, 3.0], roll=0.1, pitch=0.2, yaw=-2.9)
    np.testing.assert_allclose(s.v_n, [1, 2, 3], atol=1e-12)
    np.testing.assert_allclose(s.euler, [0.1, 0.2, -2.9], atol=1e-12)
    g = s.geodetic
    np.testing.assert_allclose([g.lat, g.lon, g.h], [np.radians(-33.9), np.radians(151.2), 50],
                               atol=1e-9)


def test_increments_from_rates():
    t = np.array([0.0, 0.01, 0.03])
    w = np.array([[0, 0, 0.0], [0.1, 0, 0], [0.3, 0, 0]])
    f = np.array([[0, 0, -9.8], [0, 0, -9.8], [1, 0, -9.8]])
    te, dth, dv = strapdown.increments_from_rates(t, w, f)
    np.testing.assert_allclose(te, [0.01, 0.03])
    np.testing.assert_allclose(dth[:, 0], [0.0005, 0.004])
    np.testing.assert_allclose(dv[:, 2], [-0.098, -0.196])
    with pytest.raises(ValueError, match="degrees"):
        strapdown.increments_from_rates(t, np.degrees(w) * 100, f)


def test_bad_input():
    r, C_pe, f_p, w_p = rest_readings()
    s0 = NavState(0.0, r, np.zeros(3), C_pe)
    z = np.zeros((3, 3))
    with pytest.raises(ValueError, match="increase"):
        strapdown.integrate(s0, [0.01, 0.01, 0.02], z, z)
    with pytest.raises(ValueError, match="increase"):
        strapdown.integrate(s0, [0.02, 0.01, 0.03], z, z)
    with pytest.raises(ValueError, match=r"t\[0\]"):
        strapdown.integrate(s0, [-0.01, 0.01, 0.02], z, z)
    bad = z.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="dv_p.*finite"):
        strapdown.integrate(s0, [0.01, 0.02, 0.03], z, bad)
    with pytest.raises(ValueError, match="shape"):
        strapdown.integrate(s0, [0.01, 0.02, 0.03], z[:, :2], z)
    with pytest.raises(ValueError, match="t_next"):
        strapdown.step(s0, 0.0, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="rotation"):
        NavState(0.0, r, np.zeros(3), 2 * C_pe)
    with pytest.raises(ValueError, match="shape"):
        NavState(0.0, r[:2], np.zeros(3), C_pe)


# --- plausibility checks of the IMU data (check_increments) -----------------------------
G0 = 9.80665
DT = 0.01
N = 300  # 3 s at 100 Hz: the unit check sees the first 2 s (200 samples)
T_END = DT * np.arange(1, N + 1)
UP = np.array([0.0, 0.0, -1.0])  # any direction: the checks use magnitudes
IN, OUT = 1.0 - 1e-4, 1.0 + 1e-4  # just inside, just outside a bound (relative)


def _dv(f_mps2):
    """Increments of a constant specific force of magnitude ``f_mps2`` over DT."""
    return np.tile(UP * f_mps2 * DT, (N, 1))


def _dth(w_radps):
    return np.tile(np.array([0.0, 0.0, w_radps]) * DT, (N, 1))


def test_check_increments_mean_specific_force_bounds():
    check = strapdown.check_increments
    # the bounds are 0.2 g = 1.96133 m/s^2 and 5 g = 49.03325 m/s^2 (g = 9.80665 m/s^2):
    # 1e-4 relative either side is 2e-4 / 5e-3 m/s^2, far above the rounding of |dv| / dt
    for f in (0.2 * G0 * IN, 5.0 * G0 * OUT):
        with pytest.raises(ValueError, match=r"`dv_p`.*in g, or rates passed as increments"):
            check(0.0, T_END, _dth(0.0), _dv(f))
    for f in (0.2 * G0 * OUT, G0, 5.0 * G0 * IN):
        check(0.0, T_END, _dth(0.0), _dv(f))
    check(0.0, T_END, _dth(0.0), _dv(0.0))  # exactly zero: free fall, legal
    # only the mean over the first 2 s counts: g there, 0.1 g after passes ...
    dv = _dv(G0)
    dv[200:] *= 0.1
    check(0.0, T_END, _dth(0.0), dv)
    # ... and 0.1 g there, g after fails; the 2 s end at t[199] = 2.0 s, so that
    # 0.1 g in the first 199 samples and g in the 200th still fail: mean 0.1045 g
    dv = _dv(G0)
    dv[:199] *= 0.1
    with pytest.raises(ValueError, match=r"`dv_p`.*first 2 s"):
        check(0.0, T_END, _dth(0.0), dv)
    check(0.0, T_END, _dth(0.0), dv, check_units=False)  # the override
    # the names are the caller's
    with pytest.raises(ValueError, match=r"`my_dv`"):
        check(0.0, T_END, _dth(0.0), _dv(1.0), names=("tt", "my_dth", "my_dv"))


def test_check_increments_one_sample_above_100_g():
    check = strapdown.check_increments
    # 100 g = 980.665 m/s^2 in one sample; the mean over 2 s stays about 1.5 g
    for scale, raises in ((IN, False), (OUT, True)):
        dv = _dv(G0)
        dv[150] = UP * 100.0 * G0 * scale * DT
        if raises:
            with pytest.raises(ValueError, match=r"`dv_p`.*100 g.*t\[150\] = 1.51 s"):
                check(0.0, T_END, _dth(0.0), dv)
            with pytest.raises(ValueError, match=r"`dv_p`.*100 g"):  # no override
                check(0.0, T_END, _dth(0.0), dv, check_units=False)
        else:
            check(0.0, T_END, _dth(0.0), dv)


def test_check_increments_angular_rate_bound():
    check = strapdown.check_increments
    dv = _dv(G0)
    # default 30 rad/s (1719 deg/s); a rate of 0.5 rad/s passed as increments at
    # 100 Hz is 50 rad/s, 0.5 deg passed as rad in 0.01 s is 50 rad/s too
    check(0.0, T_END, _dth(30.0 * IN), dv)
    with pytest.raises(ValueError, match=r"`dtheta_p`.*degrees, or rates passed as increments"):
        check(0.0, T_END, _dth(30.0 * OUT), dv)
    check(0.0, T_END, _dth(50.0), dv, max_rate_radps=50.0 / IN)
    with pytest.raises(ValueError, match=r"max_rate_radps = 50 rad/s"):
        check(0.0, T_END, _dth(50.0 * OUT), dv, max_rate_radps=50.0)
    check(0.0, T_END, _dth(50.0), dv, check_units=False)


def test_check_increments_gaps():
    check = strapdown.check_increments
    dv, dth = _dv(G0), _dth(0.0)
    # default limit max(1 s, 50 median intervals): 50 * 0.01 s = 0.5 s, so 1 s; the
    # interval that ends at t[100] lasts 0.01 s + the added shift
    for shift, raises in ((1.0 * IN - DT, False), (1.0 * OUT - DT, True)):
        t = np.where(np.arange(N) >= 100, T_END + shift, T_END)
        if raises:
            with pytest.raises(ValueError, match=r"`t`.*gap of 1 s at t = 1 s.*max_gap_s"):
                check(0.0, t, dth, dv)
            with pytest.raises(ValueError, match=r"gap"):  # not a unit check
                check(0.0, t, dth, dv, check_units=False)
        else:
            check(0.0, t, dth, dv)
    # at 20 Hz the default is 50 * 0.05 s = 2.5 s
    t20 = 0.05 * np.arange(1, N + 1)
    t20 = np.where(np.arange(N) >= 100, t20 + 2.5 * IN - 0.05, t20)
    check(0.0, t20, dth * 5, dv * 5)
    # an explicit max_gap_s, either way; and the first interval counts (from t_prev)
    t = np.where(np.arange(N) >= 100, T_END + 29.99, T_END)
    check(0.0, t, dth, dv, max_gap_s=30.0 * OUT)
    with pytest.raises(ValueError, match=r"max_gap_s = 0.5 s, got a gap of 0.61 s at t = -0.6 s"):
        check(-0.6, T_END, dth, dv, max_gap_s=0.5)  # from t_prev = -0.6 s to t[0] = 0.01 s


def test_check_increments_through_the_public_functions():
    r, C_pe, f_p, w_p = rest_readings()
    s0 = NavState(0.0, r, np.zeros(3), C_pe)
    dth, dv = np.tile(w_p * DT, (N, 1)), np.tile(f_p * DT, (N, 1))
    with pytest.raises(ValueError, match=r"`dv_p`.*in g"):
        strapdown.integrate(s0, T_END, dth, dv / G0)
    out = strapdown.integrate(s0, T_END, dth, dv / G0, check_units=False)
    assert len(out) == N + 1
    # step: one interval of 0.01 s is below UNIT_CHECK_MIN_SPAN_S (0.5 s): one sample
    # of a stream may be a shock, so the mean-force check needs half a second of data
    strapdown.step(s0, DT, dth[0], dv[0] / G0)
    with pytest.raises(ValueError, match=r"`dv_p`.*first 0.6 s"):
        strapdown.step(s0, 0.6, dth[0] * 60, dv[0] * 60 / G0)
    strapdown.step(s0, 0.6, dth[0] * 60, dv[0] * 60 / G0, check_units=False)
    strapdown.step(s0, DT, np.zeros(3), np.zeros(3))  # zero data: legal
    with pytest.raises(ValueError, match=r"`dtheta_p`"):  # the rate bound is per sample
        strapdown.step(s0, DT, np.array([0.0, 0.0, 0.5]), dv[0])
    with pytest.raises(ValueError, match=r"`t_next`.*gap"):
        strapdown.step(s0, 2.0, dth[0], dv[0] * 200, max_gap_s=1.0)
    # the rates variant names f_p and omega_ip_p
    w, f = np.tile(w_p, (N, 1)), np.tile(f_p, (N, 1))
    with pytest.raises(ValueError, match=r"`f_p`.*accelerations in g"):
        strapdown.increments_from_rates(T_END, w, f / G0)
    with pytest.raises(ValueError, match=r"`omega_ip_p`.*degrees per second"):
        strapdown.increments_from_rates(T_END, np.degrees(w) + [0.0, 0.0, 40.0], f)
    strapdown.increments_from_rates(T_END, w, f / G0, check_units=False)


def test_check_mean_specific_force_bounds():
    """[0.2 g, 5 g] with g = 9.80665 m/s^2: 1.961 and 49.03 m/s^2; 0 passes (free fall);
    the message names the argument passed and its unit hint."""
    g0 = 9.80665
    for ok in (0.0, 0.2 * g0 * (1 + 1e-9), g0, 5.0 * g0 * (1 - 1e-9)):
        strapdown.check_mean_specific_force(ok, 2.0, "dv_p")
    with pytest.raises(ValueError, match=r"`dv_p`.*velocity increments in g"):
        strapdown.check_mean_specific_force(0.2 * g0 * (1 - 1e-6), 2.0, "dv_p")
    with pytest.raises(ValueError, match=r"`f_p` in m/s\^2.*accelerations in g"):
        strapdown.check_mean_specific_force(5.0 * g0 * (1 + 1e-6), 2.0, "f_p", rates=True)
