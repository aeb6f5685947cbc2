"""Scalar, tight, vector and deeply coupled tracking on the same drive and constellation.

Simulated correlators (GPS L1 C/A, T = 20 ms, early-late spacing 0.5 chip,
50 bit/s data) for the 10 highest satellites, a tactical-grade IMU at 100 Hz
(:data:`insgnss.imu.TACTICAL`; the deep ramp also with the industrial MEMS
:data:`insgnss.imu.INDUSTRIAL`), a TCXO receiver clock; the four receivers of
:mod:`insgnss.workflows.deep`:

- **scalar**: FLL-assisted third-order PLL (6 Hz, FLL 4 Hz out of phase lock),
  carrier-aided DLL (1 Hz), per channel; position by 1 Hz least squares;
- **tight**: the same discriminators, INS-aided carrier loops (FLL 1 Hz on top of
  the filter's range rate, DLL 0.5 Hz), pseudoranges and range rates into the
  tightly coupled filter (15 INS states plus clock);
- **vector**: the filter's predicted range and range rate steer the NCOs, with a
  kinematic model (white jerk) instead of the INS;
- **deep**: the same with the INS filter.

Scenarios: (a) a C/N0 ramp from 45 dB-Hz down at 0.5 dB/s, ``n_runs`` seeded
Monte Carlo runs per method: the tracking threshold is the median over the runs
of the C/N0 at which half of the satellites have lost lock (bootstrap standard
error); (b) 100 deg turns in 2.5 s at 25 m/s (about 4.7 g peak) at 30 dB-Hz;
(c) 30 s of 25 dB attenuation (urban canyon) and what is tracked afterwards
(no receiver here re-acquires: a dropped scalar channel stays dropped, the
vector and deep NCOs are steered by the filter throughout).

Lock: "receiver" lock is code aligned (true code error below 0.5 chip) *and*
declared by the channel's lock detector (C/N0 estimate above 15 dB-Hz, 1 s
average); "code" lock is the alignment alone (for deep and vector: held by the
filter's prediction, also while the detector rejects the channel).

The table, then ``deep_realtime_factor=`` (60 s, 10 satellites, 50 Hz
accumulations, 100 Hz IMU, wall clock) and, as the last line,
``deep_threshold_gain_db=<number>``: scalar minus deep threshold, receiver
criterion.

Run: ``python examples/deeply_coupled.py [--runs N] [--short] [--detector baseline|sensitive]
[--out DIR]``.
``main()`` writes plots only with ``plot=True``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from insgnss.gnss.tracking import LockDetector
from insgnss.imu import INDUSTRIAL, TACTICAL
from insgnss.workflows.deep import (
    METHODS,
    DeepConfig,
    TrackingRun,
    lock_loss_cn0,
    make_scenario,
    run_tracking,
)

#: The lock detectors compared: the baseline (code lock lost below 15 dB-Hz of C/N0
#: estimated over 1 s, regained above 18) and a more sensitive one (12 / 14 dB-Hz over
#: 3 s: noise alone reads 0 +- 2.9 Hz, so 12 dB-Hz = 15.8 Hz is 5.5 sigma above it).
DETECTORS = {"baseline": DeepConfig(),
             "sensitive": DeepConfig(lock=LockDetector(12.0, 14.0, 0.5), cn0_tau_s=3.0)}

NAME = "deeply_coupled"


def out_dir_for(name: str, out_dir: str | os.PathLike | None = None) -> Path:
    if out_dir is not None:
        return Path(out_dir)
    base = os.environ.get("INSGNSS_EXAMPLES_OUT")
    return Path(base) / name if base else Path("out") / name


def median_and_se(values: Sequence[float], seed: int = 0) -> tuple[float, float]:
    """Median of finite values and its bootstrap standard error (1000 resamples)."""
    v = np.asarray([x for x in values if np.isfinite(x)])
    if v.size == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    boots = np.median(rng.choice(v, size=(1000, v.size)), axis=1)
    return float(np.median(v)), float(boots.std())


def _pos_rms(run: TrackingRun, sel: np.ndarray) -> float:
    e = run.pos_error_e[sel]
    e = e[np.isfinite(e[:, 0])]
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if len(e) else float("nan")


def main(
    seed: int = 0,
    *,
    n_runs: int = 10,
    short: bool = False,
    detector: str = "baseline",
    plot: bool = False,
    out_dir: str | os.PathLike | None = None,
    verbose: bool = True,
) -> dict[str, Any]:
    """Run the three scenarios for the four methods; print the table; return the numbers.

    ``detector``: ``"baseline"`` or ``"sensitive"`` (:data:`DETECTORS`), the same
    for all four receivers.

    ``short=True`` (for the test suite, < 60 s): 2 runs per method, a 1.5 dB/s
    ramp from 36 dB-Hz, a 12 s manoeuvre, a 24 s drive with 8 s of attenuation,
    a 6 s speed run.

    Returns
    -------
    dict
        ``threshold[method]`` = (median, standard error) [dB-Hz] (receiver
        criterion), ``threshold_code[method]`` (code criterion, NaN-runs left
        out; ``never_lost_code[method]`` counts them), ``thresholds`` (every run),
        ``threshold_mems_deep``, ``pos_rms_ramp`` (C/N0 >= 30 dB-Hz),
        ``manoeuvre`` and ``canyon`` per method (``pos_rms``, ``min_tracked``,
        ``tracked_end``), ``gain_db`` (scalar minus deep) with ``gain_se_db``,
        ``gain_vs_tight_db``, ``realtime_factor`` (wall), ``realtime_factor_cpu``,
        ``runtime_s``, ``files``.
    """
    t_start = time.perf_counter()
    if detector not in DETECTORS:
        raise ValueError(f"Expected `detector` one of {sorted(DETECTORS)}, got {detector!r}")
    cfg = DETECTORS[detector]
    if short:
        n_runs = min(n_runs, 2)
        ramp = dict(cn0_start_dbhz=36.0, ramp_start_s=3.0, ramp_db_per_s=1.5, cn0_end_dbhz=10.0)
        man_s, canyon_kw, speed_s = 12.0, dict(duration_s=24.0, canyon=(6.0, 14.0, 25.0)), 6.0
    else:
        ramp = dict(cn0_start_dbhz=45.0, ramp_start_s=10.0, ramp_db_per_s=0.5, cn0_end_dbhz=8.0)
        man_s, canyon_kw, speed_s = 40.0, dict(duration_s=80.0, canyon=(20.0, 50.0, 25.0)), 60.0
    out: dict[str, Any] = {"n_runs": n_runs, "ramp": ramp, "detector": detector}
    thr: dict[str, list[float]] = {m: [] for m in METHODS}
    thr_code: dict[str, list[float]] = {m: [] for m in METHODS}
    pos30: dict[str, list[float]] = {m: [] for m in METHODS}
    ramp_runs: dict[str, list[TrackingRun]] = {m: [] for m in METHODS}
    mems: list[float] = []
    for r in range(n_runs):
        sc = make_scenario("ramp", rng=seed + r, **ramp)  # type: ignore[arg-type]
        for method in METHODS:
            run = run_tracking(sc, method, config=cfg,  # type: ignore[arg-type]
                               rng=1000 + seed + r)
            thr[method].append(lock_loss_cn0(run))
            thr_code[method].append(lock_loss_cn0(run, criterion="code"))
            pos30[method].append(_pos_rms(run, run.cn0_dbhz.mean(axis=1) >= 30.0))
            ramp_runs[method].append(run)
        sc_m = make_scenario("ramp", imu=INDUSTRIAL, rng=seed + r, **ramp)  # type: ignore[arg-type]
        mems.append(lock_loss_cn0(run_tracking(sc_m, "deep", config=cfg, rng=1000 + seed + r)))
    out["thresholds"] = thr
    out["threshold"] = {m: median_and_se(thr[m]) for m in METHODS}
    out["threshold_code"] = {m: median_and_se(thr_code[m]) for m in METHODS}
    out["never_lost_code"] = {m: int(np.sum(~np.isfinite(thr_code[m]))) for m in METHODS}
    out["threshold_mems_deep"] = median_and_se(mems)
    out["pos_rms_ramp"] = {m: float(np.nanmean(pos30[m])) for m in METHODS}

    scenarios = {"manoeuvre": make_scenario("manoeuvre", duration_s=man_s, cn0_dbhz=30.0,
                                            rng=seed + 500),
                 "canyon": make_scenario("canyon", rng=seed + 600, **canyon_kw)}  # type: ignore[arg-type]
    runs_bc: dict[str, dict[str, TrackingRun]] = {}
    for key, sc in scenarios.items():
        out[key] = {}
        runs_bc[key] = {}
        for method in METHODS:
            run = run_tracking(sc, method, config=cfg, rng=2000 + seed)  # type: ignore[arg-type]
            lk = run.code_lock & run.detector_lock
            out[key][method] = {"pos_rms": _pos_rms(run, np.ones(len(run.t), dtype=bool)),
                                "min_tracked": int(lk.sum(axis=1).min()),
                                "tracked_end": int(lk[-1].sum())}
            runs_bc[key][method] = run
    out["peak_accel_mps2"] = float(np.max(np.linalg.norm(
        np.diff(scenarios["manoeuvre"].truth.v_ant_e, axis=0), axis=1) / 0.02))

    sc = make_scenario("constant", duration_s=speed_s, cn0_dbhz=45.0, imu=TACTICAL, rng=seed + 700)
    run = run_tracking(sc, "deep", rng=seed + 700)
    out["realtime_factor"] = speed_s / run.runtime_s
    out["realtime_factor_cpu"] = speed_s / run.cpu_s
    s, s_se = out["threshold"]["scalar"]
    t, t_se = out["threshold"]["tight"]
    d, d_se = out["threshold"]["deep"]
    out["gain_db"] = s - d
    out["gain_se_db"] = float(np.hypot(s_se, d_se))
    out["gain_vs_tight_db"] = t - d
    out["files"] = []
    if plot:
        out["files"] = _plot(ramp_runs, runs_bc, scenarios, out_dir_for(NAME, out_dir))
    out["runtime_s"] = time.perf_counter() - t_start
    if verbose:
        _print(out)
    return out


def _fmt(v: tuple[float, float]) -> str:
    return "   -   " if not np.isfinite(v[0]) else f"{v[0]:5.1f}+-{v[1]:.1f}"


def _print(out: dict[str, Any]) -> None:
    r = out["ramp"]
    print(f"Deep coupling: 10 satellites, T = 20 ms, tactical IMU at 100 Hz; ramp from "
          f"{r['cn0_start_dbhz']:.0f} dB-Hz at {r['ramp_db_per_s']} dB/s, {out['n_runs']} runs "
          f"per method, {out['detector']} lock detector; manoeuvre peak "
          f"{out['peak_accel_mps2'] / 9.81:.1f} g at 30 dB-Hz")
    print("method   threshold [dB-Hz]    code-lock thr.    pos RMS [m]   manoeuvre:       "
          "canyon:")
    print("         receiver (50 %)      (runs never lost) C/N0>=30     pos RMS  min sats "
          "pos RMS  sats after")
    for m in METHODS:
        man, can = out["manoeuvre"][m], out["canyon"][m]
        code = out["threshold_code"][m]
        never = out["never_lost_code"][m]
        code_s = f"{_fmt(code)} ({never})" if np.isfinite(code[0]) else f"  never ({never})"
        print(f"{m:8s} {_fmt(out['threshold'][m]):>12s}       {code_s:>16s}  "
              f"{out['pos_rms_ramp'][m]:8.2f}   {man['pos_rms']:9.2f} {man['min_tracked']:6d}  "
              f"{can['pos_rms']:9.2f} {can['tracked_end']:6d}")
    print(f"deep with the industrial MEMS IMU: threshold {_fmt(out['threshold_mems_deep'])} dB-Hz")
    print(f"deep below scalar {out['gain_db']:.1f} +- {out['gain_se_db']:.1f} dB, below tight "
          f"{out['gain_vs_tight_db']:.1f} dB (targets 6 and 3 dB)")
    print(f"runtime {out['runtime_s']:.0f} s; deep CPU real-time factor "
          f"{out['realtime_factor_cpu']:.1f}")
    for p in out["files"]:
        print(f"wrote {p}")
    print(f"deep_realtime_factor={out['realtime_factor']:.1f}")
    print(f"deep_threshold_gain_db={out['gain_db']:.2f}")


def _plot(ramp_runs: dict[str, list[TrackingRun]], runs_bc: dict[str, dict[str, TrackingRun]],
          scenarios: dict[str, Any], folder: Path) -> list[str]:
    from matplotlib.figure import Figure

    from insgnss.gnss.tracking import CA_CHIP_M, CodeLoop, dll_jitter_chips

    folder.mkdir(parents=True, exist_ok=True)
    files = []
    colors = {"scalar": "C3", "tight": "C1", "vector": "C2", "deep": "C0"}
    bins = np.arange(8.0, 46.0, 1.0)
    # 1. tracking error against C/N0 (channels in receiver lock)
    fig = Figure(figsize=(8, 5))
    ax = fig.add_subplot()
    for m, runs in ramp_runs.items():
        c = np.concatenate([r.cn0_dbhz.ravel() for r in runs])
        e = np.concatenate([r.code_error_m.ravel() for r in runs])
        ok = np.concatenate([(r.code_lock & r.detector_lock).ravel() for r in runs])
        idx = np.digitize(c, bins)
        centre, rms = [], []
        for b in range(1, len(bins)):
            sel = (idx == b) & ok
            if sel.sum() > 200:
                centre.append(bins[b - 1] + 0.5)
                rms.append(np.sqrt(np.mean(e[sel] ** 2)))
        ax.semilogy(centre, rms, "o-", color=colors[m], ms=3, label=m)
    cc = np.linspace(15, 45, 61)
    ax.semilogy(cc, CA_CHIP_M * dll_jitter_chips(cc, CodeLoop(1.0, 0.02).discrete_bandwidth_hz,
                                                  0.02, 0.5), "k--", lw=1,
                label="DLL 1 Hz thermal-noise formula")
    ax.set_xlabel("C/N0 [dB-Hz]")
    ax.set_ylabel("RMS code tracking error [m]")
    ax.set_title("Code tracking error against C/N0 (ramp runs, channels in lock)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend()
    path = folder / "tracking_error_vs_cn0.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    files.append(str(path))
    # 2. lock status along the ramp
    fig = Figure(figsize=(8, 5))
    ax = fig.add_subplot()
    for m, runs in ramp_runs.items():
        c = runs[0].cn0_dbhz.mean(axis=1)
        frac = np.mean([(r.code_lock & r.detector_lock).mean(axis=1) for r in runs], axis=0)
        code = np.mean([r.code_lock.mean(axis=1) for r in runs], axis=0)
        ax.plot(c, frac, color=colors[m], label=f"{m} (aligned and declared)")
        ax.plot(c, code, color=colors[m], ls=":", lw=1)
    ax.axhline(0.5, color="k", lw=0.5)
    ax.invert_xaxis()
    ax.set_xlabel("C/N0 along the ramp [dB-Hz]")
    ax.set_ylabel("fraction of satellites in lock")
    ax.set_title("Lock along the ramp (dotted: code aligned, whatever the detector says)")
    ax.grid(True, lw=0.3)
    ax.legend(loc="lower left")
    path = folder / "lock_along_ramp.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    files.append(str(path))
    # 3. manoeuvre and canyon: satellites tracked over time
    fig = Figure(figsize=(9, 6))
    axes = fig.subplots(2, 1)
    for ax, key in zip(axes, ("manoeuvre", "canyon"), strict=True):
        for m, run in runs_bc[key].items():
            ax.plot(run.t, (run.code_lock & run.detector_lock).sum(axis=1), color=colors[m],
                    label=m, lw=1.2)
        ax.set_ylabel("satellites in lock")
        ax.grid(True, lw=0.3)
        ax.set_title(key)
    ax2 = axes[0].twinx()
    sc = scenarios["manoeuvre"]
    acc = np.linalg.norm(np.diff(sc.truth.v_ant_e, axis=0), axis=1) / sc.T_s / 9.81
    ax2.plot(sc.t_mid, acc, color="0.6", lw=0.8)
    ax2.set_ylabel("acceleration [g]", color="0.4")
    c = runs_bc["canyon"]["deep"].cn0_dbhz.mean(axis=1)
    ax3 = axes[1].twinx()
    ax3.plot(runs_bc["canyon"]["deep"].t, c, color="0.6", lw=0.8)
    ax3.set_ylabel("mean C/N0 [dB-Hz]", color="0.4")
    axes[0].legend(loc="lower left")
    axes[1].set_xlabel("time [s]")
    path = folder / "manoeuvre_canyon.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    files.append(str(path))
    return files


def _cli(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--short", action="store_true")
    ap.add_argument("--detector", choices=sorted(DETECTORS), default="baseline")
    ap.add_argument("--out", default=None, help="folder for the plots")
    args = ap.parse_args(argv)
    return main(args.seed, n_runs=args.runs, short=args.short, detector=args.detector, plot=True,
                out_dir=args.out)


if __name__ == "__main__":
    _cli()
