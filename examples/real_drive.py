"""The shipped car drive, closed loop, scored through simulated GNSS outages.

A consumer MEMS IMU (TDK ICM-45686) and an RTK receiver on a car
(``insgnss/data/README.md``). Everything goes through the front door,
:func:`insgnss.workflows.loosely.loosely_coupled`: the filter starts at rest at
the first IMU sample, levelled from the first standstill, with the heading from
the GNSS course over ground of the first metres driven (before the first
outage) carried back through the gyros; ZUPT and ZARU at the stops the IMU
detects, the non-holonomic constraint while moving. GNSS is withheld in
outages of ``outage_s`` separated by ``gnss_s`` of GNSS, from 40 s after the
start of the GNSS data to 30 s before its end; each outage is scored against the withheld RTK fixes
(``docs/real_data.md``).

Run ``python examples/real_drive.py`` (15 s outages, 30 s of GNSS between)
or ``python examples/real_drive.py 30 60``; ``--no-zupt``, ``--no-nhc``,
``--noise-from-data`` (the white noise set by :func:`insgnss.workflows.tuning.tune_noise`
instead of the hand factors), ``--plot [--out DIR]``, ``--set FIELD=VALUE`` for any
:class:`DriveSetup` field (e.g. ``--set imu_time_offset=False``). The last printed line is
``outage_max_horizontal_rms_m=<number>``.
"""

from __future__ import annotations

import argparse
import ast
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from insgnss.analysis.outages import OutageSummary, outage_schedule, score_outages
from insgnss.analysis.plots import local_ned, save_figures
from insgnss.ekf import FilterResult
from insgnss.errors import StateLayout
from insgnss.imu import ImuSpec
from insgnss.imu_data import ImuData
from insgnss.io.datasets import load_rtklibexplorer_drive
from insgnss.io.pos import GnssSolution
from insgnss.measurements import Measurement
from insgnss.workflows.loosely import LooselyCoupled, loosely_coupled
from insgnss.workflows.realdata import (
    ICM45686,
    icm45686_spec,
)
from insgnss.workflows.tuning import NoiseTuning, tune_noise

NAME = "real_drive"
DEG = np.pi / 180.0


@dataclass(frozen=True)
class DriveSetup:
    """Every choice of the run (``docs/real_data.md`` explains each)."""

    outage_s: float = 15.0
    gnss_s: float = 30.0
    with_outages: bool = True  #: False: GNSS throughout (nothing withheld, nothing scored)
    zupt: bool = True
    zaru: bool = True
    nhc: bool = True
    imu: ImuSpec = field(default_factory=lambda: ICM45686)
    imu_time_offset: bool = True  #: apply upstream's -0.125 s
    imu_time_offset_s: float | None = None  #: another offset instead [s]
    accel_scale: bool = True  #: calibrate |f| at the first standstill to normal gravity
    gnss_sigma_scale: float = 1.0
    gnss_sigma_floor_m: float = 0.01
    gnss_sigma_floor_mps: float = 0.03
    gnss_velocity_time_offset_s: float = -0.11  #: receiver velocity latency (docs) [s]
    gnss_time_offset_s: float = 0.0  #: added to every fix's stamp (docs/latency.md) [s]
    zupt_rate_hz: float = 4.0
    zupt_sigma_mps: float = 0.02
    zaru_rate_hz: float = 1.0
    zaru_sigma_radps: float = 0.05 * DEG
    nhc_rate_hz: float = 4.0
    nhc_at_gnss_epochs: bool = True  #: NHC at the GNSS epoch times (fewer filter stops)
    nhc_sigma_mps: tuple[float, float] = (0.1, 0.1)
    nhc_max_yaw_rate_radps: float = 30.0 * DEG
    nhc_lever_arm_p: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: IMU to the NHC point
    heading_min_speed_mps: float = 0.3
    cov_step_s: float = 0.25
    gnss_gate: float | None = None  #: GNSS gate probability (None: the library's; 1.0: none)
    #: (start after the GNSS start [s], length [s], jump [m]): instead of the outage
    #: schedule, one outage after which every fix is shifted east by the jump (a
    #: receiver reset): the gate lock-out trigger of docs/reliability.md
    lock_trigger: tuple[float, float, float] | None = None
    gate_recover_after: int = 2  #: FilterConfig.gate_recover_after (0: a plain gate)
    until_s: float | None = None  #: stop this many seconds after the GNSS start (shorter runs)
    layout: StateLayout | None = None  #: filter state layout (None: the filter's default)
    #: set the white-noise densities from the data (workflows.tuning.tune_noise:
    #: Allan deviation at the standstills, level from the GNSS innovations while
    #: moving) instead of the hand factors of ``imu``; its bias models are kept
    noise_from_data: bool = False
    frame: str = "e"  #: "e" (ECEF, psi angle) or "n" (local NED, phi angle; docs/nframe.md)


@dataclass(frozen=True)
class DriveRun:
    """What :func:`run` produced."""

    setup: DriveSetup
    result: FilterResult
    summary: OutageSummary
    outages: list[tuple[float, float]]
    standstills: list[tuple[float, float]]
    imu: ImuData
    gnss: GnssSolution
    lever_arm_p: np.ndarray
    t0: float  #: start of the GNSS data (times are printed relative to it)
    accel_scale: float
    yaw0_rad: float
    yaw0_sigma_rad: float
    n_measurements: dict[str, int]
    runtime_s: float
    front_door: LooselyCoupled  #: everything the front door did (its .summary())
    tuning: NoiseTuning | None = None  #: with ``noise_from_data``: the search


def run(setup: DriveSetup = DriveSetup()) -> DriveRun:
    """Load the drive, run it through the front door, score the outages."""
    imu, gnss, mounting = load_rtklibexplorer_drive()
    if setup.imu_time_offset_s is not None:
        mounting = replace(mounting, imu_time_offset_s=setup.imu_time_offset_s)
    elif not setup.imu_time_offset:
        mounting = replace(mounting, imu_time_offset_s=0.0)
    t0 = float(gnss.t_gps[0])
    t_hi = float(imu.t[-1]) + mounting.imu_time_offset_s
    if setup.until_s is not None:
        t_hi = min(t_hi, t0 + setup.until_s)
    outages = outage_schedule(t0, min(float(gnss.t_gps[-1]), t_hi), setup.outage_s,
                              setup.gnss_s)
    jump = None
    if setup.lock_trigger is not None:
        start, length, jump = setup.lock_trigger
        outages = [(t0 + start, t0 + start + length)]
    scored = outages

    def lock_trigger(meas: list[Measurement], init: Any) -> list[Measurement]:
        """Every position fix after the outage moved east by the jump (a receiver reset)."""
        east = init.nav.C_ne[:, 1] * jump
        end = scored[0][1]
        return [replace(m, r_e=m.r_e + east) if m.kind == "gnss_pos" and m.t > end else m
                for m in meas]

    gates = {} if setup.gnss_gate is None else {"gnss_pos": setup.gnss_gate,
                                                "gnss_vel": setup.gnss_gate}
    common = dict(
        mounting=mounting, zupt=setup.zupt, zaru=setup.zaru, nhc=setup.nhc,
        accel_scale=setup.accel_scale, gnss_sigma_scale=setup.gnss_sigma_scale,
        gnss_sigma_floor_m=setup.gnss_sigma_floor_m,
        gnss_sigma_floor_mps=setup.gnss_sigma_floor_mps,
        gnss_velocity_time_offset_s=setup.gnss_velocity_time_offset_s,
        gnss_time_offset_s=setup.gnss_time_offset_s, zupt_rate_hz=setup.zupt_rate_hz,
        zupt_sigma_mps=setup.zupt_sigma_mps,
        zaru_rate_hz=setup.zaru_rate_hz, zaru_sigma_radps=setup.zaru_sigma_radps,
        nhc_rate_hz=setup.nhc_rate_hz, nhc_at_gnss_epochs=setup.nhc_at_gnss_epochs,
        nhc_sigma_mps=setup.nhc_sigma_mps, nhc_max_yaw_rate_radps=setup.nhc_max_yaw_rate_radps,
        nhc_lever_arm_p=setup.nhc_lever_arm_p, course_min_speed_mps=setup.heading_min_speed_mps,
        t_end=t_hi, layout=setup.layout, gates=gates,
        gate_recover_after=setup.gate_recover_after, cov_step_s=setup.cov_step_s)
    spec, tuning = setup.imu, None
    if setup.noise_from_data:
        tuning = tune_noise(imu, gnss, setup.imu, start="standstills", **common)
        spec = tuning.spec
    tic = time.process_time()
    lc = loosely_coupled(imu, gnss, spec, outages=outages if setup.with_outages else [],
                         modify_measurements=lock_trigger if jump is not None else None,
                         frame=setup.frame, **common)
    runtime = time.process_time() - tic
    # without outages, the same windows are scored (the filter saw the fixes there)
    summary = score_outages(lc.result, gnss, scored, lc.lever_arm_p)
    init = lc.initialisation
    return DriveRun(setup, lc.result, summary, scored, lc.standstills, lc.imu, gnss,
                    lc.lever_arm_p, t0, lc.accel_scale, float(init.nav.euler[2]),
                    float(init.sigma_att_rad[2]), lc.n_measurements, runtime, lc, tuning)


def out_dir_for(out_dir: str | os.PathLike | None = None) -> Path:
    """``out_dir``, else ``$INSGNSS_EXAMPLES_OUT/real_drive``, else ``out/real_drive``."""
    if out_dir is not None:
        return Path(out_dir)
    base = os.environ.get("INSGNSS_EXAMPLES_OUT")
    return Path(base) / NAME if base else Path("out") / NAME


def track_figure(r: DriveRun):
    """Track (filter antenna and RTK fixes) in local north/east, the outages marked."""
    from matplotlib.figure import Figure

    g = r.gnss
    fix = local_ned(g.r_e, g.r_e[0])
    nav = r.result.nav
    ant = nav.r_e + np.einsum("nij,j->ni", nav.C_pe, r.lever_arm_p)
    d = local_ned(ant, g.r_e[0])
    fig = Figure(figsize=(8.0, 7.0), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(fix[:, 1], fix[:, 0], color="0.6", lw=3.0, label="RTK fixes")
    ax.plot(d[:, 1], d[:, 0], color="C0", lw=1.0, label="filter (antenna)")
    for i, (o, (a, b)) in enumerate(zip(r.summary.outages, r.outages, strict=True)):
        m = (nav.t >= a) & (nav.t <= b)
        ax.plot(d[m, 1], d[m, 0], color="C3", lw=2.0, label="coast in outage" if i == 0 else None)
        k = np.flatnonzero(m)[-1]
        ax.annotate(f"{i + 1}: {o.max_horizontal_m:.1f} m", (d[k, 1], d[k, 0]),
                    textcoords="offset points", xytext=(4, 4), fontsize=8, color="C3")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    st = r.setup
    ax.set_title(f"{st.outage_s:g} s outages, {st.gnss_s:g} s GNSS between "
                 f"(ZUPT {'on' if st.zupt else 'off'}, NHC {'on' if st.nhc else 'off'})\n"
                 f"RMS of per-outage max horizontal {r.summary.horizontal_rms_m:.2f} m")
    return fig


def main(
    outage_s: float = 15.0,
    gnss_s: float = 30.0,
    zupt: bool = True,
    nhc: bool = True,
    plot: bool = False,
    out_dir: str | os.PathLike | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Run, print the per-outage table and the summary; return the numbers.

    Parameters
    ----------
    outage_s, gnss_s : float
        Length of each outage and of the GNSS span between two [s].
    zupt, nhc : bool
        ZUPT (with ZARU) at the detected stops; non-holonomic constraint.
    plot : bool
        Write ``track.png`` into ``out_dir`` (:func:`out_dir_for`).
    **options
        Any other :class:`DriveSetup` field (e.g. ``until_s=200.0``); ``imu``
        may also be a dict of :func:`insgnss.workflows.realdata.icm45686_spec` arguments.
    """
    if isinstance(options.get("imu"), dict):
        options["imu"] = icm45686_spec(**options["imu"])
    setup = DriveSetup(outage_s=outage_s, gnss_s=gnss_s, zupt=zupt, nhc=nhc, **options)
    r = run(setup)
    s = r.summary
    print(f"drive: {r.imu.t.size} IMU samples, accel scale {r.accel_scale:.5f}, initial yaw "
          f"{np.degrees(r.yaw0_rad):.2f} deg (sigma {np.degrees(r.yaw0_sigma_rad):.2f})")
    print("standstills [s from GNSS start]: "
          + ", ".join(f"{a - r.t0:.1f}-{b - r.t0:.1f}" for a, b in r.standstills))
    print(f"measurements: {r.n_measurements}; withheld GNSS: {r.result.withheld}; "
          f"rejected: {r.result.n_rejected()}; filter {r.runtime_s:.1f} s")
    print(f"outages: {outage_s:g} s every {outage_s + gnss_s:g} s, ZUPT {'on' if zupt else 'off'}, "
          f"NHC {'on' if nhc else 'off'}")
    if r.tuning is not None:
        print(r.tuning.summary())
    print(s.table(r.t0))
    print(r.result.health)
    files = []
    if plot:
        files = save_figures({"track": track_figure(r)}, out_dir_for(out_dir))
        print(f"wrote {files[0]}")
    out = {
        "horizontal_rms_m": s.horizontal_rms_m,
        "horizontal_mean_m": s.horizontal_mean_m,
        "horizontal_max_m": s.horizontal_max_m,
        "vertical_rms_m": s.vertical_rms_m,
        "n_outages": float(len(s.outages)),
        "runtime_s": r.runtime_s,
        "summary": s,
        "files": files,
        "tuning": r.tuning,
    }
    print(f"outage_max_horizontal_rms_m={s.horizontal_rms_m:.3f}")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outage_s", nargs="?", type=float, default=15.0)
    ap.add_argument("gnss_s", nargs="?", type=float, default=30.0)
    ap.add_argument("--no-zupt", action="store_true")
    ap.add_argument("--no-nhc", action="store_true")
    ap.add_argument("--noise-from-data", action="store_true",
                    help="white noise from the data (tune_noise), not the hand factors")
    ap.add_argument("--plot", action="store_true", help="write track.png")
    ap.add_argument("--out", default=None, help="folder for the plot")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a DriveSetup field, e.g. --set imu_time_offset=False")
    a = ap.parse_args()
    options = {}
    for item in a.set:
        key, _, value = item.partition("=")
        if key not in DriveSetup.__dataclass_fields__:
            ap.error(f"unknown DriveSetup field {key!r}")
        options[key] = ast.literal_eval(value)
    if a.noise_from_data:
        options["noise_from_data"] = True
    main(a.outage_s, a.gnss_s, zupt=not a.no_zupt, nhc=not a.no_nhc, plot=a.plot, out_dir=a.out,
         **options)
