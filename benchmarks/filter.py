"""Filter benchmark: 1 hour of 200 Hz IMU data, 1 Hz GNSS position and velocity,
closed loop, in the 15-state layout (``NAV15``) and in the default 21-state layout
(``with_turn_on(NAV15)``: the turn-on constants, what ``FilterConfig`` chooses
for the tactical spec).

Run: ``python benchmarks/filter.py [--duration S] [--repeat N] [--profile]``.

The data are the simulated car drive of :func:`insgnss.sim.scenarios.car_drive`
(tactical-grade IMU, lever arm, 1 Hz GNSS position and velocity); building them
is not timed. Timed: ``ErrorStateEKF(...)`` and one ``kf.run(t, dtheta_p, dv_p,
measurements)`` with the default options (covariance sub-step 0.25 s, records
at 1 Hz, navigation output at every IMU sample), ``--repeat`` times (3 by
default) per layout, in CPU seconds of the process (``time.process_time``) and
in wall seconds; the figures are min / median / max over the runs.

Last lines: ``filter_samples_per_s=`` (15 states, best wall-clock rate),
``filter_samples_per_cpu_s=`` (15 states, best CPU rate) and
``filter21_samples_per_cpu_s=`` (21 states, best CPU rate; the target is on it).
``--profile`` prints the cProfile of one 21-state run (top 25 by own time).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from insgnss import ekf
from insgnss.errors import NAV15
from insgnss.imu import TACTICAL
from insgnss.sim.scenarios import car_drive


def data(duration_s: float = 3600.0, rate_hz: float = 200.0, seed: int = 0):
    sc = car_drive(duration_s, TACTICAL, imu_rate_hz=rate_hz, gnss_rate_hz=1.0, rng=seed)
    return sc, sc.truth0, sc.t, sc.dtheta_p, sc.dv_p, sc.measurements


def spread(rates: list[float]) -> str:
    return f"{min(rates):,.0f} / {statistics.median(rates):,.0f} / {max(rates):,.0f}"


def main(duration_s: float = 3600.0, repeat: int = 3, profile: bool = False) -> dict[str, float]:
    t0 = time.perf_counter()
    sc, s0, t, dth, dv, meas = data(duration_s)
    n = len(t)
    print(f"simulated {n} IMU samples, {len(meas)} GNSS measurements in "
          f"{time.perf_counter() - t0:.1f} s")
    out: dict[str, float] = {}
    configs = {"15": ekf.FilterConfig(TACTICAL, layout=NAV15), "21": ekf.FilterConfig(TACTICAL)}
    for name, cfg in configs.items():
        cpu, wall = [], []
        for _ in range(repeat):
            w0, c0 = time.perf_counter(), time.process_time()
            res = ekf.ErrorStateEKF(s0, cfg).run(t, dth, dv, meas)
            cpu.append(time.process_time() - c0)
            wall.append(time.perf_counter() - w0)
        truth = sc.trajectory.states(res.t_epoch)
        rms = float(np.sqrt(np.mean(np.sum((res.solution_epoch.r_e - truth.r_e) ** 2, axis=1))))
        print(f"{name} states ({cfg.state_layout.dim}): CPU s per run "
              + ", ".join(f"{c:.2f}" for c in cpu) + "; wall s "
              + ", ".join(f"{w:.2f}" for w in wall) + f"; position RMS {rms:.3f} m")
        print(f"  samples per CPU second, min / median / max: {spread([n / c for c in cpu])}")
        print(f"  samples per wall second, min / median / max: {spread([n / w for w in wall])}")
        out[f"cpu_{name}"] = n / min(cpu)
        out[f"wall_{name}"] = n / min(wall)
        out[f"rms_{name}"] = rms
    print("load average " + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    if profile:
        import cProfile
        import pstats

        pr = cProfile.Profile()
        pr.enable()
        ekf.ErrorStateEKF(s0, configs["21"]).run(t, dth, dv, meas)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(25)
    print(f"filter_samples_per_s={out['wall_15']:.0f}")
    print(f"filter_samples_per_cpu_s={out['cpu_15']:.0f}")
    print(f"filter21_samples_per_cpu_s={out['cpu_21']:.0f}")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args()
    main(a.duration, a.repeat, a.profile)
