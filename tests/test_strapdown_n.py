"""The local-level (NED) strapdown: exact simulated increments, batch == step, e vs n.

Tolerances: the issue's requirements (1 mm after 1 h at rest; 0.1 m and 1 urad after
the 30-minute flight), float rounding, and for e vs n the algorithms' own error
estimated by Richardson extrapolation (both are second order, derivation in the test).
"""

from __future__ import annotations

import numpy as np
import pytest

from insgnss import earth, strapdown, strapdown_n
from insgnss.attitude import dcm_to_rotvec
from insgnss.sim.trajectory import (
    Segment,
    Trajectory,
    accelerate,
    climb,
    cruise,
    imu_increments,
    turn,
)
from insgnss.strapdown import NavState
from insgnss.strapdown_n import NavStateN

DEG = np.pi / 180.0

FLIGHT = [
    cruise(60), turn(60, 90 * DEG), accelerate(40, 20.0), climb(120, 500.0),
    turn(120, -180 * DEG), Segment(60, delta_speed=-30.0, delta_heading_rad=45 * DEG),
    climb(100, -300.0), cruise(100), turn(180, 360 * DEG),
    Segment(80, delta_speed=15.0, delta_heading_rad=-60 * DEG, delta_height=200.0),
    cruise(50), turn(30, 45 * DEG), turn(30, -45 * DEG), accelerate(60, -20.0),
    Segment(150, delta_flight_path_rad=3 * DEG), cruise(100),
    Segment(150, delta_flight_path_rad=-3 * DEG, delta_heading_rad=120 * DEG),
    climb(100, -250.0), turn(90, -90 * DEG), cruise(120),
]  # 1800 s, the flight of tests/test_simulate.py


def _attitude_error(C_true, C_est):
    return np.linalg.norm(dcm_to_rotvec(np.swapaxes(C_true, -1, -2) @ C_est), axis=-1)


def _free(traj, rate_hz, frame="n"):
    n = int(round((traj.t_end - traj.t_start) * rate_hz))
    t = traj.t_start + np.arange(n + 1) / rate_hz
    inc = imu_increments(traj, t)
    if frame == "n":
        s0 = NavStateN.from_e(traj.initial_state)
        nav = strapdown_n.integrate(s0, t[1:], inc.dtheta, inc.dv,
                                    gravitation=traj.true_gravitation_e).to_e()
    else:
        nav = strapdown.integrate(traj.initial_state, t[1:], inc.dtheta, inc.dv,
                                  gravitation=traj.true_gravitation_e)
    return nav, traj.states(t)


@pytest.mark.slow
def test_one_hour_at_rest_within_1_mm():
    traj = Trajectory.stationary(45 * DEG, 0.3, 100.0, 3600.0, roll=0.01, pitch=-0.02, yaw=0.4)
    nav, truth = _free(traj, 100.0)
    pos = np.linalg.norm(nav.r_e - truth.r_e, axis=1).max()
    att = _attitude_error(truth.C_pe, nav.C_pe).max()
    assert pos < 1e-3, f"max position error {pos:.3e} m"  # measured 9.5e-6 m
    assert att < 1e-8, f"max attitude error {att:.3e} rad"  # measured 3.8e-14 rad


@pytest.fixture(scope="module")
def flight():
    return Trajectory.from_segments(45 * DEG, 7 * DEG, 1000.0, 80.0, 30 * DEG, FLIGHT,
                                    vehicle="aircraft", pitch_offset_rad=0.03)


@pytest.mark.slow
def test_30_minute_flight_within_10_cm_and_1_urad(flight):
    nav, truth = _free(flight, 100.0)
    assert flight.t_end == 1800.0
    pos = np.linalg.norm(nav.r_e[-1] - truth.r_e[-1])
    att = _attitude_error(truth.C_pe[-1:], nav.C_pe[-1:])[0]
    assert pos < 0.1, f"final position error {pos:.4f} m"  # measured 1.2e-4 m
    assert att < 1e-6, f"final attitude error {att:.3e} rad"  # measured 6.4e-11 rad


@pytest.mark.slow
def test_e_and_n_agree_within_their_own_error(flight):
    """e vs n on the same increments (the first 600 s of the flight: turns, a climb).

    Both algorithms are second order: the error of each at interval h is
    ``c h^2 + o(h^2)``, so from runs at h and 2h its error at h is estimated by
    ``|x(2h) - x(h)| / 3`` (Richardson). If both are that accurate,
    ``|x_e(h) - x_n(h)| <= err_e + err_n``; the test allows twice that (the
    ``o(h^2)`` rest and the error's direction), plus the float floor of the position
    (the step-by-step rounding of |r| = 6.4e6 m, 1e-9 m per interval, over 60000 steps
    as a random walk: 2.5e-7 m, taken as 1e-6 m).
    """
    traj = Trajectory.from_segments(45 * DEG, 7 * DEG, 1000.0, 80.0, 30 * DEG, FLIGHT[:6],
                                    vehicle="aircraft", pitch_offset_rad=0.03)
    out = {}
    for rate in (100.0, 50.0):
        for frame in "en":
            nav, truth = _free(traj, rate, frame)
            out[frame, rate] = nav.r_e[-1], nav.v_e[-1], nav.C_pe[-1]
    for i, floor in ((0, 1e-6), (1, 1e-9)):
        err_e = np.linalg.norm(out["e", 50.0][i] - out["e", 100.0][i]) / 3.0
        err_n = np.linalg.norm(out["n", 50.0][i] - out["n", 100.0][i]) / 3.0
        diff = np.linalg.norm(out["e", 100.0][i] - out["n", 100.0][i])
        assert diff <= 2.0 * (err_e + err_n) + floor, (i, diff, err_e, err_n)
    # the attitude chain is shared, C_pe = R_3 C_pi in both: only rounding differs
    att = _attitude_error(out["e", 100.0][2][None], out["n", 100.0][2][None])[0]
    assert att < 1e-12


def _dynamic_increments(n, dt, seed=0):
    rng = np.random.default_rng(seed)
    t = dt * np.arange(1, n + 1)
    w = 0.05 * np.stack([np.sin(0.7 * t), np.cos(0.3 * t), np.sin(0.11 * t)], axis=1)
    f = np.stack([2.0 * np.sin(0.2 * t), 1.0 * np.cos(0.13 * t), -9.81 + 0.1 * np.sin(t)], 1)
    return t, (w + 1e-3 * rng.standard_normal((n, 3))) * dt, (f + 1e-2 * rng.standard_normal(
        (n, 3))) * dt


@pytest.mark.parametrize("block_seconds", [10.0, 0.15])
def test_batch_equals_step(block_seconds):
    n, dt = 80, 0.005
    t, dth, dv = _dynamic_increments(n, dt)
    s0 = NavStateN.from_geodetic(0.0, 0.7, 2.0, 300.0, v_n=[30.0, -5.0, 1.0], roll=0.1,
                                 pitch=-0.05, yaw=2.0)
    prev = (np.array([1e-4, 0, 0]), np.array([0, 0, -0.049]))
    out = strapdown_n.integrate(s0, t, dth, dv, *prev, block_seconds=block_seconds)
    s = s0
    for k in range(n):
        p = prev if k == 0 else (dth[k - 1], dv[k - 1])
        s = strapdown_n.step(s, t[k], dth[k], dv[k], *p)
        if k in (0, 39, n - 1):
            o = out[k + 1]
            # both solve the same recurrences to the fixed-point tolerances (1e-8 m,
            # 1e-11 m/s per block); rounding of lat (ulp 1.1e-16 rad = 7e-10 m) per step
            R = earth.A
            assert abs(o.lat - s.lat) * R < 1e-8 + 1e-9 * (k + 1)
            assert abs(o.lon - s.lon) * R < 1e-8 + 1e-9 * (k + 1)
            assert abs(o.h - s.h) < 1e-8 + 1e-9 * (k + 1)
            assert np.abs(o.v_n - s.v_n).max() < 1e-11 * (k + 2)
            assert np.abs(o.C_pn - s.C_pn).max() < 1e-14 * (k + 1)


def test_level_imu_at_rest_stays_at_rest():
    """Physics: a level, north-facing IMU at rest reads f_p = -g_n, omega = omega_ie_n."""
    lat, lon, h = 0.8, -1.2, 250.0
    g_n = strapdown_n.gravity_n(lat, lon, h)
    w_n = earth.OMEGA_IE * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    assert abs(g_n[1]) < 1e-15 and g_n[2] > 9.8  # gravity points down (and slightly south)
    n, dt = 1000, 0.01
    s0 = NavStateN.from_geodetic(0.0, lat, lon, h)
    out = strapdown_n.integrate(s0, dt * np.arange(1, n + 1), np.tile(w_n * dt, (n, 1)),
                                np.tile(-g_n * dt, (n, 1)))
    # the algorithm's third-order residual at a constant rate: the rotation terms
    # dtheta x dv / 2 + dtheta x (dtheta x dv) / 6 against the frame's half-interval
    # turn leave -omega x (omega x f) dt^3 / 12 per interval, |omega|^2 g dt^3 / 12 =
    # 4.3e-15 m/s, times 1000 intervals
    assert np.abs(out.v_n).max() < 2 * 1000 * earth.OMEGA_IE**2 * 9.81 * dt**3 / 12
    assert abs(out.h[-1] - h) < 1e-11 and abs(out.lat[-1] - lat) < 1e-17
    assert np.abs(out.C_pn[-1] - np.eye(3)).max() < 1e-14


def test_navstate_n_matches_e_frame_state():
    s = NavStateN.from_geodetic(0.0, -0.6, 3.0, 120.0, v_n=[1.0, -2.0, 0.5], roll=0.1,
                                pitch=0.2, yaw=-2.5)
    e = NavState.from_geodetic(0.0, -0.6, 3.0, 120.0, v_n=[1.0, -2.0, 0.5], roll=0.1,
                               pitch=0.2, yaw=-2.5)
    se = s.to_e()
    np.testing.assert_allclose(se.r_e, e.r_e, rtol=0, atol=1e-8)
    np.testing.assert_allclose(se.v_e, e.v_e, rtol=0, atol=1e-14)
    np.testing.assert_allclose(se.C_pe, e.C_pe, rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.euler, e.euler, rtol=0, atol=1e-14)
    back = NavStateN.from_e(e)
    assert abs(back.lat - s.lat) < 1e-15 and abs(back.h - s.h) < 1e-8


def test_polar_limit_raises():
    with pytest.raises(ValueError, match="polar limit"):
        NavStateN.from_geodetic(0.0, np.radians(89.95), 0.0, 0.0)
    with pytest.raises(ValueError, match="polar limit"):
        NavStateN.from_e(NavState.from_geodetic(0.0, np.radians(89.99), 0.0, 0.0))
    # flying north at 200 m/s from 89.89 deg (1.2 km short of the limit) for 10 s
    lat0 = np.radians(89.89)
    s0 = NavStateN.from_geodetic(0.0, lat0, 0.0, 0.0, v_n=[200.0, 0.0, 0.0])
    g = strapdown_n.gravity_n(lat0, 0.0, 0.0)
    n = 1000
    with pytest.raises(ValueError, match="latitude reached"):
        strapdown_n.integrate(s0, 0.01 * np.arange(1, n + 1), np.zeros((n, 3)),
                              np.tile(-g * 0.01, (n, 1)))


def test_bad_input():
    s0 = NavStateN.from_geodetic(0.0, 0.5, 0.1, 0.0)
    with pytest.raises(TypeError, match="NavStateN"):
        strapdown_n.integrate(NavState.from_geodetic(0.0, 0.5, 0.1, 0.0), [0.01],
                              np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="t_next"):
        strapdown_n.step(s0, 0.0, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="dv_p"):
        strapdown_n.integrate(s0, [0.01, 0.02], np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="lat"):
        NavStateN.from_geodetic(0.0, 45.0, 0.1, 0.0)  # degrees
    with pytest.raises(ValueError, match="v_n"):
        NavStateN.from_geodetic(0.0, 0.5, 0.1, 0.0, v_n=[3e4, 0.0, 0.0])
