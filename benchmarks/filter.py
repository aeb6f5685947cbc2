"""Filter benchmark: 1 hour of 200 Hz IMU data, 1 Hz GNSS position and velocity,
closed loop, 15 states.

Run: python benchmarks/filter.py [--profile]
Last line: ``filter_samples_per_s=<number>``.

The data are the simulated car drive of :func:`insgnss.sim.scenarios.car_drive`
(tactical-grade IMU, lever arm, 1 Hz GNSS position and velocity).
"""

from __future__ import annotations

import sys
import time

from insgnss import ekf
from insgnss.errors import NAV15
from insgnss.imu import TACTICAL
from insgnss.sim.scenarios import car_drive


def data(duration_s: float = 3600.0, rate_hz: float = 200.0, seed: int = 0):
    sc = car_drive(duration_s, TACTICAL, imu_rate_hz=rate_hz, gnss_rate_hz=1.0,
                             rng=seed)
    return sc.truth0, sc.t, sc.dtheta_p, sc.dv_p, sc.measurements


def main(duration_s: float = 3600.0, profile: bool = False) -> float:
    t0 = time.perf_counter()
    s0, t, dth, dv, meas = data(duration_s)
    n = len(t)
    print(f"simulated {n} IMU samples in {time.perf_counter() - t0:.1f} s")
    kf = ekf.ErrorStateEKF(s0, ekf.FilterConfig(TACTICAL, layout=NAV15))
    t0 = time.perf_counter()
    if profile:
        import cProfile
        import pstats

        cProfile.runctx("kf.run(t, dth, dv, meas)", globals(), locals(), "/tmp/filter.prof")
        pstats.Stats("/tmp/filter.prof").sort_stats("tottime").print_stats(25)
    else:
        kf.run(t, dth, dv, meas)
    elapsed = time.perf_counter() - t0
    rate = n / elapsed
    print(f"{n} IMU samples, {len(meas)} GNSS measurements in {elapsed:.2f} s")
    print(f"filter_samples_per_s={rate:.0f}")
    return rate


if __name__ == "__main__":
    main(profile="--profile" in sys.argv)
