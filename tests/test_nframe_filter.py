"""The n-frame filter (FilterConfig(frame="n")) against the e-frame filter.

- Every measurement kind, one h(x): an update of the n-frame filter equals the
  e-frame filter's update mapped through ``T`` (``x_e = T x_n``, ``P_e = T P_n T^T``),
  exactly in exact arithmetic (``H_n = H_e T``); the tolerance is float rounding.
- The 20-minute drive with outages: positions within 5 % of the filter sigma,
  the covariances through ``T`` within 5 %, the smoother too (slow).
- Monte Carlo NEES of the n-frame filter inside its chi-square interval (slow).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from _mc import DURATION, INITIAL, LEVER, OUTAGE, SIG_R, SIG_V, trajectory_and_exact
from insgnss import earth, ekf
from insgnss import errors_n as EN
from insgnss.attitude import dcm_to_rotvec
from insgnss.errors import NAV15, StateLayout
from insgnss.gnss.tight import TCXO, Pseudorange, RangeRate
from insgnss.imu import TACTICAL
from insgnss.measurements import (
    BodyVelocity,
    GnssHorizontalVelocity,
    GnssPosition,
    GnssVelocity,
    Heading,
    KnownPoint,
    NonHolonomic,
    Odometer,
    ZeroAngularRate,
    ZeroVelocity,
)
from insgnss.sim.gnss import simulate_gnss
from insgnss.sim.imu_errors import corrupt_imu
from insgnss.sim.scenarios import car_drive, fix_measurements
from insgnss.smoother import smooth
from insgnss.strapdown import NavState
from insgnss.strapdown_n import NavStateN

NAV0 = NavState.from_geodetic(5.0, 0.85, 0.15, 420.0, v_n=[12.0, -7.0, 0.4], roll=0.05,
                              pitch=-0.03, yaw=2.4)
LEV = np.array([0.8, -0.3, -1.1])
_S = NavStateN.from_e(NAV0)
_R_SAT = NAV0.r_e * 4.2 + np.array([3e6, -2e6, 1e6])
_V_SAT = np.array([1500.0, -2200.0, 800.0])


def _measurements():
    n = NAV0
    yaw = float(n.euler[2])
    speed = float(np.linalg.norm(n.v_e))
    rng_ = float(np.linalg.norm(_R_SAT - n.r_e))
    return [
        GnssPosition(n.t, n.r_e + [1.0, -2.0, 0.5], [1.0, 1.5, 2.0], lever_arm_p=LEV),
        KnownPoint(n.t, n.r_e + [0.3, 0.1, -0.2], 0.05, lever_arm_p=LEV),
        GnssVelocity(n.t, n.v_e + [0.1, -0.05, 0.02], 0.03, lever_arm_p=LEV),
        GnssHorizontalVelocity(n.t, n.v_n[:2] + [0.1, -0.1], 0.03, lever_arm_p=LEV),
        ZeroVelocity(n.t, sigma_mps=0.3),
        ZeroAngularRate(n.t, sigma_radps=1e-5),
        Heading(n.t, yaw + 0.01, 0.01),
        NonHolonomic(n.t, sigma_mps=[0.1, 0.1], lever_arm_p=LEV),
        Odometer(n.t, speed + 0.2, 0.05, lever_arm_p=LEV, block=None),
        BodyVelocity(n.t, speed + 0.2, [0.05, 0.1, 0.1], lever_arm_p=LEV, block=None),
        Odometer(n.t, speed + 0.2, 0.05, lever_arm_p=LEV),
        Pseudorange(n.t, prn=3, rho_m=rng_ + 25.0, sigma_m=2.0, r_sat_e=_R_SAT,
                    sat_clock_m=0.0, lever_arm_p=LEV),
        RangeRate(n.t, prn=3, rate_mps=-300.0, sigma_mps=0.1, r_sat_e=_R_SAT, v_sat_e=_V_SAT,
                  lever_arm_p=LEV),
    ]


def _config(m, frame):
    layout: StateLayout = NAV15.extended("odo_scale", 1).extended("clk", 2)
    aux = (ekf.odometer_scale_model(0.02),
           TCXO.aux_model(10.0, 0.5, 30.0, 1.0))
    return ekf.FilterConfig(TACTICAL, layout=layout, aux=aux, frame=frame,
                            gates={m.kind: 1.0})


@pytest.mark.parametrize("m", _measurements(), ids=lambda m: m.kind)
def test_every_measurement_updates_both_frames_alike(m):
    cfg_n = _config(m, "n")
    lay_n = cfg_n.state_layout
    rng = np.random.default_rng(7)
    # a correlated prior with the sigmas of a running filter
    s = np.concatenate([[2.0] * 3, [0.1] * 3, [1e-3] * 3, [1e-3] * 3, [1e-5] * 3, [0.02],
                        [30.0, 1.0]])
    A = rng.normal(size=(lay_n.dim, lay_n.dim))
    corr = A @ A.T + lay_n.dim * np.eye(lay_n.dim)
    d = 1.0 / np.sqrt(np.diag(corr))
    P_n = s[:, None] * (d[:, None] * corr * d[None, :]) * s[None, :]
    T = EN.e_from_n(lay_n, _S.lat, _S.lon, _S.h, _S.v_n)
    P_e = T @ P_n @ T.T
    P_e = 0.5 * (P_e + P_e.T)
    kf_n = ekf.ErrorStateEKF(NAV0, cfg_n, P_n)
    kf_e = ekf.ErrorStateEKF(NAV0, _config(m, "e"), P_e)
    up_n = kf_n.update(m, feedback=False)
    up_e = kf_e.update(m, feedback=False)
    assert up_n.accepted and up_e.accepted
    # the same innovation and S (one h(x)); the posterior through T
    np.testing.assert_allclose(up_n.nu, up_e.nu, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(up_n.S, up_e.S, rtol=1e-9)
    sig = np.sqrt(np.diag(kf_e.P))
    assert np.all(np.abs(T @ kf_n.x - kf_e.x) <= 1e-9 * sig)
    Pm = T @ kf_n.P @ T.T
    assert np.all(np.abs(Pm - kf_e.P) <= 1e-9 * np.outer(sig, sig))
    # and the update did something (ZARU at the initial rate has a zero innovation)
    s0 = np.sqrt(np.diag(P_e))
    assert (np.abs(kf_e.P - P_e) / np.outer(s0, s0)).max() > 1e-3


def test_frame_option_and_layouts():
    cfg = ekf.FilterConfig(TACTICAL, frame="n")
    assert cfg.state_layout == EN.NAV21_N or cfg.state_layout == EN.NAV15_N
    assert ekf.FilterConfig(TACTICAL, layout=NAV15, frame="n").state_layout == EN.NAV15_N
    with pytest.raises(ValueError, match="frame"):
        ekf.FilterConfig(TACTICAL, frame="ned")
    with pytest.raises(ValueError, match="e-frame layout"):
        ekf.FilterConfig(TACTICAL, layout=EN.NAV15_N)
    # initial covariance: phi_n holds the tilt and yaw sigmas in NED directly
    kf = ekf.ErrorStateEKF(NAV0, ekf.FilterConfig(TACTICAL, layout=NAV15, frame="n"))
    s = ekf.InitialSigmas()
    np.testing.assert_allclose(np.sqrt(np.diag(kf.P))[6:9], [s.tilt_rad, s.tilt_rad,
                                                            s.yaw_rad])


def test_heading_reset_in_n_matches_e():
    P = None
    out = {}
    for frame in "en":
        kf = ekf.ErrorStateEKF(NAV0, ekf.FilterConfig(TACTICAL, layout=NAV15, frame=frame), P)
        kf.reset_heading(1.0, 0.02)
        out[frame] = kf
    g = out["n"].nav
    T = EN.e_from_n(EN.NAV15_N, *earth.ecef_to_geodetic(g.r_e), g.v_n)
    Pm = T @ out["n"].P @ T.T
    sig = np.sqrt(np.diag(out["e"].P))
    # the reset's own neglect (the frame turn by the position error, 1.6e-7 rad/m)
    # is the only difference between the two: 5 m * 1.6e-7 rad/m against 0.02 rad
    np.testing.assert_allclose(np.sqrt(np.diag(Pm)), sig, rtol=1e-3)
    np.testing.assert_allclose(out["n"].nav.C_pe, out["e"].nav.C_pe, rtol=0, atol=1e-15)


# --- the 20-minute drive ------------------------------------------------------------

OUTAGES = [(300.0, 360.0), (700.0, 790.0)]


@pytest.fixture(scope="module")
def drive():
    sc = car_drive(1200.0, TACTICAL, imu_rate_hz=50.0, outages=OUTAGES, rng=1)
    out = {}
    for frame in "en":
        kf = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL, frame=frame))
        out[frame] = kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, outages=OUTAGES,
                            store_smoother=True)
    return sc, out


def _T_at(sol, k, lay):
    g = earth.ecef_to_geodetic(sol.r_e[k])
    return EN.e_from_n(lay, float(g.lat), float(g.lon), float(g.h), sol.v_n[k])


@pytest.mark.slow
def test_e_and_n_filters_agree_on_the_drive(drive):
    """Positions within 5 % of the sigma throughout; covariances through T within 5 %.

    The two filters linearise the same nonlinear system in two coordinate systems
    of the error; they differ by the second-order terms each drops (``|x|^2``
    relative) and by the discretisation (second order in the sub-step), far below
    5 % of the sigma here (measured: 2e-6 of it).
    """
    sc, out = drive
    e, n = out["e"], out["n"]
    np.testing.assert_array_equal(e.t_epoch, n.t_epoch)
    # every output sample (IMU rate) and every record
    d_nav = np.abs(np.einsum("kji,kj->ki", e.nav.C_ne, n.nav.r_e - e.nav.r_e))
    sig_nav = np.interp(e.nav.t, e.t_epoch, e.sigma_ned[:, :3].min(axis=1))
    assert np.all(d_nav.max(axis=1) <= 0.05 * sig_nav)
    d = np.abs(np.einsum("kji,kj->ki", e.solution_epoch.C_ne,
                         n.solution_epoch.r_e - e.solution_epoch.r_e))
    assert np.all(d <= 0.05 * e.sigma_ned[:, :3])
    assert np.all(np.abs(n.sigma_ned / e.sigma_ned - 1.0) <= 0.05)
    lay = n.layout
    for k in range(0, len(e.t_epoch), 10):
        T = _T_at(n.solution_epoch, k, lay)
        Pm = T @ n.smoother.P_post[k] @ T.T
        Pe = e.smoother.P_post[k]
        se, sm = np.sqrt(np.diag(Pe)), np.sqrt(np.diag(Pm))
        assert np.all(np.abs(sm / se - 1.0) <= 0.05), k
        # correlation coefficients within 0.05
        assert np.abs(Pm / np.outer(sm, sm) - Pe / np.outer(se, se)).max() <= 0.05, k


@pytest.mark.slow
def test_smoother_works_in_both_frames(drive):
    sc, out = drive
    sm = {f: smooth(r) for f, r in out.items()}
    e, n = sm["e"], sm["n"]
    d = np.abs(np.einsum("kji,kj->ki", e.solution.C_ne, n.solution.r_e - e.solution.r_e))
    lay = out["e"].layout
    sig_e = np.sqrt(np.einsum("kji,kjl,kli->ki", e.solution.C_ne,
                              e.P[:, lay["dx_e"], lay["dx_e"]], e.solution.C_ne))
    assert np.all(d <= 0.05 * sig_e)
    np.testing.assert_allclose(n.sigma[:, :3] / sig_e, 1.0, atol=0.05)
    # and smoothing helps in the outages: the smoothed error is below the filtered one
    truth = sc.truth(e.t)
    inside = (e.t > 700.0) & (e.t < 790.0)
    err_f = np.linalg.norm(out["n"].solution_epoch.r_e - truth.r_e, axis=1)[inside]
    err_s = np.linalg.norm(n.solution.r_e - truth.r_e, axis=1)[inside]
    assert err_s.max() < 0.5 * err_f.max()


# --- Monte Carlo NEES of the n-frame filter ---------------------------------------------

N_RUNS = 8


def _one_run_n(seed):
    traj, t_imu, exact = trajectory_and_exact()
    rng = np.random.default_rng(seed)
    meas_imu = corrupt_imu(exact.dtheta, exact.dv, t_imu, TACTICAL, rng)
    gnss = simulate_gnss(traj, np.arange(1.0, DURATION + 1e-9, 1.0), lever_arm_p=LEVER,
                         sigma_r_n=SIG_R, sigma_v_n=SIG_V, rng=rng, outages=[OUTAGE])
    cfg = ekf.FilterConfig(TACTICAL, initial=INITIAL, layout=NAV15, frame="n")
    truth0 = NavStateN.from_e(traj.state(0.0))
    lay = cfg.state_layout
    P0 = ekf.initial_covariance(traj.state(0.0), cfg)
    draw = np.linalg.cholesky(P0) @ rng.standard_normal(lay.dim)
    dx0 = lay.pack(**{b: draw[lay[b]] for b in ("dr_n", "dv_n", "phi_n")})
    kf = ekf.ErrorStateEKF(EN.inject_error_n(truth0, dx0, lay).to_e(), cfg, P0)
    res = kf.run(t_imu[1:], meas_imu.dtheta_p, meas_imu.dv_p, fix_measurements(gnss),
                 store_smoother=True)
    truth = traj.states(res.t_epoch)
    sol = res.solution_epoch
    C_en = np.swapaxes(truth.C_ne, 1, 2)
    err = np.concatenate([
        np.einsum("kij,kj->ki", C_en, sol.r_e - truth.r_e),
        np.einsum("kij,kj->ki", C_en, sol.v_e) - truth.v_n,
        -dcm_to_rotvec(np.einsum("kij,kjl->kil", C_en, sol.C_pe)
                       @ np.swapaxes(truth.C_pn, 1, 2)),
    ], axis=1)
    return res.t_epoch, err, res.smoother.P_post[:, :9, :9]


@pytest.mark.slow
def test_monte_carlo_nees_of_the_n_frame_filter():
    """Average NEES per block (8 runs, checkpoints every 30 s) inside its 99 % interval.

    ``sum NEES ~ chi2(3 K)`` for K independent draws of a consistent 3-state block. The
    checkpoints of one run are correlated, so the average over them spreads more than
    that of independent draws; the interval of the K = 8 runs alone (the independent
    draws), [1.24, 5.70] around 3, is the conservative one.
    """
    runs = [_one_run_n(1000 + s) for s in range(N_RUNS)]
    t = runs[0][0]
    checks = np.nonzero(np.isclose(np.mod(t, 30.0), 0.0, atol=1e-6) & (t > 0))[0]
    lo, hi = chi2.ppf(0.005, 3 * N_RUNS) / N_RUNS, chi2.ppf(0.995, 3 * N_RUNS) / N_RUNS
    for b, sl in (("dr_n", slice(0, 3)), ("dv_n", slice(3, 6)), ("phi_n", slice(6, 9))):
        nees = np.array([[e[k, sl] @ np.linalg.solve(P[k, sl, sl], e[k, sl]) for k in checks]
                         for _, e, P in runs])
        anees = float(nees.mean())
        assert lo < anees < hi, (b, anees, lo, hi)


# --- the shipped real drive and the plots ---------------------------------------------


def _real_drive_example():
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "real_drive.py"
    spec = importlib.util.spec_from_file_location("example_real_drive_n", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve their module
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_real_drive_outage_figures_agree():
    """The shipped car drive through the front door (loosely_coupled(frame=...)), 15-s
    outages every 45 s over its first 200 s: the n-frame filter's outage figures within
    10 % of the e-frame filter's (the issue's requirement; over the whole drive, 11
    outages, they agree to 3e-7, docs/nframe.md)."""
    ex = _real_drive_example()
    out = {f: ex.run(ex.DriveSetup(until_s=200.0, frame=f)).summary for f in "en"}
    e, n = out["e"], out["n"]
    assert len(e.outages) == len(n.outages) >= 3
    for name in ("horizontal_rms_m", "horizontal_max_m", "vertical_rms_m"):
        assert abs(getattr(n, name) / getattr(e, name) - 1.0) <= 0.10, name
    for a, b in zip(e.outages, n.outages, strict=True):
        assert abs(b.max_horizontal_m - a.max_horizontal_m) <= 0.10 * a.max_horizontal_m + 0.05


@pytest.mark.slow
def test_results_and_plots_of_an_n_frame_run():
    import matplotlib

    matplotlib.use("Agg")
    from insgnss.analysis.plots import plot_errors, plot_innovations, plot_trajectory

    sc = car_drive(40.0, TACTICAL, outages=[(20.0, 30.0)], rng=2)
    kf = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL, frame="n"))
    res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, outages=[(20.0, 30.0)])
    # NED sigmas are the n-frame blocks' own
    np.testing.assert_allclose(res.sigma_ned[:, :3], res.block_sigma("dr_n"), rtol=1e-12)
    np.testing.assert_allclose(res.sigma_ned[:, 6:], res.block_sigma("phi_n"), rtol=1e-12)
    # and the solution is a navigation solution: within 5 sigma of the truth
    truth = sc.truth(res.t_epoch)
    d = np.einsum("kji,kj->ki", truth.C_ne, res.solution_epoch.r_e - truth.r_e)
    assert np.all(np.abs(d) <= 5.0 * res.sigma_ned[:, :3])
    figs = [plot_trajectory(res, truth=sc.truth(res.nav.t)), plot_errors(res, sc.truth),
            plot_innovations(res)]
    assert all(len(f.axes) >= 1 for f in figs)


@pytest.mark.slow
def test_gravimetry_in_both_frames():
    """The 18-state airborne gravimetry (one 6-km line at 2500 m, 50 Hz) in n and in e:
    the smoothed down disturbance agrees within 5 % of its sigma, and both reach
    the survey's 1 mGal after the 2-km low-pass."""
    from insgnss.sim.airborne import airborne_survey
    from insgnss.workflows.survey_study import assess, run_survey

    sv = airborne_survey(1, 6e3, rng=0, imu_rate_hz=50.0)
    run_e = run_survey(sv)
    # the same Gauss-Markov model (its field statistics are the costly part)
    a = {"e": assess(sv, run_e), "n": assess(sv, run_survey(sv, gravity=run_e.gravity,
                                                            frame="n"))}
    e, n = a["e"].smoothed, a["n"].smoothed
    m = a["e"].mask
    assert np.all(np.abs(n.ned[m] - e.ned[m]) <= 0.05 * e.sigma_ned[m])
    np.testing.assert_allclose(n.sigma_ned[m], e.sigma_ned[m], rtol=0.05)
    assert a["n"].smoothed_lp_score.rms_mgal <= 1.0


@pytest.mark.slow
def test_open_loop_in_both_frames():
    """Open loop: the free n-frame strapdown corrected by its estimate (correct_state
    dispatches the n-frame layout) agrees with the e-frame's within 5 % of the sigma
    (measured 4e-4)."""
    sc = car_drive(120.0, TACTICAL, imu_rate_hz=50.0, outages=[(60.0, 90.0)], rng=3)
    res = {}
    for frame in "en":
        cfg = ekf.FilterConfig(TACTICAL, layout=NAV15, frame=frame, closed_loop=False)
        res[frame] = ekf.ErrorStateEKF(sc.truth0, cfg).run(
            sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, outages=[(60.0, 90.0)])
    e, n = res["e"], res["n"]
    d = np.abs(np.einsum("kji,kj->ki", e.nav.C_ne, n.nav.r_e - e.nav.r_e)).max(axis=1)
    sig = np.interp(e.nav.t, e.t_epoch, e.sigma_ned[:, :3].min(axis=1))
    assert np.all(d <= 0.05 * sig)


def test_chunked_n_frame_run_equals_one_run():
    """runner.run_chunks with frame="n": chunks cut between records give one run's
    records (the same strapdown batches and covariance steps)."""
    from insgnss import runner

    sc = car_drive(30.0, TACTICAL, imu_rate_hz=100.0, rng=3)
    cfg = ekf.FilterConfig(TACTICAL, frame="n")
    opts = {"outages": [(8.0, 17.5)]}
    one = ekf.ErrorStateEKF(sc.truth0, cfg).run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements,
                                                **opts)
    edges = [0, 1234, 1500, 2217, len(sc.t)]
    pieces = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        lo = sc.t[a - 1] if a else -np.inf
        meas = [m for m in sc.measurements if lo < m.t <= sc.t[b - 1]]
        pieces.append(runner.Chunk(sc.t[a:b], sc.dtheta_p[a:b], sc.dv_p[a:b], meas))
    chunked = ekf.ErrorStateEKF(sc.truth0, cfg).run_chunks(iter(pieces), **opts)
    np.testing.assert_array_equal(chunked.t_epoch, one.t_epoch)
    np.testing.assert_allclose(chunked.nav.r_e, one.nav.r_e, rtol=0, atol=1e-8)
    np.testing.assert_allclose(chunked.sigma_ned, one.sigma_ned, rtol=1e-10, atol=0)
