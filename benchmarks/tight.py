"""Tightly coupled filter benchmark: 1 hour of 200 Hz IMU, 1 Hz pseudoranges and range rates.

The simulated car drive of :func:`insgnss.sim.scenarios.drive_scenario` (industrial MEMS
IMU) with a 31-satellite GPS-like constellation and a 5 deg mask, so that 8-10
satellites are in view: about 3600 epochs x 9 x 2 = 65 000 scalar updates.
The filter has 17 states (NAV15 + clock bias and drift) and the default
configuration (closed loop, covariance sub-steps of 0.25 s, records at 1 Hz,
navigation output at every IMU sample). Timed: building the filter
(``tight_filter``) and one ``kf.run`` over the hour, ``--repeat`` times (3 by
default), in CPU seconds of the process (``time.process_time``) and in wall
seconds; building the data (simulation, single-point solution, measurements)
is reported separately and not timed. The figures are min / median / max over
the runs.

Run: ``python benchmarks/tight.py [--duration S] [--rate HZ] [--repeat N] [--profile]``.
The last lines are ``tight_samples_per_s=<number>`` (IMU samples per second of
filter wall time, best run) and ``tight_samples_per_cpu_s=<number>`` (per CPU
second, best run; a busy machine does not inflate CPU time, and the target is
on it). ``--profile`` prints where the time goes (cProfile, top 15).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import statistics
import time

import numpy as np

from insgnss.errors import NAV15
from insgnss.gnss.spp import single_point
from insgnss.gnss.tight import build_measurements, tight_filter
from insgnss.imu import INDUSTRIAL
from insgnss.sim.scenarios import drive_scenario


def build(duration_s: float, rate_hz: float, seed: int = 0):
    ts = drive_scenario(duration_s, INDUSTRIAL, imu_rate_hz=rate_hz, rng=seed, n_sats=31,
                              elevation_mask_deg=5.0)
    sol = single_point(ts.obs, ts.ephemerides)
    tm = build_measurements(ts.obs, ts.ephemerides, sol.r_e,
                                  lever_arm_p=ts.sim.lever_arm_p)
    return ts, tm


def run_once(ts, tm):
    sc = ts.scenario
    kf = tight_filter(sc.truth0, INDUSTRIAL, tm.by_epoch[0], layout=NAV15)  # 17 states
    return kf.run(sc.t, sc.dtheta_p, sc.dv_p, tm.flat(1))


def spread(rates: list[float]) -> str:
    return f"{min(rates):,.0f} / {statistics.median(rates):,.0f} / {max(rates):,.0f}"


def main(duration_s: float = 3600.0, rate_hz: float = 200.0, repeat: int = 3,
         profile: bool = False) -> dict[str, float]:
    t0 = time.perf_counter()
    ts, tm = build(duration_s, rate_hz)
    build_s = time.perf_counter() - t0
    n = len(ts.scenario.t)
    nv = ts.obs.n_visible
    print(f"data: {n} IMU samples ({duration_s / 3600:.2f} h at {rate_hz:g} Hz), "
          f"{len(ts.obs)} epochs, {nv.min()}-{nv.max()} satellites (mean {nv.mean():.1f}), "
          f"{tm.n_measurements} scalar measurements; built in {build_s:.1f} s")
    cpu, wall = [], []
    for _ in range(repeat):
        t1, c1 = time.perf_counter(), time.process_time()
        res = run_once(ts, tm)
        cpu.append(time.process_time() - c1)
        wall.append(time.perf_counter() - t1)
    best, best_cpu = min(wall), min(cpu)
    e = res.solution_epoch.r_e - ts.scenario.trajectory.states(res.t_epoch).r_e
    rms = float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
    per_update = best / tm.n_measurements
    print(f"filter: {best:.2f} s (best of {repeat}); {best / len(ts.obs) * 1e3:.2f} ms per epoch, "
          f"{per_update * 1e6:.0f} us per scalar update if all of it were updates; "
          f"position RMS {rms:.2f} m, {res.n_rejected()} rejected")
    # on a shared machine the wall time includes waiting for a core; the CPU time not
    print("CPU s per run " + ", ".join(f"{c:.2f}" for c in cpu) + "; wall s "
          + ", ".join(f"{w:.2f}" for w in wall) + "; load average "
          + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(f"samples per CPU second, min / median / max: {spread([n / c for c in cpu])}")
    print(f"samples per wall second, min / median / max: {spread([n / w for w in wall])}")
    if profile:
        pr = cProfile.Profile()
        pr.enable()
        run_once(ts, tm)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(15)
    rate = n / best
    print(f"tight_samples_per_s={rate:.0f}")
    print(f"tight_samples_per_cpu_s={n / best_cpu:.0f}")
    return {"samples_per_s": rate, "samples_per_cpu_s": n / best_cpu, "filter_s": best,
            "build_s": build_s, "pos_rms_m": rms}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args()
    main(a.duration, a.rate, a.repeat, a.profile)
