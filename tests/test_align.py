"""Tests of insgnss.align on exact synthetic data: levelling and gyrocompassing from
the specific force and Earth rate of a resting IMU, heading from velocity, standstill
detection with its window edges counted, and bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from insgnss import earth
from insgnss.align import (
    StandstillTest,
    coarse_alignment,
    detect_standstill,
    gyrocompass,
    heading_from_velocity,
    level,
    standstill_intervals,
)
from insgnss.attitude import euler_to_dcm
from insgnss.measurements import wrap_angle

W = earth.OMEGA_IE
DEG_PER_H = np.radians(1.0) / 3600.0  # [rad/s]

# (lat, roll, pitch, yaw) [deg]: upside down, steep pitch, all quadrants of yaw
ATTITUDES = [
    (0.0, 0.0, 0.0, 0.0),
    (48.78, 5.0, -3.0, 30.0),
    (-33.9, -170.0, 20.0, -120.0),
    (62.0, 45.0, 80.0, 179.9),
    (80.0, -30.0, -75.0, -179.9),
    (-80.0, 120.0, 10.0, 95.0),
]


def _at_rest(lat, roll, pitch, yaw):
    """Exact specific force and angular rate [p] of an IMU at rest, lat etc. in rad.

    Normal gravity on the ellipsoid is along the ellipsoid normal (the n-frame down
    axis): f_n = [0, 0, -gamma]; the Earth rate in n is [W cos lat, 0, -W sin lat].
    """
    C_pn = euler_to_dcm(roll, pitch, yaw)
    f_p = C_pn.T @ [0.0, 0.0, -float(earth.somigliana(lat))]
    omega_p = C_pn.T @ [W * np.cos(lat), 0.0, -W * np.sin(lat)]
    return f_p, omega_p


@pytest.mark.parametrize(("lat", "roll", "pitch", "yaw"), ATTITUDES)
def test_level_recovers_roll_pitch(lat, roll, pitch, yaw):
    f_p, _ = _at_rest(*np.radians([lat, roll, pitch, yaw]))
    r, p = level(f_p)
    # f_p is exact to a few eps; atan2 of it is conditioned ~1 -> errors ~1e-15 rad
    # (the roll, at pitch 80 deg, on a horizontal component shrunk by cos(pitch) ~ 0.17)
    assert abs(wrap_angle(r - np.radians(roll))) < 1e-12
    assert abs(p - np.radians(pitch)) < 1e-12


def test_level_sign_convention():
    """Nose up 10 deg: the accelerometers' x reads +g sin(10 deg) (f = -g, g down)."""
    f_p, _ = _at_rest(0.0, 0.0, np.radians(10.0), 0.0)
    assert f_p[0] > 0
    assert level(f_p)[1] == pytest.approx(np.radians(10.0), abs=1e-12)
    # right wing down 10 deg: y reads -g sin(10 deg)
    f_p, _ = _at_rest(0.0, np.radians(10.0), 0.0, 0.0)
    assert f_p[1] < 0
    assert level(f_p)[0] == pytest.approx(np.radians(10.0), abs=1e-12)


@pytest.mark.parametrize(("lat", "roll", "pitch", "yaw"), ATTITUDES)
def test_gyrocompass_recovers_yaw(lat, roll, pitch, yaw):
    f_p, omega_p = _at_rest(*np.radians([lat, roll, pitch, yaw]))
    y = gyrocompass(f_p, omega_p)
    # the levelling error (~1e-16 rad) tilts the vertical Earth rate W sin(lat) into the
    # horizontal W cos(lat): ~1e-16 tan(lat) ~ 1e-15 rad at 80 deg
    assert abs(wrap_angle(y - np.radians(yaw))) < 1e-12


@pytest.mark.parametrize(("lat", "bias_deg_per_h"), [(0.0, 0.5), (45.0, -1.0), (60.0, 2.0),
                                                     (80.0, 1.0)])
def test_gyrocompass_error_from_east_gyro_bias(lat, bias_deg_per_h):
    """An east gyro bias b turns the sensed north: yaw error = -atan2(b, W cos lat)
    ~ -b / (W cos lat). The first-order formula is within x^2/3 of the exact one
    (x = b / (W cos lat) <= 0.39 here, at 1 deg/h over 2.6 deg/h at 80 deg: < 5%),
    so it holds within 10%."""
    lat_r = np.radians(lat)
    roll, pitch, yaw = np.radians([3.0, -2.0, 40.0])
    f_p, omega_p = _at_rest(lat_r, roll, pitch, yaw)
    b = bias_deg_per_h * DEG_PER_H
    C_pn = euler_to_dcm(roll, pitch, yaw)
    err = wrap_angle(gyrocompass(f_p, omega_p + C_pn.T @ [0.0, b, 0.0]) - yaw)
    predicted = -b / (W * np.cos(lat_r))
    assert abs(err - predicted) <= 0.1 * abs(predicted)
    assert err == pytest.approx(-np.arctan2(b, W * np.cos(lat_r)), abs=1e-12)


def test_gyrocompass_insensitive_to_north_and_down_bias():
    """A north bias only scales the sensed horizontal Earth rate, a down bias is
    removed by the levelling: the yaw stays exact (to float)."""
    lat, roll, pitch, yaw = np.radians([45.0, 10.0, -5.0, -60.0])
    f_p, omega_p = _at_rest(lat, roll, pitch, yaw)
    C_pn = euler_to_dcm(roll, pitch, yaw)
    for b_n in ([3.0, 0.0, 0.0], [0.0, 0.0, 5.0]):
        y = gyrocompass(f_p, omega_p + C_pn.T @ (np.array(b_n) * DEG_PER_H))
        assert abs(wrap_angle(y - yaw)) < 1e-12, b_n


def test_coarse_alignment_from_samples():
    lat, roll, pitch, yaw = np.radians([48.78, -4.0, 2.5, 135.0])
    f_p, omega_p = _at_rest(lat, roll, pitch, yaw)
    f = np.tile(f_p, (200, 1))
    w = np.tile(omega_p, (200, 1))
    r, p, y = coarse_alignment(f, w)
    np.testing.assert_allclose([r, p, wrap_angle(y - yaw)], [roll, pitch, 0.0], atol=1e-12)
    assert coarse_alignment(f, w, yaw=0.25)[2] == 0.25  # a given yaw is passed through


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 90.0, 179.0, -179.0, -90.0, 180.0])
def test_heading_from_velocity(yaw_deg):
    yaw = np.radians(yaw_deg)
    v_n = [15.0 * np.cos(yaw), 15.0 * np.sin(yaw), -2.0]  # climbing: no effect
    assert abs(wrap_angle(heading_from_velocity(v_n) - yaw)) < 1e-14


def test_heading_from_velocity_too_slow():
    with pytest.raises(ValueError, match="speed.*2.*m/s"):
        heading_from_velocity([1.0, 1.0, 0.0])  # 1.41 m/s < 2 m/s
    with pytest.raises(ValueError, match="speed"):
        heading_from_velocity([0.0, 0.0, 20.0], min_speed_mps=0.5)  # vertical only
    assert heading_from_velocity([0.0, 2.0, 0.0]) == pytest.approx(np.pi / 2)  # at the limit
    assert heading_from_velocity([0.3, 0.0, 0.0], min_speed_mps=0.2) == 0.0


def test_level_rejects_g_units_and_bad_values():
    with pytest.raises(ValueError, match="g passed"):
        level([0.0, 0.0, -1.0])  # 1 g, in g
    with pytest.raises(ValueError, match="g passed"):
        level([0.02, -0.01, -0.999])
    with pytest.raises(ValueError, match="`f_p_mean`.*finite"):
        level([0.0, np.nan, -9.8])
    with pytest.raises(ValueError, match="`f_p_mean`.*shape"):
        level([0.0, -9.8])
    with pytest.raises(ValueError, match="g passed"):
        gyrocompass([0.0, 0.0, -1.0], [W, 0.0, 0.0])
    with pytest.raises(ValueError, match="`v_n`.*finite"):
        heading_from_velocity([np.nan, 10.0, 0.0])


# --- standstill detection ------------------------------------------------------------

DT = 0.01  # 100 Hz
WINDOW_S = 1.0
SIZE = 101  # samples in the window: round(1.0 / 0.01) = 100, made odd
HALF = SIZE // 2


def _segments(rest_a=8.0, move=10.0, rest_b=6.0):
    n_a, n_m, n_b = (int(round(s / DT)) for s in (rest_a, move, rest_b))
    t = np.arange(n_a + n_m + n_b) * DT
    moving = np.zeros(len(t), dtype=bool)
    moving[n_a:n_a + n_m] = True
    return t, moving, n_a, n_a + n_m


def _rest_imu(n):
    f_p, omega_p = _at_rest(np.radians(48.78), 0.02, -0.01, 0.5)
    return np.tile(f_p, (n, 1)), np.tile(omega_p, (n, 1))


def test_standstill_turntable_edges_exact():
    """Rest, then spinning at 2 rad/s about the vertical (|f| unchanged), then rest.
    One spinning sample in a window lifts the mean rate by 2/101 = 0.02 rad/s, above
    the 0.5 deg/s = 0.0087 rad/s threshold: a rest sample is flagged exactly when its
    centred window holds no motion, i.e. HALF = 50 rest samples are lost at each of the
    two edges, none at the ends of the record ('nearest' padding repeats rest)."""
    t, moving, i0, i1 = _segments()
    f, w = _rest_imu(len(t))
    w[moving, 2] += 2.0
    still = detect_standstill(t, f, w, StandstillTest(window_s=WINDOW_S))
    assert not still[moving].any()
    assert still.sum() == (~moving).sum() - 2 * HALF
    assert still[:i0 - HALF].all() and not still[i0 - HALF:i0].any()
    assert still[i1 + HALF:].all() and not still[i1:i1 + HALF].any()


def _brute_force(f, w, size, accel_std, gyro_mean):
    """The documented rule, sample by sample, with edge-repeat padding."""
    n, half = len(f), size // 2
    fn, wn = np.linalg.norm(f, axis=1), np.linalg.norm(w, axis=1)
    out = np.empty(n, dtype=bool)
    for j in range(n):
        idx = np.clip(np.arange(j - half, j + half + 1), 0, n - 1)
        out[j] = fn[idx].std() < accel_std and wn[idx].mean() < gyro_mean
    return out


def test_standstill_straight_line_acceleration():
    """Rest, a straight run with f_x = 3 sin(pi tau) m/s^2 over 5 periods (the velocity
    returns to zero), rest; the gyros read the Earth rate throughout. |f| varies by
    ~0.46 m/s^2 in the run, its 1 s standard deviation ~0.16 m/s^2 > 0.05: the run is
    never flagged. At the edges the acceleration starts from zero, so fewer than HALF
    rest samples are lost; the flags equal the documented rule evaluated directly."""
    t, moving, i0, i1 = _segments(move=10.0)
    f, w = _rest_imu(len(t))
    tau = t[moving] - t[i0]
    f[moving, 0] += 3.0 * np.sin(np.pi * tau)
    still = detect_standstill(t, f, w, StandstillTest(window_s=WINDOW_S))
    assert not still[moving].any()
    n_rest = (~moving).sum()
    assert n_rest - 2 * HALF <= still.sum() < n_rest
    assert still[:i0 - HALF].all() and still[i1 + HALF:].all()
    np.testing.assert_array_equal(still, _brute_force(f, w, SIZE, 0.05, np.radians(0.5)))


def test_standstill_with_sensor_noise():
    """White noise well inside the thresholds (0.01 m/s^2 per sample; |omega| noise
    mean 1.6 * 1e-3 rad/s < 0.0087) keeps the rest flagged away from the edges; the
    turntable run stays unflagged."""
    rng = np.random.default_rng(3)
    t, moving, i0, i1 = _segments()
    f, w = _rest_imu(len(t))
    f += rng.normal(0.0, 0.01, f.shape)
    w += rng.normal(0.0, 1e-3, w.shape)
    w[moving, 2] += 2.0
    still = detect_standstill(t, f, w, StandstillTest(window_s=WINDOW_S))
    assert not still[moving].any()
    assert still[:i0 - HALF].all() and still[i1 + HALF:].all()


def test_standstill_window_rounded_to_odd_samples():
    """window_s = 0.2 s at 100 Hz: 20 samples, made odd (21), HALF = 10 per edge."""
    t, moving, i0, i1 = _segments(rest_a=2.0, move=1.0, rest_b=2.0)
    f, w = _rest_imu(len(t))
    w[moving, 2] += 2.0
    still = detect_standstill(t, f, w, StandstillTest(window_s=0.2))
    assert still.sum() == (~moving).sum() - 2 * 10


def test_standstill_bad_input():
    t, _, _, _ = _segments(rest_a=1.0, move=1.0, rest_b=1.0)
    f, w = _rest_imu(len(t))
    t_bad = t.copy()
    t_bad[50] = t_bad[49]
    with pytest.raises(ValueError, match="`t`.*increase"):
        detect_standstill(t_bad, f, w)
    with pytest.raises(ValueError, match="`f_p`.*shape"):
        detect_standstill(t, f[:-1], w)
    with pytest.raises(ValueError, match="`omega_ip_p`.*shape"):
        detect_standstill(t, f, w[:, :2])
    with pytest.raises(ValueError, match="`window_s`.*positive"):
        detect_standstill(t, f, w, StandstillTest(window_s=0.0))
    with pytest.raises(ValueError, match="`accel_std_mps2`.*positive"):
        detect_standstill(t, f, w, StandstillTest(accel_std_mps2=-0.05))
    f_nan = f.copy()
    f_nan[10, 1] = np.nan
    with pytest.raises(ValueError, match="`f_p`.*finite"):
        detect_standstill(t, f_nan, w)


def _vibrating_rest_then_motion():
    """6 s at 100 Hz: rest with a 0.03 rad/s gyro vibration (one cycle per pi samples)
    on every axis, then from 3 s a horizontal acceleration sin(k / 20) m/s^2."""
    t = np.arange(600) * DT
    f = np.tile([0.0, 0.0, -9.8], (600, 1))
    f[300:, 0] += np.sin(np.arange(300) / 20.0)
    w = 0.03 * np.sin(np.arange(600)[:, None] * 2.0) * np.ones(3)
    return t, f, w


def test_standstill_per_axis_lowpassed_sees_through_vibration():
    """The magnitude test sees the vibration's mean |omega| (about 0.033 rad/s, four
    times the 0.5 deg/s threshold) and flags nothing; low-passed over 0.2 s (20 samples,
    a vibration of period pi samples drops below 1e-3 of its amplitude) each axis is
    steady at rest, and the 1 m/s^2 motion after 3 s is not."""
    t, f, w = _vibrating_rest_then_motion()
    assert not detect_standstill(t, f, w).any()
    test = StandstillTest(per_axis=True, lowpass_s=0.2, accel_std_mps2=0.06,
                          gyro_mean_radps=None, gyro_std_radps=np.radians(0.25),
                          centred_windows=False)
    still = detect_standstill(t, f, w, test)
    assert still[:200].all() and not still[300:].any()
    # the runs, shrunk by 0.25 s at both ends, kept from 1 s on
    shrunk = replace(test, min_duration_s=1.0, shrink_s=0.25)
    last = int(np.flatnonzero(still)[-1])
    assert standstill_intervals(t, f, w, shrunk) == [(0.25, t[last] - 0.25)]
    too_short = replace(shrunk, min_duration_s=t[last] - 0.5 + DT)
    assert standstill_intervals(t, f, w, too_short) == []


def test_standstill_test_fields_checked():
    with pytest.raises(ValueError, match="`gyro_std_radps`.*positive"):
        StandstillTest(gyro_std_radps=0.0)
    with pytest.raises(ValueError, match="`lowpass_s`.*non-negative"):
        StandstillTest(lowpass_s=-0.1)
    with pytest.raises(ValueError, match="`shrink_s`.*non-negative"):
        StandstillTest(shrink_s=-1.0)
    t, f, w = _vibrating_rest_then_motion()
    with pytest.raises(TypeError, match="`test`.*StandstillTest"):
        detect_standstill(t, f, w, {"window_s": 1.0})
