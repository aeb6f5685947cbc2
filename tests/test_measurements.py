"""Tests of insgnss.measurements: each analytic H against finite differences of its
own ``predict``, sign conventions pinned by hand-computed cases, the error-state
round trip, and bad input.

The error state is the one :func:`inject_error` defines: computed = true + error,
``C_pe(computed) = exp(-[psi_e x]) C_pe(true)``; the measured angular rate is
``omega_true + dw_p``. So the oracle for ``H[:, block]`` is the central difference
of ``m.predict(inject_error(nav, dx, layout), omega)`` in ``dx[block]``, and for
``H[:, dw_p]`` the central difference of ``m.predict(nav, omega + d)``.

Tolerances of the finite differences (central difference with step ``h``):

- truncation ``M3 h^2 / 6`` with ``M3`` a bound of the third derivative along the
  step. ``predict`` is linear in ``dx_e``, ``dv_e`` and ``omega`` (``M3 = 0``; the
  heading's position dependence is neglected on purpose and tested on its own).
  Along an attitude step ``h e`` (|e| = 1) a term ``A exp(-h [e x]) y`` has third
  derivative ``A (-[e x])^3 y``, of norm <= |A| |y|, so ``M3`` is the norm of the
  vector the attitude rotates: |l| (position), |omega x l| + W |l| (velocity),
  W (ZARU), |v| (NHC). For the heading, atan2 of the horizontal projection of body x
  (norm rho = cos(pitch)), ``M3 <= 6 / rho^3``.
- rounding ``2 eps S / h``: each evaluation of ``predict`` carries an absolute
  rounding error of at most ~eps S / 2 per operation on quantities of magnitude S
  (|r_e| ~ 6.4e6 m for the position, where one ulp is 9.3e-10 m), and the difference
  of two such evaluations is divided by 2 h; the factor 2 allows for a few such
  operations (4x the one-rounding bound).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pytest

from insgnss import earth
from insgnss.attitude import euler_to_dcm, rotvec_to_dcm, skew
from insgnss.errors import GRAV18, NAV15
from insgnss.measurements import (
    GnssPosition,
    GnssVelocity,
    Heading,
    KnownPoint,
    NonHolonomic,
    ZeroAngularRate,
    ZeroVelocity,
    correct_state,
    inject_error,
    wrap_angle,
)
from insgnss.strapdown import NavSeries, NavState

EPS = np.finfo(float).eps
W = earth.OMEGA_IE

# --- random moving states: arbitrary roll and yaw, |pitch| <= 60 deg (the heading is
# undefined at +-90 deg), lever arms ~1 m, body rates ~0.3 rad/s, latitudes up to 80 deg

LATITUDES_DEG = [0.0, 33.0, -47.0, 62.0, 80.0, -80.0]


@dataclass(frozen=True)
class Case:
    nav: NavState
    omega_ip_p: np.ndarray  # measured (corrected) angular rate [rad/s]
    lever_arm_p: np.ndarray  # [m]
    C_vp: np.ndarray  # IMU body to vehicle frame


def _case(lat_deg: float, seed: int) -> Case:
    rng = np.random.default_rng(seed)
    nav = NavState.from_geodetic(
        0.0,
        np.radians(lat_deg),
        rng.uniform(-np.pi, np.pi),
        rng.uniform(-50.0, 2000.0),
        v_n=np.array([rng.normal(0, 15), rng.normal(0, 15), rng.normal(0, 1)]),
        roll=rng.uniform(-np.pi, np.pi),
        pitch=rng.uniform(-np.radians(60), np.radians(60)),
        yaw=rng.uniform(-np.pi, np.pi),
    )
    return Case(
        nav=nav,
        omega_ip_p=rng.normal(0.0, 0.3, 3),
        lever_arm_p=rng.uniform(-1.5, 1.5, 3),
        C_vp=rotvec_to_dcm(rng.normal(0.0, 0.1, 3)),
    )


CASES = [_case(lat, seed) for seed, lat in enumerate(LATITUDES_DEG)]
CASE_IDS = [f"lat{lat:+.0f}" for lat in LATITUDES_DEG]
LAYOUTS = {"NAV15": NAV15, "GRAV18": GRAV18}


@dataclass(frozen=True)
class Spec:
    """How to build a measurement at a case, its FD steps and tolerance scales."""

    build: Callable[[Case], object]
    scale: Callable[[Case], float]  # S: magnitude of the quantities predict rounds
    m3_psi: Callable[[Case], float]  # third-derivative bound along an attitude step
    h_psi: float  # attitude step [rad]
    angular: bool = False  # the output is an angle: difference through wrap_angle


def _norm(v) -> float:
    return float(np.linalg.norm(v))


def _rho(c: Case) -> float:
    """Horizontal projection of body x (cos pitch)."""
    return float(np.hypot(c.nav.C_pn[0, 0], c.nav.C_pn[1, 0]))


SPECS = {
    # |r_e| rounding vs |l| h^2/6: h = 2e-3 rad puts both near 1.4e-6 (entries ~1 m/rad)
    "GnssPosition": Spec(
        lambda c: GnssPosition(0.0, r_e=c.nav.r_e, cov_e=[2.0, 2.0, 4.0],
                               lever_arm_p=c.lever_arm_p),
        lambda c: _norm(c.nav.r_e), lambda c: _norm(c.lever_arm_p), 2e-3),
    "KnownPoint": Spec(
        lambda c: KnownPoint(0.0, r_e=c.nav.r_e, cov_e=0.05, lever_arm_p=c.lever_arm_p),
        lambda c: _norm(c.nav.r_e), lambda c: _norm(c.lever_arm_p), 2e-3),
    "GnssVelocity": Spec(
        lambda c: GnssVelocity(0.0, v_e=c.nav.v_e, cov_e=0.1, lever_arm_p=c.lever_arm_p),
        lambda c: _norm(c.nav.v_e) + _norm(c.omega_ip_p) * _norm(c.lever_arm_p),
        lambda c: _norm(np.cross(c.omega_ip_p, c.lever_arm_p)) + W * _norm(c.lever_arm_p),
        1e-5),
    "ZeroVelocity": Spec(
        lambda c: ZeroVelocity(0.0, sigma_mps=0.02),
        lambda c: _norm(c.nav.v_e), lambda c: 0.0, 1e-5),
    "ZeroAngularRate": Spec(
        lambda c: ZeroAngularRate(0.0, sigma_radps=1e-3),
        lambda c: _norm(c.omega_ip_p), lambda c: W, 1e-4),
    "Heading": Spec(
        lambda c: Heading(0.0, yaw_rad=0.3, sigma_rad=0.01),
        lambda c: np.pi, lambda c: 6.0 / _rho(c) ** 3, 1e-5, angular=True),
    "NonHolonomic": Spec(
        lambda c: NonHolonomic(0.0, sigma_mps=[0.1, 0.05], C_vp=c.C_vp),
        lambda c: _norm(c.nav.v_e), lambda c: _norm(c.nav.v_e), 1e-5),
    # with a lever arm to the constrained point: the omega x l term adds |omega||l|
    # to the rounding scale and W |l| to the third-derivative bound
    "NonHolonomicLever": Spec(
        lambda c: NonHolonomic(0.0, sigma_mps=[0.1, 0.05], C_vp=c.C_vp,
                               lever_arm_p=c.lever_arm_p),
        lambda c: _norm(c.nav.v_e) + _norm(c.omega_ip_p) * _norm(c.lever_arm_p),
        lambda c: _norm(c.nav.v_e) + W * _norm(c.lever_arm_p), 1e-5),
}

H_POS = 1.0  # m; predict is linear in dx_e (heading: see the coupling tests)
H_VEL = 0.1  # m/s; linear
H_OMEGA = 1e-3  # rad/s; linear


def _diff(spec: Spec, a, b):
    return wrap_angle(a - b) if spec.angular else a - b


def _fd_state(spec, m, c: Case, layout, block: str, h: float) -> np.ndarray:
    """Central difference of predict(inject_error(nav, dx)) over dx[block]."""
    sl = layout[block]
    cols = []
    for k in range(sl.start, sl.stop):
        dx = np.zeros(layout.dim)
        dx[k] = h
        fp = m.predict(inject_error(c.nav, dx, layout), c.omega_ip_p)
        fm = m.predict(inject_error(c.nav, -dx, layout), c.omega_ip_p)
        cols.append(_diff(spec, fp, fm) / (2.0 * h))
    return np.stack(cols, axis=1)


def _fd_omega(spec, m, c: Case, h: float) -> np.ndarray:
    """Central difference of predict(nav, omega + d): the measured rate is true + dw_p."""
    cols = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        fp = m.predict(c.nav, c.omega_ip_p + d)
        fm = m.predict(c.nav, c.omega_ip_p - d)
        cols.append(_diff(spec, fp, fm) / (2.0 * h))
    return np.stack(cols, axis=1)


def _tol(S: float, m3: float, h: float) -> float:
    return 2.0 * EPS * S / h + m3 * h**2 / 6.0


def jacobian_discrepancies(name: str, c: Case, layout) -> dict[str, tuple[float, float]]:
    """Per block: (max |H - FD|, tolerance). Shared with the report of the worst case."""
    spec = SPECS[name]
    m = spec.build(c)
    H = m.jacobian(c.nav, c.omega_ip_p, layout)
    S = spec.scale(c)
    out = {}
    blocks = [("dv_e", H_VEL, 0.0), ("psi_e", spec.h_psi, spec.m3_psi(c))]
    if name != "Heading":  # the heading's position block: see the coupling tests below
        blocks.insert(0, ("dx_e", H_POS, 0.0))
    for block, h, m3 in blocks:
        fd = _fd_state(spec, m, c, layout, block, h)
        out[block] = (float(np.abs(H[:, layout[block]] - fd).max()), _tol(S, m3, h))
    fd = _fd_omega(spec, m, c, H_OMEGA)
    out["dw_p"] = (float(np.abs(H[:, layout["dw_p"]] - fd).max()), _tol(S, 0.0, H_OMEGA))
    return out


@pytest.mark.parametrize("layout_name", list(LAYOUTS))
@pytest.mark.parametrize("c", CASES, ids=CASE_IDS)
@pytest.mark.parametrize("name", list(SPECS))
def test_jacobian_against_finite_differences(name, c, layout_name):
    layout = LAYOUTS[layout_name]
    for block, (err, tol) in jacobian_discrepancies(name, c, layout).items():
        assert err <= tol, f"{name} H[:, {block}]: |H - FD| = {err:.3g} > {tol:.3g}"


@pytest.mark.parametrize("layout_name", list(LAYOUTS))
@pytest.mark.parametrize("name", list(SPECS))
def test_jacobian_shape_and_blocks_without_dependence(name, layout_name):
    """No measurement here depends on the accelerometer or gravity errors: those
    columns are exactly zero, and H has one row per observed component."""
    layout = LAYOUTS[layout_name]
    c = CASES[1]
    m = SPECS[name].build(c)
    H = m.jacobian(c.nav, c.omega_ip_p, layout)
    assert H.shape == (m.dim, layout.dim)
    assert m.covariance().shape == (m.dim, m.dim)
    zero = ["da_p"] + (["dg_e"] if "dg_e" in layout.names else [])
    for block in zero:
        assert np.all(H[:, layout[block]] == 0.0), block


def test_jacobian_detects_a_wrong_sign():
    """The FD comparison is sharp enough to fail on a transposed/negated attitude block:
    a GnssPosition H with -[C l x] instead of [C l x] misses by 2 |l| ~ 2 m/rad."""
    c = CASES[0]
    spec = SPECS["GnssPosition"]
    m = spec.build(c)
    H_psi = m.jacobian(c.nav, c.omega_ip_p, NAV15)[:, NAV15["psi_e"]]
    fd = _fd_state(spec, m, c, NAV15, "psi_e", spec.h_psi)
    tol = _tol(spec.scale(c), spec.m3_psi(c), spec.h_psi)
    assert np.abs(H_psi - fd).max() <= tol
    assert np.abs(-H_psi - fd).max() > 1e5 * tol


@pytest.mark.parametrize("c", CASES, ids=CASE_IDS)
def test_gnss_velocity_gyro_jacobian_helper(c):
    m = SPECS["GnssVelocity"].build(c)
    H = m.jacobian(c.nav, c.omega_ip_p, NAV15)
    np.testing.assert_array_equal(m.jacobian_gyro(c.nav), H[:, NAV15["dw_p"]])


# --- the heading's neglected position coupling --------------------------------------
# A position error dx also turns the local-level frame the heading refers to:
# C_ne(computed) = C_ne exp([dtheta_n x]) with
# dtheta_n = [dE / (N + h), -dN / (M + h), -dE tan(lat) / (N + h)],
# so C_pn(computed) = exp(-[dtheta_n x]) C_pn and d(yaw) = h_n . dtheta_n, with h_n the
# attitude row of the heading's H in n. The vertical component makes the coupling
# tan(lat) / (N + h) per metre east for a level body, and the horizontal ones add up
# to |tan(pitch)| / R for a tilted one.


def _heading_position_fd(c: Case) -> np.ndarray:
    """d(yaw)/d(dx_n) [rad/m] by central differences over a 1 m NED step."""
    m = SPECS["Heading"].build(c)
    C_ne = c.nav.C_ne
    out = []
    for k in range(3):
        dx = NAV15.pack(dx_e=C_ne[:, k] * H_POS)
        fp = m.predict(inject_error(c.nav, dx, NAV15), c.omega_ip_p)
        fm = m.predict(inject_error(c.nav, -dx, NAV15), c.omega_ip_p)
        out.append(wrap_angle(fp - fm)[0] / (2.0 * H_POS))
    return np.array(out)


@pytest.mark.parametrize("c", CASES, ids=CASE_IDS)
def test_heading_position_coupling_follows_frame_rotation(c):
    """The coupling the heading H leaves out is the rotation of the local frame."""
    m = SPECS["Heading"].build(c)
    g = c.nav.geodetic
    M, N = earth.radii(g.lat)
    h_n = m.jacobian(c.nav, c.omega_ip_p, NAV15)[0, NAV15["psi_e"]] @ c.nav.C_ne
    dtheta_per_m = np.array([  # columns: per metre north, east, down
        [0.0, 1.0 / (N + g.h), 0.0],
        [-1.0 / (M + g.h), 0.0, 0.0],
        [0.0, -np.tan(g.lat) / (N + g.h), 0.0],
    ])
    expected = h_n @ dtheta_per_m
    # rounding: eps * pi / (1 m) ~ 7e-16; the rotation is not exactly linear in dx
    # (second order ~ 1/R^2 = 2.5e-14 rad/m^2 at a 1 m step) -> 1e-13 rad/m
    np.testing.assert_allclose(_heading_position_fd(c), expected, rtol=0, atol=1e-13)


@pytest.mark.parametrize("c", CASES, ids=CASE_IDS)
def test_heading_position_block_of_H(c):
    """The Heading H carries the frame-rotation coupling in its dx_e block: it matches
    the central difference over 1 m NED steps (rounding ~7e-16, second order
    ~2.5e-14 rad/m^2 -> 1e-13 rad/m, as above). At 80 deg latitude it is ~9e-7 rad/m,
    so dropping it would fail this comparison by four orders of magnitude."""
    m = SPECS["Heading"].build(c)
    H_x_n = m.jacobian(c.nav, c.omega_ip_p, NAV15)[0, NAV15["dx_e"]] @ c.nav.C_ne
    np.testing.assert_allclose(H_x_n, _heading_position_fd(c), rtol=0, atol=1e-13)


# --- sign conventions ----------------------------------------------------------------

LAT, LON, HGT = np.radians(48.78), np.radians(9.18), 300.0


def _level_nav(yaw=0.0, v_n=(0.0, 0.0, 0.0), lat=LAT, roll=0.0, pitch=0.0):
    return NavState.from_geodetic(0.0, lat, LON, HGT, v_n=v_n, roll=roll, pitch=pitch, yaw=yaw)


def test_gnss_position_residual_is_computed_minus_observed():
    """Computed position 1 m north of the truth: z = +1 m north (z = h(computed) - y)."""
    true = _level_nav(yaw=0.4)
    lever = np.array([0.5, -0.3, -1.2])
    y = true.r_e + true.C_pe @ lever  # exact antenna position of the truth
    m = GnssPosition(0.0, r_e=y, cov_e=1.0, lever_arm_p=lever)
    computed = inject_error(true, NAV15.pack(dx_e=true.C_ne @ [1.0, 0.0, 0.0]), NAV15)
    z = m.linearise(computed, np.zeros(3), NAV15).z
    # ECEF coordinates round to 1 ulp = 9.3e-10 m; a few of them -> 5e-9 m
    np.testing.assert_allclose(true.C_ne.T @ z, [1.0, 0.0, 0.0], rtol=0, atol=5e-9)


def test_gnss_position_lever_arm_direction():
    """Antenna 2 m ahead of the IMU of a body heading east is 2 m east of the IMU."""
    nav = _level_nav(yaw=np.pi / 2)
    m = GnssPosition(0.0, r_e=nav.r_e, lever_arm_p=[2.0, 0.0, 0.0])
    d_n = nav.C_ne.T @ (m.predict(nav, np.zeros(3)) - nav.r_e)
    np.testing.assert_allclose(d_n, [0.0, 2.0, 0.0], rtol=0, atol=5e-9)


def test_gnss_velocity_lever_arm_term():
    """Yaw rate 0.5 rad/s relative to the Earth, antenna 1 m to the right: the antenna
    moves at omega_ep x l = [0, 0, 0.5] x [0, 1, 0] = [-0.5, 0, 0] m/s (body) relative
    to the IMU. The gyro measures the inertial rate, omega_ep + C_pe^T omega_ie."""
    nav = _level_nav(yaw=0.7, v_n=[10.0, -3.0, 0.2])
    lever = np.array([0.0, 1.0, 0.0])
    m = GnssVelocity(0.0, v_e=nav.v_e, lever_arm_p=lever)
    omega_ie_p = nav.C_pe.T @ earth.OMEGA_IE_E
    # the body turns at 0.5 rad/s relative to the Earth: the Earth rate cancels
    v_rel_p = nav.C_pe.T @ (m.predict(nav, np.array([0.0, 0.0, 0.5]) + omega_ie_p) - nav.v_e)
    np.testing.assert_allclose(v_rel_p, [-0.5, 0.0, 0.0], rtol=0, atol=1e-14)
    # the gyro reads 0.5 rad/s about z: the rate relative to the Earth is less the
    # Earth rate, a difference of up to 7.3e-5 m/s the tolerance resolves
    omega = np.array([0.0, 0.0, 0.5])
    expected = np.cross(omega - omega_ie_p, lever)
    v_rel_p = nav.C_pe.T @ (m.predict(nav, omega) - nav.v_e)
    np.testing.assert_allclose(v_rel_p, expected, rtol=0, atol=1e-14)
    assert np.abs(expected - [-0.5, 0.0, 0.0]).max() > 1e-5
    # a body at rest relative to the Earth: the antenna velocity is the IMU's
    np.testing.assert_allclose(m.predict(nav, omega_ie_p), nav.v_e, rtol=0, atol=1e-14)


def test_heading_residual_sign_of_yaw_error():
    """psi_D = +0.01 rad: computed yaw = true yaw - psi_D, so z = -0.01 rad."""
    true = _level_nav(yaw=0.4)
    m = Heading(0.0, yaw_rad=0.4, sigma_rad=0.01)
    computed = inject_error(true, NAV15.pack(psi_e=true.C_ne @ [0.0, 0.0, 0.01]), NAV15)
    z = m.linearise(computed, np.zeros(3), NAV15).z
    # a rotation about the down axis of a level body changes the yaw exactly
    np.testing.assert_allclose(z, [-0.01], rtol=0, atol=1e-14)
    # the same from H: the D column of h_n is -1
    H = m.jacobian(true, np.zeros(3), NAV15)
    np.testing.assert_allclose(H[0, NAV15["psi_e"]] @ true.C_ne, [0.0, 0.0, -1.0], atol=1e-15)


@pytest.mark.parametrize(("observed_deg", "state_deg", "z_deg"), [
    (179.0, -179.0, 2.0),  # z = h - y = -179 - 179 = -358 deg, wrapped to +2 deg
    (-179.0, 179.0, -2.0),
    (0.5, -0.5, -1.0),
])
def test_heading_residual_is_wrapped(observed_deg, state_deg, z_deg):
    nav = _level_nav(yaw=np.radians(state_deg))
    m = Heading(0.0, yaw_rad=np.radians(observed_deg), sigma_rad=0.01)
    z = m.linearise(nav, np.zeros(3), NAV15).z
    np.testing.assert_allclose(np.degrees(z), [z_deg], rtol=0, atol=1e-10)


def test_wrap_angle_interval():
    a = np.array([np.pi, -np.pi, 3 * np.pi, np.radians(358.0), 0.0, -1e-3, 7.0])
    w = wrap_angle(a)
    np.testing.assert_allclose(
        w, [np.pi, np.pi, np.pi, np.radians(-2.0), 0.0, -1e-3, 7.0 - 2 * np.pi], atol=1e-14
    )
    assert np.all((w > -np.pi) & (w <= np.pi))


def test_zupt_residual_is_computed_velocity():
    nav = _level_nav(v_n=[0.03, -0.02, 0.01])
    lin = ZeroVelocity(0.0, sigma_mps=0.02).linearise(nav, np.zeros(3), GRAV18)
    np.testing.assert_array_equal(lin.z, nav.v_e)
    np.testing.assert_allclose(lin.R, 4e-4 * np.eye(3), rtol=1e-15)


def test_zaru_residual_is_rate_relative_to_earth():
    """At rest the gyros read the Earth rate: in n it is [W cos lat, 0, -W sin lat]."""
    nav = _level_nav(roll=0.2, pitch=-0.1, yaw=2.0)
    omega = nav.C_pn.T @ [W * np.cos(LAT), 0.0, -W * np.sin(LAT)]
    m = ZeroAngularRate(0.0, sigma_radps=1e-4)
    # rounding of products of magnitude W = 7.3e-5 rad/s: ~1e-20
    np.testing.assert_allclose(m.linearise(nav, omega, NAV15).z, 0.0, rtol=0, atol=1e-19)
    bias = np.array([1e-5, -2e-5, 3e-5])  # the residual of a biased gyro is its bias
    np.testing.assert_allclose(m.linearise(nav, omega + bias, NAV15).z, bias, rtol=0,
                               atol=1e-19)


def test_nhc_residual_is_lateral_and_vertical_body_velocity():
    v_p = np.array([12.0, 0.3, -0.2])  # forward, right, down [m/s]
    roll, pitch, yaw = 0.05, -0.03, 1.2
    nav = _level_nav(v_n=euler_to_dcm(roll, pitch, yaw) @ v_p, roll=roll, pitch=pitch, yaw=yaw)
    z = NonHolonomic(0.0).linearise(nav, np.zeros(3), NAV15).z
    np.testing.assert_allclose(z, [0.3, -0.2], rtol=0, atol=1e-13)
    # IMU mounted so that the vehicle's forward axis is the IMU's y: v_v = C_vp v_p
    C_vp = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    z = NonHolonomic(0.0, C_vp=C_vp).linearise(nav, np.zeros(3), NAV15).z
    np.testing.assert_allclose(z, [-12.0, -0.2], rtol=0, atol=1e-13)


# --- inject_error / correct_state round trip ------------------------------------------


def test_correct_state_of_a_series_is_that_of_each_state():
    """One function for a NavState and a NavSeries: the series is corrected state by
    state (the attitude to rounding, 1e-15: the stacked Rodrigues sums |psi|^2 in
    another order than the single-vector one)."""
    rng = np.random.default_rng(4)
    navs = [c.nav for c in CASES]
    series = NavSeries(np.arange(len(navs), dtype=float), np.array([s.r_e for s in navs]),
                       np.array([s.v_e for s in navs]), np.array([s.C_pe for s in navs]))
    dx = rng.normal(size=(len(navs), GRAV18.dim)) * 1e-2
    out = correct_state(series, dx, GRAV18)
    assert isinstance(out, NavSeries)
    for k, nav in enumerate(navs):
        one = correct_state(nav, dx[k], GRAV18)
        assert isinstance(one, NavState)
        np.testing.assert_array_equal(out.r_e[k], one.r_e)
        np.testing.assert_array_equal(out.v_e[k], one.v_e)
        np.testing.assert_allclose(out.C_pe[k], one.C_pe, rtol=0, atol=1e-15)


def test_only_zero_velocity_says_at_rest():
    """The filter builds F with the specific force of rest after the measurements that
    say so (their rest_tolerance_mps2), not after a kind it knows by name."""
    assert ZeroVelocity(0.0).rest_tolerance_mps2 == 0.5
    for m in (ZeroAngularRate(0.0), Heading(0.0), NonHolonomic(0.0),
              GnssVelocity(0.0, np.zeros(3))):
        assert m.rest_tolerance_mps2 is None


@pytest.mark.parametrize("psi_size", [1e-3, 0.5])
@pytest.mark.parametrize("layout", [NAV15, GRAV18], ids=["NAV15", "GRAV18"])
def test_correct_state_inverts_inject_error(layout, psi_size):
    """correct(inject(nav, dx), dx) = nav, not only to second order in psi: both
    left-multiply by a rotation about the same e-frame vector, exp(+psi) exp(-psi) = I
    exactly, so a large psi (0.5 rad) returns as well as a small one. What remains is
    rounding: 1 ulp of the ECEF coordinates (9.3e-10 m), ~eps on velocity and C_pe."""
    rng = np.random.default_rng(7)
    for c in CASES:
        dx = rng.normal(size=layout.dim)
        dx[layout["dx_e"]] *= 5.0  # m
        dx[layout["dv_e"]] *= 0.5  # m/s
        psi = rng.normal(size=3)
        dx[layout["psi_e"]] = psi_size * psi / np.linalg.norm(psi)
        back = correct_state(inject_error(c.nav, dx, layout), dx, layout)
        r_ulp = np.spacing(np.abs(c.nav.r_e).max())
        np.testing.assert_allclose(back.r_e, c.nav.r_e, rtol=0, atol=2 * r_ulp)
        np.testing.assert_allclose(back.v_e, c.nav.v_e, rtol=0, atol=1e-13)
        np.testing.assert_allclose(back.C_pe, c.nav.C_pe, rtol=0, atol=1e-14)
        # and the injected attitude error is the one asked for
        computed = inject_error(c.nav, dx, layout)
        np.testing.assert_allclose(computed.C_pe @ c.nav.C_pe.T,
                                   rotvec_to_dcm(-dx[layout["psi_e"]]), atol=1e-14)


def test_inject_error_first_order_is_seed_convention():
    """exp(-[psi x]) = I - [psi x] + O(psi^2): for psi ~1e-4 they differ by |psi|^2/2."""
    nav = CASES[2].nav
    psi = np.array([1e-4, -2e-4, 5e-5])
    computed = inject_error(nav, NAV15.pack(psi_e=psi), NAV15)
    first = (np.eye(3) - skew(psi)) @ nav.C_pe
    diff = np.abs(computed.C_pe - first).max()
    assert diff <= 0.5 * float(psi @ psi) * 1.01
    assert diff > 0.1 * float(psi @ psi)  # second order, not zero


# --- bad input -------------------------------------------------------------------------

R_OK = CASES[0].nav.r_e


@pytest.mark.parametrize(("make", "name"), [
    (lambda: ZeroVelocity(0.0, sigma_mps=0.0), "sigma_mps"),
    (lambda: ZeroVelocity(0.0, sigma_mps=-0.1), "sigma_mps"),
    (lambda: ZeroAngularRate(0.0, sigma_radps=0.0), "sigma_radps"),
    (lambda: ZeroAngularRate(0.0, sigma_radps=-1e-3), "sigma_radps"),
    (lambda: Heading(0.0, yaw_rad=0.1, sigma_rad=0.0), "sigma_rad"),
    (lambda: NonHolonomic(0.0, sigma_mps=[0.1, 0.0]), "sigma_mps"),
    (lambda: NonHolonomic(0.0, sigma_mps=-0.1), "sigma_mps"),
    (lambda: GnssPosition(0.0, r_e=R_OK, cov_e=0.0), "cov_e"),
    (lambda: GnssPosition(0.0, r_e=R_OK, cov_e=[1.0, -1.0, 1.0]), "cov_e"),
    (lambda: GnssVelocity(0.0, cov_e=[0.1, 0.1, 0.0]), "cov_e"),
    (lambda: KnownPoint(0.0, r_e=R_OK, cov_e=-0.01), "cov_e"),
])
def test_zero_or_negative_sigma(make, name):
    with pytest.raises(ValueError, match=f"`{name}`.*positive"):
        make()


@pytest.mark.parametrize("cov", [np.eye(2), np.ones(4), np.ones((3, 3, 1)), np.eye(6)[:3]])
@pytest.mark.parametrize("cls", [GnssPosition, GnssVelocity])
def test_wrong_covariance_shape(cls, cov):
    with pytest.raises(ValueError, match="`cov_e`.*shape"):
        cls(0.0, r_e=R_OK, cov_e=cov) if cls is GnssPosition else cls(0.0, cov_e=cov)


def test_wrong_nhc_sigma_shape():
    with pytest.raises(ValueError, match="sigma_mps"):
        NonHolonomic(0.0, sigma_mps=[0.1, 0.1, 0.1])


@pytest.mark.parametrize("cls", [GnssPosition, GnssVelocity])
def test_non_symmetric_or_non_pd_covariance(cls):
    kw = {"r_e": R_OK} if cls is GnssPosition else {}
    nonsym = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="`cov_e`.*symmetric"):
        cls(0.0, cov_e=nonsym, **kw)
    indefinite = np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # eig -1, 3, 1
    with pytest.raises(ValueError, match="`cov_e`.*positive definite"):
        cls(0.0, cov_e=indefinite, **kw)
    singular = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # eig 0, 2, 1
    with pytest.raises(ValueError, match="`cov_e`.*positive definite"):
        cls(0.0, cov_e=singular, **kw)
    # a proper full covariance with correlations is accepted as given
    good = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, -0.2], [0.5, -0.2, 9.0]])
    np.testing.assert_array_equal(cls(0.0, cov_e=good, **kw).covariance(), good)


NAN3 = [1.0, np.nan, 0.0]


@pytest.mark.parametrize(("make", "name"), [
    (lambda: GnssPosition(0.0, r_e=[R_OK[0], np.nan, R_OK[2]]), "r_e"),
    (lambda: GnssPosition(0.0, r_e=R_OK, lever_arm_p=NAN3), "lever_arm_p"),
    (lambda: GnssPosition(0.0, r_e=R_OK, cov_e=[1.0, np.nan, 1.0]), "cov_e"),
    (lambda: GnssPosition(np.nan, r_e=R_OK), "t"),
    (lambda: GnssVelocity(0.0, v_e=NAN3), "v_e"),
    (lambda: GnssVelocity(0.0, cov_e=np.full((3, 3), np.nan)), "cov_e"),
    (lambda: ZeroVelocity(0.0, sigma_mps=np.nan), "sigma_mps"),
    (lambda: ZeroAngularRate(0.0, sigma_radps=np.nan), "sigma_radps"),
    (lambda: Heading(0.0, yaw_rad=np.nan), "yaw_rad"),
    (lambda: NonHolonomic(0.0, C_vp=np.diag([1.0, np.nan, 1.0])), "C_vp"),
    (lambda: inject_error(CASES[0].nav, np.full(15, np.nan), NAV15), "dx"),
])
def test_nan_values(make, name):
    with pytest.raises(ValueError, match=f"`{name}`.*finite"):
        make()


@pytest.mark.parametrize("geodetic", [[0.8514, 0.1602, 300.0], [48.78, 9.18, 300.0]])
def test_gnss_position_geodetic_instead_of_ecef(geodetic):
    with pytest.raises(ValueError, match="`r_e`.*ECEF"):
        GnssPosition(0.0, r_e=geodetic)


def test_heading_in_degrees():
    with pytest.raises(ValueError, match="`yaw_rad`.*degrees"):
        Heading(0.0, yaw_rad=90.0)
    Heading(0.0, yaw_rad=-np.pi)  # the ends of the radian range are accepted
    Heading(0.0, yaw_rad=2.0 * np.pi)


@pytest.mark.parametrize(("make", "name"), [
    (lambda: GnssPosition(0.0, r_e=R_OK[:2]), "r_e"),
    (lambda: GnssPosition(0.0, r_e=R_OK, lever_arm_p=[1.0, 0.0]), "lever_arm_p"),
    (lambda: GnssVelocity(0.0, v_e=np.zeros((3, 1))), "v_e"),
    (lambda: NonHolonomic(0.0, C_vp=np.eye(2)), "C_vp"),
    (lambda: inject_error(CASES[0].nav, np.zeros(18), NAV15), "dx"),
])
def test_wrong_vector_shapes(make, name):
    with pytest.raises(ValueError, match=f"`{name}`.*shape"):
        make()


def test_nhc_lever_arm_to_the_rear_axle():
    """A car turning right at 0.2 rad/s with the IMU 1.5 m ahead of the rear axle: the
    IMU slides sideways at +0.3 m/s (body y), the axle does not. With the lever arm
    to the axle the constraint is met (the rate relative to the Earth is exactly the
    0.2 rad/s yaw here, so the residual is zero to rounding); without it the residual
    is the 0.3 m/s."""
    r = 0.2
    v_p = np.array([10.0, 1.5 * r, 0.0])
    nav = _level_nav(yaw=0.4)
    nav = NavState(0.0, nav.r_e, nav.C_pe @ v_p, nav.C_pe)
    omega = np.array([0.0, 0.0, r]) + nav.C_pe.T @ earth.OMEGA_IE_E
    lever = np.array([-1.5, 0.0, 0.65])
    with_arm = NonHolonomic(0.0, lever_arm_p=lever).linearise(nav, omega, NAV15).z
    without = NonHolonomic(0.0).linearise(nav, omega, NAV15).z
    np.testing.assert_allclose(with_arm, 0.0, atol=1e-12)
    np.testing.assert_allclose(without, [0.3, 0.0], atol=1e-12)


# Upper bounds: each just inside passes, just outside raises (1e-6 relative either side)
IN_, OUT_ = 1.0 - 1e-6, 1.0 + 1e-6
BOUNDS: list[tuple[Callable[[float], object], float, str]] = [
    (lambda x: GnssPosition(0.0, r_e=R_OK, cov_e=x), 1e6, "cov_e"),  # sigma [m]
    (lambda x: GnssPosition(0.0, r_e=R_OK, cov_e=np.diag([1.0, x * x, 1.0])), 1e6, "cov_e"),
    (lambda x: GnssVelocity(0.0, cov_e=[0.1, 0.1, x]), 1e4, "cov_e"),  # sigma [m/s]
    (lambda x: GnssVelocity(0.0, v_e=[0.0, x, 0.0]), 1e4, "v_e"),  # speed [m/s]
    (lambda x: ZeroVelocity(0.0, sigma_mps=x), 1e4, "sigma_mps"),
    (lambda x: NonHolonomic(0.0, sigma_mps=[0.1, x]), 1e4, "sigma_mps"),
    (lambda x: ZeroAngularRate(0.0, sigma_radps=x), 1.0, "sigma_radps"),  # 57 deg/s
    (lambda x: Heading(0.0, yaw_rad=0.1, sigma_rad=x), 1.0, "sigma_rad"),  # 57 deg
    (lambda x: Heading(0.0, yaw_rad=-x, sigma_rad=0.01), 2 * np.pi, "yaw_rad"),
    (lambda x: GnssPosition(0.0, r_e=R_OK, lever_arm_p=[0.0, 0.0, x]), 100.0, "lever_arm_p"),
    (lambda x: NonHolonomic(0.0, lever_arm_p=[x, 0.0, 0.0]), 100.0, "lever_arm_p"),
]


@pytest.mark.parametrize("make,limit,name", BOUNDS)
def test_upper_bounds(make, limit, name):
    make(limit * IN_)
    with pytest.raises(ValueError, match=f"`{name}`"):
        make(limit * OUT_)
