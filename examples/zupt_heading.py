"""Without GNSS: zero-velocity updates at the stops, and heading updates.

A delivery-style drive (stop every 50 s) with an industrial MEMS IMU and no
GNSS at all. The filter gets

- ZUPT and ZARU (zero velocity, zero angular rate) at 10 Hz whenever
  :func:`insgnss.align.detect_standstill` flags the IMU data as at rest. The
  simulated IMU feels a 12.5 Hz, 0.5 m/s^2 engine/road vibration while the car
  moves: without it, the vibration-free simulation would look at rest on every
  straight at constant speed (``|f| = g``, ``omega = 0``); in a real car too,
  vibration is what tells the detector that the car moves;
- in the second run, also a heading measurement at 1 Hz from a simulated
  magnetometer: the true yaw plus white noise of 1 deg (declination applied,
  no hard- or soft-iron error).

The stops observe velocity, tilt and (ZARU) the gyro biases, but hardly the
heading: a constant heading error causes no velocity error between two stops
in a flat, non-rotating world (``psi x (v_end - v_start) = 0``). What the
filter still learns comes from small terms of the e-frame error model that
scale with the distance driven (Coriolis ``2 Omega x D``, the turn of the
local vertical by ``D / R``) and from the turns between stops; it is slow: the
heading sigma falls from 5 deg to about 2 deg in ten minutes (3 deg on the
same drive without turns), and the position error grows with distance times
heading error. The magnetometer brings the heading to a tenth of a degree.

Run: ``python examples/zupt_heading.py [--seed N] [--out DIR]``; plots go to
``DIR`` (default ``out/zupt_heading`` or ``$INSGNSS_EXAMPLES_OUT/zupt_heading``).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from insgnss import align, ekf
from insgnss.analysis.plots import plot_errors, plot_innovations, plot_trajectory, save_figures
from insgnss.analysis.report import navigation_errors, sigma_ned
from insgnss.errors import NAV15
from insgnss.imu import INDUSTRIAL
from insgnss.measurements import Heading, ZeroAngularRate, ZeroVelocity, inject_error, wrap_angle
from insgnss.sim.scenarios import car_drive
from insgnss.sim.trajectory import Trajectory, accelerate, cruise, rest, turn

NAME = "zupt_heading"
VIBRATION_MPS2 = 0.5  #: amplitude of the vibration felt while moving [m/s^2]
VIBRATION_HZ = 12.5
HEADING_SIGMA_RAD = np.radians(1.0)
ZUPT_SIGMA_MPS = 0.01
ZARU_SIGMA_RADPS = 1e-3  #: covers the per-sample gyro noise (4.4e-4 rad/s at 100 Hz)


def out_dir_for(name: str, out_dir: str | os.PathLike | None = None) -> Path:
    """``out_dir``, else ``$INSGNSS_EXAMPLES_OUT/name``, else ``out/name``."""
    if out_dir is not None:
        return Path(out_dir)
    base = os.environ.get("INSGNSS_EXAMPLES_OUT")
    return Path(base) / name if base else Path("out") / name


def stop_and_go(n_blocks: int) -> Trajectory:
    """20 s at rest, then ``n_blocks`` of: accelerate to 10 m/s, drive, turn 90 deg
    (alternating to the right twice and to the left twice), drive, brake, stop 8 s."""
    segs = [rest(20.0)]
    for k in range(n_blocks):
        sign = 1.0 if k % 4 in (0, 1) else -1.0
        segs += [accelerate(8.0, 10.0), cruise(12.0),
                 turn(6.0, sign * np.pi / 2), cruise(8.0),
                 accelerate(8.0, -10.0), rest(8.0)]
    return Trajectory.from_segments(np.radians(48.78), np.radians(9.18), 300.0, 0.0,
                                        np.radians(30.0), segs, vehicle="car")


def add_vibration(t_imu: np.ndarray, dv_p: np.ndarray, moving: np.ndarray,
                  rng: np.random.Generator) -> np.ndarray:
    """Add a sinusoidal vibration along the body z axis on the intervals flagged
    ``moving``, integrated exactly over each interval (it adds no drift)."""
    w = 2.0 * np.pi * VIBRATION_HZ
    phase = rng.uniform(0.0, 2.0 * np.pi)
    dv_vib = VIBRATION_MPS2 / w * (np.cos(w * t_imu[:-1] + phase) - np.cos(w * t_imu[1:] + phase))
    out = dv_p.copy()
    out[:, 2] += np.where(moving, dv_vib, 0.0)
    return out


def simulate(seed: int, n_blocks: int = 12) -> dict[str, Any]:
    """The drive, the IMU data with vibration, the standstill flags and the magnetometer."""
    rng = np.random.default_rng(seed)
    traj = stop_and_go(n_blocks)
    sc = car_drive(traj.t_end - traj.t_start, INDUSTRIAL, imu_rate_hz=100.0,
                             trajectory=traj, rng=rng)
    t_imu = np.concatenate([[sc.truth0.t], sc.t])
    truth = sc.truth(sc.t)
    speed = np.linalg.norm(truth.v_e, axis=1)
    dv_p = add_vibration(t_imu, sc.dv_p, speed > 0.01, rng)
    dt = np.diff(t_imu)
    still = align.detect_standstill(sc.t, dv_p / dt[:, None], sc.dtheta_p / dt[:, None],
                                    align.StandstillTest(window_s=1.0))
    at_rest = speed < 1e-3
    t_mag = np.arange(1.0, sc.t[-1] + 1e-9, 1.0)
    yaw_true = sc.truth(t_mag).euler[:, 2]
    yaw_mag = wrap_angle(yaw_true + HEADING_SIGMA_RAD * rng.standard_normal(len(t_mag)))
    return {"sc": sc, "dv_p": dv_p, "still": still, "at_rest": at_rest, "t_mag": t_mag,
            "yaw_mag": yaw_mag, "rng": rng}


def stop_measurements(t: np.ndarray, still: np.ndarray, rate_hz: float = 10.0) -> list:
    """ZUPT and ZARU at ``rate_hz`` on the IMU samples flagged as at rest."""
    step = max(1, int(round(1.0 / (rate_hz * np.median(np.diff(t))))))
    idx = np.flatnonzero(still)
    idx = idx[idx % step == 0]
    out: list = []
    for tk in t[idx]:
        out.append(ZeroVelocity(tk, sigma_mps=ZUPT_SIGMA_MPS))
        out.append(ZeroAngularRate(tk, sigma_radps=ZARU_SIGMA_RADPS))
    return out


def main(
    seed: int = 1,
    *,
    n_blocks: int = 12,
    plot: bool = False,
    out_dir: str | os.PathLike | None = None,
    verbose: bool = True,
) -> dict[str, Any]:
    """Run without and with heading updates; print and return the comparison.

    Returns
    -------
    dict
        ``detection`` (``precision``: share of flagged samples truly at rest,
        ``recall``: share of rest samples flagged), and per run (``zupt``,
        ``zupt_heading``): ``yaw_sigma_end_deg`` (filter sigma of the heading at
        the end), ``yaw_sigma_max_deg``, ``yaw_err_rms_deg``, ``yaw_err_end_deg``,
        ``tilt_err_rms_deg``, ``horizontal_end_m``, ``horizontal_max_m``,
        ``distance_m``, ``n_updates``, ``n_rejected``; ``runtime_s``, ``files``.
    """
    t0 = time.perf_counter()
    d = simulate(seed, n_blocks)
    sc = d["sc"]
    still, at_rest = d["still"], d["at_rest"]
    detection = {
        "precision": float((still & at_rest).sum() / max(1, still.sum())),
        "recall": float((still & at_rest).sum() / max(1, at_rest.sum())),
        "flagged_s": float(still.sum() / 100.0), "at_rest_s": float(at_rest.sum() / 100.0),
    }
    stops = stop_measurements(sc.t, still)
    heading = [Heading(tk, yaw_rad=y, sigma_rad=HEADING_SIGMA_RAD)
               for tk, y in zip(d["t_mag"], d["yaw_mag"], strict=True)]

    initial = ekf.InitialSigmas(position_m=1.0, velocity_mps=0.05, tilt_rad=np.radians(1.0),
                                yaw_rad=np.radians(5.0))
    config = ekf.FilterConfig(INDUSTRIAL, layout=NAV15, initial=initial)
    P0 = ekf.initial_covariance(sc.truth0, config)
    nav = np.r_[NAV15["dx_e"], NAV15["dv_e"], NAV15["psi_e"]]
    dx0 = np.zeros(NAV15.dim)
    dx0[nav] = np.linalg.cholesky(P0[np.ix_(nav, nav)]) @ d["rng"].standard_normal(9)
    nav0 = inject_error(sc.truth0, dx0, NAV15)
    truth_path = sc.truth(sc.t[::100]).r_e
    distance = float(np.linalg.norm(np.diff(truth_path, axis=0), axis=1).sum())

    runs: dict[str, Any] = {}
    results = {}
    for name, meas in (("zupt", stops), ("zupt_heading", stops + heading)):
        res = ekf.ErrorStateEKF(nav0, config, P0).run(sc.t, sc.dtheta_p, d["dv_p"], meas,
                                                     output_every=10, store_smoother=True)
        err = navigation_errors(res, sc.truth)
        _, _, _, s_att = sigma_ned(res)
        yaw_err = err.euler_err[:, 2]
        runs[name] = {
            "yaw_sigma_end_deg": float(np.degrees(s_att[-1, 2])),
            "yaw_sigma_max_deg": float(np.degrees(s_att[:, 2].max())),
            "yaw_err_rms_deg": float(np.degrees(np.sqrt(np.mean(yaw_err**2)))),
            "yaw_err_end_deg": float(np.degrees(yaw_err[-1])),
            "tilt_err_rms_deg": np.degrees(np.sqrt(np.mean(err.att_err_n[:, :2] ** 2, axis=0))),
            "horizontal_end_m": float(err.horizontal[-1]),
            "horizontal_max_m": float(err.horizontal.max()),
            "vel_err_rms_mps": err.summary().vel_rms_n,
            "n_updates": {k: len(r.t) for k, r in res.innovations.items()},
            "n_rejected": res.n_rejected(),
            "nis_mean": {k: float(r.nis.mean()) for k, r in res.innovations.items()},
        }
        results[name] = (res, err)
    out = {"detection": detection, "distance_m": distance, "duration_s": float(sc.t[-1]),
           "yaw_err_init_deg": float(np.degrees(wrap_angle((nav0.euler - sc.truth0.euler)[2]))),
           **runs, "files": []}
    if plot:

        figs = {}
        for name, (res, err) in results.items():
            figs[f"{name}_errors"] = plot_errors(res, sc.truth, (), errors=err)
            figs[f"{name}_trajectory"] = plot_trajectory(res, sc.truth, ())
        figs["zupt_heading_innovations"] = plot_innovations(results["zupt_heading"][0])
        out["files"] = save_figures(figs, out_dir_for(NAME, out_dir))
    out["runtime_s"] = time.perf_counter() - t0
    if verbose:
        _print(out)
    return out


def _print(out: dict[str, Any]) -> None:
    det = out["detection"]
    print(f"Stop-and-go drive without GNSS: {out['duration_s']:.0f} s, "
          f"{out['distance_m'] / 1000:.2f} km, industrial MEMS IMU at 100 Hz")
    print(f"standstill detection: {det['flagged_s']:.1f} s flagged, {det['at_rest_s']:.1f} s "
          f"truly at rest; precision {det['precision']:.4f}, recall {det['recall']:.3f}")
    print(f"initial heading error {out['yaw_err_init_deg']:+.2f} deg (filter sigma 5 deg)")
    print("                                ZUPT+ZARU   + heading (1 deg, 1 Hz)")
    a, b = out["zupt"], out["zupt_heading"]
    rows = [
        ("yaw sigma at the end [deg]", "yaw_sigma_end_deg", "10.3f"),
        ("yaw error RMS [deg]", "yaw_err_rms_deg", "10.3f"),
        ("yaw error at the end [deg]", "yaw_err_end_deg", "+10.3f"),
        ("horizontal error, end [m]", "horizontal_end_m", "10.2f"),
        ("horizontal error, max [m]", "horizontal_max_m", "10.2f"),
    ]
    for label, key, f in rows:
        print(f"  {label:<28} {a[key]:{f}}   {b[key]:{f}}")
    ta, tb = a["tilt_err_rms_deg"], b["tilt_err_rms_deg"]
    print(f"  {'tilt error RMS N/E [deg]':<28} {ta[0]:.3f}/{ta[1]:.3f}  {tb[0]:.3f}/{tb[1]:.3f}")
    for name, r in (("ZUPT+ZARU", a), ("+ heading", b)):
        print(f"  {name}: " + ", ".join(
            f"{k} {n} (mean NIS {r['nis_mean'][k]:.2f})" for k, n in r["n_updates"].items())
            + f"; {r['n_rejected']} rejected")
    print(f"total {out['runtime_s']:.1f} s")
    for p in out["files"]:
        print(f"wrote {p}")


def _cli(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--blocks", type=int, default=12, help="number of 50 s stop-and-go blocks")
    ap.add_argument("--out", default=None, help="folder for the plots")
    args = ap.parse_args(argv)
    return main(args.seed, n_blocks=args.blocks, plot=True, out_dir=args.out)


if __name__ == "__main__":
    _cli()
