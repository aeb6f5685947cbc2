"""The n-frame filter against the e-frame filter on the same data, in the same run.

1 hour of 200 Hz IMU data of the simulated car drive, 1 Hz GNSS position and
velocity, closed loop, 15 states, as ``benchmarks/filter.py``; each filter runs
``--repeat`` times (default 2) in alternation and the best wall and CPU time of
each is kept (the machine is shared: the best run is the least disturbed one).

Run: python benchmarks/filter_n.py [--minutes M] [--repeat K]
Prints ``filter_samples_per_s=``, ``nframe_filter_samples_per_s=`` (wall) and the
``*_cpu_samples_per_s=`` rates (``time.process_time``), and the ratio n / e.
"""

from __future__ import annotations

import sys
import time

from insgnss import ekf
from insgnss.errors import NAV15
from insgnss.imu import TACTICAL
from insgnss.sim.scenarios import car_drive


def _arg(name: str, default: float) -> float:
    if name in sys.argv:
        return float(sys.argv[sys.argv.index(name) + 1])
    return default


def main(duration_s: float = 3600.0, repeat: int = 2) -> dict[str, float]:
    t0 = time.perf_counter()
    sc = car_drive(duration_s, TACTICAL, imu_rate_hz=200.0, gnss_rate_hz=1.0, rng=0)
    n = len(sc.t)
    print(f"simulated {n} IMU samples in {time.perf_counter() - t0:.1f} s")
    best = {f: (float("inf"), float("inf")) for f in "en"}
    for _ in range(repeat):
        for frame in "en":
            kf = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL, layout=NAV15,
                                                               frame=frame))
            w0, c0 = time.perf_counter(), time.process_time()
            kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            best[frame] = (min(best[frame][0], wall), min(best[frame][1], cpu))
    out = {}
    for frame, label in (("e", "filter"), ("n", "nframe_filter")):
        wall, cpu = best[frame]
        out[f"{label}_samples_per_s"] = n / wall
        out[f"{label}_cpu_samples_per_s"] = n / cpu
        print(f"{label}_samples_per_s={n / wall:.0f}")
        print(f"{label}_cpu_samples_per_s={n / cpu:.0f}")
    ratio = out["nframe_filter_samples_per_s"] / out["filter_samples_per_s"]
    ratio_cpu = out["nframe_filter_cpu_samples_per_s"] / out["filter_cpu_samples_per_s"]
    print(f"nframe_over_eframe={ratio:.3f} (cpu {ratio_cpu:.3f})")
    out["ratio"], out["ratio_cpu"] = ratio, ratio_cpu
    return out


if __name__ == "__main__":
    main(_arg("--minutes", 60.0) * 60.0, int(_arg("--repeat", 2)))
