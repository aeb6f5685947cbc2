"""Monte Carlo benchmark: the speed-up of two workers, and the cost of the executor path.

Run: ``python benchmarks/montecarlo.py [--runs 16] [--duration 60] [--short 10]
[--no-dask]``.

1. Speed-up: a study of ``--runs`` runs (16) of the car drive
   (:func:`insgnss.sim.scenarios.car_drive`, tactical IMU at 100 Hz, 1 Hz GNSS,
   ``--duration`` s each, 60 by default) through
   :func:`insgnss.workflows.montecarlo.run`: serially (``executor=None``), on
   a :class:`~concurrent.futures.ProcessPoolExecutor` of two workers, on two
   threads (``mc_speedup_2_threads=``), and on a
   dask ``LocalCluster`` of two single-threaded worker processes when
   ``distributed`` is installed). The pool and the cluster are started and
   warmed up (one task per worker) before the clock starts; their start-up time
   is printed apart. Each run simulates its data in its worker, so the case
   building is part of every run.
2. Overhead of the executor path, for runs of ``--short`` s (10) of filter time:
   the same study serially and on a one-worker pool; the difference of the wall
   times per run, as a fraction of the serial time per run
   (``mc_overhead_per_run_fraction=``), and the same in CPU seconds: the caller's
   plus the pool's worker process's whole CPU time (``resource.getrusage`` of the
   children: start-up, pickling, the queues included) against the serial run's
   (``mc_overhead_cpu_per_run_fraction=``), and the executor path's own CPU:
   all of that but what the runs used inside their worker,
   i.e. submitting, pickling, the queues, unpickling
   (``mc_executor_cpu_per_run_fraction=``). On a busy machine the wall figure
   measures the share of a core the worker got, and even the runs' own CPU
   seconds grow with the contention (caches, shared cores); the last figure is
   the one that depends least on it.

The figures: wall seconds (``time.perf_counter``) in the caller, CPU seconds of
the caller (``time.process_time``) and the CPU seconds the runs took in their
workers, and IMU samples per wall second. The last lines are
``mc_speedup_2_workers=`` (serial wall / two-process wall),
``mc_speedup_2_threads=``, ``mc_speedup_2_workers_dask=`` (when dask ran),
``mc_overhead_per_run_fraction=``, ``mc_overhead_cpu_per_run_fraction=`` and
``mc_executor_cpu_per_run_fraction=``. The load average is printed: on a
machine shared with other work the speed-up measures the share of the cores it
got, not the workflow.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor
from functools import partial
from typing import Any

import numpy as np

from insgnss.ekf import FilterConfig
from insgnss.imu import TACTICAL
from insgnss.sim.scenarios import car_drive, drive_segments
from insgnss.sim.trajectory import Trajectory
from insgnss.workflows import montecarlo

RATE_HZ = 100.0


def make_case(rng: np.random.Generator, trajectory: Trajectory,
              duration_s: float) -> montecarlo.Case:
    sc = car_drive(duration_s, TACTICAL, imu_rate_hz=RATE_HZ, rng=rng, trajectory=trajectory)
    return montecarlo.Case(sc, FilterConfig(TACTICAL))


def builder(duration_s: float) -> Callable[[np.random.Generator], Any]:
    traj = Trajectory.from_segments(np.radians(48.78), np.radians(9.18), 300.0, 0.0,
                                    np.radians(30.0), drive_segments(duration_s),
                                    vehicle="car")
    return partial(make_case, trajectory=traj, duration_s=duration_s)


def timed(build: Callable, n: int, executor: Executor | None) -> dict[str, Any]:
    w0, c0 = time.perf_counter(), time.process_time()
    res = montecarlo.run(build, n, seed=1, executor=executor, progress=False)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    if res.failures:
        raise RuntimeError(str(res.failures[0]))
    return {"wall": wall, "cpu": cpu, "worker_cpu": float(res.run_cpu_s.sum()),
            "worker_wall": float(res.run_wall_s.sum()), "result": res}


def report(name: str, r: dict[str, Any], n: int, samples: int) -> None:
    print(f"{name:<22} wall {r['wall']:7.2f} s ({r['wall'] / n:.3f} s per run), caller CPU "
          f"{r['cpu']:6.2f} s, CPU in the runs {r['worker_cpu']:6.2f} s; "
          f"{n * samples / r['wall']:,.0f} IMU samples per wall second")


def warm(executor: Executor, workers: int) -> None:
    list(executor.map(abs, range(-workers, 0)))


def main(runs: int = 16, duration_s: float = 60.0, short_s: float = 10.0,
         dask: bool = True) -> dict[str, float]:
    print("load average at start " + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    out: dict[str, float] = {}
    build = builder(duration_s)
    samples = int(duration_s * RATE_HZ)
    montecarlo.run(build, 1, seed=0, progress=False)  # imports and caches warm here
    serial = timed(build, runs, None)
    report("serial", serial, runs, samples)
    s0 = time.perf_counter()
    with ProcessPoolExecutor(2) as pool:
        warm(pool, 2)
        print(f"process pool of 2 started in {time.perf_counter() - s0:.2f} s")
        procs = timed(build, runs, pool)
    report("ProcessPoolExecutor(2)", procs, runs, samples)
    out["speedup"] = serial["wall"] / procs["wall"]
    with ThreadPoolExecutor(2) as pool:
        threads = timed(build, runs, pool)
    report("ThreadPoolExecutor(2)", threads, runs, samples)
    out["speedup_threads"] = serial["wall"] / threads["wall"]
    if dask:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            print("distributed not installed: no dask figures")
        else:
            s0 = time.perf_counter()
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as client:
                ex = client.get_executor()
                warm(ex, 2)
                print(f"dask LocalCluster of 2 started in {time.perf_counter() - s0:.2f} s")
                dk = timed(build, runs, ex)
            report("dask LocalCluster(2)", dk, runs, samples)
            out["speedup_dask"] = serial["wall"] / dk["wall"]
    # the executor path's own cost, on short runs
    short = builder(short_s)
    n_short = max(runs, 16)
    montecarlo.run(short, 1, seed=0, progress=False)
    s_serial = timed(short, n_short, None)
    kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with ProcessPoolExecutor(1) as pool:
        warm(pool, 1)
        s_pool = timed(short, n_short, pool)
    kids1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the worker, joined at shutdown
    worker_cpu = (kids1.ru_utime - kids0.ru_utime) + (kids1.ru_stime - kids0.ru_stime)
    per_run = s_serial["wall"] / n_short
    overhead = (s_pool["wall"] - s_serial["wall"]) / n_short
    cpu_per_run = s_serial["cpu"] / n_short
    cpu_overhead = (s_pool["cpu"] + worker_cpu - s_serial["cpu"]) / n_short
    # what the runs themselves did not use: the executor path's own CPU
    own_cpu = (s_pool["cpu"] + worker_cpu - s_pool["worker_cpu"]) / n_short
    report(f"serial, {short_s:g} s runs", s_serial, n_short, int(short_s * RATE_HZ))
    report(f"1-process pool, {short_s:g} s", s_pool, n_short, int(short_s * RATE_HZ))
    print(f"executor path: {1e3 * overhead:+.1f} ms per run against {1e3 * per_run:.1f} ms "
          f"per run serially")
    print(f"executor path in CPU: caller {s_pool['cpu']:.2f} s + worker process "
          f"{worker_cpu:.2f} s against {s_serial['cpu']:.2f} s serially: "
          f"{1e3 * cpu_overhead:+.1f} ms per run against {1e3 * cpu_per_run:.1f} ms")
    out["overhead"] = overhead / per_run
    print(f"executor path's own CPU (all but the runs' own): {1e3 * own_cpu:.1f} ms per run")
    out["overhead_cpu"] = cpu_overhead / cpu_per_run
    out["executor_cpu"] = own_cpu / cpu_per_run
    print("load average at end " + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(f"mc_speedup_2_workers={out['speedup']:.2f}")
    print(f"mc_speedup_2_threads={out['speedup_threads']:.2f}")
    if "speedup_dask" in out:
        print(f"mc_speedup_2_workers_dask={out['speedup_dask']:.2f}")
    print(f"mc_overhead_per_run_fraction={out['overhead']:.3f}")
    print(f"mc_overhead_cpu_per_run_fraction={out['overhead_cpu']:.3f}")
    print(f"mc_executor_cpu_per_run_fraction={out['executor_cpu']:.3f}")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--short", type=float, default=10.0)
    ap.add_argument("--no-dask", action="store_true")
    a = ap.parse_args()
    main(a.runs, a.duration, a.short, dask=not a.no_dask)
