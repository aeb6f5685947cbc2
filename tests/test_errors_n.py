"""The n-frame phi-angle error model against the n-frame strapdown, and the e <-> n map.

As in tests/test_errors.py: a navigation state (and the sensors, and the gravity
model) is perturbed by a small error, the perturbed and the nominal local-level
strapdown are integrated along a dynamic trajectory, and the difference is compared
with ``Phi dx0`` from :func:`insgnss.errors_n.transition_n`. A mutation test flips the
sign of each block of ``F`` and shows that the same check then fails.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from insgnss import earth
from insgnss import errors as E
from insgnss import errors_n as EN
from insgnss import strapdown_n as sn
from insgnss.attitude import dcm_to_rotvec, rotvec_to_dcm
from insgnss.imu import ImuSpec
from insgnss.measurements import GnssPosition, GnssVelocity, Heading, ZeroAngularRate
from insgnss.strapdown_n import NavStateN

RATE = 100.0
SPAN = 10.0
N_IMU = int(RATE * SPAN)
T_END = np.arange(1, N_IMU + 1) / RATE
T_START = np.concatenate([[0.0], T_END[:-1]])
DT = T_END - T_START
OMEGA_IP_P = [(0.10, 0.5, 0.0, "s"), (0.08, 0.3, 0.0, "c"), (0.15, 0.2, 0.3, "s")]
F_P_HORIZONTAL = [(0.5, 0.7, 0.0, "s"), (0.3, 0.4, 0.0, "c")]


def _integral(terms, ta, tb):
    out = []
    for amp, w, ph, kind in terms:
        if kind == "s":
            out.append(amp * (np.cos(w * ta + ph) - np.cos(w * tb + ph)) / w)
        else:
            out.append(amp * (np.sin(w * tb + ph) - np.sin(w * ta + ph)) / w)
    return np.stack(out, axis=-1)


DTHETA_P = _integral(OMEGA_IP_P, T_START, T_END)
DV_P = np.concatenate([_integral(F_P_HORIZONTAL, T_START, T_END), (-9.8 * DT)[:, None]], axis=1)
# 72 m/s north-east: transport rate 1.1e-5 rad/s, so that its blocks show within 10 s
STATE0 = NavStateN.from_geodetic(0.0, np.radians(48.78), np.radians(9.18), 300.0,
                                 v_n=[60.0, 40.0, 0.5], roll=np.radians(5.0),
                                 pitch=np.radians(3.0), yaw=np.radians(30.0))
IMU = ImuSpec(gyro_arw=1e-4, accel_vrw=1e-3, gyro_bias_sigma=1e-5, gyro_bias_tau=30.0,
              accel_bias_sigma=1e-3, accel_bias_tau=20.0)
GRAVITY = E.GravitySpec(sigma=1e-4, tau=15.0)
BETA = {"da_p": 1.0 / IMU.accel_bias_tau, "dw_p": 1.0 / IMU.gyro_bias_tau, "dg_n": GRAVITY.beta}
_DIRS = np.random.default_rng(1).normal(size=(6, 3))
_DIRS /= np.linalg.norm(_DIRS, axis=1, keepdims=True)
PERTURBATION = {
    "dr_n": 100.0 * _DIRS[0],  # m: nonlinearity |dr| / R = 1.6e-5
    "dv_n": 0.01 * _DIRS[1],
    "phi_n": 1e-4 * _DIRS[2],
    "da_p": 1e-3 * _DIRS[3],
    "dw_p": 1e-5 * _DIRS[4],
    "dg_n": 1e-4 * _DIRS[5],
}
# numerical floor per row block: the strapdown's fixed-point tolerances (1e-8 m,
# 1e-11 m/s per block) and rounding (latitude ulp 7e-10 m per step)
FLOOR = {"dr_n": 1e-8, "dv_n": 1e-10, "phi_n": 1e-13, "da_p": 1e-15, "dw_p": 1e-15,
         "dg_n": 1e-15}


def _gm_integral(beta, ta, tb):
    return (np.exp(-beta * ta) - np.exp(-beta * tb)) / beta


def _position_moved(s: NavStateN, dr_n) -> NavStateN:
    """``s`` with its ECEF position moved by C_ne dr_n exactly (the definition of dr_n)."""
    e = s.to_e()
    g = earth.ecef_to_geodetic(e.r_e + earth.C_ne(s.lat, s.lon_wrapped) @ dr_n)
    return NavStateN.unchecked(s.t, float(g.lat), float(g.lon), float(g.h), s.v_n, s.C_pn)


@functools.lru_cache(maxsize=None)
def nominal() -> sn.NavSeriesN:
    return sn.integrate(STATE0, T_END, DTHETA_P, DV_P)


@functools.lru_cache(maxsize=None)
def perturbed(name: str) -> sn.NavSeriesN:
    d = PERTURBATION[name]
    s0, dtheta, dv = STATE0, DTHETA_P, DV_P
    if name == "dr_n":
        s0 = _position_moved(s0, d)
    elif name == "dv_n":
        s0 = NavStateN.unchecked(0.0, s0.lat, s0.lon, s0.h, s0.v_n + d, s0.C_pn)
    elif name == "phi_n":
        s0 = NavStateN.unchecked(0.0, s0.lat, s0.lon, s0.h, s0.v_n, rotvec_to_dcm(-d) @ s0.C_pn)
    elif name == "da_p":
        dv = DV_P + d * _gm_integral(BETA["da_p"], T_START, T_END)[:, None]
    elif name == "dw_p":
        dtheta = DTHETA_P + d * _gm_integral(BETA["dw_p"], T_START, T_END)[:, None]
    elif name == "dg_n":
        # the model's gravitation off by dg_n(t) = dg0 exp(-beta t) (NED), piecewise
        # constant over chunks of 0.2 s at the chunk's middle: the midpoint rule's
        # relative error (beta h)^2 / 24 = 7e-6
        chunk = 20
        parts = [s0]
        s, prev = s0, (None, None)
        for a in range(0, N_IMU, chunk):
            b = a + chunk
            offset = d * np.exp(-BETA["dg_n"] * 0.5 * (T_START[a] + T_END[b - 1]))

            def model(r, offset=offset):
                g = earth.ecef_to_geodetic(r)
                return earth.gravitation_e(r) + np.einsum("nij,j->ni",
                                                          earth.C_ne(g.lat, g.lon), offset)

            out = sn.integrate(s, T_END[a:b], dtheta[a:b], dv[a:b], *prev, gravitation=model)
            s, prev = out.final, (dtheta[b - 1], dv[b - 1])
            parts.extend(out[k] for k in range(1, len(out)))
        return sn.NavSeriesN(
            np.array([p.t for p in parts]), np.array([p.lat for p in parts]),
            np.array([p.lon for p in parts]), np.array([p.h for p in parts]),
            np.array([p.v_n for p in parts]), np.array([p.to_e().C_pe for p in parts]))
    return sn.integrate(s0, T_END, dtheta, dv)


def true_error(layout, name, k):
    p, n = perturbed(name), nominal()
    x = np.zeros(layout.dim)
    r_p = earth.geodetic_to_ecef(p.lat[k], p.lon[k], p.h[k])
    r_n = earth.geodetic_to_ecef(n.lat[k], n.lon[k], n.h[k])
    x[layout["dr_n"]] = earth.C_ne(n.lat[k], n.lon[k]).T @ (r_p - r_n)
    x[layout["dv_n"]] = p.v_n[k] - n.v_n[k]
    x[layout["phi_n"]] = -dcm_to_rotvec(p.C_pn[k] @ n.C_pn[k].T)
    if name in BETA:
        x[layout[name]] = PERTURBATION[name] * np.exp(-BETA[name] * n.t[k])
    return x


def midpoint_model(layout, k):
    n = nominal()
    lat = 0.5 * (n.lat[1 : k + 1] + n.lat[:k])
    h = 0.5 * (n.h[1 : k + 1] + n.h[:k])
    v = 0.5 * (n.v_n[1 : k + 1] + n.v_n[:k])
    C = 0.5 * (n.C_pn[1 : k + 1] + n.C_pn[:k])
    f = DV_P[:k] / DT[:k, None]
    F = EN.F_matrix_n(layout, lat, h, v, C, f, IMU, GRAVITY)
    G, Qc = EN.noise_input_n(layout, C, IMU, GRAVITY)
    return F, G, Qc, (lat, h, v, C, f)


def residuals(layout, k, Phi):
    out = {}
    for name in layout.names:
        x0 = layout.pack(**{name: PERTURBATION[name]})
        xt = true_error(layout, name, k)
        xp = Phi @ x0
        for row in layout.names:
            sl = layout[row]
            res = np.linalg.norm(xp[sl] - xt[sl])
            change = np.linalg.norm(xt[sl] - x0[sl])
            size = np.linalg.norm(xt[sl])
            out[name, row] = (res / max(change, 100.0 * FLOOR[row]),
                              res / max(size, 100.0 * FLOOR[row]))
    return out


@pytest.mark.parametrize("seconds", [1.0, 10.0])
def test_F_matches_the_n_frame_strapdown(seconds):
    layout = EN.GRAV18_N
    k = int(seconds * RATE)
    _, _, _, (lat, h, v, C, f) = midpoint_model(layout, k)
    Phi, _ = EN.transition_n(layout, lat, h, v, C, f, DT[:k], IMU, GRAVITY)
    res = residuals(layout, k, Phi)
    worst = max(res, key=lambda key: res[key][0])
    # below 1 % of the change of every block over the interval (e-frame test's yardstick)
    assert res[worst][0] < 1e-2, (worst, res[worst])
    assert max(r[1] for r in res.values()) < 1e-2


BLOCKS = [("dr_n", "dr_n"), ("dr_n", "dv_n"), ("dv_n", "dr_n"), ("dv_n", "dv_n"),
          ("dv_n", "phi_n"), ("dv_n", "da_p"), ("dv_n", "dg_n"), ("phi_n", "dr_n"),
          ("phi_n", "dv_n"), ("phi_n", "phi_n"), ("phi_n", "dw_p"), ("da_p", "da_p"),
          ("dw_p", "dw_p"), ("dg_n", "dg_n")]


GROUP = 10  # IMU intervals per sub-step of the mutation test (0.1 s)


@pytest.fixture(scope="module")
def model10():
    """F, G, Qc over 10 s at the midpoints of 0.1-s sub-steps (the filter's way)."""
    n, k = nominal(), np.arange(0, N_IMU + 1, GROUP)
    lat = 0.5 * (n.lat[k[1:]] + n.lat[k[:-1]])
    h = 0.5 * (n.h[k[1:]] + n.h[k[:-1]])
    v = 0.5 * (n.v_n[k[1:]] + n.v_n[k[:-1]])
    C = 0.5 * (n.C_pn[k[1:]] + n.C_pn[k[:-1]])
    f = (DV_P.reshape(-1, GROUP, 3).sum(axis=1) / (GROUP * DT[0]))
    F = EN.F_matrix_n(EN.GRAV18_N, lat, h, v, C, f, IMU, GRAVITY)
    G, Qc = EN.noise_input_n(EN.GRAV18_N, C, IMU, GRAVITY)
    return F, G, Qc, (lat, h, v, C, f), np.full(len(lat), GROUP * DT[0])


def test_the_mutation_model_itself_passes(model10):
    F, G, Qc, _, dt = model10
    Phi, _ = E.propagate(*E.discretize(F, G, Qc, dt, method="series"))
    res = residuals(EN.GRAV18_N, N_IMU, Phi)
    assert max(r[0] for r in res.values()) < 1e-2


def test_every_block_of_F_is_nonzero(model10):
    F = model10[0]
    for row, col in BLOCKS:
        assert np.abs(EN.GRAV18_N.block(F, row, col)).max() > 0, (row, col)


@pytest.mark.parametrize("row,col", BLOCKS, ids=[f"{r}-{c}" for r, c in BLOCKS])
def test_F_check_catches_a_sign_flip(model10, row, col):
    layout = EN.GRAV18_N
    F, G, Qc, _, dt = model10
    F = F.copy()
    F[..., layout[row], layout[col]] *= -1.0
    Phi, _ = E.propagate(*E.discretize(F, G, Qc, dt, method="series"))
    res = residuals(layout, N_IMU, Phi)
    assert max(r[0] for r in res.values()) > 0.1  # ten times the pass threshold


def test_F_with_turn_on_states_matches_the_plain_sensor_blocks(model10):
    lat, h, v, C, f = model10[3]
    F = EN.F_matrix_n(EN.NAV21_N, lat[:3], h[:3], v[:3], C[:3], f[:3], IMU)
    lay = EN.NAV21_N
    np.testing.assert_array_equal(lay.block(F, "dv_n", "da0_p"), lay.block(F, "dv_n", "da_p"))
    np.testing.assert_array_equal(lay.block(F, "phi_n", "dw0_p"), lay.block(F, "phi_n", "dw_p"))
    assert not np.any(lay.block(F, "da0_p", "da0_p")) and not np.any(lay.block(F, "dw0_p",
                                                                                "dw0_p"))


# --- the map between the error states ---------------------------------------------------

S_MAP = NavStateN.from_geodetic(0.0, 0.9, -2.0, 800.0, v_n=[80.0, -60.0, 3.0], roll=0.2,
                                pitch=-0.1, yaw=2.0)
X_MAP = EN.NAV15_N.pack(dr_n=[30.0, -20.0, 10.0], dv_n=[0.05, 0.02, -0.03],
                        phi_n=[2e-4, -1e-4, 3e-4])


def _inject_exact(s: NavStateN, x):
    lay = EN.NAV15_N
    s = _position_moved(s, x[lay["dr_n"]])
    return NavStateN.unchecked(0.0, s.lat, s.lon, s.h, s.v_n + x[lay["dv_n"]],
                               rotvec_to_dcm(-x[lay["phi_n"]]) @ s.C_pn)


def test_e_from_n_against_finite_differences():
    """x_e of the e-frame definitions, of a state perturbed by x_n, against T x_n.

    The map is first order: its residual is quadratic, ~|dr| / R = 5e-6 and |phi| of
    the relative change; 1e-4 of each block leaves room for both and fails a sign flip.
    """
    lay = EN.NAV15_N
    true_e = S_MAP.to_e()
    comp_e = _inject_exact(S_MAP, X_MAP).to_e()
    x_e = np.concatenate([comp_e.r_e - true_e.r_e, comp_e.v_e - true_e.v_e,
                          -dcm_to_rotvec(comp_e.C_pe @ true_e.C_pe.T)])
    T = EN.e_from_n(lay, S_MAP.lat, S_MAP.lon, S_MAP.h, S_MAP.v_n)
    pred = (T @ X_MAP)[:9]
    for b in range(3):
        sl = slice(3 * b, 3 * b + 3)
        assert np.linalg.norm(pred[sl] - x_e[sl]) < 1e-4 * np.linalg.norm(x_e[sl]), b
    # the position-induced parts are what distinguishes the map from a rotation: without
    # them the velocity and attitude blocks are wrong by more than 1e-4 (v / R, 1 / R)
    assert np.linalg.norm(T[3:6, :3] @ X_MAP[:3]) > 1e-3 * np.linalg.norm(x_e[3:6])
    assert np.linalg.norm(T[6:9, :3] @ X_MAP[:3]) > 1e-2 * np.linalg.norm(x_e[6:9])
    Ti = EN.n_from_e(lay, S_MAP.lat, S_MAP.lon, S_MAP.h, S_MAP.v_n)
    np.testing.assert_allclose(Ti @ T, np.eye(lay.dim), rtol=0, atol=1e-12)


def test_covariance_map_is_T_P_T():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(15, 15))
    P = A @ A.T
    Pe = EN.covariance_e_from_n(P, EN.NAV15_N, S_MAP.lat, S_MAP.lon, S_MAP.h, S_MAP.v_n)
    T = EN.e_from_n(EN.NAV15_N, S_MAP.lat, S_MAP.lon, S_MAP.h, S_MAP.v_n)
    np.testing.assert_allclose(Pe, T @ P @ T.T, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("meas", [
    GnssPosition(0.0, np.zeros(3) + 7e6, 1.0, lever_arm_p=[1.0, 0.5, -1.5]),
    GnssVelocity(0.0, np.zeros(3), 0.1, lever_arm_p=[1.0, 0.5, -1.5]),
    Heading(0.0, 1.0, 0.01),
    ZeroAngularRate(0.0, 1e-4),
], ids=["gnss_pos", "gnss_vel", "heading", "zaru"])
def test_one_h_serves_both_frames(meas):
    """h(x) of insgnss.measurements, differenced in n, against H_e T (jacobian_n)."""
    lay = EN.NAV15_N
    omega = np.array([0.01, -0.02, 0.03])
    true_e = S_MAP.to_e()
    x = 1e-2 * X_MAP  # |phi| 3e-6: second-order residual ~1e-6 relative
    dh = meas.predict(_inject_exact(S_MAP, x).to_e(), omega) - meas.predict(true_e, omega)
    if meas.kind == "heading":
        dh = (dh + np.pi) % (2 * np.pi) - np.pi
    H_e = meas.jacobian(true_e, omega, EN.e_equivalent(lay))
    H_n = EN.jacobian_n(H_e, lay, S_MAP.lat, S_MAP.lon, S_MAP.h, S_MAP.v_n)
    np.testing.assert_allclose(H_n @ x, dh, rtol=1e-4, atol=1e-12 * np.abs(dh).max())


def test_correct_state_removes_an_injected_error():
    lay = EN.NAV15_N
    comp = EN.inject_error_n(S_MAP, X_MAP, lay)
    back = EN.correct_state_n(comp.to_e(), X_MAP, lay)
    t = S_MAP.to_e()
    # first order in dr: the curvilinear step at the computed radii, |dr|^2 / R = 1.5e-4 m
    assert np.linalg.norm(back.r_e - t.r_e) < 1e-3
    assert np.abs(back.v_e - t.v_e).max() < 1e-12 + 1e-6
    assert np.linalg.norm(dcm_to_rotvec(back.C_pe @ t.C_pe.T)) < 1e-9


def test_layout_names_and_bad_input():
    assert EN.e_equivalent(EN.GRAV18_N) == E.GRAV18
    assert EN.n_equivalent(E.with_turn_on(E.NAV15)) == EN.NAV21_N
    assert EN.nav_blocks(E.NAV15) == ("dx_e", "dv_e", "psi_e")
    with pytest.raises(ValueError, match="n-frame layout"):
        EN.F_matrix_n(E.NAV15, 0.8, 0.0, np.zeros(3), np.eye(3), [0, 0, -9.8], IMU)
    with pytest.raises(ValueError, match="lat"):
        EN.F_matrix_n(EN.NAV15_N, 48.0, 0.0, np.zeros(3), np.eye(3), [0, 0, -9.8], IMU)
    with pytest.raises(ValueError, match="gravity"):
        EN.F_matrix_n(EN.GRAV18_N, 0.8, 0.0, np.zeros(3), np.eye(3), [0, 0, -9.8], IMU)
