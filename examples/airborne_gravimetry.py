"""Airborne strapdown gravimetry: a simulated survey, the 18-state filter and the RTS smoother.

The survey: a lead-in with an S-turn, then four straight 20 km lines at 70 m/s
and 2500 m height joined by 120 s half-circle turns (lines 5.3 km apart),
31.5 minutes of flight in all. The true gravity is normal gravity plus the
field of 60 buried point masses (down component 20 mGal RMS at flight height,
correlation distance ~16 km), so the simulated accelerometers sense it. The
IMU is navigation grade (:data:`insgnss.imu.GRAVIMETRY_IMU`: the
numbers of ``insgnss.imu.NAVIGATION`` with a 1 ug in-run accelerometer
stability, 25 ug turn-on bias) at 50 Hz; GNSS antenna positions (2 cm, PPK)
and velocities (2 cm/s) at 10 Hz.

The closed-loop 18-state filter estimates the gravity-model error ``dg_e`` as a
first-order Gauss-Markov process whose sigma and correlation time come from
the field's statistics; the RTS smoother (:mod:`insgnss.smoother`) runs
backwards over the filter's records. The report gives the RMS of estimated
minus true down component on the lines for the forward filter, the smoother,
and the smoother low-passed to a 2 km half-wavelength (the same zero-phase
Butterworth filter on estimate and truth), each after removing one constant
(the level that a ground tie would fix; see ``docs/gravimetry.md``).

Run: ``python examples/airborne_gravimetry.py [--lines N] [--length-km L] [--seed S]
[--out DIR]``; the plots go to ``DIR`` (default ``out/airborne_gravimetry``, or
``$INSGNSS_EXAMPLES_OUT/airborne_gravimetry``). ``main()`` writes nothing unless
``plot=True``. The last printed line is ``gravimetry_rms_mgal=<number>``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from insgnss.analysis.plots import save_figures
from insgnss.imu import MGAL
from insgnss.sim.airborne import Survey, airborne_survey
from insgnss.workflows.survey_study import Assessment, SurveyRun, assess, run_survey

NAME = "airborne_gravimetry"
HALF_WAVELENGTH_M = 2000.0


def out_dir_for(name: str, out_dir: str | os.PathLike | None = None) -> Path:
    """``out_dir``, else ``$INSGNSS_EXAMPLES_OUT/name``, else ``out/name``."""
    if out_dir is not None:
        return Path(out_dir)
    base = os.environ.get("INSGNSS_EXAMPLES_OUT")
    return Path(base) / name if base else Path("out") / name


def main(
    n_lines: int = 4,
    line_length_m: float = 20e3,
    seed: int = 0,
    *,
    imu_rate_hz: float = 50.0,
    plot: bool = False,
    out_dir: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Simulate, filter, smooth, score; print the report and return the figures.

    Returns
    -------
    dict
        ``forward_rms_mgal``, ``smoothed_rms_mgal``, ``smoothed_lp_rms_mgal``
        (level-adjusted, down component, on the lines), their unadjusted
        ``*_raw_mgal`` and the ``level_mgal``, ``forward_lp_rms_mgal``,
        ``inside_3sigma``, the GM model, the timings [s] and the survey size.
    """
    t0 = time.perf_counter()
    survey = airborne_survey(n_lines, line_length_m, rng=seed, imu_rate_hz=imu_rate_hz)
    t_sim = time.perf_counter() - t0
    run = run_survey(survey)
    a = assess(survey, run, half_wavelength_m=HALF_WAVELENGTH_M)
    t_total = time.perf_counter() - t0
    out = {
        "forward_rms_mgal": a.forward_score.rms_mgal,
        "smoothed_rms_mgal": a.smoothed_score.rms_mgal,
        "forward_lp_rms_mgal": a.forward_lp_score.rms_mgal,
        "smoothed_lp_rms_mgal": a.smoothed_lp_score.rms_mgal,
        "forward_raw_mgal": a.forward_score.rms_raw_mgal,
        "smoothed_lp_raw_mgal": a.smoothed_lp_score.rms_raw_mgal,
        "level_mgal": a.smoothed_lp_score.level_mgal,
        "inside_3sigma": a.inside_3sigma,
        "gm_sigma_mgal": run.gravity.sigma / MGAL,
        "gm_tau_s": run.gravity.tau,
        "duration_s": survey.duration_s,
        "line_km": survey.line_length_m / 1e3,
        "n_records": len(run.result.t_epoch),
        "seconds_simulate": t_sim,
        "seconds_filter": run.seconds_filter,
        "seconds_smoother": run.seconds_smoother,
        "seconds_total": t_total,
    }
    _print(out, survey, run, a)
    if plot:
        out["files"] = _plots(survey, a, out_dir_for(NAME, out_dir))
    print(f"gravimetry_rms_mgal={out['smoothed_lp_rms_mgal']:.3f}")
    return out


def _print(out: dict[str, Any], survey: Survey, run: SurveyRun, a: Assessment) -> None:
    sc = survey.scenario
    st = run.stats
    n_lines = len(survey.lines)
    print(f"survey: {n_lines} lines x {survey.line_length_m / n_lines / 1e3:.1f} km at "
          f"{survey.speed_mps:.0f} m/s, {survey.height_m:.0f} m; "
          f"{out['duration_s'] / 60:.1f} min flight")
    print(f"IMU: {sc.imu.name}, {len(sc.t)} samples at "
          f"{1.0 / np.median(np.diff(sc.t)):.0f} Hz; GNSS: {len(sc.gnss.t)} epochs at 10 Hz, "
          "2 cm / 2 cm/s")
    print(f"field: down sigma {st.sigma_down / MGAL:.1f} mGal, north {st.sigma_north / MGAL:.1f}, "
          f"east {st.sigma_east / MGAL:.1f}; correlation distance "
          f"{st.corr_distance_m / 1e3:.1f} km")
    print(f"GM model of dg_e: sigma {out['gm_sigma_mgal']:.1f} mGal, tau {out['gm_tau_s']:.0f} s "
          f"(= {st.corr_distance_m / 1e3:.1f} km / {survey.speed_mps:.0f} m/s)")
    print("down component on the lines [mGal]   RMS    RMS(raw)  level")
    for label, s in (("forward filter", a.forward_score),
                     ("smoothed", a.smoothed_score),
                     (f"forward, low-passed {a.half_wavelength_m / 1e3:g} km", a.forward_lp_score),
                     (f"smoothed, low-passed {a.half_wavelength_m / 1e3:g} km",
                      a.smoothed_lp_score)):
        print(f"  {label:<34s} {s.rms_mgal:6.3f}  {s.rms_raw_mgal:7.3f}  {s.level_mgal:6.2f}")
    print(f"smoothed down error inside 3 sigma: {100 * out['inside_3sigma']:.1f} % of the "
          f"line epochs (mean sigma {a.smoothed.sigma_down[a.mask].mean() / MGAL:.2f} mGal)")
    rest = (out["seconds_total"] - out["seconds_simulate"] - out["seconds_filter"]
            - out["seconds_smoother"])
    print(f"time: simulate {out['seconds_simulate']:.1f} s, filter {out['seconds_filter']:.1f} s "
          f"({out['n_records']} records, {1e3 * out['seconds_filter'] / out['n_records']:.2f} "
          f"ms each), smoother {out['seconds_smoother']:.1f} s, field statistics and "
          f"scoring {rest:.1f} s; total {out['seconds_total']:.1f} s")


def _plots(survey: Survey, a: Assessment, out: Path) -> list:
    from matplotlib.figure import Figure


    t = a.truth.t
    figs = {}
    n = len(survey.lines)
    fig = Figure(figsize=(11, 2.6 * n), layout="constrained")
    axes = fig.subplots(n, 1, squeeze=False)[:, 0]
    for ax, (t0, t1), j in zip(axes, survey.lines, range(n), strict=True):
        k = (t >= t0) & (t <= t1)
        d_km = (t[k] - t0) * survey.speed_mps / 1e3
        sig = a.smoothed.sigma_down[k] / MGAL
        level = a.smoothed_lp_score.level_mgal
        ax.fill_between(d_km, a.smoothed.down[k] / MGAL - level - 3 * sig,
                        a.smoothed.down[k] / MGAL - level + 3 * sig, color="C1", alpha=0.15,
                        label="smoothed +-3 sigma")
        ax.plot(d_km, a.forward.down[k] / MGAL - a.forward_score.level_mgal, color="C0",
                lw=0.5, label="forward filter")
        ax.plot(d_km, a.smoothed_lp[k] / MGAL - level, color="C1",
                label=f"smoothed, low-passed {a.half_wavelength_m / 1e3:g} km")
        ax.plot(d_km, a.truth.down[k] / MGAL, "k", lw=0.8, label="truth")
        ax.plot(d_km, a.truth_lp[k] / MGAL, "k--", lw=0.8, label="truth, low-passed")
        ax.set_ylabel(f"line {j + 1}\ndown [mGal]")
        lo = min(a.truth.down[k].min(), a.smoothed_lp[k].min() - level * MGAL) / MGAL
        hi = max(a.truth.down[k].max(), a.smoothed_lp[k].max() - level * MGAL) / MGAL
        ax.set_ylim(lo - 8, hi + 8)
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("distance along the line [km]")
    fig.suptitle("Gravity disturbance, down component (estimates level-adjusted)")
    figs["down_along_lines"] = fig

    fig = Figure(figsize=(11, 7), layout="constrained")
    ax = fig.subplots(3, 1, sharex=True)
    names = ("north", "east", "down")
    for c in range(3):
        err = (a.smoothed.ned[:, c] - a.truth.ned[:, c]) / MGAL
        ax[c].plot(t, err, color="C1", lw=0.6, label="smoothed - truth")
        ax[c].plot(t, 3 * a.smoothed.sigma_ned[:, c] / MGAL, "C1:", lw=0.8, label="+-3 sigma")
        ax[c].plot(t, -3 * a.smoothed.sigma_ned[:, c] / MGAL, "C1:", lw=0.8)
        for t0, t1 in survey.lines:
            ax[c].axvspan(t0, t1, color="0.9", zorder=0)
        ax[c].set_ylabel(f"{names[c]} [mGal]")
    ax[0].legend(loc="upper right", fontsize=7)
    ax[-1].set_xlabel("time [s] (grey: survey lines)")
    fig.suptitle("Smoothed disturbance errors, NED, with the smoother's 3 sigma (no level removed)")
    figs["errors_ned"] = fig
    return save_figures(figs, out)


def _cli(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=4)
    ap.add_argument("--length-km", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    return main(args.lines, args.length_km * 1e3, args.seed, plot=True, out_dir=args.out)


if __name__ == "__main__":
    _cli()
