"""The Monte Carlo cases of the filter consistency tests, for the public workflow.

One seeded case of the 300 s car drive (tactical IMU at 50 Hz, GNSS position and
velocity at 1 Hz, a 60 s outage), built by :func:`make_case` from the run's
generator; :func:`insgnss.workflows.montecarlo.run` draws the initial error, runs
the filter and scores it. ``seed=range(n)`` gives run ``i`` the generator
``default_rng(i)``: the seeds these tests have always used.
"""

from __future__ import annotations

from functools import lru_cache, partial

import numpy as np

from insgnss import ekf
from insgnss.errors import NAV15, NAV21
from insgnss.imu import TACTICAL, ImuSpec
from insgnss.measurements import GnssPosition, GnssVelocity, Measurement
from insgnss.sim.gnss import simulate_gnss
from insgnss.sim.imu_errors import corrupt_imu
from insgnss.sim.scenarios import Scenario, drive_segments, fix_measurements
from insgnss.sim.trajectory import Trajectory, imu_increments
from insgnss.workflows import montecarlo

DURATION = 300.0
RATE = 50.0
OUTAGE = (150.0, 210.0)
LEVER = np.array([0.3, -0.2, -1.2])
SIG_R = np.array([0.5, 0.5, 1.0])
SIG_V = np.array([0.03, 0.03, 0.05])
LAYOUTS = {"NAV15": NAV15, "NAV21": NAV21}
INITIAL = ekf.InitialSigmas(position_m=1.0, velocity_mps=0.1, tilt_rad=np.radians(0.3),
                            yaw_rad=np.radians(2.0))


@lru_cache(maxsize=1)
def trajectory_and_exact():
    traj = Trajectory.from_segments(
        np.radians(48.78), np.radians(9.18), 300.0, 0.0, np.radians(30.0),
        drive_segments(DURATION), vehicle="car")
    t_imu = np.arange(int(DURATION * RATE) + 1) / RATE
    exact = imu_increments(traj, t_imu)
    return traj, t_imu, exact


def scaled_r(meas: list[Measurement], r_scale: float) -> list[Measurement]:
    """The measurements with their covariances times ``r_scale`` (a mistuned R)."""
    return [GnssPosition(m.t, m.r_e, m.cov_e * r_scale, m.lever_arm_p)
            if m.kind == "gnss_pos" else
            GnssVelocity(m.t, m.v_e, m.cov_e * r_scale, m.lever_arm_p) for m in meas]


def make_case(rng: np.random.Generator, imu: ImuSpec = TACTICAL, *, r_scale: float = 1.0,
              filter_imu: ImuSpec | None = None, outage: bool = True,
              layout: str = "NAV15") -> montecarlo.Case:
    """The drive with ``imu``'s errors and GNSS noise from ``rng``; the filter on
    ``filter_imu`` (default ``imu``) with the GNSS covariances times ``r_scale``,
    state layout ``LAYOUTS[layout]`` (by name: a StateLayout does not pickle)."""
    traj, t_imu, exact = trajectory_and_exact()
    meas_imu = corrupt_imu(exact.dtheta, exact.dv, t_imu, imu, rng)
    t_gnss = np.arange(1.0, DURATION + 1e-9, 1.0)
    gnss = simulate_gnss(traj, t_gnss, lever_arm_p=LEVER, sigma_r_n=SIG_R, sigma_v_n=SIG_V,
                         rng=rng, outages=[OUTAGE] if outage else ())
    meas = fix_measurements(gnss)
    if r_scale != 1.0:
        meas = scaled_r(meas, r_scale)
    sc = Scenario(t=t_imu[1:], dtheta_p=meas_imu.dtheta_p, dv_p=meas_imu.dv_p,
                  errors=meas_imu.errors, gnss=gnss, measurements=meas,
                  truth0=traj.state(0.0), trajectory=traj, imu=imu)
    return montecarlo.Case(sc, ekf.FilterConfig(filter_imu or imu, initial=INITIAL,
                                                layout=LAYOUTS[layout]))


def study(n_runs: int, *, executor=None, smoother: bool = False,
          **case) -> montecarlo.MonteCarloResult:
    """Runs 0 .. n_runs - 1 of :func:`make_case` (seeds ``default_rng(i)``)."""
    return montecarlo.run(partial(make_case, **case), n_runs, seed=range(n_runs),
                          executor=executor, progress=False, smoother=smoother)
