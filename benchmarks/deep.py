"""Deep-coupling benchmark: closed-loop tracking of 10 satellites for 60 s.

Run: python benchmarks/deep.py [--seconds S]
Prints, per method (scalar, tight, vector, deep), accumulations per second
(satellite-epochs of 20 ms, 50 Hz) and the real-time factor, in wall-clock and
CPU time (``time.process_time``), for a 60 s drive at 45 dB-Hz with a 100 Hz
tactical IMU; the scenario's construction (truth, IMU simulation) is timed
apart. The last line is ``deep_realtime_factor=<number>`` (wall clock).
"""

from __future__ import annotations

import argparse
import time

from insgnss.workflows.deep import METHODS, make_scenario, run_tracking


def main(seconds: float = 60.0) -> dict[str, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    sc = make_scenario("constant", duration_s=seconds, cn0_dbhz=45.0, n_sats=10, rng=1)
    print(f"scenario: {seconds:.0f} s, {sc.cn0_dbhz.shape[1]} satellites, "
          f"{sc.n_epochs} accumulations of {sc.T_s * 1e3:.0f} ms, {len(sc.imu_t)} IMU samples; "
          f"built in {time.perf_counter() - t0:.2f} s wall, {time.process_time() - c0:.2f} s CPU")
    out = {}
    for method in METHODS:
        run = run_tracking(sc, method, rng=2)  # type: ignore[arg-type]
        n = sc.n_epochs * sc.cn0_dbhz.shape[1]
        print(f"{method:7s} {n / run.runtime_s:9.0f} satellite-accumulations/s wall, "
              f"{n / run.cpu_s:9.0f} CPU; real-time factor {seconds / run.runtime_s:6.1f} wall, "
              f"{seconds / run.cpu_s:6.1f} CPU")
        out[method] = seconds / run.runtime_s
        out[method + "_cpu"] = seconds / run.cpu_s
    print(f"deep_realtime_factor={out['deep']:.1f}")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    main(ap.parse_args().seconds)
