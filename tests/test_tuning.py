"""workflows.tuning.tune_noise: the filter's white noise set from the data.

A simulated car whose IMU is ten times noisier than the spec the user holds (as
an engine's vibration makes a datasheet's densities ten times too low, see
docs/real_data.md), with RTK-grade fixes (2 cm) so that the position
innovations see the IMU's noise.

The tolerances come from the statistics of the criterion: the median of N
chi-square(3) variables has a standard deviation of ``1 / (2 f(m) sqrt(N))``
with ``f(m) = 0.188`` the density at the median ``m = 2.366``: 7.1 % of the
median for the N of about 250 moving epochs here. The ratio falls with the
noise scale as about ``s^-0.67`` (measured along the search), so ``log s`` has
a standard deviation of about 0.071 / 0.67 = 0.106: three of them, 0.32. The
search stops anywhere within 5 % of a ratio of 1, which adds up to
0.05 / 0.67 = 0.075: the bound on ``|log(s / 10)|`` is 0.39.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from insgnss.imu import CONSUMER_MEMS
from insgnss.sim.scenarios import car_drive
from insgnss.workflows.tuning import consistency_ratio, tune_noise
from test_loosely import _solution

K = 10.0  #: the true noise over the spec's
LOG_SCALE_TOL = 0.39  #: on |log(scale / truth)| (module docstring)


@pytest.fixture(scope="module")
def noisy_drive():
    true = replace(CONSUMER_MEMS, gyro_arw=CONSUMER_MEMS.gyro_arw * K,
                   accel_vrw=CONSUMER_MEMS.accel_vrw * K)
    sc = car_drive(300.0, true, sigma_r_n=(0.02, 0.02, 0.04), sigma_v_n=(0.02, 0.02, 0.03),
                   rng=5)
    return sc, _solution(sc)


@pytest.fixture(scope="module")
def short_drive():
    sc = car_drive(40.0, CONSUMER_MEMS, rng=5)
    return sc, _solution(sc)


def test_the_median_criterion_is_one_for_chi_square_and_scales_with_the_noise():
    rng = np.random.default_rng(1)
    x = rng.chisquare(3, 200_000)
    # the sample median's standard deviation at this N is 0.25 % of the median
    assert consistency_ratio(x, 3) == pytest.approx(1.0, abs=0.01)
    assert consistency_ratio(4.0 * x, 3) == pytest.approx(4.0, rel=0.01)
    # robust: 5 % gross outliers move it by less than the 1 % above times 10
    y = x.copy()
    y[: x.size // 20] = 1e6
    assert consistency_ratio(y, 3) == pytest.approx(1.0, abs=0.1)
    assert stats.chi2.median(3) == pytest.approx(2.366, abs=1e-3)


@pytest.mark.slow
def test_the_level_is_found_from_the_innovations_while_moving(noisy_drive):
    """From the spec's own densities (ten times too low), the search finds the
    common factor of ten within three standard deviations of the criterion."""
    sc, sol = noisy_drive
    tn = tune_noise(sc.imu_data, sol, CONSUMER_MEMS, start="spec",
                    lever_arm_p=sc.gnss.lever_arm_p)
    assert tn.start_from == "spec" and tn.converged
    assert abs(np.log(tn.scale / K)) <= LOG_SCALE_TOL
    assert tn.spec.gyro_arw / CONSUMER_MEMS.gyro_arw == pytest.approx(tn.scale, rel=1e-12)
    assert tn.spec.accel_vrw / CONSUMER_MEMS.accel_vrw == pytest.approx(tn.scale, rel=1e-12)
    # the first run sees the noise too low (ratio 4.2 measured), the last is consistent
    ratios = [s.ratio["gnss_pos"] for s in tn.steps]
    assert ratios[0] > 2.0 and abs(ratios[-1] - 1.0) <= 0.05
    assert len(tn.steps) <= 8
    # the returned run is the tuned one, and the bias models are the user's
    assert tn.run is not None and tn.run.settings["spec"] == tn.spec.name.replace(
        " (noise from the data)", f" (noise from the data, x{tn.scale:.3g})")
    assert tn.spec.gyro_bias_sigma == CONSUMER_MEMS.gyro_bias_sigma
    text = tn.summary()
    assert "start from the spec" in text and "converged" in text
    assert repr(tn).startswith("NoiseTuning(")


@pytest.mark.slow
def test_the_shape_comes_from_the_standstills(noisy_drive):
    """The simulated drive stands (the stretches the GNSS confirms, not the cruising
    the IMU alone cannot tell from standing): the Allan deviation there gives the
    true densities within its own error, and the innovations then need no further
    factor."""
    sc, sol = noisy_drive
    tn = tune_noise(sc.imu_data, sol, CONSUMER_MEMS, lever_arm_p=sc.gnss.lever_arm_p)
    assert tn.start_from == "standstills" and tn.standstills
    # the largest of three axes' estimates, each within a few per cent (Allan's
    # cluster statistics over about 200 s at rest): 10 % covers three sigma
    assert tn.start.gyro_arw / CONSUMER_MEMS.gyro_arw == pytest.approx(K, rel=0.10)
    assert tn.start.accel_vrw / CONSUMER_MEMS.accel_vrw == pytest.approx(K, rel=0.10)
    assert abs(np.log(tn.scale)) <= LOG_SCALE_TOL


def test_bad_choices_are_named(short_drive):
    sc, sol = short_drive
    kw = dict(lever_arm_p=sc.gnss.lever_arm_p)
    with pytest.raises(ValueError, match="`start`"):
        tune_noise(sc.imu_data, sol, CONSUMER_MEMS, start="allan", **kw)
    with pytest.raises(ValueError, match="`axes`"):
        tune_noise(sc.imu_data, sol, CONSUMER_MEMS, axes="mean", **kw)
    with pytest.raises(ValueError, match="`outages`"):
        tune_noise(sc.imu_data, sol, CONSUMER_MEMS, outages=[(10.0, 20.0)], **kw)
    for bad in (0.0, 1.0):
        with pytest.raises(ValueError, match="`tolerance`"):
            tune_noise(sc.imu_data, sol, CONSUMER_MEMS, tolerance=bad, **kw)
    with pytest.raises(ValueError, match="`max_runs`"):
        tune_noise(sc.imu_data, sol, CONSUMER_MEMS, max_runs=1, **kw)
    with pytest.raises(TypeError, match="`spec`"):
        tune_noise(sc.imu_data, sol, "consumer", **kw)
    with pytest.raises(ValueError, match="kind 'odometer'"):
        tune_noise(sc.imu_data, sol, CONSUMER_MEMS, kind="odometer", start="spec",
                   max_runs=2, **kw)
    with pytest.raises(ValueError, match="at least one innovation"):
        consistency_ratio(np.array([]), 3)
    with pytest.raises(ValueError, match="`nis`"):
        consistency_ratio(np.array([1.0, np.nan]), 3)
    with pytest.raises(ValueError, match="`dim`"):
        consistency_ratio(np.array([1.0, 2.0]), 0)
