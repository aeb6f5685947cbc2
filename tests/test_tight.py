"""Tests of insgnss.gnss.tight: tightly coupled GNSS/INS.

- the clock model against its closed form and the composition property;
- every H of Pseudorange and RangeRate against central differences of the
  class's own predict (through measurements.inject_error and a clock
  perturbation), and predict against the independent models of insgnss.gnss;
- the simulator and the least-squares single-point solution against the truth
  and their own stated statistics;
- Monte Carlo (12 runs of 180 s at 50 Hz, industrial MEMS IMU, TCXO clock,
  7 satellites, white noise only): tightly coupled at least as accurate as
  loosely coupled on the same data, NEES and NIS in their 95 % chi-square
  intervals;
- 60 s with only 2 satellites: tightly coupled inside its 3 sigma and at least
  3 times better than the free-inertial drift of loosely coupled;
- a 100 m pseudorange fault rejected by the gate; bad input.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2, poisson

from insgnss import ekf
from insgnss.attitude import dcm_to_rotvec
from insgnss.earth import C_ne, ecef_to_geodetic
from insgnss.errors import GRAV18, NAV15, GravitySpec, StateLayout, with_turn_on
from insgnss.gnss.observables import from_rinex
from insgnss.gnss.satellites import (
    C_LIGHT,
    OMEGA_E_DOT_GPS,
    pseudorange_model,
    range_rate_model,
    signal_geometry,
)
from insgnss.gnss.spp import (
    PointSolutions,
    point_measurements,
    pseudorange_corrections,
    single_point,
)
from insgnss.gnss.tight import (
    OCXO,
    TCXO,
    TIGHT17,
    TIGHT20,
    TIGHT_GATES,
    ClockModel,
    Pseudorange,
    RangeRate,
    build_measurements,
    clock_covariance,
    initial_clock,
    tight_filter,
)
from insgnss.imu import INDUSTRIAL, TACTICAL
from insgnss.io.stations import load_geonet
from insgnss.measurements import inject_error
from insgnss.sim.gnss import VisibilityWindow, nominal_constellation
from insgnss.sim.imu_errors import corrupt_imu
from insgnss.sim.scenarios import TightScenario, drive_scenario, drive_segments
from insgnss.sim.trajectory import Trajectory, imu_increments
from insgnss.strapdown import NavState

LAT, LON, HEIGHT = np.radians(48.78), np.radians(9.18), 300.0
INITIAL = ekf.InitialSigmas(position_m=2.0, velocity_mps=0.1, tilt_rad=np.radians(0.2),
                            yaw_rad=np.radians(2.0))
N_MC = 12
DUR_MC = 180.0
RATE = 50.0


# --- the clock model ------------------------------------------------------------------


def test_clock_model_closed_form_and_composition():
    c = C_LIGHT
    assert TCXO.Sf == pytest.approx(c**2 * 2e-19 / 2, rel=1e-15)
    assert TCXO.Sg == pytest.approx(c**2 * 2 * np.pi**2 * 2e-20, rel=1e-15)
    assert round(TCXO.Sf, 4) == 0.0090 and round(TCXO.Sg, 4) == 0.0355
    Phi, Qd = TCXO.discretize(2.5)
    Sf, Sg, T = TCXO.Sf, TCXO.Sg, 2.5
    np.testing.assert_array_equal(Phi, [[1.0, T], [0.0, 1.0]])
    np.testing.assert_allclose(Qd, [[Sf * T + Sg * T**3 / 3, Sg * T**2 / 2],
                                    [Sg * T**2 / 2, Sg * T]], rtol=1e-15)
    # exact discretisation: two steps compose to one (float rounding only)
    P1, Q1 = OCXO.discretize(0.7)
    P2, Q2 = OCXO.discretize(1.8)
    P3, Q3 = OCXO.discretize(2.5)
    np.testing.assert_allclose(P2 @ P1, P3, rtol=1e-15)
    np.testing.assert_allclose(P2 @ Q1 @ P2.T + Q2, Q3, rtol=1e-12)
    aux = TCXO.aux_model(100.0, 5.0, 3.0, 0.2)
    assert aux.block == "clk" and list(aux.nominal0) == [100.0, 5.0]
    with pytest.raises(ValueError):
        ClockModel(Sf=0.0, Sg=1.0)
    with pytest.raises(ValueError):
        TCXO.aux_model(0.0, 0.0, -1.0, 1.0)


# --- H against finite differences -----------------------------------------------------------


def _satellites(nav: NavState, tow: float = 345700.0):
    ephs = nominal_constellation(2300, 345600.0)
    geo = signal_geometry(nav.r_e, tow, ephs, range(1, 25), elevation_mask_deg=5.0)
    return geo, np.flatnonzero(geo.visible)


def _meas(geo, j, lever, t=0.0):
    pr = Pseudorange(t, prn=int(geo.prn[j]), rho_m=2.1e7, sigma_m=1.5,
                           r_sat_e=geo.r_sat_e[j], sat_clock_m=C_LIGHT * geo.clock_bias_s[j],
                           lever_arm_p=lever)
    rr = RangeRate(t, prn=int(geo.prn[j]), rate_mps=-300.0, sigma_mps=0.05,
                         r_sat_e=geo.r_sat_e[j], v_sat_e=geo.v_sat_e[j],
                         sat_drift_mps=C_LIGHT * geo.clock_drift_s_per_s[j],
                         lever_arm_p=lever)
    return pr, rr


#: central-difference steps per block (truncation step^2 |h'''| / 6 below 1e-7)
STEPS = {"dx_e": 1.0, "dv_e": 1e-2, "psi_e": 1e-3, "da_p": 1e-3, "dw_p": 1e-5, "dg_e": 1e-3,
         "dw0_p": 1e-5, "clk": 1.0}


def _fd_jacobian(m, nav, omega, clk, layout: StateLayout) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of predict, and their tolerance per column: the rounding of
    h (eps |h|: 4e-9 m for a 2e7 m range) over the step, times 20, plus 1e-7."""
    Hn = np.zeros((1, layout.dim))
    tol = np.zeros((1, layout.dim))
    h0 = abs(m.predict(nav, omega, {"clk": clk})[0])
    for name in layout.names:
        for i in range(layout[name].start, layout[name].stop):
            eps = STEPS.get(name, 1e-3)

            def h(sign, i=i, eps=eps):
                dx = np.zeros(layout.dim)
                dx[i] = sign * eps
                w = omega + sum((dx[layout[b]] for b in ("dw_p", "dw0_p") if b in layout),
                                np.zeros(3))
                return m.predict(inject_error(nav, dx, layout), w,
                                 {"clk": clk + dx[layout["clk"]]})[0]

            Hn[0, i] = (h(1.0) - h(-1.0)) / (2.0 * eps)
            tol[0, i] = 20.0 * np.finfo(float).eps * max(h0, 1.0) / eps + 1e-7
    return Hn, tol


@pytest.mark.parametrize("layout", [TIGHT17, TIGHT20,
                                    NAV15.extended("dw0_p", 3).extended("clk", 2)],
                         ids=["17", "20", "turn-on"])
def test_jacobians_against_finite_differences(layout):
    rng = np.random.default_rng(7)
    for trial in range(3):
        nav = NavState.from_geodetic(0.0, LAT + 0.1 * trial, LON, HEIGHT + 50 * trial,
                                     v_n=rng.normal(0, 10, 3), roll=rng.normal(0, 0.1),
                                     pitch=rng.normal(0, 0.1), yaw=rng.uniform(-3, 3))
        omega = rng.normal(0, 0.2, 3)
        lever = rng.normal(0, 1.0, 3)
        clk = np.array([rng.normal(0, 1e4), rng.normal(0, 100)])
        geo, vis = _satellites(nav)
        for j in vis[:4]:
            pr, rr = _meas(geo, j, lever)
            # the range rate also without its light-time factor (RangeRate.light_time)
            for m in (pr, rr, dataclasses.replace(rr, light_time=False)):
                H = m.jacobian(nav, omega, layout)
                Hn, tol = _fd_jacobian(m, nav, omega, clk, layout)
                assert np.all(np.abs(H - Hn) <= tol), (m.kind, H - Hn, tol)
                z, H2, R = m.linearise(nav, omega, layout, {"clk": clk})
                np.testing.assert_array_equal(H2, H)
                np.testing.assert_allclose(z, m.predict(nav, omega, {"clk": clk})
                                           - m.observed(), rtol=0, atol=1e-9)
                np.testing.assert_array_equal(R, m.covariance())


def test_h_structure_and_independent_models():
    """H rows are -u (position) and -u/k (velocity) and 1 on the clock; predict equals
    pseudorange_model / range_rate_model at the antenna."""
    nav = NavState.from_geodetic(0.0, LAT, LON, HEIGHT, v_n=[12.0, -5.0, 0.3], roll=0.1,
                                 pitch=-0.05, yaw=1.0)
    omega = np.array([0.02, -0.01, 0.3])
    lever = np.array([0.3, -0.2, -1.2])
    geo, vis = _satellites(nav)
    lay = TIGHT17
    clk = np.array([1.0e4, 50.0])
    r_ant = nav.r_e + nav.C_pe @ lever
    v_ant = (nav.v_e + nav.C_pe @ np.cross(omega, lever)
             - np.cross([0, 0, 7.292115e-5], nav.C_pe @ lever))
    pr_model = pseudorange_model(r_ant, clk[0], geo)
    rr_model = range_rate_model(r_ant, v_ant, clk[1], geo)
    for j in vis:
        pr, rr = _meas(geo, j, lever)
        u = (geo.r_sat_e[j] - r_ant) / np.linalg.norm(geo.r_sat_e[j] - r_ant)
        np.testing.assert_allclose(pr.jacobian(nav, omega, lay)[0, lay["dx_e"]], -u, atol=1e-15)
        np.testing.assert_allclose(rr.jacobian(nav, omega, lay)[0, lay["dv_e"]], -u, atol=2e-5)
        assert pr.jacobian(nav, omega, lay)[0, lay["clk"]].tolist() == [1.0, 0.0]
        assert rr.jacobian(nav, omega, lay)[0, lay["clk"]].tolist() == [0.0, 1.0]
        # same formulas, coded twice: float rounding of a 2e7 m range
        assert abs(pr.predict(nav, omega, {"clk": clk})[0] - pr_model[j]) < 1e-7
        assert abs(rr.predict(nav, omega, {"clk": clk})[0] - rr_model[j]) < 1e-9


# --- simulator, least squares, clock initialisation -----------------------------------------


@pytest.fixture(scope="module")
def trajectory():
    return Trajectory.from_segments(LAT, LON, HEIGHT, 0.0, np.radians(30.0),
                                             drive_segments(240.0), vehicle="car")


@pytest.fixture(scope="module")
def short_drive(trajectory):
    return drive_scenario(180.0, INDUSTRIAL, imu_rate_hz=RATE, rng=5,
                                trajectory=trajectory)


def test_simulated_observables_match_the_model(short_drive):
    """Residuals against the models at the true antenna and clock are N(0, sigma^2)."""
    sim, obs = short_drive.sim, short_drive.obs
    geo = signal_geometry(sim.r_ant_e, obs.tow, short_drive.ephemerides, obs.prn)
    z_pr = (obs.pseudorange_m - pseudorange_model(sim.r_ant_e, sim.clock_bias_m, geo)
            ) / obs.sigma_pr_m
    z_rr = (obs.range_rate_mps - range_rate_model(sim.r_ant_e, sim.v_ant_e,
                                                       sim.clock_drift_mps, geo)
            ) / obs.sigma_rr_mps
    for z in (z_pr, z_rr):
        z = z[np.isfinite(z)]
        n = z.size
        assert n > 1000
        assert abs(z.mean()) < 4.0 / np.sqrt(n)  # 4 sigma of the mean
        lo, hi = chi2.ppf([0.0005, 0.9995], n) / n
        assert lo < np.mean(z**2) < hi
    # elevation mask and weighting
    el = sim.elevation
    seen = np.isfinite(obs.pseudorange_m)
    assert np.all(el[seen] >= np.radians(10.0))
    np.testing.assert_array_equal(seen, el >= np.radians(10.0))  # no windows here
    np.testing.assert_allclose(obs.sigma_pr_m[seen], 1.0 / np.sin(el[seen]), rtol=1e-12)
    assert obs.n_visible.min() >= 6


def test_visibility_windows(trajectory):
    w = [VisibilityWindow(20.0, 40.0, 2), VisibilityWindow(50.0, 60.0, (10, 11))]
    ts = drive_scenario(80.0, INDUSTRIAL, imu_rate_hz=RATE, rng=1, trajectory=trajectory,
                              windows=w)
    obs, el = ts.obs, ts.sim.elevation
    for k, tk in enumerate(obs.t):
        seen = np.isfinite(obs.pseudorange_m[k])
        if 20.0 <= tk <= 40.0:
            assert seen.sum() == 2
            visible = el[k] >= np.radians(10.0)
            assert el[k, seen].min() >= np.sort(el[k, visible])[-2]  # the two highest
        elif 50.0 <= tk <= 60.0:
            assert sorted(obs.prn[seen].tolist()) == [10, 11]
        else:
            assert seen.sum() >= 6
    with pytest.raises(ValueError):
        VisibilityWindow(5.0, 5.0, 2)


def test_single_point_solution_is_consistent(short_drive):
    sim, obs = short_drive.sim, short_drive.obs
    sol = single_point(obs, short_drive.ephemerides)
    assert sol.valid_r.all() and sol.valid_v.all()
    n = len(obs)
    for err, cov in ((sol.r_e - sim.r_ant_e, sol.cov_r_e), (sol.v_e - sim.v_ant_e, sol.cov_v_e)):
        nees = np.einsum("ni,nij,nj->n", err, np.linalg.inv(cov), err)
        lo, hi = chi2.ppf([0.0005, 0.9995], 3 * n) / n  # independent epochs (white noise)
        assert lo < nees.mean() < hi
    for err, sig in ((sol.clock_bias_m - sim.clock_bias_m, sol.sigma_clock_bias_m),
                     (sol.clock_drift_mps - sim.clock_drift_mps, sol.sigma_clock_drift_mps)):
        lo, hi = chi2.ppf([0.0005, 0.9995], n) / n
        assert lo < np.mean((err / sig) ** 2) < hi
    assert np.all((sol.pdop > 1.0) & (sol.pdop < 10.0))
    # noise-free observables: exact to the Gauss-Newton tolerance
    geo = signal_geometry(sim.r_ant_e, obs.tow, short_drive.ephemerides, obs.prn)
    exact = dataclasses.replace(
        obs, pseudorange_m=np.where(np.isfinite(obs.pseudorange_m),
                                     pseudorange_model(sim.r_ant_e, sim.clock_bias_m, geo),
                                     np.nan))
    sol0 = single_point(exact, short_drive.ephemerides)
    assert np.abs(sol0.r_e - sim.r_ant_e).max() < 1e-3
    assert np.abs(sol0.clock_bias_m - sim.clock_bias_m).max() < 1e-3


def test_no_solution_with_fewer_than_four(trajectory):
    ts = drive_scenario(60.0, INDUSTRIAL, imu_rate_hz=RATE, rng=2, trajectory=trajectory,
                              windows=[VisibilityWindow(20.0, 30.0, 3)])
    sol = single_point(ts.obs, ts.ephemerides)
    inside = (ts.obs.t >= 20.0) & (ts.obs.t <= 30.0)
    assert not sol.valid_r[inside].any() and sol.valid_r[~inside].all()
    assert np.isnan(sol.r_e[inside]).all()
    meas = point_measurements(sol, ts.sim.lever_arm_p)
    assert len(meas) == 2 * (~inside).sum()
    assert not any(20.0 <= m.t <= 30.0 for m in meas)


def test_initial_clock_linear_error_model(short_drive):
    """The clock from the first epoch: error J dx for an INS error dx (plus the noise)."""
    sim, obs = short_drive.sim, short_drive.obs
    tm = build_measurements(obs, short_drive.ephemerides, sim.r_ant_e,
                                  lever_arm_p=sim.lever_arm_p)
    truth0 = short_drive.scenario.truth0
    lay = TIGHT17
    at_truth = initial_clock(tm.by_epoch[0], truth0, lay)
    dx = lay.pack(dx_e=[3.0, -2.0, 4.0], dv_e=[0.1, 0.05, -0.1], psi_e=[1e-3, -2e-3, 5e-3])
    off = initial_clock(tm.by_epoch[0], inject_error(truth0, dx, lay), lay)
    pred = np.array([at_truth.bias_m, at_truth.drift_mps]) + off.J @ dx
    assert abs(off.bias_m - pred[0]) < 1e-5 and abs(off.drift_mps - pred[1]) < 1e-7
    true_clk = np.array([sim.clock_bias_m[0], sim.clock_drift_mps[0]])
    z = (np.array([at_truth.bias_m, at_truth.drift_mps]) - true_clk) / np.sqrt(at_truth.noise_var)
    assert np.all(np.abs(z) < 4.0)
    assert at_truth.n_pseudorange == at_truth.n_range_rate == obs.n_visible[0]
    # P0 from the linear model: the clock-position cross-covariance is J P
    P = np.diag(np.arange(1.0, lay.dim + 1))
    P0 = clock_covariance(P, off)
    ins = np.r_[tuple(lay[b] for b in NAV15.names)]  # the INS blocks, without the clock
    np.testing.assert_allclose(P0[lay["clk"]][:, ins], off.J[:, ins] @ P[np.ix_(ins, ins)],
                               rtol=1e-12)
    np.linalg.cholesky(P0)


# --- Monte Carlo: >= 6 satellites ----------------------------------------------------------


def _nav_errors(res: ekf.FilterResult, traj) -> tuple[np.ndarray, np.ndarray]:
    """True navigation errors (m, dim) in the result's layout (other blocks zero), and P."""
    truth = traj.states(res.t_epoch)
    sol = res.solution_epoch
    lay = res.layout
    e = np.zeros((len(res.t_epoch), lay.dim))
    e[:, lay["dx_e"]] = sol.r_e - truth.r_e
    e[:, lay["dv_e"]] = sol.v_e - truth.v_e
    # C_est = exp(-[psi x]) C_true  ->  psi = -rotvec(C_est C_true^T)
    e[:, lay["psi_e"]] = -dcm_to_rotvec(sol.C_pe @ np.swapaxes(truth.C_pe, 1, 2))
    return e, res.smoother.P_post


def _start(sc, seed: int) -> NavState:
    cfg = ekf.FilterConfig(INDUSTRIAL, layout=NAV15, initial=INITIAL)
    P0 = ekf.initial_covariance(sc.truth0, cfg)
    nav = np.r_[NAV15["dx_e"], NAV15["dv_e"], NAV15["psi_e"]]
    dx0 = np.zeros(NAV15.dim)
    dx0[nav] = np.linalg.cholesky(P0[np.ix_(nav, nav)]) @ np.random.default_rng(
        10_000 + seed).standard_normal(len(nav))
    return inject_error(sc.truth0, dx0, NAV15)


def _approx_positions(sol: PointSolutions, fallback: np.ndarray) -> np.ndarray:
    r = sol.r_e.copy()
    for k in range(len(r)):
        if not sol.valid_r[k]:
            r[k] = r[k - 1] if k else fallback
    return r


def _both(ts: TightScenario, seed: int, clock: ClockModel = TCXO,
          layout: StateLayout = NAV15):
    """Loosely and tightly coupled on the same observables, the same INS layout
    (tight: plus the clock) and the same initial error."""
    sc, obs, lever = ts.scenario, ts.obs, ts.sim.lever_arm_p
    sol = single_point(obs, ts.ephemerides)
    tm = build_measurements(obs, ts.ephemerides, _approx_positions(sol, ts.sim.r_ant_e[0]),
                                  lever_arm_p=lever)
    nav0 = _start(sc, seed)
    cfg = ekf.FilterConfig(INDUSTRIAL, layout=layout, initial=INITIAL)
    res_l = ekf.ErrorStateEKF(nav0, cfg).run(
        sc.t, sc.dtheta_p, sc.dv_p, point_measurements(sol, lever, start=1),
        store_smoother=True)
    kf = tight_filter(nav0, INDUSTRIAL, tm.by_epoch[0], clock=clock, layout=layout,
                            initial=INITIAL)
    res_t = kf.run(sc.t, sc.dtheta_p, sc.dv_p, tm.flat(1), store_smoother=True)
    return res_l, res_t, tm, kf


#: the Monte Carlo's INS layout: with the turn-on bias states, so that the INS
#: model matches the simulated IMU (turn-on constant plus Gauss-Markov); 15 + 6 + clock
MC_LAYOUT = with_turn_on(NAV15)


@pytest.fixture(scope="module")
def monte_carlo(trajectory):
    """Per run: loosely and tightly coupled on MC_LAYOUT, and tightly coupled with 17
    states (NAV15 + clock) on the same data."""
    runs = []
    for seed in range(N_MC):
        ts = drive_scenario(DUR_MC, INDUSTRIAL, imu_rate_hz=RATE, rng=seed,
                                  trajectory=trajectory)
        res_l, res_t, tm, _ = _both(ts, seed, layout=MC_LAYOUT)
        sc = ts.scenario
        res_17 = tight_filter(_start(sc, seed), INDUSTRIAL, tm.by_epoch[0], layout=NAV15,
                                    initial=INITIAL).run(sc.t, sc.dtheta_p, sc.dv_p, tm.flat(1),
                                                         store_smoother=True)
        runs.append({"ts": ts, "loose": res_l, "tight": res_t, "tight17": res_17, "tm": tm,
                     "err": {k: _nav_errors(r, trajectory) for k, r in
                             (("loose", res_l), ("tight", res_t), ("tight17", res_17))}})
    return runs


@pytest.mark.slow
def test_premise_six_or_more_satellites(monte_carlo):
    assert min(r["ts"].obs.n_visible.min() for r in monte_carlo) >= 6
    assert monte_carlo[0]["tight"].layout.dim == MC_LAYOUT.dim + 2
    assert monte_carlo[0]["tight17"].layout.dim == 17


def _rms(monte_carlo, kind: str) -> float:
    e = np.concatenate([r["err"][kind][0][r[kind].t_epoch >= 20.0][:, r[kind].layout["dx_e"]]
                        for r in monte_carlo])
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


@pytest.mark.slow
def test_tight_at_least_as_accurate_as_loose(monte_carlo):
    """Same pseudoranges, white noise: both weight them optimally, tight also uses the
    clock dynamics, so equality is expected; the tolerance 5 % is ten times the
    observed paired difference (< 0.5 %)."""
    loose = _rms(monte_carlo, "loose")
    for kind in ("tight", "tight17"):
        assert _rms(monte_carlo, kind) <= 1.05 * loose, (kind, _rms(monte_carlo, kind), loose)
    assert 0.3 < _rms(monte_carlo, "tight") < 1.5  # m: 1 m zenith noise, PDOP ~2, 1 Hz + IMU


def _anees(monte_carlo, kind: str, block: str) -> tuple[float, tuple[float, float]]:
    """Average NEES of one block over runs and checkpoints every 30 s (well apart:
    roughly independent), with the 95 % interval chi2(3 m) / m of its m samples."""
    vals = []
    for r in monte_carlo:
        t = r[kind].t_epoch
        s = r[kind].layout[block]
        e, P = r["err"][kind]
        for k in np.flatnonzero(np.isclose(np.mod(t, 30.0), 0.0, atol=1e-6) & (t >= 30.0)):
            vals.append(e[k, s] @ np.linalg.solve(P[k, s, s], e[k, s]))
    m = len(vals)
    return float(np.mean(vals)), (chi2.ppf(0.025, 3 * m) / m, chi2.ppf(0.975, 3 * m) / m)


BLOCKS = {"position": "dx_e", "velocity": "dv_e", "attitude": "psi_e"}


@pytest.mark.slow
def test_nees_consistent(monte_carlo):
    """ANEES of position, velocity and attitude in the 95 % interval chi2(3 m) / m
    ([2.46, 3.59] for m = 12 runs x 6 checkpoints).

    With 17 states (no turn-on states: the IMU's turn-on constants are modelled as
    Gauss-Markov processes that decay) the INS filter itself is optimistic in
    velocity and attitude (ANEES about 3.55 and 3.9, loosely coupled with NAV15
    too); there position must be in the interval, velocity and attitude below
    4.5 (sigmas optimistic by less than 25 %)."""
    for name, block in BLOCKS.items():
        anees, (lo, hi) = _anees(monte_carlo, "tight", block)
        assert lo <= anees <= hi, (name, anees, lo, hi)
    anees, (lo, hi) = _anees(monte_carlo, "tight17", BLOCKS["position"])
    assert lo <= anees <= hi, ("17 states, position", anees, lo, hi)
    for name in ("velocity", "attitude"):
        a17, _ = _anees(monte_carlo, "tight17", BLOCKS[name])
        assert a17 < 4.5, (name, a17)  # optimistic by < 25 % in sigma


@pytest.mark.slow
def test_innovations_consistent(monte_carlo):
    """Mean NIS of each kind in its 95 % interval chi2(n) / n; rejections as the gate
    probability predicts (Poisson, 99.9 %)."""
    for run_kind in ("tight", "tight17"):
        for kind in ("pseudorange", "range_rate"):
            nis = np.concatenate([r[run_kind].innovations[kind].nis for r in monte_carlo])
            n = nis.size
            lo, hi = chi2.ppf([0.025, 0.975], n) / n
            assert lo <= nis.mean() <= hi, (run_kind, kind, nis.mean(), lo, hi)
            rejected = sum(r[run_kind].n_rejected(kind) for r in monte_carlo)
            assert rejected <= poisson.ppf(0.999, (1 - TIGHT_GATES[kind]) * n)


# --- two satellites for 60 s ----------------------------------------------------------------


TWO = (100.0, 160.0)


@pytest.fixture(scope="module")
def two_satellites(trajectory):
    """PRNs 10 and 11 (40 and 33 deg elevation, 110 deg apart in azimuth) for 60 s;
    an OCXO, whose bias coasts, so that each satellite constrains one direction."""
    runs = []
    for seed in range(3):
        ts = drive_scenario(220.0, INDUSTRIAL, imu_rate_hz=RATE, rng=100 + seed,
                                  trajectory=trajectory, clock=OCXO,
                                  windows=[VisibilityWindow(*TWO, (10, 11))])
        res_l, res_t, _, _ = _both(ts, 100 + seed, OCXO)
        runs.append((ts, res_l, res_t))
    return runs


@pytest.mark.slow
def test_two_satellites(two_satellites, trajectory):
    sq = {"loose": [], "tight": []}
    for ts, res_l, res_t in two_satellites:
        inside = (ts.obs.t >= TWO[0]) & (ts.obs.t <= TWO[1])
        assert (ts.obs.n_visible[inside] == 2).all()
        assert (ts.obs.n_visible[~inside] >= 6).all()
        for kind, res in (("loose", res_l), ("tight", res_t)):
            e, P = _nav_errors(res, trajectory)
            pos = res.layout["dx_e"]
            w = (res.t_epoch >= TWO[0]) & (res.t_epoch <= TWO[1])
            sq[kind].append(np.sum(e[w][:, pos] ** 2, axis=1))
            if kind == "tight":  # each ECEF axis inside its 3 sigma at every epoch
                sig = np.sqrt(np.diagonal(P[w][:, pos, pos], axis1=1, axis2=2))
                assert np.all(np.abs(e[w][:, pos]) <= 3.0 * sig)
        assert len(res_t.innovations["pseudorange"].t) > 0
    rms = {k: float(np.sqrt(np.mean(np.concatenate(v)))) for k, v in sq.items()}
    assert rms["loose"] >= 3.0 * rms["tight"], rms


# --- 18-state layout, gating, bad input -----------------------------------------------------


def test_twenty_states_with_gravity(short_drive, trajectory):
    ts = short_drive
    sc = ts.scenario
    sol = single_point(ts.obs, ts.ephemerides)
    tm = build_measurements(ts.obs, ts.ephemerides, sol.r_e, lever_arm_p=ts.sim.lever_arm_p)
    nav0 = _start(sc, 5)
    grav = GravitySpec.from_mgal(10.0, corr_time_s=3000.0)
    kf = tight_filter(nav0, INDUSTRIAL, tm.by_epoch[0], layout=GRAV18,
                            gravity=grav, initial=INITIAL)
    assert kf.layout.dim == 20 and kf.layout.names[-1] == "clk"
    res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, tm.flat(1))
    kf17 = tight_filter(nav0, INDUSTRIAL, tm.by_epoch[0], layout=NAV15, initial=INITIAL)
    res17 = kf17.run(sc.t, sc.dtheta_p, sc.dv_p, tm.flat(1))
    rms = []
    for r in (res, res17):
        e = r.solution_epoch.r_e - trajectory.states(r.t_epoch).r_e
        rms.append(np.sqrt(np.mean(np.sum(e[r.t_epoch >= 20] ** 2, axis=1))))
    assert rms[0] < 1.5 and abs(rms[0] - rms[1]) < 0.1 * rms[1]


def test_open_loop_agrees_with_closed_loop(trajectory):
    """Tactical IMU, 60 s: the free solution stays linear, so both modes must agree
    (position to 5 %, clock to 0.1 m). Open loop never corrects the nominal clock: its
    estimate is the nominal minus the error in x, as closed loop's."""
    from insgnss.imu import TACTICAL

    ts = drive_scenario(60.0, TACTICAL, imu_rate_hz=RATE, rng=3, trajectory=trajectory)
    sc = ts.scenario
    sol = single_point(ts.obs, ts.ephemerides)
    tm = build_measurements(ts.obs, ts.ephemerides, sol.r_e, lever_arm_p=ts.sim.lever_arm_p)
    out = {}
    for closed in (True, False):
        kf = tight_filter(sc.truth0, TACTICAL, tm.by_epoch[0], closed_loop=closed)
        res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, tm.flat(1))
        e = res.solution_epoch.r_e - trajectory.states(res.t_epoch).r_e
        clk = kf.aux_nominal["clk"] - kf.x[kf.layout["clk"]]  # nominal minus error estimate
        out[closed] = (np.sqrt(np.mean(np.sum(e**2, axis=1))), clk, res.n_rejected())
    assert out[False][2] <= 2 and abs(out[False][0] - out[True][0]) < 0.05 * out[True][0]
    np.testing.assert_allclose(out[False][1], out[True][1], atol=0.1)


@pytest.mark.slow
def test_gate_rejects_a_faulty_satellite(monte_carlo):
    run = monte_carlo[0]
    ts = run["ts"]
    obs = ts.obs
    j = int(np.flatnonzero(np.isfinite(obs.pseudorange_m).all(axis=0))[0])  # seen throughout
    bad = (obs.t >= 60.0) & (obs.t < 90.0)
    pr = obs.pseudorange_m.copy()
    pr[bad, j] += 100.0
    faulty = dataclasses.replace(obs, pseudorange_m=pr)
    sol = single_point(obs, ts.ephemerides)
    tm = build_measurements(faulty, ts.ephemerides, sol.r_e, lever_arm_p=ts.sim.lever_arm_p)
    sc = ts.scenario
    kf = tight_filter(_start(sc, 0), INDUSTRIAL, tm.by_epoch[0], layout=NAV15,
                            initial=INITIAL)
    res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, tm.flat(1))
    rec = res.innovations["pseudorange"]
    prn = np.array([m.prn for m in tm.flat(1) if m.kind == "pseudorange"])
    t_pr = np.array([m.t for m in tm.flat(1) if m.kind == "pseudorange"])
    order = np.argsort(t_pr, kind="stable")  # the filter applies them in time order
    np.testing.assert_allclose(rec.t, t_pr[order])
    prn = prn[order]
    hit = (prn == obs.prn[j]) & (rec.t >= 60.0) & (rec.t < 90.0)
    assert hit.sum() == bad.sum() and not rec.accepted[hit].any()  # all 30 rejected
    assert rec.nis[hit].min() > 100.0  # (100 m)^2 / S with S of a few m^2
    others = ~hit
    assert (~rec.accepted[others]).sum() <= 1  # the rest kept (0.9999 gate)
    e = res.solution_epoch.r_e - ts.scenario.trajectory.states(res.t_epoch).r_e
    w = (res.t_epoch >= 60.0) & (res.t_epoch < 90.0)
    assert np.linalg.norm(e[w], axis=1).max() < 3.0


def test_bad_input(short_drive):
    ts = short_drive
    obs, ephs = ts.obs, ts.ephemerides
    # a satellite without an ephemeris: a clear error, or an explicit counted skip
    no_eph = [e for e in nominal_constellation(2300, 345600.0) if e.prn != int(obs.prn[0])]
    with pytest.raises(ValueError, match=f"PRN.*{int(obs.prn[0])}.*no ephemeris"):
        build_measurements(obs, no_eph, ts.sim.r_ant_e)
    with pytest.raises(ValueError, match="no ephemeris"):
        single_point(obs, no_eph)
    tm = build_measurements(obs, no_eph, ts.sim.r_ant_e, on_missing_ephemeris="skip")
    n_col = int(np.isfinite(obs.pseudorange_m[:, 0]).sum() * 2)
    assert tm.n_no_ephemeris == n_col and tm.prns_without_ephemeris == (int(obs.prn[0]),)
    full = build_measurements(obs, ephs, ts.sim.r_ant_e)
    assert full.n_measurements - tm.n_measurements == n_col
    # non-finite pseudoranges: NaN is "not tracked" (skipped, counted); inf is refused
    pr = obs.pseudorange_m.copy()
    j = int(np.flatnonzero(np.isfinite(pr[5]))[0])
    pr[5, j] = np.nan
    tm_nan = build_measurements(dataclasses.replace(obs, pseudorange_m=pr), ephs,
                                      ts.sim.r_ant_e)
    assert tm_nan.n_missing == full.n_missing + 1
    assert tm_nan.n_measurements == full.n_measurements - 1
    pr[5, j] = np.inf
    with pytest.raises(ValueError, match="pseudorange_m.*inf"):
        dataclasses.replace(obs, pseudorange_m=pr)
    m = full.by_epoch[1][0]
    with pytest.raises(ValueError, match="rho_m.*finite"):
        Pseudorange(1.0, prn=3, rho_m=np.nan, r_sat_e=m.r_sat_e)
    with pytest.raises(ValueError, match="sigma_m"):
        Pseudorange(1.0, prn=3, rho_m=2e7, sigma_m=0.0, r_sat_e=m.r_sat_e)
    with pytest.raises(ValueError, match="rate_mps.*finite"):
        RangeRate(1.0, prn=3, rate_mps=np.inf, r_sat_e=m.r_sat_e)
    sig = obs.sigma_pr_m.copy()
    sig[3, int(np.flatnonzero(np.isfinite(obs.pseudorange_m[3]))[0])] = -1.0
    with pytest.raises(ValueError, match="sigma_pr_m"):
        dataclasses.replace(obs, sigma_pr_m=sig)
    # the clock is needed, and a layout with the clock block
    nav = ts.scenario.truth0
    with pytest.raises(ValueError, match="nominal receiver clock"):
        m.predict(nav, np.zeros(3))
    with pytest.raises(ValueError, match="clk"):
        m.jacobian(nav, np.zeros(3), NAV15)
    # an epoch outside the IMU span: the filter refuses it
    sc = ts.scenario
    kf = tight_filter(nav, INDUSTRIAL, full.by_epoch[0], initial=INITIAL)
    late = dataclasses.replace(full.by_epoch[1][0], t=float(sc.t[-1]) + 1.0)
    with pytest.raises(ValueError, match="inside the IMU span"):
        kf.run(sc.t, sc.dtheta_p, sc.dv_p, [late])
    with pytest.raises(ValueError, match="Pseudorange"):
        initial_clock([], nav, TIGHT17)
    with pytest.raises(ValueError, match="r_approx_e"):
        build_measurements(obs, ephs, np.zeros((2, 3)))


# --- the example -----------------------------------------------------------------------------


@pytest.mark.slow
def test_example_runs_and_tight_wins_with_few_satellites():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    try:
        import tightly_coupled
    finally:
        sys.path.pop(0)
    out = tightly_coupled.main(seed=1, verbose=False)
    assert out["n_visible_two"] == (2, 2) and out["n_visible_three"] == (3, 3)
    assert out["ls_epochs"] == out["epochs"] - 2 * 61  # no fix with < 4 satellites
    for key in ("two_sats", "three_sats"):
        assert out["tight"][key]["rms"] < out["loose"][key]["rms"]
    assert out["tight"]["overall"]["rms"] <= 1.05 * out["loose"]["overall"]["rms"]
    assert out["files"] == []


# --- real observations: GEONET station 0759 with a simulated IMU at rest -----------------------


REAL_IMU_RATE_HZ = 10.0


@pytest.fixture(scope="module")
def real_tight():
    """One hour of real pseudoranges of 0759 (Klobuchar + Saastamoinen, 10 deg mask) and
    range rates from its L1 phase (the file holds no Doppler), with exact IMU increments of a
    tactical IMU at rest at the station plus its errors; clock from the single-point solution."""
    st = load_geonet("0759")
    o = st.obs
    corr = dict(ionosphere="klobuchar", klobuchar=st.klobuchar, troposphere="saastamoinen")
    t_rel = o.t_gps - o.t_gps[0]
    raw = from_rinex(o, sigma_pr_m=0.5, sigma_rr_mps=0.02, range_rate="phase", t=t_rel)
    sol = single_point(raw, st.ephemerides, elevation_mask_deg=10.0, weighting="elevation",
                       **corr)
    # the filter weights each pseudorange as the single-point solution did (0.5 m at the
    # zenith, sqrt((1 + 1/sin^2 E) / 2) below), and takes those above the mask only
    obs = dataclasses.replace(
        raw, pseudorange_m=np.where(sol.used, raw.pseudorange_m, np.nan),
        sigma_pr_m=np.where(sol.used, sol.sigma_pr_m, np.nan),
    ).with_gps_time(sol.clock_bias_m)
    tm = build_measurements(obs, st.ephemerides, sol.r_e, elevation_mask_deg=10.0, **corr)
    geo = ecef_to_geodetic(st.reference_r_e)
    C = C_ne(geo.lat, geo.lon)
    traj = Trajectory.stationary(geo.lat, geo.lon, geo.h, float(t_rel[-1]) + 1.0,
                                 yaw=np.radians(30.0))
    t_imu = np.arange(0.0, t_rel[-1] + 1.0 / REAL_IMU_RATE_HZ + 1e-9, 1.0 / REAL_IMU_RATE_HZ)
    inc = imu_increments(traj, t_imu)
    imu = corrupt_imu(inc.dtheta, inc.dv, t_imu, TACTICAL, rng=1)
    # start at the first single-point fix, levelled to 0.014 deg, heading 1 deg off
    dx = NAV15.pack(dx_e=sol.r_e[0] - st.reference_r_e, psi_e=C @ np.radians([0.014, -0.014,
                                                                                1.0]))
    nav0 = inject_error(traj.state(0.0), dx, NAV15)
    drift0 = (sol.clock_bias_m[1] - sol.clock_bias_m[0]) / (t_rel[1] - t_rel[0])
    kf = tight_filter(nav0, TACTICAL, [], clock=TCXO, layout=NAV15,
                      initial=ekf.InitialSigmas(position_m=2.0, velocity_mps=0.05,
                                                tilt_rad=np.radians(0.02),
                                                yaw_rad=np.radians(2.0)),
                      clock_init=(float(sol.clock_bias_m[0]), float(drift0), 2.0, 0.5))
    res = kf.run(t_imu[1:], imu.dtheta_p, imu.dv_p, tm.flat(1), record_interval_s=0.0)
    nav = res.solution_epoch
    at = np.flatnonzero(np.isin(nav.t, t_rel))  # the records at measurement epochs
    assert at.size == len(t_rel) - 1
    k = np.searchsorted(t_rel, nav.t[at])
    err = (nav.r_e[at] - traj.states(nav.t[at]).r_e) @ C
    spp_err = (sol.r_e[k] - st.reference_r_e) @ C
    return {"res": res, "at": at, "t": nav.t[at], "err": err, "spp_err": spp_err,
            "v_e": nav.v_e[at], "sol": sol, "k": k, "tm": tm, "obs": obs}


def test_tight_on_real_observations_beats_single_point(real_tight):
    r = real_tight
    after = r["t"] >= 300.0
    assert after.sum() >= 100
    rms = float(np.sqrt(np.mean(np.sum(r["err"][after] ** 2, axis=1))))
    rms_spp = float(np.sqrt(np.mean(np.sum(r["spp_err"][after] ** 2, axis=1))))
    # issue 13: 3-D RMS after the first 5 min at most the single-point one
    # (measured 0.815 m against 0.876 m)
    assert rms <= rms_spp
    # within the filter's own 3-sigma bounds, every axis at every epoch after 5 min
    # (largest |error| / sigma measured: 0.97 north, 1.72 east, 2.25 down)
    sig = r["res"].sigma_ned[r["at"]][after, :3]
    assert np.all(np.abs(r["err"][after]) <= 3.0 * sig)
    # velocity from the phase-derived range rates: the IMU is at rest (measured 1.5 cm/s)
    v_rms = float(np.sqrt(np.mean(np.sum(r["v_e"][after] ** 2, axis=1))))
    assert v_rms < 0.05
    assert r["res"].n_rejected("pseudorange") == 0 and r["res"].n_rejected("range_rate") == 0


def test_tight_clock_drift_is_smooth_on_real_data(real_tight):
    r = real_tight
    clk = r["res"].aux["clk"][r["at"]]
    t = r["t"]
    d = clk[:, 1]
    dd = np.diff(d)
    T = np.diff(t)
    # the drift is about 418 m/s (1.4 ppm); its 30 s increments stay far inside the
    # TCXO model's sqrt(Sg T) = 1.03 m/s (measured: 0.028 m/s RMS, 0.060 m/s at most)
    assert 400.0 < np.median(d) < 440.0
    bound = np.sqrt(TCXO.Sg * T)
    assert np.all(np.abs(dd) <= 3.0 * bound)
    assert np.sqrt(np.mean(dd**2)) < 0.1 * np.sqrt(TCXO.Sg * 30.0)
    # and the bias follows the single-point clock it was started from (measured 0.39 m RMS,
    # the single-point clock's own noise)
    b_spp = r["sol"].clock_bias_m[r["k"]]
    assert np.sqrt(np.mean((clk[:, 0] - b_spp) ** 2)) < 2.0


def test_tight_measurement_options_and_messages(real_tight):
    r = real_tight
    st = load_geonet("0759")
    obs, sol = r["obs"], r["sol"]
    corr = dict(ionosphere="klobuchar", klobuchar=st.klobuchar, troposphere="saastamoinen")
    # the delays in each Pseudorange are those single_point uses (spp.pseudorange_corrections)
    geo = signal_geometry(sol.r_e, obs.tow, st.ephemerides, obs.prn, elevation_mask_deg=10.0)
    iono, tropo = pseudorange_corrections(sol.r_e, geo, **corr)
    prs = [m for m in r["tm"].by_epoch[7] if isinstance(m, Pseudorange)]
    assert len(prs) >= 6
    for m in prs:
        j = int(np.flatnonzero(obs.prn == m.prn)[0])
        assert m.corrections_m == pytest.approx(iono[7, j] + tropo[7, j], abs=1e-9)
        assert 2.0 < m.corrections_m < 40.0  # 2.3 m of zenith troposphere and more, plus iono
    # receiver time tags are refused with the remedy
    tags = from_rinex(st.obs)
    with pytest.raises(ValueError, match="with_gps_time"):
        build_measurements(tags, st.ephemerides, sol.r_e)
    # iono-free: no T_GD, sigma 2.98 times; refused without L2 or with apply_tgd=True
    tm_if = build_measurements(obs, st.ephemerides, sol.r_e, ionosphere="iono-free",
                               troposphere="saastamoinen", elevation_mask_deg=10.0)
    m_if = [m for m in tm_if.by_epoch[7] if isinstance(m, Pseudorange)][0]
    j = int(np.flatnonzero(obs.prn == m_if.prn)[0])
    assert m_if.sigma_m == pytest.approx(2.978 * obs.sigma_pr_m[7, j], rel=1e-3)
    assert m_if.corrections_m == pytest.approx(tropo[7, j], abs=1e-9)
    with pytest.raises(ValueError, match="apply_tgd"):
        build_measurements(obs, st.ephemerides, sol.r_e, ionosphere="iono-free", apply_tgd=True)
    # the humidity of the troposphere model reaches the corrections as in single_point
    tm_wet = build_measurements(obs, st.ephemerides, sol.r_e, troposphere="saastamoinen",
                                elevation_mask_deg=10.0, relative_humidity=0.7)
    _, tropo_wet = pseudorange_corrections(sol.r_e, geo, troposphere="saastamoinen",
                                           relative_humidity=0.7)
    m_wet = [m for m in tm_wet.by_epoch[7] if isinstance(m, Pseudorange)][0]
    j = int(np.flatnonzero(obs.prn == m_wet.prn)[0])
    assert m_wet.corrections_m == pytest.approx(tropo_wet[7, j], abs=1e-9)
    assert tropo_wet[7, j] > tropo[7, j]  # more water vapour, more wet delay
    with pytest.raises(ValueError, match="klobuchar"):
        build_measurements(obs, st.ephemerides, sol.r_e, ionosphere="klobuchar")
    # the message of a pseudorange without the nominal clock: well formed, and it tells
    # filter users to build the filter with the clock block (not to pass `aux` by hand)
    nav = NavState.from_geodetic(0.0, 0.6, 2.4, 70.0)
    with pytest.raises(ValueError) as info:
        prs[0].predict(nav, np.zeros(3))
    msg = str(info.value)
    assert "tight_filter" in msg and "aux_model" in msg
    assert "np.array([bias_m, drift_mps])}" in msg and "}}" not in msg
    assert msg.count("{") == msg.count("}") and msg.count("[") == msg.count("]")
    # a known clock: first_epoch may be empty, the clock block of P0 is the given sigmas
    kf = tight_filter(nav, TACTICAL, [], clock=TCXO, layout=NAV15,
                      clock_init=(1000.0, 400.0, 3.0, 0.25))
    np.testing.assert_array_equal(kf.aux_nominal["clk"], [1000.0, 400.0])
    sl = kf.config.state_layout["clk"]
    np.testing.assert_allclose(kf.P[sl, sl], np.diag([9.0, 0.0625]))
    assert np.all(kf.P[sl, :sl.start] == 0.0)
    with pytest.raises(ValueError, match="clock_init"):
        tight_filter(nav, TACTICAL, [], clock_init=(0.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="clock_init"):
        tight_filter(nav, TACTICAL, [])


def test_the_range_rate_light_time_factor_is_an_option():
    """Without the light-time factor the range rate changes by u.(v_sat - v_ant) (1 - 1/k),
    k = 1 + u.q / c: between 0 and |v| |u.q| / c (under 1.3e-5 of the rate, 1 cm/s at
    800 m/s), as the closed form computed here says; build_measurements passes it on."""
    nav = NavState.from_geodetic(0.0, LAT, LON, HEIGHT, v_n=[12.0, -5.0, 0.3])
    omega = np.zeros(3)
    geo, vis = _satellites(nav)
    for j in vis:
        _, rr = _meas(geo, j, np.zeros(3))
        off = dataclasses.replace(rr, light_time=False)
        clk = {"clk": np.zeros(2)}
        a, b = rr.predict(nav, omega, clk)[0], off.predict(nav, omega, clk)[0]
        los = geo.r_sat_e[j] - nav.r_e
        u = los / np.linalg.norm(los)
        q = geo.v_sat_e[j] + np.cross([0.0, 0.0, OMEGA_E_DOT_GPS], geo.r_sat_e[j])
        k = 1.0 + u @ q / C_LIGHT
        f = 1.0 + rr.sat_drift_mps / C_LIGHT
        uw = u @ (geo.v_sat_e[j] - nav.v_e)
        assert b - a == pytest.approx(f * uw * (1.0 - 1.0 / k), abs=1e-9)
        assert abs(b - a) < 0.015
    with pytest.raises(TypeError, match="`light_time`"):
        dataclasses.replace(rr, light_time="no")


def test_filter_config_refuses_a_clock_block_without_its_model():
    """Issue 13: a layout with the clock block and no clock model is refused with the remedy."""
    with pytest.raises(ValueError, match=r"block 'clk'.*ClockModel\.aux_model.*tight_filter"):
        ekf.FilterConfig(TACTICAL, layout=TIGHT17)
    cfg = ekf.FilterConfig(TACTICAL, layout=TIGHT17,
                           aux=(TCXO.aux_model(1000.0, 400.0, 3.0, 0.25),))
    assert cfg.state_layout["clk"] == slice(15, 17)
    with pytest.raises(ValueError, match="one AuxModel per block"):
        ekf.FilterConfig(TACTICAL, layout=TIGHT17,
                         aux=(TCXO.aux_model(0.0, 0.0, 1.0, 1.0),) * 2)
