"""Strapdown benchmark: 1 hour of 200 Hz IMU increments through the batch API.

Run: ``python benchmarks/strapdown.py [--repeat N] [--profile]``.

The increments are those of the simulated car drive (``car_drive``, tactical
IMU errors). Timed: one call of :func:`insgnss.strapdown.integrate` on the
whole hour (720,000 samples), input checks included, ``--repeat`` times (3 by
default) after a warm-up on 2000 samples; the simulation is not timed. Each
run is timed in CPU seconds of the process (``time.process_time``) and in wall
seconds (``time.perf_counter``); the figures are min / median / max over the
runs. Then 20,000 samples through the step API (:func:`insgnss.strapdown.step`).

Last lines: ``strapdown_samples_per_s=<number>`` (best wall-clock rate) and
``strapdown_samples_per_cpu_s=<number>`` (best CPU rate; the target is on it).
``--profile`` prints the cProfile of one batch call (top 20 by own time).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from insgnss import strapdown
from insgnss.sim.scenarios import car_drive


def drive_increments(duration_s: float, rate_hz: float):
    """IMU increments of the simulated car drive (a physical trajectory: a free
    synthetic motion would fall through the Earth within the hour)."""

    sc = car_drive(duration_s, imu_rate_hz=rate_hz, rng=0)
    return sc.truth0, sc.t, sc.dtheta_p, sc.dv_p


def timed_runs(fn, repeat: int) -> tuple[list[float], list[float]]:
    """CPU and wall seconds of ``repeat`` calls of ``fn``."""
    cpu, wall = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return cpu, wall


def spread(rates: list[float]) -> str:
    return f"{min(rates):,.0f} / {statistics.median(rates):,.0f} / {max(rates):,.0f}"


def main(duration_s: float = 3600.0, rate_hz: float = 200.0, n_step: int = 20_000,
         repeat: int = 3, profile: bool = False) -> dict[str, float]:
    t0 = time.perf_counter()
    s0, t, dth, dv = drive_increments(duration_s, rate_hz)
    n = len(t)
    print(f"simulated {n} samples in {time.perf_counter() - t0:.1f} s")
    strapdown.integrate(s0, t[:2000], dth[:2000], dv[:2000])  # warm-up
    cpu, wall = timed_runs(lambda: strapdown.integrate(s0, t, dth, dv), repeat)
    cpu_rates = [n / c for c in cpu]
    wall_rates = [n / w for w in wall]
    s = s0
    c0 = time.process_time()
    for k in range(n_step):
        s = strapdown.step(s, t[k], dth[k], dv[k], dth[k - 1] if k else None,
                           dv[k - 1] if k else None)
    step_cost = (time.process_time() - c0) / n_step
    print(f"batch: {n} samples ({n / rate_hz / 3600:.2f} h at {rate_hz:g} Hz); CPU s per run "
          + ", ".join(f"{c:.3f}" for c in cpu) + "; wall s " + ", ".join(f"{w:.3f}" for w in wall))
    print(f"batch samples per CPU second, min / median / max: {spread(cpu_rates)}")
    print(f"batch samples per wall second, min / median / max: {spread(wall_rates)}")
    print(f"step API: {step_cost * 1e6:.1f} CPU us per sample ({1 / step_cost:,.0f} samples "
          "per CPU second)")
    print("load average " + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    if profile:
        import cProfile
        import pstats

        pr = cProfile.Profile()
        pr.enable()
        strapdown.integrate(s0, t, dth, dv)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(20)
    print(f"strapdown_samples_per_s={max(wall_rates):.0f}")
    print(f"strapdown_samples_per_cpu_s={max(cpu_rates):.0f}")
    return {"batch_samples_per_s": max(wall_rates), "batch_samples_per_cpu_s": max(cpu_rates),
            "batch_cpu_s": cpu, "step_s_per_sample": step_cost}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args()
    main(repeat=a.repeat, profile=a.profile)
