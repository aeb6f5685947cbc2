"""Long-run benchmark: 1 h, 6 h and 24 h of 100 Hz IMU data with 1 Hz GNSS position and
velocity through the filter, in bounded memory.

Run: ``python benchmarks/long_run.py [--hours 1 6 24] [--chunk-s 3600]``.

Each duration runs in a fresh process (so that its peak resident memory is its
own): the data are generated in chunks of ``--chunk-s`` seconds (a day of
float64 increments alone would be 480 MB) and fed to
:meth:`insgnss.ekf.ErrorStateEKF.run_chunks` with records at 1 Hz
(``record_interval_s=1``) and the navigation output at the records only
(``output_interval_s=1``): the whole day's result (86,400 records of the
21-state filter, 172,800 innovations) stays in memory, the IMU data only a
chunk at a time. Timed (CPU seconds, ``time.process_time``, and wall seconds):
the whole ``run_chunks`` call, data generation included (it is part of what
streaming has to do; it costs a few per cent). Peak memory:
``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of the process at the end.

The data: a tactical IMU (:data:`insgnss.imu.TACTICAL`: white angle and velocity
noise, constant turn-on biases drawn once) at rest, level, heading 30 deg, at
48.78 N 9.18 E, 300 m; fixes with 0.5 m and 0.03 m/s white noise. The filter is
the default configuration for the spec (21 states: Gauss-Markov and turn-on
biases). The memory and the conditioning of ``P`` over a day are the point, not
the motion. Reported per duration: samples per CPU second, peak resident
memory, the smallest eigenvalue of ``P`` over the records
(``FilterResult.health.min_eigenvalue_P``) and the largest asymmetry of the
final ``P``. Last line: ``long_run_peak_rss_mb=<number>`` for the longest
duration (the target: under 500 MB for 24 h).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

from insgnss import earth, ekf
from insgnss.imu import TACTICAL
from insgnss.measurements import GnssPosition, GnssVelocity
from insgnss.runner import Chunk
from insgnss.strapdown import NavState

RATE_HZ = 100.0
LAT, LON, H = np.radians(48.78), np.radians(9.18), 300.0


def start_state() -> NavState:
    return NavState.from_geodetic(0.0, LAT, LON, H, yaw=np.radians(30.0))


def day_chunks(hours: float, chunk_s: float, seed: int = 0):
    """Chunks of IMU increments and fixes of a vehicle at rest, generated one at a time."""
    rng = np.random.default_rng(seed)
    nav0 = start_state()
    f_p = -nav0.C_pe.T @ earth.gravity_e(nav0.r_e)  # exact at rest
    w_p = nav0.C_pe.T @ earth.OMEGA_IE_E
    b_a = TACTICAL.accel_bias_total_sigma * rng.standard_normal(3)
    b_w = TACTICAL.gyro_bias_total_sigma * rng.standard_normal(3)
    dt = 1.0 / RATE_HZ
    n_total = int(round(hours * 3600.0 * RATE_HZ))
    per_chunk = int(round(chunk_s * RATE_HZ))
    sigma_r, sigma_v = 0.5, 0.03  # standard deviations per axis [m], [m/s]
    for a in range(0, n_total, per_chunk):
        k = np.arange(a + 1, min(n_total, a + per_chunk) + 1)
        t = k * dt
        n = len(t)
        dth = (w_p + b_w) * dt + TACTICAL.gyro_arw * np.sqrt(dt) * rng.standard_normal((n, 3))
        dv = (f_p + b_a) * dt + TACTICAL.accel_vrw * np.sqrt(dt) * rng.standard_normal((n, 3))
        seconds = np.arange(np.floor(t[0]) + (t[0] % 1.0 > 0), np.floor(t[-1] + 1e-9) + 1)
        meas = []
        for s in seconds:
            meas.append(GnssPosition(float(s), nav0.r_e + sigma_r * rng.standard_normal(3),
                                     sigma_r))
            meas.append(GnssVelocity(float(s), sigma_v * rng.standard_normal(3), sigma_v))
        yield Chunk(t, dth, dv, meas)


def child(hours: float, chunk_s: float) -> dict[str, float]:
    """One duration, in this process."""
    kf = ekf.ErrorStateEKF(start_state(), ekf.FilterConfig(TACTICAL))
    w0, c0 = time.perf_counter(), time.process_time()
    res = kf.run_chunks(day_chunks(hours, chunk_s), record_interval_s=1.0,
                        output_interval_s=1.0)
    cpu = time.process_time() - c0
    wall = time.perf_counter() - w0
    P = kf.P
    n = int(round(hours * 3600.0 * RATE_HZ))
    return {
        "hours": hours, "samples": n, "cpu_s": cpu, "wall_s": wall,
        "samples_per_cpu_s": n / cpu, "samples_per_s": n / wall,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "records": len(res.t_epoch), "nav_rows": len(res.nav.t),
        "min_eig_P": res.health.min_eigenvalue_P,
        "asymmetry_P": float(np.abs(P - P.T).max() / np.abs(P).max()),
        "pos_sigma_end_m": float(res.sigma_ned[-1, :3].max()),
        "layout_dim": kf.layout.dim,
        "updates": sum(h.n for h in res.health.kinds.values()),
        "rejected": sum(h.rejected for h in res.health.kinds.values()),
    }


def main(hours: tuple[float, ...] = (1.0, 6.0, 24.0), chunk_s: float = 3600.0
         ) -> list[dict[str, float]]:
    out = []
    for h in hours:
        proc = subprocess.run([sys.executable, __file__, "--child", str(h), "--chunk-s",
                               str(chunk_s)], capture_output=True, text=True, check=True)
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        out.append(r)
        print(f"{r['hours']:g} h: {r['samples']} samples, {r['records']} records, "
              f"{r['nav_rows']} output rows; CPU {r['cpu_s']:.1f} s "
              f"({r['samples_per_cpu_s']:,.0f} samples per CPU second), wall {r['wall_s']:.1f} s; "
              f"peak RSS {r['peak_rss_mb']:.0f} MB; min eigenvalue of P {r['min_eig_P']:.3e}, "
              f"asymmetry of P {r['asymmetry_P']:.1e}; load average "
              + " ".join(f"{v:.2f}" for v in os.getloadavg())
              + f"; gate: {r['rejected']} of {r['updates']} fixes rejected")
        print(f"long_run_{r['hours']:g}h_peak_rss_mb={r['peak_rss_mb']:.0f}")
    print(f"long_run_peak_rss_mb={out[-1]['peak_rss_mb']:.0f}")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, nargs="+", default=[1.0, 6.0, 24.0])
    ap.add_argument("--chunk-s", type=float, default=3600.0)
    ap.add_argument("--child", type=float, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        print(json.dumps(child(a.child, a.chunk_s)))
    else:
        main(tuple(a.hours), a.chunk_s)
