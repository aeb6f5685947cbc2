"""Tests of insgnss.errors: the linear error model against the library's own strapdown.

The central test perturbs a navigation state (and the sensors, and the gravity
model) by a small error, integrates the perturbed and the nominal strapdown
along a dynamic trajectory, and compares the difference with ``Phi dx0``. It is
the arbiter of every sign and transpose in ``F``; a second test mutates each
block of ``F`` and shows that the same check then fails.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import scipy.linalg

from insgnss import earth
from insgnss import errors as E
from insgnss import strapdown as sd
from insgnss._validate import NumericalWarning
from insgnss.attitude import dcm_to_rotvec, rotvec_to_dcm
from insgnss.imu import CONSUMER_MEMS, TACTICAL, ImuSpec

# --- a dynamic trajectory, IMU increments synthesised in closed form ----------------

RATE = 100.0  # IMU rate [Hz]
SPAN = 10.0  # [s]
N_IMU = int(RATE * SPAN)
T_END = np.arange(1, N_IMU + 1) / RATE
T_START = np.concatenate([[0.0], T_END[:-1]])
DT = T_END - T_START

# (amplitude, angular frequency, phase, "s"in or "c"os) per axis
OMEGA_IP_P = [(0.10, 0.5, 0.0, "s"), (0.08, 0.3, 0.0, "c"), (0.15, 0.2, 0.3, "s")]  # rad/s
F_P_HORIZONTAL = [(0.5, 0.7, 0.0, "s"), (0.3, 0.4, 0.0, "c")]  # m/s^2; f_z = -9.8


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

STATE0 = sd.NavState.from_geodetic(
    0.0, np.radians(48.78), np.radians(9.18), 300.0, v_n=[15.0, 10.0, 0.5],
    roll=np.radians(5.0), pitch=np.radians(3.0), yaw=np.radians(30.0),
)
# short correlation times so that the -beta blocks change the errors within 1 s
IMU = ImuSpec(gyro_arw=1e-4, accel_vrw=1e-3, gyro_bias_sigma=1e-5, gyro_bias_tau=30.0,
              accel_bias_sigma=1e-3, accel_bias_tau=20.0)
GRAVITY = E.GravitySpec(sigma=1e-4, tau=15.0)
BETA = {"da_p": 1.0 / IMU.accel_bias_tau, "dw_p": 1.0 / IMU.gyro_bias_tau, "dg_e": GRAVITY.beta}

# the perturbations of the issue, in generic directions
_DIRS = np.random.default_rng(1).normal(size=(6, 3))
_DIRS /= np.linalg.norm(_DIRS, axis=1, keepdims=True)
PERTURBATION = {
    "dx_e": 1.0 * _DIRS[0],  # m
    "dv_e": 0.01 * _DIRS[1],  # m/s
    "psi_e": 1e-4 * _DIRS[2],  # rad
    "da_p": 1e-3 * _DIRS[3],  # m/s^2 (100 micro-g)
    "dw_p": 1e-5 * _DIRS[4],  # rad/s (2 deg/h)
    "dg_e": 1e-4 * _DIRS[5],  # m/s^2 (10 mGal)
}
# numerical floor of the strapdown comparison per row block (rounding of ECEF
# coordinates ~6.4e6 m over 1000 steps; step vs integrate differ by ~1e-7 m)
FLOOR = {"dx_e": 1e-7, "dv_e": 1e-10, "psi_e": 1e-12, "da_p": 1e-15, "dw_p": 1e-15,
         "dg_e": 1e-15}


def _gm_integral(beta, ta, tb):
    """int_ta^tb exp(-beta t) dt."""
    return (np.exp(-beta * ta) - np.exp(-beta * tb)) / beta


def _stepped(state, dtheta, dv, gravitation_at):
    """The step API in a loop, with a gravitation function that depends on time."""
    r, v, C = [state.r_e], [state.v_e], [state.C_pe]
    s, prev_th, prev_v = state, None, None
    for k in range(N_IMU):
        t_mid = 0.5 * (T_START[k] + T_END[k])
        s = sd.step(s, T_END[k], dtheta[k], dv[k], prev_th, prev_v,
                    gravitation=gravitation_at(t_mid))
        prev_th, prev_v = dtheta[k], dv[k]
        r.append(s.r_e)
        v.append(s.v_e)
        C.append(s.C_pe)
    return sd.NavSeries(np.concatenate([[0.0], T_END]), np.array(r), np.array(v), np.array(C))


@functools.lru_cache(maxsize=None)
def nominal() -> sd.NavSeries:
    return sd.integrate(STATE0, T_END, DTHETA_P, DV_P)


@functools.lru_cache(maxsize=None)
def perturbed(name: str, scale: float = 1.0) -> sd.NavSeries:
    """The strapdown run with error ``scale * PERTURBATION[name]`` at t = 0."""
    d = scale * PERTURBATION[name]
    r0, v0, C0 = STATE0.r_e, STATE0.v_e, STATE0.C_pe
    dtheta, dv = DTHETA_P, DV_P
    if name == "dx_e":
        r0 = r0 + d
    elif name == "dv_e":
        v0 = v0 + d
    elif name == "psi_e":
        C0 = rotvec_to_dcm(-d) @ C0  # C(computed) = (I - [psi x]) C(true), exactly exp(-[psi x])
    elif name == "da_p":  # measured = true + da0 exp(-beta_a t)
        dv = DV_P + d * _gm_integral(BETA["da_p"], T_START, T_END)[:, None]
    elif name == "dw_p":
        dtheta = DTHETA_P + d * _gm_integral(BETA["dw_p"], T_START, T_END)[:, None]
    elif name == "dg_e":
        # the truth uses normal gravitation; the computed run's model is off by
        # dg_e(t) = dg0 exp(-beta_g t): dg_e = g(model) - g(true), the library's sign
        def model_at(t_mid):
            offset = d * np.exp(-BETA["dg_e"] * t_mid)
            return lambda r: earth.gravitation_e(r) + offset

        return _stepped(sd.NavState(0.0, r0, v0, C0), dtheta, dv, model_at)
    return sd.integrate(sd.NavState(0.0, r0, v0, C0), T_END, dtheta, dv)


def true_error(layout: E.StateLayout, name: str, k: int, scale: float = 1.0) -> np.ndarray:
    """Error state of the perturbed run at sample k (computed minus true)."""
    p, n = perturbed(name, scale), nominal()
    x = np.zeros(layout.dim)
    x[layout["dx_e"]] = p.r_e[k] - n.r_e[k]
    x[layout["dv_e"]] = p.v_e[k] - n.v_e[k]
    x[layout["psi_e"]] = -dcm_to_rotvec(p.C_pe[k] @ n.C_pe[k].T)
    if name in BETA:
        x[layout[name]] = scale * PERTURBATION[name] * np.exp(-BETA[name] * n.t[k])
    return x


def midpoint_model(layout, k):
    """F, G, Qc at the midpoints of the first k IMU intervals of the nominal run."""
    n = nominal()
    r = 0.5 * (n.r_e[1 : k + 1] + n.r_e[:k])
    C = 0.5 * (n.C_pe[1 : k + 1] + n.C_pe[:k])
    f = DV_P[:k] / DT[:k, None]
    F = E.F_matrix(layout, r, C, f, IMU, GRAVITY)
    G, Qc = E.noise_input(layout, C, IMU, GRAVITY)
    return F, G, Qc


def residuals(layout, k, Phi, scale=1.0):
    """Per (perturbed block, row block): residual relative to the change and to the error."""
    out = {}
    for name in layout.names:
        x0 = layout.pack(**{name: scale * PERTURBATION[name]})
        xt = true_error(layout, name, k, scale)
        xp = Phi @ x0
        for row in layout.names:
            sl = layout[row]
            res = np.linalg.norm(xp[sl] - xt[sl])
            change = np.linalg.norm(xt[sl] - x0[sl])
            size = np.linalg.norm(xt[sl])
            out[name, row] = (res / max(change, 100.0 * FLOOR[row]),
                              res / max(size, 100.0 * FLOOR[row]))
    return out


LAYOUTS = {"NAV15": E.NAV15, "GRAV18": E.GRAV18}


# --- F against the strapdown -------------------------------------------------------


@pytest.mark.parametrize("seconds", [1.0, 10.0])
@pytest.mark.parametrize("layout_name", ["NAV15", "GRAV18"])
def test_F_matches_strapdown(layout_name, seconds):
    layout = LAYOUTS[layout_name]
    k = int(seconds * RATE)
    n = nominal()
    Phi, _ = E.transition_over(layout, n.r_e[: k + 1], n.C_pe[: k + 1], DV_P[:k] / DT[:k, None],
                               DT[:k], IMU, GRAVITY)
    res = residuals(layout, k, Phi)
    worst = max(res, key=lambda key: res[key][0])
    # residual below 1 % of the change of every block over the interval (a stricter
    # yardstick than the propagated error itself, which also holds)
    assert res[worst][0] < 1e-2, (worst, res[worst])
    assert max(r[1] for r in res.values()) < 1e-2


def test_F_residual_is_second_order():
    """Halving the attitude error halves the relative residual: the misfit is quadratic."""
    layout, k = E.NAV15, N_IMU
    n = nominal()
    Phi, _ = E.transition_over(layout, n.r_e, n.C_pe, DV_P / DT[:, None], DT, IMU, GRAVITY)
    full = residuals(layout, k, Phi, 1.0)["psi_e", "dv_e"][0]
    half = residuals(layout, k, Phi, 0.5)["psi_e", "dv_e"][0]
    # the quadratic term of exp(-[psi x]) gives |psi| / 2 = 5e-5 at |psi| = 1e-4
    assert 4e-5 < full < 6e-5
    assert full / half == pytest.approx(2.0, rel=0.02)


def test_transition_over_is_discretize_then_propagate():
    layout, k = E.GRAV18, 100
    n = nominal()
    F, G, Qc = midpoint_model(layout, k)
    Phi_k, Qd_k = E.discretize(F, G, Qc, DT[:k], method="series")
    direct = E.transition_over(layout, n.r_e[: k + 1], n.C_pe[: k + 1], DV_P[:k] / DT[:k, None],
                               DT[:k], IMU, GRAVITY)
    composed = E.propagate(Phi_k, Qd_k)
    np.testing.assert_allclose(direct.Phi, composed.Phi, rtol=0, atol=1e-14)
    np.testing.assert_allclose(direct.Qd, composed.Qd, rtol=1e-13, atol=0)


def _flip(F, layout, row, col):
    F[..., layout[row], layout[col]] *= -1.0


def _transpose(F, layout, row, col):
    block = layout.block(F, row, col)
    block[...] = np.swapaxes(block, -1, -2).copy()


def _swap_betas(F, layout, row, col):
    # the printed (6.4)/(6.5): F_omega in the da row, F_a in the dw row
    a, w = layout["da_p"], layout["dw_p"]
    Fa, Fw = F[..., a, a].copy(), F[..., w, w].copy()
    F[..., a, a], F[..., w, w] = Fw, Fa


def _drop(F, layout, row, col):
    # the seed's (6.5): no Gamma
    F[..., layout[row], layout[col]] = -earth.OMEGA_IE_SKEW @ earth.OMEGA_IE_SKEW


MUTATIONS = [
    ("dx_e", "dv_e", _flip),
    ("dv_e", "dx_e", _flip),
    ("dv_e", "dx_e", _drop),
    ("dv_e", "dv_e", _flip),
    ("dv_e", "psi_e", _flip),
    ("dv_e", "psi_e", _transpose),  # skew: the same as the flip
    ("dv_e", "da_p", _flip),
    ("dv_e", "da_p", _transpose),
    ("psi_e", "psi_e", _flip),
    ("psi_e", "dw_p", _flip),
    ("psi_e", "dw_p", _transpose),
    ("da_p", "da_p", _flip),  # the printed (6.4)/(6.5) lose the minus sign of (6.3)
    ("dw_p", "dw_p", _flip),
    ("da_p", "dw_p", _swap_betas),
    ("dv_e", "dg_e", _flip),
    ("dg_e", "dg_e", _flip),
]


_MUTATION_CASES = [
    pytest.param(name, r, c, m, id=f"{name}-{m.__name__[1:]}-{r}-{c}")
    for name in ("NAV15", "GRAV18")
    for r, c, m in MUTATIONS
    if r in LAYOUTS[name] and c in LAYOUTS[name]
]


@pytest.mark.parametrize("layout_name,row,col,mutate", _MUTATION_CASES)
def test_F_check_catches_mutation(layout_name, row, col, mutate):
    layout = LAYOUTS[layout_name]
    k = int(1.0 * RATE)
    F, G, Qc = midpoint_model(layout, k)
    mutate(F, layout, row, col)
    Phi, _ = E.propagate(*E.discretize(F, G, Qc, DT[:k], method="series"))
    res = residuals(layout, k, Phi)
    assert max(r[0] for r in res.values()) > 0.1  # ten times the pass threshold


# --- the layouts ------------------------------------------------------------------


def test_layouts():
    assert E.NAV15.dim == 15 and E.GRAV18.dim == 18
    assert E.NAV15.names == ("dx_e", "dv_e", "psi_e", "da_p", "dw_p")
    assert E.GRAV18.names == E.NAV15.names + ("dg_e",)
    assert E.GRAV18["dg_e"] == slice(15, 18)
    assert E.NAV15.labels[6] == "psi_e[0]" and len(E.GRAV18.labels) == 18
    assert E.NAV15.index("dw_p", 2) == 14
    ext = E.NAV15.extended("clk", 2)
    assert ext.dim == 17 and ext["clk"] == slice(15, 17) and E.NAV15.dim == 15
    assert ext == E.StateLayout(E.NAV15.blocks + (("clk", 2),))
    H = np.zeros((3, 15))
    H[:, E.NAV15["dx_e"]] = np.eye(3)
    np.testing.assert_array_equal(np.flatnonzero(H.any(axis=0)), [0, 1, 2])  # dx_e first
    P = np.zeros((15, 15))
    E.NAV15.block(P, "dv_e", "psi_e")[...] = 1.0
    np.testing.assert_array_equal(np.flatnonzero(P.any(axis=1)), [3, 4, 5])
    np.testing.assert_array_equal(np.flatnonzero(P.any(axis=0)), [6, 7, 8])
    assert P.sum() == 9.0
    x = E.GRAV18.pack(dv_e=[1.0, 2.0, 3.0], dg_e=[4.0, 5.0, 6.0])
    parts = E.GRAV18.unpack(x)
    np.testing.assert_array_equal(parts["dv_e"], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(parts["dg_e"], [4.0, 5.0, 6.0])
    assert x.sum() == 21.0
    with pytest.raises(TypeError):
        E.NAV15.slices["dx_e"] = slice(0, 1)  # read-only


def test_layout_bad_input():
    with pytest.raises(KeyError, match="psi_e"):
        E.NAV15["psi"]
    with pytest.raises(ValueError, match="unique"):
        E.NAV15.extended("dx_e", 3)
    with pytest.raises(ValueError, match="size 3"):
        E.StateLayout((("dx_e", 2),))
    with pytest.raises(ValueError, match="int >= 1"):
        E.NAV15.extended("clk", 0)
    with pytest.raises(TypeError, match="non-empty str"):
        E.StateLayout((("", 2),))
    with pytest.raises(IndexError):
        E.NAV15.index("dx_e", 3)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        E.NAV15.pack(dx_e=[1.0, 2.0])


def test_extended_layout_leaves_new_block_zero():
    ext = E.GRAV18.extended("clk", 2)
    n = nominal()
    args = (n.r_e[:5], n.C_pe[:5], DV_P[:5] / DT[:5, None])
    F_ext = E.F_matrix(ext, *args, IMU, GRAVITY)
    F = E.F_matrix(E.GRAV18, *args, IMU, GRAVITY)
    clk = ext["clk"]
    core = np.r_[tuple(ext[b] for b in E.GRAV18.names)]
    np.testing.assert_array_equal(F_ext[:, core][:, :, core], F)
    assert not F_ext[:, clk].any() and not F_ext[:, :, clk].any()
    G_ext, Qc_ext = E.noise_input(ext, n.C_pe[:5], IMU, GRAVITY)
    G, Qc = E.noise_input(E.GRAV18, n.C_pe[:5], IMU, GRAVITY)
    np.testing.assert_array_equal(G_ext[:, core], G)
    np.testing.assert_array_equal(Qc_ext, Qc)
    assert not G_ext[:, clk].any()


# --- the builders -----------------------------------------------------------------


def test_F_blocks_and_batching():
    n = nominal()
    r, C, f = n.r_e[:4], n.C_pe[:4], DV_P[:4] / DT[:4, None]
    F = E.F_matrix(E.GRAV18, r, C, f, IMU, GRAVITY)
    L = E.GRAV18
    for i in range(4):
        Fi = E.F_matrix(L, r[i], C[i], f[i], IMU, GRAVITY)
        np.testing.assert_allclose(F[i], Fi, rtol=1e-14, atol=1e-20)  # Gamma: rounding
        a_e = C[i] @ f[i]
        np.testing.assert_allclose(L.block(Fi, "dv_e", "psi_e") @ [1.0, 2.0, 3.0],
                                   np.cross(a_e, [1.0, 2.0, 3.0]), rtol=1e-14)
        np.testing.assert_allclose(
            L.block(Fi, "dv_e", "dx_e"),
            earth.gravitation_gradient_e(r[i]) - earth.OMEGA_IE_SKEW @ earth.OMEGA_IE_SKEW,
            rtol=1e-14, atol=1e-22)
        np.testing.assert_array_equal(L.block(Fi, "psi_e", "dw_p"), -C[i])
        np.testing.assert_array_equal(L.block(Fi, "da_p", "da_p"), -np.eye(3) / 20.0)
        np.testing.assert_array_equal(L.block(Fi, "dg_e", "dg_e"), -np.eye(3) / 15.0)
    seed65 = E.F_matrix(E.NAV15, r[0], C[0], f[0], IMU, include_gamma=False)
    np.testing.assert_array_equal(E.NAV15.block(seed65, "dv_e", "dx_e"),
                                  -earth.OMEGA_IE_SKEW @ earth.OMEGA_IE_SKEW)
    # one row of parameters broadcast against many attitudes
    Fb = E.F_matrix(E.NAV15, r[0], C, f[0], IMU)
    assert Fb.shape == (4, 15, 15)


def test_noise_input_psd():
    G, Qc = E.noise_input(E.GRAV18, STATE0.C_pe, TACTICAL, GRAVITY)
    assert G.shape == (18, 15) and Qc.shape == (15,)
    L = E.GRAV18  # rows: states; columns: the noises w_a, w_w, w_ba, w_bw, w_g
    np.testing.assert_array_equal(G[L["dv_e"], 0:3], STATE0.C_pe)
    np.testing.assert_array_equal(G[L["psi_e"], 3:6], -STATE0.C_pe)
    np.testing.assert_allclose(Qc[:3], TACTICAL.accel_vrw**2)
    np.testing.assert_allclose(Qc[3:6], TACTICAL.gyro_arw**2)
    np.testing.assert_allclose(Qc[6:9], 2 * TACTICAL.accel_bias_sigma**2 / TACTICAL.accel_bias_tau)
    np.testing.assert_allclose(Qc[9:12], 2 * TACTICAL.gyro_bias_sigma**2 / TACTICAL.gyro_bias_tau)
    np.testing.assert_allclose(Qc[12:], 2 * GRAVITY.sigma**2 / GRAVITY.tau)
    # white noise of an orthonormal C_pe: isotropic in e, G Qc G^T = vrw^2 I
    Q = (G * Qc) @ G.T
    np.testing.assert_allclose(L.block(Q, "dv_e", "dv_e"), TACTICAL.accel_vrw**2 * np.eye(3),
                               rtol=1e-13, atol=1e-15 * TACTICAL.accel_vrw**2)
    Gb, _ = E.noise_input(E.NAV15, nominal().C_pe[:7], TACTICAL)
    assert Gb.shape == (7, 15, 12)


def test_gravity_spec():
    g = E.GravitySpec.from_mgal(20.0, corr_distance_m=20e3, speed_m_per_s=100.0)
    assert g.sigma == pytest.approx(2e-4) and g.tau == pytest.approx(200.0)
    assert g.psd == pytest.approx(2 * 4e-8 / 200.0)
    assert E.GravitySpec.from_mgal(5.0, corr_time_s=60.0).tau == 60.0


# --- Gauss-Markov states ------------------------------------------------------------


@pytest.mark.parametrize("method", ["van_loan", "series"])
def test_gauss_markov_steady_state(method):
    """Qd accumulated to steady state is sigma^2: the PSD is 2 beta sigma^2."""
    L = E.GRAV18
    F = E.F_matrix(L, STATE0.r_e, STATE0.C_pe, [0.0, 0.0, -9.8], IMU, GRAVITY)
    G, Qc = E.noise_input(L, STATE0.C_pe, IMU, GRAVITY)
    Phi, Qd = E.discretize(F, G, Qc, 0.5, method=method)
    m = 2000  # 1000 s = 33 correlation times: exp(-2 t / tau) < 1e-28
    _, Q_total = E.propagate(np.broadcast_to(Phi, (m, 18, 18)), np.broadcast_to(Qd, (m, 18, 18)))
    for name, sigma in (("da_p", IMU.accel_bias_sigma), ("dw_p", IMU.gyro_bias_sigma),
                        ("dg_e", GRAVITY.sigma)):
        block = L.block(Q_total, name, name)
        np.testing.assert_allclose(np.diag(block), sigma**2, rtol=1e-6)
        np.testing.assert_allclose(block - np.diag(np.diag(block)), 0.0, atol=1e-12 * sigma**2)


def test_seed_gauss_markov_noise_gives_half_the_variance():
    """The printed G = sqrt(beta sigma^2) (6.3) for unit white noise: steady state sigma^2 / 2."""
    beta, sigma = 0.1, 2.0
    F, G_seed = np.array([[-beta]]), np.array([[np.sqrt(beta * sigma**2)]])
    Phi, Qd = E.discretize(F, G_seed, [1.0], 1.0)
    _, Q = E.propagate(np.repeat(Phi[None], 500, 0), np.repeat(Qd[None], 500, 0))
    assert Q[0, 0] == pytest.approx(sigma**2 / 2, rel=1e-12)


@pytest.mark.parametrize("method", ["van_loan", "series"])
def test_variance_independent_of_step(method):
    """After 100 s the covariance is the same whether discretised at 0.005 s or at 0.1 s."""
    L = E.GRAV18
    f_p = STATE0.C_pe.T @ -earth.gravity_e(STATE0.r_e)
    F = E.F_matrix(L, STATE0.r_e, STATE0.C_pe, f_p, IMU, GRAVITY)
    G, Qc = E.noise_input(L, STATE0.C_pe, IMU, GRAVITY)
    Q = {}
    for dt in (0.005, 0.1):
        m = int(round(100.0 / dt))
        Phi, Qd = E.discretize(F, G, Qc, dt, method=method)
        Q[dt] = E.propagate(np.broadcast_to(Phi, (m, 18, 18)), np.broadcast_to(Qd, (m, 18, 18)))
    for name in ("da_p", "dw_p", "dg_e"):
        np.testing.assert_allclose(np.diag(L.block(Q[0.1].Qd, name, name)),
                                   np.diag(L.block(Q[0.005].Qd, name, name)), rtol=1e-9)
    # and the whole covariance, normalised by its diagonal (a correlation-scale test)
    d = np.sqrt(np.diag(Q[0.005].Qd))
    diff = (Q[0.1].Qd - Q[0.005].Qd) / np.outer(d, d)
    assert np.abs(diff).max() < 1e-9
    np.testing.assert_allclose(Q[0.1].Phi, Q[0.005].Phi, rtol=1e-10, atol=1e-12)


# --- discretisation ---------------------------------------------------------------


def _nav_model(layout=E.GRAV18, imu=None, gravity=GRAVITY):
    imu = imu or ImuSpec(1e-3, 1e-2, 1e-4, 5.0, 1e-2, 8.0)
    gravity = E.GravitySpec(2e-4, 10.0) if gravity is GRAVITY else gravity
    F = E.F_matrix(layout, STATE0.r_e, STATE0.C_pe, [1.0, -0.5, -9.8], imu, gravity)
    G, Qc = E.noise_input(layout, STATE0.C_pe, imu, gravity)
    return F, G, Qc


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
def test_series_order(order):
    """Halving dt divides the series' error (against Van Loan) by 2^(order + 1)."""
    F, G, Qc = _nav_model()  # correlation times of 5-10 s keep the error above rounding
    err_phi, err_q = [], []
    for dt in (0.4, 0.2, 0.1):
        exact = E.discretize(F, G, Qc, dt)
        approx = E.discretize(F, G, Qc, dt, method="series", order=order)
        err_phi.append(np.abs(approx.Phi - exact.Phi).max())
        err_q.append(np.abs(approx.Qd - exact.Qd).max())
    for err in (err_phi, err_q):
        slopes = np.log2(np.array(err[:-1]) / np.array(err[1:]))
        np.testing.assert_allclose(slopes, order + 1, atol=0.1)


def test_series_default_accuracy():
    """The figures quoted in the docstring of discretize (tactical grade, NAV15)."""
    F, G, Qc = _nav_model(E.NAV15, TACTICAL, None)
    for dt, tol_phi, tol_q, tol_diag in ((1.0, 1e-11, 1e-6, 1e-6), (0.1, 1e-15, 1e-11, 1e-9)):
        exact = E.discretize(F, G, Qc, dt)
        approx = E.discretize(F, G, Qc, dt, method="series")
        assert np.abs(approx.Phi - exact.Phi).max() / np.abs(exact.Phi).max() < tol_phi
        assert np.abs(approx.Qd - exact.Qd).max() / np.abs(exact.Qd).max() < tol_q
        assert np.max(np.abs(np.diag(approx.Qd) / np.diag(exact.Qd) - 1)) < tol_diag


def test_van_loan_against_expm_and_quadrature():
    F, G, Qc = _nav_model()
    dt = 1.0
    Phi, Qd = E.discretize(F, G, Qc, dt)
    np.testing.assert_allclose(Phi, scipy.linalg.expm(F * dt), rtol=0, atol=1e-13)
    # Qd = int_0^dt expm(F s) Q expm(F^T s) ds by 24-point Gauss-Legendre (exact for the
    # smooth integrand to float precision at |F| dt ~ 10)
    Q = (G * Qc) @ G.T
    nodes, weights = np.polynomial.legendre.leggauss(24)
    s = 0.5 * dt * (nodes + 1.0)
    E_s = scipy.linalg.expm(F[None] * s[:, None, None])
    ref = 0.5 * dt * np.einsum("k,kij,jl,kml->im", weights, E_s, Q, E_s)
    np.testing.assert_allclose(Qd, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    # symmetric, positive semi-definite
    np.testing.assert_array_equal(Qd, Qd.T)
    assert np.linalg.eigvalsh(Qd).min() > -1e-14 * np.abs(Qd).max()


def test_discretize_batched():
    n = nominal()
    F = E.F_matrix(E.NAV15, n.r_e[:6], n.C_pe[:6], DV_P[:6] / DT[:6, None], IMU)
    G, Qc = E.noise_input(E.NAV15, n.C_pe[:6], IMU)
    dt = np.linspace(0.01, 0.06, 6)
    vl = E.discretize(F, G, Qc, dt)
    se = E.discretize(F, G, Qc, dt, method="series")
    for i in range(6):
        one = E.discretize(F[i], G[i], Qc, dt[i])
        np.testing.assert_array_equal(vl.Phi[i], one.Phi)
        np.testing.assert_array_equal(vl.Qd[i], one.Qd)
        one = E.discretize(F[i], G[i], Qc, dt[i], method="series")
        np.testing.assert_allclose(se.Phi[i], one.Phi, rtol=1e-15, atol=1e-18)
        np.testing.assert_allclose(se.Qd[i], one.Qd, rtol=1e-15, atol=1e-30)


def test_propagate_equals_sequential_recursion():
    rng = np.random.default_rng(7)
    m, dim = 13, 6
    Phi = np.eye(dim) + 0.1 * rng.normal(size=(m, dim, dim))
    A = rng.normal(size=(m, dim, dim))
    Qd = A @ np.swapaxes(A, -1, -2)
    P, Q = np.eye(dim), np.zeros((dim, dim))
    for k in range(m):
        P, Q = Phi[k] @ P, Phi[k] @ Q @ Phi[k].T + Qd[k]
    tot = E.propagate(list(Phi), list(Qd))
    np.testing.assert_allclose(tot.Phi, P, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tot.Qd, Q, rtol=1e-12, atol=1e-12 * np.abs(Q).max())
    # batched over a leading axis
    both = E.propagate(np.stack([Phi, Phi]), np.stack([Qd, Qd]))
    np.testing.assert_allclose(both.Qd[1], Q, rtol=1e-12, atol=1e-12 * np.abs(Q).max())


def test_transition_over_batched_epochs_and_midpoints():
    n = nominal()
    epochs, m = 4, 10
    r = np.stack([n.r_e[e * m : e * m + m + 1] for e in range(epochs)])
    C = np.stack([n.C_pe[e * m : e * m + m + 1] for e in range(epochs)])
    f = (DV_P[: epochs * m] / DT[: epochs * m, None]).reshape(epochs, m, 3)
    batched = E.transition_over(E.GRAV18, r, C, f, 1.0 / RATE, IMU, GRAVITY)
    for e in range(epochs):
        one = E.transition_over(E.GRAV18, r[e], C[e], f[e], np.full(m, 1.0 / RATE), IMU, GRAVITY)
        np.testing.assert_allclose(batched.Phi[e], one.Phi, rtol=0, atol=1e-15)
        np.testing.assert_allclose(batched.Qd[e], one.Qd, rtol=1e-14, atol=0)
        # midpoints given directly are the same thing
        mid = E.transition_over(E.GRAV18, 0.5 * (r[e, 1:] + r[e, :-1]),
                                0.5 * (C[e, 1:] + C[e, :-1]), f[e], 1.0 / RATE, IMU, GRAVITY)
        np.testing.assert_allclose(mid.Phi, one.Phi, rtol=0, atol=1e-15)


def test_transition_unchecked_is_the_kernel_of_transition_over():
    """The same Phi and Qd from the midpoint states, bit for bit."""
    n = nominal()
    m = 12
    r_mid = 0.5 * (n.r_e[1 : m + 1] + n.r_e[:m])
    C_mid = 0.5 * (n.C_pe[1 : m + 1] + n.C_pe[:m])
    f = DV_P[:m] / DT[:m, None]
    checked = E.transition_over(E.GRAV18, n.r_e[: m + 1], n.C_pe[: m + 1], f, DT[:m], IMU,
                                GRAVITY)
    kernel = E.transition_unchecked(E.GRAV18, r_mid[None], C_mid[None], f[None], DT[None, :m],
                                    IMU, GRAVITY)
    np.testing.assert_array_equal(kernel.Phi[0], checked.Phi)
    np.testing.assert_array_equal(kernel.Qd[0], checked.Qd)


@pytest.mark.parametrize("layout", [E.NAV15, E.GRAV18, E.NAV21], ids=["NAV15", "GRAV18", "NAV21"])
def test_sensor_sum_is_the_sum_of_the_sensor_blocks(layout):
    """T @ x is da_p (+ da0_p) and T P T^T its covariance, cross-covariance included."""
    rng = np.random.default_rng(2)
    x = rng.normal(size=(4, layout.dim))
    A = rng.normal(size=(layout.dim, layout.dim))
    P = A @ A.T
    for sensor, (gm, on) in E.SENSOR_BLOCKS.items():
        T = layout.sensor_sum(sensor)
        blocks = layout.sensor_blocks(sensor)
        assert blocks == ((gm, on) if on in layout else (gm,))
        total = x[:, layout[gm]] + (x[:, layout[on]] if on in layout else 0.0)
        np.testing.assert_array_equal(layout.sensor_error(x, sensor), total)
        np.testing.assert_allclose(x @ T.T, total, rtol=0, atol=1e-15)
        cov = layout.block(P, gm, gm)
        if on in layout:
            cov = cov + layout.block(P, on, on) + layout.block(P, gm, on) + layout.block(P, on, gm)
        np.testing.assert_allclose(T @ P @ T.T, cov, rtol=1e-14)
    bare = E.StateLayout((("dx_e", 3), ("clk", 2)))
    assert bare.sensor_blocks("gyro") == () and not bare.sensor_sum("gyro").any()
    np.testing.assert_array_equal(bare.sensor_error(np.ones(bare.dim), "accel"), np.zeros(3))
    with pytest.raises(ValueError, match="sensor"):
        layout.sensor_sum("magnetometer")


# --- Monte Carlo ------------------------------------------------------------------


def test_monte_carlo_reproduces_Qd():
    """10,000 runs of x_k = Phi_k x_{k-1} + w_k, w_k ~ N(0, Qd_k): sample covariance = Qd."""
    layout, m, draws = E.GRAV18, 20, 10_000
    k = 10 * m  # 2 s of the trajectory in 20 sub-intervals of 0.1 s
    n = nominal()
    idx = np.arange(0, k + 1, 10)  # sub-interval boundaries
    r_mid = 0.5 * (n.r_e[idx[1:]] + n.r_e[idx[:-1]])
    C_mid = 0.5 * (n.C_pe[idx[1:]] + n.C_pe[idx[:-1]])
    f = (DV_P[:k] / DT[:k, None]).reshape(m, 10, 3).mean(axis=1)
    F = E.F_matrix(layout, r_mid, C_mid, f, CONSUMER_MEMS, GRAVITY)
    G, Qc = E.noise_input(layout, C_mid, CONSUMER_MEMS, GRAVITY)
    Phi_k, Qd_k = E.discretize(F, G, Qc, 0.1, method="series")
    total = E.propagate(Phi_k, Qd_k)
    # square roots of the (rank-deficient in float) Qd_k by eigendecomposition
    lam, V = np.linalg.eigh(Qd_k)
    L = V * np.sqrt(np.clip(lam, 0.0, None))[:, None, :]
    rng = np.random.default_rng(20240601)
    x = np.zeros((draws, layout.dim))
    for j in range(m):
        x = x @ Phi_k[j].T + rng.standard_normal((draws, layout.dim)) @ L[j].T
    S = x.T @ x / draws  # known zero mean
    P = total.Qd
    # each element of a sample covariance has variance (P_ij^2 + P_ii P_jj) / N
    z = (S - P) / np.sqrt((P**2 + np.outer(np.diag(P), np.diag(P))) / draws)
    assert np.abs(z).max() < 5.0
    assert np.abs(x.mean(axis=0) / np.sqrt(np.diag(P) / draws)).max() < 5.0


# --- the role of Gamma in a long outage (the table of docs/error_model.md) -----------


def outage_table():
    """Position error [m] in NED after 10, 30, 60 min from a 0.1 m/s velocity error, at rest."""
    lat, lon, h = np.radians(48.78), np.radians(9.18), 300.0
    r = earth.geodetic_to_ecef(lat, lon, h)
    C_ne = earth.C_ne(lat, lon)
    f_p = C_ne.T @ -earth.gravity_e(r)  # level, north-facing, at rest
    rows = {}
    for gamma in (True, False):
        Phi_k, _ = E.discretize(
            E.F_matrix(E.NAV15, r, C_ne, f_p, TACTICAL, include_gamma=gamma),
            *E.noise_input(E.NAV15, C_ne, TACTICAL), 1.0)
        for axis, v_n in (("north", [0.1, 0.0, 0.0]), ("down", [0.0, 0.0, 0.1])):
            x0 = E.NAV15.pack(dv_e=C_ne @ v_n)
            out = []
            for minutes in (10, 30, 60):
                Phi, _ = E.propagate(np.broadcast_to(Phi_k, (60 * minutes, 15, 15)),
                                     np.zeros((60 * minutes, 15, 15)))
                out.append(C_ne.T @ (Phi @ x0)[E.NAV15["dx_e"]])
            rows[axis, gamma] = np.array(out)
    return rows


def test_gamma_in_long_outage():
    rows = outage_table()
    r = np.linalg.norm(earth.geodetic_to_ecef(np.radians(48.78), 0.0, 300.0))
    w_s = np.sqrt(earth.GM / r**3)  # Schuler frequency
    t = np.array([600.0, 1800.0, 3600.0])
    horiz = np.hypot(rows["north", True][:, 0], rows["north", True][:, 1])
    # with Gamma: the Schuler oscillation, |dx| = dv0 |sin(w_s t)| / w_s (+ Foucault rotation)
    np.testing.assert_allclose(horiz, 0.1 * np.abs(np.sin(w_s * t)) / w_s, rtol=0.01)
    # without Gamma (the seed's 6.5): the error grows linearly, dv0 t
    np.testing.assert_allclose(np.hypot(rows["north", False][:, 0], rows["north", False][:, 1]),
                               0.1 * t, rtol=0.01)
    # vertical channel: with Gamma exponential growth sinh(w_v t) / w_v, w_v^2 = 2 g / r
    g = np.linalg.norm(earth.gravity_e(earth.geodetic_to_ecef(np.radians(48.78), 0.0, 300.0)))
    w_v = np.sqrt(2 * g / r)
    np.testing.assert_allclose(rows["down", True][:, 2], 0.1 * np.sinh(w_v * t) / w_v, rtol=0.01)
    np.testing.assert_allclose(rows["down", False][:, 2], 0.1 * t, rtol=0.02)


# --- bad input --------------------------------------------------------------------


@pytest.mark.parametrize(
    "sigma,tau,match",
    [(0.0, 10.0, "positive"), (-1e-4, 10.0, "positive"), (1e-4, 0.0, "positive"),
     (1e-4, -5.0, "positive"), (np.nan, 10.0, "finite"), (1e-4, np.inf, "finite"),
     (20.0, 10.0, "mGal")],
)
def test_gravity_spec_bad_input(sigma, tau, match):
    with pytest.raises(ValueError, match=match):
        E.GravitySpec(sigma, tau)


def test_gravity_spec_from_mgal_bad_input():
    with pytest.raises(ValueError, match="corr_time_s"):
        E.GravitySpec.from_mgal(10.0)
    with pytest.raises(ValueError, match="both"):
        E.GravitySpec.from_mgal(10.0, corr_time_s=5.0, corr_distance_m=1e3, speed_m_per_s=10.0)
    with pytest.raises(ValueError, match="positive"):
        E.GravitySpec.from_mgal(10.0, corr_distance_m=1e3, speed_m_per_s=0.0)
    with pytest.raises(ValueError, match="positive"):
        E.GravitySpec.from_mgal(0.0, corr_time_s=5.0)


@pytest.mark.parametrize(
    "field,value", [("gyro_bias_sigma", -1.0), ("accel_vrw", -1e-3), ("gyro_bias_tau", 0.0),
                    ("accel_bias_tau", -3.0), ("gyro_arw", np.nan)]
)
def test_imu_spec_bad_input(field, value):
    kwargs = dict(gyro_arw=1e-4, accel_vrw=1e-3, gyro_bias_sigma=1e-5, gyro_bias_tau=30.0,
                  accel_bias_sigma=1e-3, accel_bias_tau=20.0)
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        ImuSpec(**kwargs)


R0, C0, F0 = STATE0.r_e, STATE0.C_pe, np.array([0.0, 0.0, -9.8])


@pytest.mark.parametrize(
    "args,kwargs,error,match",
    [
        ((E.NAV15, R0[:2], C0, F0, IMU), {}, ValueError, r"`r_e` to have shape \(\.\.\., 3\)"),
        ((E.NAV15, R0, C0[:2], F0, IMU), {}, ValueError, "`C_pe` to have shape"),
        ((E.NAV15, R0, C0, [0.0, np.nan, -9.8], IMU), {}, ValueError, "`f_p` to be finite"),
        ((E.NAV15, [0.85, 0.16, 300.0], C0, F0, IMU), {}, ValueError, "ECEF"),
        ((E.NAV15, R0, 2 * C0, F0, IMU), {}, ValueError, "rotation matrix"),
        ((E.NAV15, np.ones((4, 3)) * R0, C0[None].repeat(3, 0), F0, IMU), {}, ValueError,
         "broadcast"),
        (("NAV15", R0, C0, F0, IMU), {}, TypeError, "StateLayout"),
        ((E.NAV15, R0, C0, F0, "tactical"), {}, TypeError, "ImuSpec"),
        ((E.NAV15, R0, C0, F0, None), {}, ValueError, "ImuSpec"),
        ((E.GRAV18, R0, C0, F0, IMU), {}, ValueError, "GravitySpec"),
        ((E.GRAV18, R0, C0, F0, IMU), {"gravity": 1e-4}, TypeError, "GravitySpec"),
    ],
)
def test_F_matrix_bad_input(args, kwargs, error, match):
    with pytest.raises(error, match=match):
        E.F_matrix(*args, **kwargs)


def test_noise_input_bad_input():
    with pytest.raises(ValueError, match="`C_pe` to have shape"):
        E.noise_input(E.NAV15, np.eye(2), IMU)
    with pytest.raises(ValueError, match="GravitySpec"):
        E.noise_input(E.GRAV18, np.eye(3), IMU)


def test_discretize_bad_input():
    F, G, Qc = _nav_model(E.NAV15, TACTICAL, None)
    with pytest.raises(ValueError, match="`dt` > 0"):
        E.discretize(F, G, Qc, 0.0)
    with pytest.raises(ValueError, match="`dt` > 0"):
        E.discretize(F, G, Qc, -0.1, method="series")
    with pytest.raises(ValueError, match="`dt` to be finite"):
        E.discretize(F, G, Qc, np.nan)
    with pytest.raises(ValueError, match="`F` to have shape"):
        E.discretize(F[:, :14], G, Qc, 0.1)
    with pytest.raises(ValueError, match="`G` to have shape"):
        E.discretize(F, G[:14], Qc, 0.1)
    with pytest.raises(ValueError, match="`Qc` to have shape"):
        E.discretize(F, G, Qc[:11], 0.1)
    with pytest.raises(ValueError, match="`Qc` >= 0"):
        E.discretize(F, G, -Qc, 0.1)
    with pytest.raises(ValueError, match="`F` to be finite"):
        E.discretize(F * np.nan, G, Qc, 0.1)
    with pytest.raises(ValueError, match="method"):
        E.discretize(F, G, Qc, 0.1, method="euler")
    with pytest.raises(ValueError, match="order"):
        E.discretize(F, G, Qc, 0.1, method="series", order=0)
    F, G, Qc = _nav_model()  # correlation times 5-10 s
    with pytest.warns(NumericalWarning, match="beta dt"):
        E.discretize(F, G, Qc, 60.0)


def test_propagate_and_transition_over_bad_input():
    with pytest.raises(ValueError, match="same shape"):
        E.propagate(np.zeros((3, 4, 4)), np.zeros((2, 4, 4)))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., n, n, n\)"):
        E.propagate(np.zeros((4, 4)), np.zeros((4, 4)))
    n = nominal()
    r, C, f = n.r_e[:6], n.C_pe[:6], DV_P[:5] / DT[:5, None]
    with pytest.raises(ValueError, match="m >= 1"):
        E.transition_over(E.NAV15, r[:3], C[:3], f, 0.01, IMU)
    with pytest.raises(ValueError, match="`dt` to be a float or of shape"):
        E.transition_over(E.NAV15, r, C, f, np.full(4, 0.01), IMU)
    with pytest.raises(ValueError, match="`dt` > 0"):
        E.transition_over(E.NAV15, r, C, f, np.array([0.01, 0.01, 0.0, 0.01, 0.01]), IMU)
    with pytest.raises(ValueError, match="ECEF"):
        E.transition_over(E.NAV15, r - R0, C, f, 0.01, IMU)


if __name__ == "__main__":  # print the residual table of the F test
    for name, layout in LAYOUTS.items():
        for seconds in (1.0, 10.0):
            k = int(seconds * RATE)
            nom = nominal()
            Phi, _ = E.transition_over(layout, nom.r_e[: k + 1], nom.C_pe[: k + 1],
                                       DV_P[:k] / DT[:k, None], DT[:k], IMU, GRAVITY)
            res = residuals(layout, k, Phi)
            print(f"{name}, {seconds:.0f} s: worst residual / change, worst residual / error, "
                  "per perturbed block")
            for col in layout.names:
                worst = max(layout.names, key=lambda row, col=col: res[col, row][0])
                print(f"  {col:6s} {res[col, worst][0]:.1e} (row {worst})  "
                      f"{max(res[col, row][1] for row in layout.names):.1e}")
