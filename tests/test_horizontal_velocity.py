"""Horizontal-only GNSS velocity in the filter: position plus north/east velocity.

The drive, IMU (tactical, 50 Hz, 300 s) and GNSS noise are those of the Monte Carlo
consistency tests (tests/_mc.py); the filter runs on NAV21 (turn-on bias states,
the layout those tests found consistent). The horizontal velocity is the simulated
3-D antenna velocity resolved in NED at the true position, its north and east
components, with the matching 2x2 block of the simulated covariance. The runs go
through the public workflow (insgnss.workflows.montecarlo) with the seeds these tests
always used.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from _mc import DURATION, INITIAL, LEVER, SIG_R, SIG_V, trajectory_and_exact
from insgnss import ekf
from insgnss.errors import NAV21
from insgnss.imu import TACTICAL
from insgnss.measurements import GnssHorizontalVelocity, GnssPosition, GnssVelocity
from insgnss.sim.gnss import simulate_gnss
from insgnss.sim.imu_errors import corrupt_imu
from insgnss.sim.scenarios import Scenario
from insgnss.workflows import montecarlo

LAY = NAV21
SEEDS = range(8)
CHECK_EVERY_S = 30.0


def horizontal_case(rng: np.random.Generator) -> montecarlo.Case:
    """Position plus north/east velocity (module level: the workers import it)."""
    return _case(rng, True)


def full_case(rng: np.random.Generator) -> montecarlo.Case:
    """Position plus 3-D velocity."""
    return _case(rng, False)


def _case(rng: np.random.Generator, horizontal: bool) -> montecarlo.Case:
    traj, t_imu, exact = trajectory_and_exact()
    imu = corrupt_imu(exact.dtheta, exact.dv, t_imu, TACTICAL, rng)
    g = simulate_gnss(traj, np.arange(1.0, DURATION + 1e-9, 1.0), lever_arm_p=LEVER,
                      sigma_r_n=SIG_R, sigma_v_n=SIG_V, rng=rng)
    meas: list = [GnssPosition(a, r, c, LEVER)
                  for a, r, c in zip(g.t, g.r_e, g.cov_r_e, strict=True)]
    if horizontal:
        C = traj.states(g.t).C_ne
        for k in range(len(g.t)):
            v_n = C[k].T @ g.v_e[k]
            cov_n = C[k].T @ g.cov_v_e[k] @ C[k]
            meas.append(GnssHorizontalVelocity(g.t[k], v_n[:2], cov_n[:2, :2], LEVER))
    else:
        meas += [GnssVelocity(a, v, c, LEVER)
                 for a, v, c in zip(g.t, g.v_e, g.cov_v_e, strict=True)]
    sc = Scenario(t=t_imu[1:], dtheta_p=imu.dtheta_p, dv_p=imu.dv_p, errors=imu.errors,
                  gnss=g, measurements=meas, truth0=traj.state(0.0), trajectory=traj,
                  imu=TACTICAL)
    return montecarlo.Case(sc, ekf.FilterConfig(TACTICAL, initial=INITIAL, layout=LAY))


@pytest.fixture(scope="module")
def studies():
    """The 8 horizontal-velocity runs (seeds default_rng(0..7)) and run 0 with 3-D
    velocity, on two worker processes."""
    with ProcessPoolExecutor(2) as pool:
        hor = montecarlo.run(horizontal_case, len(SEEDS), seed=SEEDS, executor=pool,
                             progress=False)
        full = montecarlo.run(full_case, 1, seed=[0], executor=pool, progress=False)
    assert not hor.failures and not full.failures
    return hor, full


@pytest.mark.slow
def test_vertical_velocity_sigma_is_larger_without_vertical_rate(studies):
    """Without the vertical rate, the vertical velocity is known only through the
    heights (1 m sigma at 1 Hz) and the INS: its sigma after the first 30 s is
    larger than with the 3-D velocity (measured: median 0.0076 against 0.0060 m/s,
    ratio 1.27), while north and east, measured in both, stay within 10 %. The
    covariance hardly depends on the noise draw, so one seed shows it."""
    hor, full = studies
    late = full.t > 30.0
    s_full = np.median(full.runs[0].filter.sigma_ned[late], axis=0)
    s_hor = np.median(hor.runs[0].filter.sigma_ned[hor.t > 30.0], axis=0)
    assert s_hor[5] > 1.15 * s_full[5], (s_hor[5], s_full[5])
    np.testing.assert_allclose(s_hor[3:5], s_full[3:5], rtol=0.10)


@pytest.mark.slow
def test_horizontal_velocity_filter_is_consistent(studies):
    """Over 8 seeded runs, checked every 30 s: the average NEES of position, velocity
    and attitude (3 dof each) within the 95 % interval of the chi-square mean
    (measured 3.04, 2.89, 2.88 in [2.49, 3.56]), and the RMS of the normalised
    vertical velocity error within [0.7, 1.3] (measured 1.11): the larger vertical
    sigma is real, not just pessimistic."""
    hor, _ = studies
    c = hor.consistency(check_every_s=CHECK_EVERY_S)
    assert c.n_runs == 8 and c.check_times.size == 10
    for b, name in zip(("dx_e", "dv_e", "psi_e"), ("position", "velocity", "attitude"),
                       strict=True):
        assert c.inside(b), (name, c.anees[b], c.interval[b])
    idx = hor.check_indices(CHECK_EVERY_S)
    ratio_vd = (hor.stacked("err_ned")[:, idx, 5] / hor.stacked("sigma_ned")[:, idx, 5])
    rms = float(np.sqrt(np.mean(np.square(ratio_vd))))
    assert 0.7 <= rms <= 1.3, rms
