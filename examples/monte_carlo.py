"""A 100-run consistency study of the loosely coupled filter through a 60 s GNSS outage.

Each run is the 300 s simulated car drive (tactical IMU at 50 Hz, GNSS position
and velocity fixes at 1 Hz, none from 150 to 210 s) with its own IMU errors,
GNSS noise and initial error, all drawn from the run's random stream
(``SeedSequence(seed).spawn(n_runs)``); the filter carries the turn-on biases
(NAV21). :func:`insgnss.workflows.montecarlo.run` runs the study on a local dask
cluster of two worker processes when ``distributed`` is installed
(``pip install insgnss[dask]``), else on a two-process pool: the numbers are the
same either way. The consistency table (ANEES per block against its 95 %
interval, RMS of error / sigma per state, the fraction of runs inside 1/2/3 sigma
during the outage, NIS per kind) and the wall time per run are printed.

What travels to the workers: the case builder with the drive's trajectory
(about 95 kB, built once here) and each run's seed; every worker simulates its
run's IMU data (0.7 MB at 50 Hz) itself and sends back a record of about 0.1 MB.

Run ``python examples/monte_carlo.py`` (100 runs) or ``python examples/monte_carlo.py
20 --processes`` (20 runs on a process pool); ``--plot`` writes the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np

from insgnss.ekf import FilterConfig, InitialSigmas
from insgnss.errors import NAV21
from insgnss.imu import TACTICAL
from insgnss.sim.scenarios import car_drive, drive_segments
from insgnss.sim.trajectory import Trajectory
from insgnss.workflows import montecarlo

DURATION_S = 300.0
OUTAGE = (150.0, 210.0)
CHECK_EVERY_S = 60.0
INITIAL = InitialSigmas(position_m=1.0, velocity_mps=0.1, tilt_rad=np.radians(0.3),
                        yaw_rad=np.radians(2.0))


def drive_trajectory(duration_s: float = DURATION_S) -> Trajectory:
    """The car drive of :func:`insgnss.sim.scenarios.car_drive` (built once, shipped)."""
    return Trajectory.from_segments(np.radians(48.78), np.radians(9.18), 300.0, 0.0,
                                    np.radians(30.0), drive_segments(duration_s),
                                    vehicle="car")


def make_case(rng: np.random.Generator, trajectory: Trajectory,
              duration_s: float = DURATION_S) -> montecarlo.Case:
    """One run: the drive with its IMU errors and GNSS noise from ``rng``."""
    sc = car_drive(duration_s, TACTICAL, imu_rate_hz=50.0, outages=[OUTAGE], rng=rng,
                   trajectory=trajectory)
    return montecarlo.Case(sc, FilterConfig(TACTICAL, initial=INITIAL, layout=NAV21))


@contextlib.contextmanager
def executor(workers: int, use_dask: bool | None) -> Iterator[tuple[Executor, str]]:
    """A local dask cluster (``use_dask`` None: when installed) or a process pool."""
    if use_dask is not False:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            if use_dask:
                raise
        else:
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as client:
                yield client.get_executor(), f"dask LocalCluster, {workers} workers"
            return
    with ProcessPoolExecutor(workers) as pool:
        yield pool, f"ProcessPoolExecutor, {workers} workers"


def main(n_runs: int = 100, *, workers: int = 2, use_dask: bool | None = None,
         seed: int = 2026, progress: bool = False, verbose: bool = True,
         plot: bool = False, out_dir: Path | str = ".") -> dict:
    """Run the study; return the result, its consistency check, the outage envelope and
    the wall time per run."""
    build = partial(make_case, trajectory=drive_trajectory(), duration_s=DURATION_S)
    t0 = time.perf_counter()
    with executor(workers, use_dask) as (ex, where):
        t_ready = time.perf_counter()
        res = montecarlo.run(build, n_runs, seed=seed, executor=ex, progress=progress)
    check = res.consistency(CHECK_EVERY_S)
    env = res.envelope(OUTAGE, "dx_e")
    out = {"result": res, "consistency": check, "envelope": env, "where": where,
           "wall_per_run_s": res.wall_s / n_runs, "startup_s": t_ready - t0,
           "cpu_per_run_s": float(np.mean(res.run_cpu_s)) if res.runs else float("nan")}
    if verbose:
        print(res.table(CHECK_EVERY_S, window=OUTAGE))
        print(f"on {where} (started in {out['startup_s']:.1f} s): wall per run "
              f"{out['wall_per_run_s']:.3f} s, CPU per run in its worker "
              f"{out['cpu_per_run_s']:.3f} s")
        print(f"mc_wall_per_run_s={out['wall_per_run_s']:.3f}")
    if plot:
        from matplotlib.figure import Figure

        from insgnss.analysis.mc_plots import plot_anees, plot_anees_time, plot_error_spread

        fig = Figure(figsize=(9.0, 8.0), layout="constrained")
        axes = fig.subplots(3, 1)
        plot_error_spread(res, "dx_e", 0, ax=axes[0])
        plot_anees_time(res, "dx_e", ax=axes[1])
        plot_anees(check, ax=axes[2])
        path = Path(out_dir) / "monte_carlo.png"
        fig.savefig(path, dpi=110)
        out["figure"] = path
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n_runs", nargs="?", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--processes", action="store_true", help="a process pool, not dask")
    ap.add_argument("--plot", action="store_true")
    a = ap.parse_args()
    main(a.n_runs, workers=a.workers, use_dask=False if a.processes else None, progress=True,
         plot=a.plot)
