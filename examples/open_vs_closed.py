"""Open loop against closed loop: the same data through both modes.

Closed loop feeds the estimated errors back into the strapdown after every
update, so the linearisation point stays near the truth. Open loop lets the
strapdown run free on the raw IMU data and only corrects its output; the
linear error model (6.1) must then describe the *total* error of the free
solution, which it does only while that error is small (seed, "open vs.
closed loop"; :mod:`insgnss.ekf`).

Two cases:

A. Tactical IMU, the 20-minute car drive of ``loosely_coupled.py`` (two 60 s
   GNSS outages), the start perturbed by a draw from the initial covariance
   (5 m, 0.5 m/s, 1 deg tilt, 5 deg heading). The free solution drifts by tens
   of kilometres (the initial tilt alone drives a Schuler oscillation of
   ``R * tilt``), but its attitude error stays within a few degrees, so the
   linear model holds and both modes give nearly the same answer.
B. Consumer MEMS IMU (100 deg/h gyro and 2 mg accelerometer turn-on biases),
   a 10-minute drive with GNSS throughout, and an initial heading error of
   20 deg (the filter is told: yaw sigma 20 deg). The free solution's attitude
   error stays near 20 deg and its position error grows to ~100 km; the
   neglected second-order terms (``|psi|^2 |f| / 2`` is 0.6 m/s^2 at 20 deg)
   make the predicted innovations wrong. A plain chi-square gate would reject
   the fixes as outliers and the open-loop estimate would diverge; the
   library's gate fades them in instead (``docs/reliability.md``), so the
   position follows the GNSS, but the tilt errors are several times those of
   closed loop and the velocity NIS is far above the 3 of a consistent
   filter: the covariance no longer describes the error. A third run with the
   gates disabled shows the same. Closed loop copes with the same 20 deg.

Run: ``python examples/open_vs_closed.py [--seed N] [--out DIR]``; plots go to
``DIR`` (default ``out/open_vs_closed`` or ``$INSGNSS_EXAMPLES_OUT/open_vs_closed``).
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
from insgnss.analysis.plots import plot_errors, plot_trajectory, save_figures
from insgnss.analysis.report import NavigationErrors, navigation_errors
from insgnss.attitude import rotvec_to_dcm
from insgnss.errors import NAV15
from insgnss.imu import CONSUMER_MEMS, TACTICAL, ImuSpec
from insgnss.measurements import inject_error
from insgnss.sim.scenarios import Scenario, car_drive
from insgnss.strapdown import NavSeries

NAME = "open_vs_closed"
OUTAGES_A = ((400.0, 460.0), (800.0, 860.0))


def out_dir_for(name: str, out_dir: str | os.PathLike | None = None) -> Path:
    """``out_dir``, else ``$INSGNSS_EXAMPLES_OUT/name``, else ``out/name``."""
    if out_dir is not None:
        return Path(out_dir)
    base = os.environ.get("INSGNSS_EXAMPLES_OUT")
    return Path(base) / name if base else Path("out") / name


def _run(
    sc: Scenario,
    imu: ImuSpec,
    nav0: Any,
    initial: ekf.InitialSigmas,
    closed_loop: bool,
    outages: Sequence[tuple[float, float]] = (),
    gates: dict[str, float] | None = None,
) -> tuple[ekf.FilterResult, NavigationErrors]:
    config = ekf.FilterConfig(imu, layout=NAV15, closed_loop=closed_loop, initial=initial,
                              gates=gates or {})
    P0 = ekf.initial_covariance(sc.truth0, config)
    res = ekf.ErrorStateEKF(nav0, config, P0).run(
        sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, output_every=10, outages=outages)
    return res, navigation_errors(res, sc.truth)


def free_solution(res: ekf.FilterResult) -> NavSeries:
    """The free-running strapdown of an open-loop run at ``t_epoch``.

    Open loop outputs ``free corrected by x`` (:func:`insgnss.measurements.correct_state`),
    and ``x`` is recorded, so the free solution is the output with ``x``
    put back (:func:`insgnss.measurements.inject_error`, its exact inverse).
    """
    sol, x, lay = res.solution_epoch, res.x, res.layout
    return NavSeries(sol.t, sol.r_e + x[:, lay["dx_e"]], sol.v_e + x[:, lay["dv_e"]],
                     rotvec_to_dcm(-x[:, lay["psi_e"]]) @ sol.C_pe)


def _row(res: ekf.FilterResult, err: NavigationErrors) -> dict[str, Any]:
    s = err.summary()
    return {
        "pos_rms_n": s.pos_rms_n, "pos_rms_3d": float(np.sqrt(np.sum(s.pos_rms_n**2))),
        "horizontal_max": s.horizontal_max, "vel_rms_n": s.vel_rms_n,
        "att_rms_deg": np.degrees(s.att_rms_n), "att_max_deg": np.degrees(s.att_max_n),
        "n_rejected": res.n_rejected(),
        "nis_mean": {k: float(r.nis.mean()) for k, r in res.innovations.items()},
        "n_updates": sum(len(r.t) for r in res.innovations.values()),
    }


def case_a(seed: int, duration_s: float = 1200.0,
           outages: Sequence[tuple[float, float]] = OUTAGES_A) -> dict[str, Any]:
    """Tactical IMU: both modes agree (returns the numbers and the runs)."""
    rng = np.random.default_rng(seed)
    sc = car_drive(duration_s, TACTICAL, rng=rng)
    initial = ekf.InitialSigmas()
    P0 = ekf.initial_covariance(sc.truth0, ekf.FilterConfig(TACTICAL, initial=initial))
    nav = np.r_[NAV15["dx_e"], NAV15["dv_e"], NAV15["psi_e"]]
    dx0 = np.zeros(NAV15.dim)
    dx0[nav] = np.linalg.cholesky(P0[np.ix_(nav, nav)]) @ rng.standard_normal(9)
    nav0 = inject_error(sc.truth0, dx0, NAV15)
    closed, e_closed = _run(sc, TACTICAL, nav0, initial, True, outages)
    opened, e_open = _run(sc, TACTICAL, nav0, initial, False, outages)
    # how far the two solutions are apart, and how far the free strapdown drifted
    diff = e_open.pos_err_n - e_closed.pos_err_n
    free = navigation_errors(free_solution(opened), sc.truth)
    return {
        "closed": _row(closed, e_closed), "open": _row(opened, e_open),
        "outages": [(float(x), float(y)) for x, y in outages],
        "max_difference_m": float(np.abs(diff).max()),
        "rms_difference_m": float(np.sqrt(np.mean(np.sum(diff**2, axis=1)))),
        "initial_yaw_error_deg": float(np.degrees(-(sc.truth0.C_ne.T @ dx0[NAV15["psi_e"]])[2])),
        "free_solution_error_end_m": float(free.horizontal[-1]),
        "free_solution_att_max_deg": float(np.degrees(np.abs(free.att_err_n).max())),
        "_runs": (sc, closed, e_closed, opened, e_open),
    }


def case_b(seed: int, duration_s: float = 600.0, yaw_error_deg: float = 20.0) -> dict[str, Any]:
    """Consumer MEMS with a 20 deg heading error: open loop fails."""
    sc = car_drive(duration_s, CONSUMER_MEMS, rng=seed + 1000)
    initial = ekf.InitialSigmas(position_m=2.0, velocity_mps=0.1, tilt_rad=np.radians(1.0),
                                yaw_rad=np.radians(yaw_error_deg))
    dx0 = np.zeros(NAV15.dim)
    # yaw(computed) - yaw(true) = +yaw_error  <=>  psi_n = [0, 0, -yaw_error]
    dx0[NAV15["psi_e"]] = sc.truth0.C_ne @ np.array([0.0, 0.0, -np.radians(yaw_error_deg)])
    nav0 = inject_error(sc.truth0, dx0, NAV15)
    closed, e_closed = _run(sc, CONSUMER_MEMS, nav0, initial, True)
    opened, e_open = _run(sc, CONSUMER_MEMS, nav0, initial, False)
    no_gate = {"gnss_pos": 1.0, "gnss_vel": 1.0}
    ungated, e_ungated = _run(sc, CONSUMER_MEMS, nav0, initial, False, gates=no_gate)
    free = navigation_errors(free_solution(opened), sc.truth)
    rc, ro, ru = _row(closed, e_closed), _row(opened, e_open), _row(ungated, e_ungated)
    return {
        "closed": rc, "open": ro, "open_no_gate": ru,
        "rms_ratio": ro["pos_rms_3d"] / rc["pos_rms_3d"],
        "rms_ratio_no_gate": ru["pos_rms_3d"] / rc["pos_rms_3d"],
        "free_solution_error_end_m": float(free.horizontal[-1]),
        "free_solution_att_max_deg": float(np.degrees(np.abs(free.att_err_n).max())),
        "yaw_error_deg": yaw_error_deg,
        "_runs": (sc, closed, e_closed, opened, e_open),
    }


def main(
    seed: int = 1,
    *,
    duration_a_s: float = 1200.0,
    duration_b_s: float = 600.0,
    plot: bool = False,
    out_dir: str | os.PathLike | None = None,
    verbose: bool = True,
) -> dict[str, Any]:
    """Run both cases, print the comparison, return the numbers.

    Returns
    -------
    dict
        ``a`` and ``b``: per mode (``closed``, ``open``, and in ``b``
        ``open_no_gate``) the position RMS per NED axis and 3-D [m], maximum
        horizontal error [m], velocity and attitude RMS, rejected updates;
        ``a["max_difference_m"]`` (largest open-minus-closed position
        difference), ``b["rms_ratio"]`` (open / closed 3-D position RMS);
        ``runtime_s``, ``files``.
    """
    t0 = time.perf_counter()
    a = case_a(seed, duration_a_s, [w for w in OUTAGES_A if w[1] < duration_a_s])
    b = case_b(seed, duration_b_s)
    files: list[Path] = []
    if plot:

        figs = {}
        for tag, case in (("a", a), ("b", b)):
            sc, closed, e_closed, opened, e_open = case["_runs"]
            figs[f"{tag}_closed_errors"] = plot_errors(closed, sc.truth, errors=e_closed)
            figs[f"{tag}_open_errors"] = plot_errors(opened, sc.truth, errors=e_open)
            figs[f"{tag}_open_trajectory"] = plot_trajectory(opened, sc.truth)
        files = save_figures(figs, out_dir_for(NAME, out_dir))
    for case in (a, b):
        case.pop("_runs")
    out = {"a": a, "b": b, "files": files, "runtime_s": time.perf_counter() - t0}
    if verbose:
        _print(out, duration_a_s, duration_b_s)
    return out


def _line(name: str, r: dict[str, Any]) -> str:
    p = r["pos_rms_n"]
    a = r["att_rms_deg"]
    nis = "/".join(f"{v:.1f}" for v in r["nis_mean"].values())
    return (f"  {name:<19} position RMS N/E/D {p[0]:9.3f} {p[1]:9.3f} {p[2]:9.3f} m, "
            f"max horiz. {r['horizontal_max']:9.2f} m; psi RMS {a[0]:.3f} {a[1]:.3f} "
            f"{a[2]:.3f} deg; NIS pos/vel {nis}; {r['n_rejected']}/{r['n_updates']} rejected")


def _print(out: dict[str, Any], da: float, db: float) -> None:
    a, b = out["a"], out["b"]
    gaps = ", ".join(f"{x:.0f}-{y:.0f} s" for x, y in a["outages"]) or "none"
    print(f"A. tactical IMU, {da:.0f} s car drive, GNSS outages {gaps}, initial heading error "
          f"{a['initial_yaw_error_deg']:+.2f} deg")
    print(_line("closed loop", a["closed"]))
    print(_line("open loop", a["open"]))
    print(f"  open minus closed: max {a['max_difference_m']:.3f} m, RMS "
          f"{a['rms_difference_m']:.3f} m; the free strapdown ended "
          f"{a['free_solution_error_end_m']:.0f} m off with attitude errors up to "
          f"{a['free_solution_att_max_deg']:.2f} deg (still linear)")
    print(f"B. consumer MEMS IMU, {db:.0f} s car drive, GNSS throughout, initial heading error "
          f"{b['yaw_error_deg']:.0f} deg")
    print(_line("closed loop", b["closed"]))
    print(_line("open loop", b["open"]))
    print(_line("open loop, no gate", b["open_no_gate"]))
    print(f"  the free strapdown ended {b['free_solution_error_end_m']:.0f} m off with attitude "
          f"errors up to {b['free_solution_att_max_deg']:.1f} deg; "
          f"open/closed position RMS ratio {b['rms_ratio']:.3g} "
          f"({b['rms_ratio_no_gate']:.3g} without the gate)")
    print(f"total {out['runtime_s']:.1f} s")
    for p in out["files"]:
        print(f"wrote {p}")


def _cli(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration-a", type=float, default=1200.0, help="case A drive [s]")
    ap.add_argument("--duration-b", type=float, default=600.0, help="case B drive [s]")
    ap.add_argument("--out", default=None, help="folder for the plots")
    args = ap.parse_args(argv)
    return main(args.seed, duration_a_s=args.duration_a, duration_b_s=args.duration_b,
                plot=True, out_dir=args.out)


if __name__ == "__main__":
    _cli()
