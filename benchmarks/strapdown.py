"""Strapdown benchmark: 1 hour of 200 Hz IMU increments through the batch API.

Run: python benchmarks/strapdown.py
The increments are those of the simulated car drive (``car_drive``,
tactical IMU errors). Prints the batch throughput (last line
``strapdown_samples_per_s=<number>``) and the step API's cost per sample.
"""

from __future__ import annotations

import time

import numpy as np

from insgnss import strapdown
from insgnss.sim.scenarios import car_drive


def drive_increments(duration_s: float, rate_hz: float):
    """IMU increments of the simulated car drive (a physical trajectory: a free
    synthetic motion would fall through the Earth within the hour)."""

    sc = car_drive(duration_s, imu_rate_hz=rate_hz, rng=0)
    return sc.truth0, sc.t, sc.dtheta_p, sc.dv_p


def main(duration_s: float = 3600.0, rate_hz: float = 200.0,
         n_step: int = 20_000) -> dict[str, float]:
    t0 = time.perf_counter()
    s0, t, dth, dv = drive_increments(duration_s, rate_hz)
    n = len(t)
    dt = 1.0 / rate_hz
    print(f"simulated {n} samples in {time.perf_counter() - t0:.1f} s")
    strapdown.integrate(s0, t[:2000], dth[:2000], dv[:2000])  # warm-up
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        strapdown.integrate(s0, t, dth, dv)
        best = min(best, time.perf_counter() - t0)
    s = s0
    t0 = time.perf_counter()
    for k in range(n_step):
        s = strapdown.step(s, t[k], dth[k], dv[k], dth[k - 1] if k else None,
                           dv[k - 1] if k else None)
    step_cost = (time.perf_counter() - t0) / n_step
    rate = n / best
    print(f"batch: {n} samples ({n * dt / 3600:.2f} h at {rate_hz:g} Hz) in {best:.3f} s")
    print(f"step API: {step_cost * 1e6:.1f} us per sample ({1 / step_cost:,.0f} samples/s)")
    print(f"strapdown_samples_per_s={rate:.0f}")
    return {"batch_samples_per_s": rate, "step_s_per_sample": step_cost}


if __name__ == "__main__":
    main()
