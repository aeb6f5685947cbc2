"""Tightly vs loosely coupled GNSS/INS on one simulated drive with few satellites.

A 348 s car drive (industrial MEMS IMU at 50 Hz, antenna 1.2 m above the IMU)
with 1 Hz pseudoranges and range rates from a GPS-like constellation (24
satellites, 10 deg mask, 7 in view; noise 1 m / 0.05 m/s at the zenith,
scaled by 1 / sin(elevation); a slowly varying, atmosphere-like error of
0.3 m RMS per satellite that neither filter models; a two-state receiver clock).
Two stretches of poor visibility: 60 s with only 2 satellites (PRNs 10 and 11,
40 and 33 deg elevation, 110 deg apart in azimuth) and 60 s with the 3
highest satellites.

The same observables go through the same filter object twice:

- **loosely coupled**: a weighted least-squares single-point solution per epoch
  (:func:`insgnss.gnss.spp.single_point`), fed as GnssPosition / GnssVelocity with
  its least-squares covariance; with fewer than 4 satellites there is no
  solution and the INS coasts;
- **tightly coupled**: one Pseudorange and one RangeRate per satellite, 17
  states (15 + receiver clock bias and drift), clock initialised from the
  first epoch given the INS position.

The report gives the position errors of both in each stretch and overall. The
receiver clock matters: a TCXO's bias wanders by tens of metres within a minute,
so with 2 satellites one pseudorange goes into the clock; an OCXO coasts, and
each satellite constrains one direction (``--clock OCXO``).

Run: ``python examples/tightly_coupled.py [--seed N] [--clock TCXO|OCXO] [--out DIR]``;
the plot goes to ``DIR`` (default ``out/tightly_coupled``, or
``$INSGNSS_EXAMPLES_OUT/tightly_coupled``). ``main()`` writes nothing unless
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
from insgnss.errors import NAV15
from insgnss.gnss.spp import point_measurements, single_point
from insgnss.gnss.tight import OCXO, TCXO, build_measurements, tight_filter
from insgnss.imu import INDUSTRIAL
from insgnss.measurements import inject_error
from insgnss.sim.gnss import VisibilityWindow
from insgnss.sim.scenarios import drive_scenario

NAME = "tightly_coupled"
TWO_SATS = (100.0, 160.0)  #: stretch with PRNs 10 and 11 only [s]
THREE_SATS = (230.0, 290.0)  #: stretch with the 3 highest satellites [s]
TWO_PRNS = (10, 11)
INITIAL = ekf.InitialSigmas(position_m=2.0, velocity_mps=0.1, tilt_rad=np.radians(0.2),
                            yaw_rad=np.radians(2.0))


def out_dir_for(name: str, out_dir: str | os.PathLike | None = None) -> Path:
    if out_dir is not None:
        return Path(out_dir)
    base = os.environ.get("INSGNSS_EXAMPLES_OUT")
    return Path(base) / name if base else Path("out") / name


def position_errors_n(result: ekf.FilterResult, trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Times and NED position errors (computed minus true) of the posterior solution."""
    truth = trajectory.states(result.t_epoch)
    e = result.solution_epoch.r_e - truth.r_e
    return result.t_epoch, np.einsum("nji,nj->ni", truth.C_ne, e)


def _stats(t: np.ndarray, e_n: np.ndarray, window: tuple[float, float] | None,
           t_min: float) -> dict[str, float]:
    sel = t >= t_min
    if window is not None:
        sel &= (t >= window[0]) & (t <= window[1])
    norm = np.linalg.norm(e_n[sel], axis=1)
    horiz = np.linalg.norm(e_n[sel, :2], axis=1)
    return {"rms": float(np.sqrt(np.mean(norm**2))), "max": float(norm.max()),
            "horizontal_rms": float(np.sqrt(np.mean(horiz**2))),
            "horizontal_max": float(horiz.max())}


def main(
    seed: int = 1,
    *,
    duration_s: float = 348.0,
    clock: str = "TCXO",
    slow_error_m: float = 0.3,
    imu_rate_hz: float = 50.0,
    plot: bool = False,
    out_dir: str | os.PathLike | None = None,
    verbose: bool = True,
) -> dict[str, Any]:
    """Simulate, run both couplings, score; print a report and return its numbers.

    Returns
    -------
    dict
        ``loose`` and ``tight``: each a dict of ``overall``, ``two_sats``,
        ``three_sats`` (position error ``rms``, ``max``, ``horizontal_rms``,
        ``horizontal_max`` [m], from 10 s on), ``n_rejected``, ``filter_s``;
        ``ls_epochs`` / ``epochs`` (epochs with a least-squares fix / all),
        ``n_visible_two``, ``n_visible_three`` (satellites per epoch in each
        stretch, min and max), ``clock_error_end`` (tight: estimated minus true
        bias [m] and drift [m/s] at the end), ``runtime_s``, ``files``.
    """
    t_start = time.perf_counter()
    clock_model = {"TCXO": TCXO, "OCXO": OCXO}[clock]
    windows = [VisibilityWindow(*TWO_SATS, TWO_PRNS),
               VisibilityWindow(*THREE_SATS, 3)]
    ts = drive_scenario(duration_s, INDUSTRIAL, imu_rate_hz=imu_rate_hz, rng=seed,
                              clock=clock_model, windows=windows, slow_error_m=slow_error_m)
    sc, obs, lever = ts.scenario, ts.obs, ts.sim.lever_arm_p

    # loosely coupled: least-squares fixes (none with < 4 satellites); epoch 0 is the start
    sol = single_point(obs, ts.ephemerides)
    loose_meas = point_measurements(sol, lever, start=1)
    # tightly coupled: geometry at the LS fix, held through the stretches without one
    r_approx = sol.r_e.copy()
    for k in range(len(r_approx)):
        if not sol.valid_r[k]:
            r_approx[k] = r_approx[k - 1] if k else ts.sim.r_ant_e[0]
    tm = build_measurements(obs, ts.ephemerides, r_approx, lever_arm_p=lever)

    # the same initial error for both: drawn from the filter's own P0 (navigation part)
    rng = np.random.default_rng(10_000 + seed)
    cfg = ekf.FilterConfig(INDUSTRIAL, layout=NAV15, initial=INITIAL)
    P0 = ekf.initial_covariance(sc.truth0, cfg)
    dx0 = np.zeros(NAV15.dim)
    dx0[:9] = np.linalg.cholesky(P0[:9, :9]) @ rng.standard_normal(9)
    nav0 = inject_error(sc.truth0, dx0, NAV15)

    out: dict[str, Any] = {}
    results = {}
    t0 = time.perf_counter()
    results["loose"] = ekf.ErrorStateEKF(nav0, cfg).run(sc.t, sc.dtheta_p, sc.dv_p, loose_meas)
    t1 = time.perf_counter()
    kf = tight_filter(nav0, INDUSTRIAL, tm.by_epoch[0], clock=clock_model, layout=NAV15,
                            initial=INITIAL)
    results["tight"] = kf.run(sc.t, sc.dtheta_p, sc.dv_p, tm.flat(1))
    t2 = time.perf_counter()
    for name, res, dt in (("loose", results["loose"], t1 - t0), ("tight", results["tight"],
                                                                  t2 - t1)):
        t, e_n = position_errors_n(res, sc.trajectory)
        out[name] = {
            "overall": _stats(t, e_n, None, 10.0),
            "two_sats": _stats(t, e_n, TWO_SATS, 10.0),
            "three_sats": _stats(t, e_n, THREE_SATS, 10.0),
            "n_rejected": res.n_rejected(),
            "filter_s": dt,
            "t": t, "pos_err_n": e_n,
        }
    nv = obs.n_visible
    for key, w in (("n_visible_two", TWO_SATS), ("n_visible_three", THREE_SATS)):
        sel = (obs.t >= w[0]) & (obs.t <= w[1])
        out[key] = (int(nv[sel].min()), int(nv[sel].max()))
    out["n_visible"] = (int(nv.min()), int(nv.max()))
    out["ls_epochs"] = int(sol.valid_r.sum())
    out["epochs"] = len(obs)
    out["n_measurements"] = tm.n_measurements
    out["clock_error_end"] = (kf.aux_nominal["clk"]
                              - [ts.sim.clock_bias_m[-1], ts.sim.clock_drift_mps[-1]])
    out["clock"] = clock
    out["files"] = []
    if plot:
        out["files"] = _plot(out, out_dir_for(NAME, out_dir))
    out["runtime_s"] = time.perf_counter() - t_start
    if verbose:
        _print(out, duration_s, imu_rate_hz, slow_error_m)
    return out


def _print(out: dict[str, Any], duration_s: float, rate: float, slow: float) -> None:
    print(f"Tightly vs loosely coupled: simulated {duration_s:.0f} s car drive, industrial MEMS "
          f"IMU at {rate:.0f} Hz, 1 Hz pseudoranges/range rates, {out['clock']} receiver clock, "
          f"slowly varying error {slow} m RMS")
    print(f"satellites in view {out['n_visible'][0]}-{out['n_visible'][1]}; "
          f"{TWO_SATS[0]:.0f}-{TWO_SATS[1]:.0f} s: {out['n_visible_two'][0]}-"
          f"{out['n_visible_two'][1]} (PRNs {TWO_PRNS}); {THREE_SATS[0]:.0f}-"
          f"{THREE_SATS[1]:.0f} s: {out['n_visible_three'][0]}-{out['n_visible_three'][1]}; "
          f"least-squares fixes at {out['ls_epochs']} of {out['epochs']} epochs")
    print("position error [m]            overall RMS  2-sat RMS  2-sat max  3-sat RMS  3-sat max")
    for name in ("loose", "tight"):
        r = out[name]
        print(f"  {name:27s} {r['overall']['rms']:10.2f} {r['two_sats']['rms']:10.2f} "
              f"{r['two_sats']['max']:10.2f} {r['three_sats']['rms']:10.2f} "
              f"{r['three_sats']['max']:10.2f}")
    for key, label in (("two_sats", "2 satellites"), ("three_sats", "3 satellites")):
        print(f"  {label}: tight RMS {out['loose'][key]['rms'] / out['tight'][key]['rms']:.1f}x "
              "smaller than loose (free inertial)")
    ce = out["clock_error_end"]
    print(f"tight: {out['n_measurements']} scalar measurements, {out['tight']['n_rejected']} "
          f"rejected by the gate; clock error at the end {ce[0]:+.2f} m, {ce[1]:+.3f} m/s")
    print(f"filters: loose {out['loose']['filter_s']:.1f} s, "
          f"tight {out['tight']['filter_s']:.1f} s; total {out['runtime_s']:.1f} s")
    for p in out["files"]:
        print(f"wrote {p}")


def _plot(out: dict[str, Any], folder: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for name, style in (("loose", "C3"), ("tight", "C0")):
        r = out[name]
        for i, lab in enumerate(("north", "east", "down")):
            axes[i].plot(r["t"], r["pos_err_n"][:, i], style, lw=1.0, label=name)
            axes[i].set_ylabel(f"{lab} error [m]")
    for ax in axes:
        ax.axvspan(*TWO_SATS, color="0.85", lw=0)
        ax.axvspan(*THREE_SATS, color="0.93", lw=0)
        ax.grid(True, lw=0.3)
    axes[0].legend(loc="upper left")
    axes[0].set_title(f"Position error, loosely vs tightly coupled ({out['clock']}); "
                      "shaded: 2 and 3 satellites")
    axes[-1].set_xlabel("time [s]")
    path = folder / "position_errors.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [str(path)]


def _cli(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--clock", choices=("TCXO", "OCXO"), default="TCXO")
    ap.add_argument("--out", default=None, help="folder for the plot")
    args = ap.parse_args(argv)
    return main(args.seed, clock=args.clock, plot=True, out_dir=args.out)


if __name__ == "__main__":
    _cli()
