"""Loosely coupled GNSS/INS: a simulated 20-minute car drive with two GNSS outages.

A tactical-grade IMU (100 Hz) and 1 Hz GNSS position and velocity fixes at an
antenna 1.2 m above the IMU (noise 0.5 m horizontal, 1 m vertical,
0.03 / 0.05 m/s) go through the closed-loop 15-state error-state filter. GNSS
is withheld for 60 s twice (400-460 s and 800-860 s), and the solution coasts
on the IMU. The filter starts from the true state perturbed by a draw from its
own initial covariance (5 m, 0.5 m/s, 1 deg tilt, 5 deg heading; the sensor
biases start at zero, so their initial errors are the simulated biases).

The report scores the solution against the simulated truth (from 60 s on,
once the drawn initial error has converged): RMS and maximum
NED position, velocity and attitude errors (with and without the outages), the
drift at the end of each outage, the share of errors inside the filter's own
3-sigma bounds, the innovation statistics, and the estimated sensor biases
against the simulated ones.

Run: ``python examples/loosely_coupled.py [--seed N] [--out DIR]``; the plots
go to ``DIR`` (default ``out/loosely_coupled``, or
``$INSGNSS_EXAMPLES_OUT/loosely_coupled``). ``main()`` writes nothing unless
``plot=True``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from insgnss import ekf
from insgnss.analysis.plots import plot_errors, plot_innovations, plot_trajectory, save_figures
from insgnss.analysis.report import bias_estimates, navigation_errors, outage_drift, sigma_ned
from insgnss.imu import DEG_PER_HR, TACTICAL, UG
from insgnss.measurements import inject_error
from insgnss.sim.scenarios import Scenario, car_drive

NAME = "loosely_coupled"
OUTAGES = ((400.0, 460.0), (800.0, 860.0))
SIGMA_R_N = (0.5, 0.5, 1.0)  #: GNSS position noise, NED [m]
SIGMA_V_N = (0.03, 0.03, 0.05)  #: GNSS velocity noise, NED [m/s]
SETTLE_S = 60.0  #: the statistics start here (before: the drawn initial error converging)


def out_dir_for(name: str, out_dir: str | os.PathLike | None = None) -> Path:
    """The examples' output folder: ``out_dir``, else ``$INSGNSS_EXAMPLES_OUT/name``,
    else ``out/name``."""
    if out_dir is not None:
        return Path(out_dir)
    base = os.environ.get("INSGNSS_EXAMPLES_OUT")
    return Path(base) / name if base else Path("out") / name


def perturbed_start(
    sc: Scenario, config: ekf.FilterConfig, rng: np.random.Generator
) -> tuple[Any, np.ndarray]:
    """Initial state: the truth with a navigation error drawn from the filter's P0.

    The sensor-error states start at zero (their error is the simulated bias),
    so the draw only perturbs position, velocity and attitude.
    """
    P0 = ekf.initial_covariance(sc.truth0, config)
    lay = config.state_layout
    nav_part = np.r_[lay["dx_e"], lay["dv_e"], lay["psi_e"]]
    dx0 = np.zeros(lay.dim)
    L = np.linalg.cholesky(P0[np.ix_(nav_part, nav_part)])
    dx0[nav_part] = L @ rng.standard_normal(len(nav_part))
    return inject_error(sc.truth0, dx0, lay), P0


def _fmt(v: Sequence[float], f: str = "8.3f") -> str:
    return " ".join(format(float(x), f) for x in v)


def main(
    seed: int = 1,
    *,
    duration_s: float = 1200.0,
    outages: Sequence[tuple[float, float]] = OUTAGES,
    plot: bool = False,
    out_dir: str | os.PathLike | None = None,
    verbose: bool = True,
) -> dict[str, Any]:
    """Simulate, filter, score; print a report and return its numbers.

    Parameters
    ----------
    seed : int
        Seed of the simulation and of the initial-error draw.
    duration_s : float
        Length of the drive [s] (whole 169 s blocks of the shipped drive).
    outages : sequence of (start, end)
        GNSS outage windows [s]; those not inside the drive are dropped.
    plot : bool
        Write the plots (trajectory, errors, innovations) into ``out_dir``.
    out_dir : path, optional
        See :func:`out_dir_for`.

    Returns
    -------
    dict
        From ``SETTLE_S`` (60 s) on, after the drawn initial error has converged:
        ``pos_rms_n``, ``pos_rms_n_gnss`` (outside the outages), ``pos_max_n``,
        ``vel_rms_n``, ``vel_rms_n_gnss``, ``vel_max_n`` [m, m/s], ``att_rms_deg``, ``att_max_deg``
        (psi in NED), ``horizontal_rms``, ``horizontal_max`` [m], ``outages``
        (per outage: window, ``max_horizontal``, ``end_horizontal``,
        ``end_sigma_n`` [m]), ``inside_3sigma`` (share of epochs per block and
        axis), ``nis_mean``, ``n_rejected``, ``bias`` (a
        :class:`insgnss.analysis.report.BiasEstimates` over the last 60 s),
        ``runtime_s``, ``files``.
    """
    t_start = time.perf_counter()
    outages = [(float(a), float(b)) for a, b in outages if b < duration_s]
    rng = np.random.default_rng(seed)
    # GNSS is simulated throughout; the filter withholds it in the outage windows
    sc = car_drive(duration_s, TACTICAL, imu_rate_hz=100.0, gnss_rate_hz=1.0,
                             sigma_r_n=SIGMA_R_N, sigma_v_n=SIGMA_V_N, rng=rng)
    # default layout: NAV15 plus the spec's turn-on biases as random constants (21 states)
    config = ekf.FilterConfig(TACTICAL, closed_loop=True)
    nav0, P0 = perturbed_start(sc, config, rng)
    t_filter = time.perf_counter()
    result = ekf.ErrorStateEKF(nav0, config, P0).run(
        sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, output_every=10, outages=outages,
    )
    filter_s = time.perf_counter() - t_filter

    err = navigation_errors(result, sc.truth)
    t_settle = float(err.t[0]) + SETTLE_S
    every = err.summary(t0=t_settle)
    gnss_on = err.summary(t0=t_settle, exclude=outages)
    drift = outage_drift(err, outages)
    t_sig, s_pos, s_vel, s_att = sigma_ned(result)
    k_err = np.clip(np.searchsorted(err.t, t_sig), 0, len(err.t) - 1)
    exact = (np.abs(err.t[k_err] - t_sig) < 1e-6) & (t_sig >= t_settle)
    inside = {
        name: (np.abs(e[k_err[exact]]) <= 3.0 * s[exact]).mean(axis=0)
        for name, e, s in (("position", err.pos_err_n, s_pos), ("velocity", err.vel_err_n, s_vel),
                           ("attitude", err.att_err_n, s_att))
    }
    t_end = float(result.t_epoch[-1])
    bias = bias_estimates(result, sc.errors, t_end - 60.0, t_end)
    outage_rows = []
    for d in drift:
        k = int(np.argmin(np.abs(t_sig - d.t_end_sample)))
        outage_rows.append({
            "start": d.start, "end": d.end, "max_horizontal": d.max_horizontal,
            "end_horizontal": d.end_horizontal, "end_pos_err_n": d.end_pos_err_n,
            "end_sigma_n": s_pos[k],
        })
    nis = {kind: float(r.nis.mean()) for kind, r in result.innovations.items()}
    out: dict[str, Any] = {
        "pos_rms_n": every.pos_rms_n, "pos_rms_n_gnss": gnss_on.pos_rms_n,
        "pos_max_n": every.pos_max_n, "vel_rms_n": every.vel_rms_n,
        "vel_rms_n_gnss": gnss_on.vel_rms_n, "vel_max_n": every.vel_max_n,
        "att_rms_deg": np.degrees(every.att_rms_n), "att_max_deg": np.degrees(every.att_max_n),
        "horizontal_rms": every.horizontal_rms, "horizontal_max": every.horizontal_max,
        "outages": outage_rows, "inside_3sigma": inside, "nis_mean": nis,
        "n_updates": {kind: len(r.t) for kind, r in result.innovations.items()},
        "n_rejected": result.n_rejected(), "withheld": result.withheld, "bias": bias,
        "filter_s": filter_s, "files": [],
    }

    if plot:

        figs = {
            "trajectory": plot_trajectory(result, sc.truth, outages),
            "errors": plot_errors(result, sc.truth, outages, errors=err),
            "innovations": plot_innovations(result),
        }
        out["files"] = save_figures(figs, out_dir_for(NAME, out_dir))
    out["runtime_s"] = time.perf_counter() - t_start
    out["n_states"] = config.state_layout.dim
    if verbose:
        _print(out, sc, duration_s, outages)
    return out


def _print(out: dict[str, Any], sc: Scenario, duration_s: float,
           outages: Sequence[tuple[float, float]]) -> None:
    print(f"Loosely coupled GNSS/INS: simulated {duration_s:.0f} s car drive, {sc.imu.name} IMU "
          f"at 100 Hz, 1 Hz GNSS (noise {SIGMA_R_N[0]}/{SIGMA_R_N[1]}/{SIGMA_R_N[2]} m NED), "
          f"closed loop, {out['n_states']} states")
    print(f"GNSS outages: {', '.join(f'{a:.0f}-{b:.0f} s' for a, b in outages)} "
          f"({out['withheld']} measurements withheld)")
    print(f"errors, computed minus true, from {SETTLE_S:.0f} s on   north     east     down")
    print(f"  position RMS [m]                 {_fmt(out['pos_rms_n'])}")
    print(f"  position RMS, GNSS on [m]        {_fmt(out['pos_rms_n_gnss'])}")
    print(f"  position max [m]                 {_fmt(out['pos_max_n'])}")
    print(f"  velocity RMS [m/s]               {_fmt(out['vel_rms_n'], '8.4f')}")
    print(f"  velocity max [m/s]               {_fmt(out['vel_max_n'], '8.4f')}")
    print(f"  attitude psi RMS [deg]           {_fmt(out['att_rms_deg'], '8.4f')}")
    print(f"  attitude psi max [deg]           {_fmt(out['att_max_deg'], '8.4f')}")
    print(f"  horizontal RMS {out['horizontal_rms']:.3f} m, max {out['horizontal_max']:.3f} m")
    for o in out["outages"]:
        e, s = o["end_pos_err_n"], o["end_sigma_n"]
        print(f"  outage {o['start']:.0f}-{o['end']:.0f} s: horizontal drift at the end "
              f"{o['end_horizontal']:.2f} m (max {o['max_horizontal']:.2f} m); "
              f"N {e[0]:+.2f} E {e[1]:+.2f} D {e[2]:+.2f} m, filter sigma "
              f"{s[0]:.2f}/{s[1]:.2f}/{s[2]:.2f} m")
    ins = out["inside_3sigma"]
    print("share of epochs inside +-3 sigma (N/E/D): "
          + "; ".join(f"{k} {_fmt(v, '.3f')}" for k, v in ins.items()))
    print("innovations: " + "; ".join(
        f"{k} {out['n_updates'][k]} updates, mean NIS {v:.2f} (expect 3)"
        for k, v in out["nis_mean"].items()) + f"; {out['n_rejected']} rejected")
    b = out["bias"]
    print(f"sensor biases, mean over {b.t0:.0f}-{b.t1:.0f} s      x         y         z")
    print(f"  accel estimated [ug]        {_fmt(b.accel_est / UG, '9.1f')}")
    print(f"  accel simulated [ug]        {_fmt(b.accel_true / UG, '9.1f')}")
    print(f"  accel filter sigma [ug]     {_fmt(b.accel_sigma / UG, '9.1f')}")
    print(f"  gyro estimated [deg/h]      {_fmt(b.gyro_est / DEG_PER_HR, '9.3f')}")
    print(f"  gyro simulated [deg/h]      {_fmt(b.gyro_true / DEG_PER_HR, '9.3f')}")
    print(f"  gyro filter sigma [deg/h]   {_fmt(b.gyro_sigma / DEG_PER_HR, '9.3f')}")
    print(f"filter {out['filter_s']:.1f} s, total {out['runtime_s']:.1f} s")
    for p in out["files"]:
        print(f"wrote {p}")


def _cli(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=1200.0, help="drive length [s]")
    ap.add_argument("--out", default=None, help="folder for the plots")
    args = ap.parse_args(argv)
    return main(args.seed, duration_s=args.duration, plot=True, out_dir=args.out)


if __name__ == "__main__":
    _cli()
