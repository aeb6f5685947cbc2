"""The example scripts run, and the numbers they report are what physics says.

Each example's ``main()`` is imported from ``examples/`` and run with the
non-interactive Agg backend (the plots are pyplot-free Figures anyway). The
bounds come from the scenarios: GNSS noise 0.5 m horizontal / 1 m vertical per
fix, the filter's own covariance (a consistent filter keeps 99.7 % of its
errors inside +-3 sigma), and the noise levels of the simulated sensors.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from insgnss import ekf
from insgnss.analysis.plots import (
    local_ned,
    plot_errors,
    plot_innovations,
    plot_trajectory,
    save_figures,
)
from insgnss.imu import INDUSTRIAL, TACTICAL  # noqa: E402
from insgnss.measurements import GnssPosition, Heading, ZeroVelocity  # noqa: E402
from insgnss.sim.scenarios import car_drive

pytestmark = pytest.mark.slow  # runs the examples / the real drive: minutes

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
GNSS_SIGMA_N = np.array([0.5, 0.5, 1.0])  # the scenarios' GNSS position noise [m]


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def loosely(tmp_path_factory):
    out = tmp_path_factory.mktemp("lc")
    return load("loosely_coupled").main(seed=1, plot=True, out_dir=out), out


def test_loosely_coupled_accuracy(loosely):
    r, _ = loosely
    # with GNSS, the filter must beat a single fix on every axis
    assert np.all(r["pos_rms_n_gnss"] < GNSS_SIGMA_N)
    # velocity: GNSS velocity noise is 0.03 / 0.05 m/s per fix
    assert np.all(r["vel_rms_n_gnss"] < [0.03, 0.03, 0.05])
    assert r["n_rejected"] == 0


def test_loosely_coupled_is_consistent(loosely):
    r, _ = loosely
    # 99.7 % for a Gaussian; errors are correlated in time, so a few percent of
    # the epochs can go together: require 97 %
    for block, share in r["inside_3sigma"].items():
        assert np.all(share >= 0.97), (block, share)
    # the drift at the end of each outage is inside the filter's 3-sigma prediction
    for o in r["outages"]:
        assert np.all(np.abs(o["end_pos_err_n"][:2]) < 3.0 * o["end_sigma_n"][:2]), o
        assert o["end_horizontal"] > 0.3, "a 60 s outage must show some drift"
    # mean NIS of 1078 3-dof updates; consecutive innovations are correlated through
    # the state, so the effective sample is small: +-20 % around 3
    for kind, nis in r["nis_mean"].items():
        assert 2.4 < nis < 3.6, (kind, nis)


def test_loosely_coupled_learns_the_biases(loosely):
    r, _ = loosely
    b = r["bias"]
    # the filter must have learnt the turn-on biases: residual below half the prior
    assert np.all(np.abs(b.accel_est - b.accel_true) < 0.5 * TACTICAL.accel_bias_turn_on)
    assert np.all(np.abs(b.gyro_est - b.gyro_true) < 0.5 * TACTICAL.gyro_bias_turn_on)
    # the gyro estimates are consistent with their sigma (the accelerometer ones
    # are not: the turn-on bias is modelled as decaying with the in-run tau)
    assert np.all(np.abs(b.gyro_normalised) < 3.0)


def test_loosely_coupled_writes_its_plots(loosely):
    r, out = loosely
    assert sorted(p.name for p in r["files"]) == ["errors.png", "innovations.png",
                                                  "trajectory.png"]
    _check_files(r["files"], out, 3)


def test_open_vs_closed(tmp_path):
    r = load("open_vs_closed").main(seed=1, duration_a_s=600.0, plot=True, out_dir=tmp_path)
    _check_files(r["files"], tmp_path, 6)
    a, b = r["a"], r["b"]
    # A: tactical grade stays linear: the two modes agree to well below the GNSS noise
    assert a["rms_difference_m"] < 0.2
    assert a["free_solution_att_max_deg"] < 5.0
    assert a["free_solution_error_end_m"] > 100.0  # while the free strapdown drifts away
    ratio = a["open"]["pos_rms_3d"] / a["closed"]["pos_rms_3d"]
    assert 0.8 < ratio < 1.25
    # B: consumer MEMS, 20 deg heading error: closed loop beats one GNSS fix ...
    assert np.all(b["closed"]["pos_rms_n"] < GNSS_SIGMA_N)
    assert b["closed"]["n_rejected"] == 0
    # ... open loop is worse, and its model no longer holds: with the default gate
    # (which fades the large innovations in instead of locking the filter out) and
    # without a gate alike, the velocity NIS is far above the 3 of a consistent
    # filter and the tilt errors are several times those of closed loop
    assert b["rms_ratio"] > 1.0 and b["rms_ratio_no_gate"] > 1.0
    assert b["open"]["n_rejected"] < 0.05 * b["open"]["n_updates"]  # no lock-out
    for run in (b["open"], b["open_no_gate"]):
        assert run["nis_mean"]["gnss_vel"] > 2.0 * b["closed"]["nis_mean"]["gnss_vel"]
        assert np.all(run["att_rms_deg"][:2] > 2.0 * b["closed"]["att_rms_deg"][:2])


def test_zupt_heading(tmp_path):
    r = load("zupt_heading").main(seed=1, n_blocks=6, plot=True, out_dir=tmp_path)
    _check_files(r["files"], tmp_path, 5)
    det = r["detection"]
    # a ZUPT while driving at 10 m/s would be a gross error: no moving sample flagged
    assert det["precision"] == 1.0
    # the 1 s centred window loses about half a window at each end of each stop
    n_stops = 6 + 1
    assert det["recall"] > 1.0 - n_stops * 1.0 / det["at_rest_s"]
    a, b = r["zupt"], r["zupt_heading"]
    # heading updates of 1 deg at 1 Hz: the yaw sigma falls well below 1 deg
    assert b["yaw_sigma_end_deg"] < 0.3
    # without them the stops hardly observe yaw: it stays above 1 deg (from 5)
    assert a["yaw_sigma_end_deg"] > 1.0
    assert b["yaw_sigma_end_deg"] < 0.2 * a["yaw_sigma_end_deg"]
    assert abs(b["yaw_err_end_deg"]) < 3.0 * b["yaw_sigma_end_deg"]
    assert b["horizontal_end_m"] < a["horizontal_end_m"]
    # ZARU: the true rate noise is ARW / sqrt(dt) = 4.4e-4 rad/s against the assumed
    # 1e-3, so its mean NIS is 3 (4.4e-4 / 1e-3)^2 = 0.57 (+-20 %)
    expect = 3.0 * (INDUSTRIAL.gyro_arw / np.sqrt(0.01) / 1e-3) ** 2
    assert b["nis_mean"]["zaru"] == pytest.approx(expect, rel=0.2)
    assert b["nis_mean"]["heading"] == pytest.approx(1.0, rel=0.25)


def test_example_as_script_writes_plots(tmp_path):
    # the README's example run as a user would (shortened to 350 s: no outage)
    env = dict(os.environ, MPLBACKEND="Agg", INSGNSS_EXAMPLES_OUT=str(tmp_path / "out"))
    proc = subprocess.run([sys.executable, str(EXAMPLES / "loosely_coupled.py"), "--duration",
                           "350"], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    pngs = sorted((tmp_path / "out" / "loosely_coupled").glob("*.png"))
    assert [p.name for p in pngs] == ["errors.png", "innovations.png", "trajectory.png"]
    assert all(p.stat().st_size > 10_000 for p in pngs)
    assert proc.stdout.count("wrote ") == 3
    assert "position RMS" in proc.stdout


def _check_files(files, out, n):
    assert len(files) == n
    for p in files:
        assert Path(p).parent == out and Path(p).stat().st_size > 10_000


@pytest.fixture(scope="module")
def short_run():
    """60 s of the car drive with every kind of measurement and one outlier."""
    sc = car_drive(60.0, TACTICAL, rng=3)
    truth = sc.truth(np.array([20.0, 30.0]))
    outlier = GnssPosition(30.0, truth.r_e[1] + 100.0, 1.0)  # 100 m off: rejected
    meas = [*sc.measurements, ZeroVelocity(5.0), ZeroVelocity(6.0),
            Heading(20.0, yaw_rad=float(truth.euler[0, 2]), sigma_rad=0.01), outlier]
    config = ekf.FilterConfig(TACTICAL)
    kf = ekf.ErrorStateEKF(sc.truth0, config)
    res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, meas, outages=[(40.0, 50.0)],
                 store_smoother=True, output_every=5)
    return sc, res


def test_plot_functions(short_run, tmp_path):
    sc, res = short_run
    assert res.n_rejected("gnss_pos") == 1
    fig = plot_trajectory(res, sc.truth)
    assert len(fig.axes) == 1
    fig = plot_errors(res, sc.truth)
    assert len(fig.axes) == 9
    assert len(fig.axes[0].collections) == 1  # the envelope
    fig = plot_innovations(res)
    assert len(fig.axes) == len(res.innovations) == 4  # gnss_pos, gnss_vel, zupt, heading
    assert [ax.get_ylabel().split()[0] for ax in fig.axes] == list(res.innovations)
    paths = save_figures({"innov": fig}, tmp_path / "figs")
    assert paths[0].exists() and paths[0].stat().st_size > 10_000
    # a NavSeries alone and a result without the full covariance work too
    assert len(plot_trajectory(res.nav).axes) == 1
    approx = ekf.FilterResult(**{**res.__dict__, "smoother": None})
    assert len(plot_errors(approx, sc.truth, ()).axes) == 9


def test_local_ned_offsets():
    sc = car_drive(30.0, TACTICAL, rng=0)
    tr = sc.truth(np.array([0.0, 20.0]))
    d = local_ned(tr.r_e)
    assert np.all(d[0] == 0.0)
    # within 20 s the car rests 10 s, then accelerates along 30 deg heading
    heading = np.arctan2(d[1, 1], d[1, 0])
    assert heading == pytest.approx(np.radians(30.0), abs=1e-3)


def test_station_spp(capsys):
    """Issue 13's figures on the two GEONET stations (RTKLIB on 0759: 0.52 m horizontal,
    1.21 m 3-D with broadcast ionosphere and Saastamoinen, 3.05 m iono-free; 14.47 m down
    without corrections); RTKLIB's own models in our solver reproduce its iono-free figure
    to 0.015 m, and the common per-satellite biases explain the rest of the iono-free
    error; the tightly coupled filter no worse than single-point and within its 3 sigma.
    The script's last line is the figure of record."""
    r = load("station_spp").main(verbose=True)
    assert r["spp_horizontal_rms_m"] <= 0.5
    assert r["results"]["0759"]["klobuchar+saastamoinen"]["rms_3d_m"] <= 1.2
    assert r["results"]["0759"]["none"]["mean_ned_m"][2] < -12.0
    for st in ("0759", "3040"):
        assert r["results"][st]["iono-free+saastamoinen, smoothed 600 s"]["rms_3d_m"] <= 3.0
    assert abs(r["rtklib_models"][("0759", "iono-free")]["rms_3d_m"] - 3.05) < 0.015
    assert r["common_biases_removed"]["0759"]["rms_3d_m"] < 2.0
    t = r["tight"]["0759"]
    assert t["rms_3d_m"] <= t["spp_rms_3d_m"] and t["max_error_over_sigma"] <= 3.0
    assert t["velocity_rms_mps"] < 0.05
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("spp_horizontal_rms_m=")
    assert float(last.split("=")[1]) == pytest.approx(r["spp_horizontal_rms_m"], abs=5e-4)


def test_monte_carlo_study():
    """examples/monte_carlo.py, small mode: 6 runs of the 300 s drive on a local dask
    cluster, none failing; ANEES of position, velocity, attitude inside their 99.9 %
    intervals for 6 runs x 5 checks (measured 3.23, 3.42, 2.93 in [1.74, 4.69]); every
    run inside 3 sigma throughout the outage (measured 6 of 6)."""
    r = load("monte_carlo").main(n_runs=6, verbose=False)
    res = r["result"]
    assert len(res.runs) == 6 and not res.failures
    c = res.consistency(60.0, level=0.999)
    for b in ("dx_e", "dv_e", "psi_e"):
        assert c.inside(b), (b, c.anees[b], c.interval[b])
    assert r["envelope"].runs[2] >= 5 / 6
    assert r["wall_per_run_s"] > 0.0


def test_deeply_coupled_short(tmp_path):
    """examples/deeply_coupled.py in its short mode: deep keeps code lock to a lower
    C/N0 than scalar tracking, and after the urban canyon and through the manoeuvre
    it tracks all ten satellites (docs/deep_coupling.md has the full study)."""
    r = load("deeply_coupled").main(short=True, plot=True, out_dir=tmp_path, verbose=False)
    assert r["threshold"]["deep"][0] < r["threshold"]["scalar"][0]
    assert r["canyon"]["deep"]["tracked_end"] == 10 and r["manoeuvre"]["deep"]["min_tracked"] == 10
    assert len(r["files"]) == 3
