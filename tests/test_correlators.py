"""The correlator simulator: power, noise correlation between taps, sinc loss, data bits, truth.

Tolerances are Monte Carlo errors of the estimates (stated per test) or float precision.
"""

from __future__ import annotations

import numpy as np
import pytest

from insgnss.gnss.tight import OCXO
from insgnss.sim.correlators import (
    CA_CHIP_M,
    CorrelatorBank,
    attenuation_db,
    autocorrelation,
    cn0_from_elevation,
    data_bits,
    signal_truth,
    simulate_accumulations,
    tap_covariance,
)
from insgnss.sim.gnss import nominal_constellation
from insgnss.sim.trajectory import Trajectory

N = 20_000


@pytest.mark.parametrize(("cn0_dbhz", "T"), [(30.0, 0.020), (45.0, 0.001), (25.0, 0.005)])
def test_mean_prompt_power_is_2cT_plus_noise(cn0_dbhz: float, T: float) -> None:
    # E|P|^2 = A^2 + 2 with A^2 = 2 c T (unit noise per component); Var|P|^2 = 4 A^2 + 4
    acc = simulate_accumulations(np.zeros(N), 0.0, 0.0, cn0_dbhz, T_s=T, rng=1)
    p2 = np.abs(acc.prompt) ** 2
    A2 = 2.0 * 10.0 ** (cn0_dbhz / 10.0) * T
    sigma_mean = np.sqrt((4.0 * A2 + 4.0) / N)
    assert abs(p2.mean() - (A2 + 2.0)) < 4.0 * sigma_mean
    # the post-correlation SNR is c T: (E|P|^2 - 2) / 2
    assert abs((p2.mean() - 2.0) / 2.0 / (10.0 ** (cn0_dbhz / 10.0) * T) - 1.0) \
        < 4.0 * sigma_mean / A2


@pytest.mark.parametrize("d", [0.5, 1.0, 0.2])
def test_noise_correlation_between_taps_follows_R_of_spacing(d: float) -> None:
    acc = simulate_accumulations(np.zeros(N), 0.0, 0.0, -200.0, spacing_chips=d, rng=2)
    X = np.stack([acc.early, acc.prompt, acc.late])
    C = np.real(X @ X.conj().T) / (2.0 * N)  # per component
    expected = np.array([[1.0, 1 - d / 2, 1 - d], [1 - d / 2, 1.0, 1 - d / 2],
                         [1 - d, 1 - d / 2, 1.0]])
    np.testing.assert_allclose(tap_covariance(d), expected, atol=1e-15)
    # standard error of a sample covariance ~ sqrt((1 + rho^2) / (2 N)) per component pair
    np.testing.assert_allclose(C, expected, atol=5.0 * np.sqrt(2.0 / (2.0 * N)))
    # I and Q are uncorrelated
    assert abs(np.mean(acc.prompt.real * acc.prompt.imag)) < 5.0 / np.sqrt(N)
    # the halves are independent, each of half the noise power
    h = acc.prompt_halves
    assert abs(np.mean(np.abs(h[:, 0]) ** 2) - 1.0) < 5.0 * np.sqrt(1.0 / N)
    assert abs(np.mean(np.real(h[:, 0] * np.conj(h[:, 1])))) < 5.0 * 0.5 / np.sqrt(N)


@pytest.mark.parametrize("df", [25.0, 12.5, 40.0])
def test_sinc_loss_and_phase_of_a_frequency_error(df: float) -> None:
    T, cn0 = 0.020, 40.0
    A = np.sqrt(2.0 * 1e4 * T)
    acc = simulate_accumulations(np.zeros(N), df, 0.3, cn0, T_s=T, rng=3)
    mean = acc.prompt.mean()
    # sin(pi x)/(pi x) applied once: at 25 Hz, 20 ms it is 2/pi = 0.6366 (a doubled pi
    # would give sin(pi^2 x)/(pi^2 x), -0.0996 here)
    gain = np.sin(np.pi * df * T) / (np.pi * df * T)
    tol = 5.0 / np.sqrt(N)  # the mean's noise per component is 1 / sqrt(N)
    assert abs(abs(mean) - A * abs(gain)) < 2.0 * tol
    expected = A * gain * np.exp(1j * (np.pi * df * T + 0.3))
    assert abs(mean - expected) < 2.0 * tol
    # the halves sum to the accumulation
    np.testing.assert_allclose(acc.prompt_halves.sum(-1), acc.prompt, atol=1e-9)


def test_early_prompt_late_means_follow_the_triangle() -> None:
    d, dtau = 0.5, 0.1
    A = np.sqrt(2.0 * 1e4 * 0.02)
    acc = simulate_accumulations(np.full(N, dtau), 0.0, 0.0, 40.0, spacing_chips=d, rng=4)
    tol = 5.0 / np.sqrt(N)
    for tap, offset in ((acc.early, -d / 2), (acc.prompt, 0.0), (acc.late, d / 2)):
        assert abs(tap.mean().real - A * (1.0 - abs(dtau - offset))) < tol
    assert autocorrelation(1.3) == 0.0


def test_data_bit_flips_the_sign_and_pilot_is_ones() -> None:
    bits = data_bits(100, 0.005, rng=5)
    assert set(np.unique(bits)) == {-1.0, 1.0}
    # 4 accumulations of 5 ms per 20 ms bit: constant within a bit
    assert np.all(bits.reshape(25, 4) == bits.reshape(25, 4)[:, :1])
    np.testing.assert_array_equal(data_bits(7, pilot=True), np.ones(7))
    acc = simulate_accumulations(np.zeros(N), 0.0, 0.0, 40.0, data_bit=-1.0, rng=6)
    assert abs(acc.prompt.real.mean() + 20.0) < 5.0 / np.sqrt(N)  # A = sqrt(2 c T) = 20
    with pytest.raises(ValueError, match="dividing the 20 ms"):
        data_bits(10, 0.003)


def test_bank_with_predrawn_normals_equals_drawing() -> None:
    bank = CorrelatorBank(0.02, 0.5)
    z = np.zeros(5)
    a = bank.accumulate(z + 0.1, z + 3.0, z + 0.2, z + 35.0, z + 1.0, np.random.default_rng(7))
    normals = np.random.default_rng(7).standard_normal((5, 2, 2, 3))
    b = bank.accumulate(z + 0.1, z + 3.0, z + 0.2, z + 35.0, z + 1.0, None, normals)
    np.testing.assert_array_equal(a.prompt, b.prompt)
    with pytest.raises(ValueError, match="neither"):
        bank.accumulate(z, z, z, z, z, None)


def test_bad_settings_name_the_argument() -> None:
    with pytest.raises(ValueError, match="T_s.*milliseconds"):
        simulate_accumulations(0.0, 0.0, 0.0, 40.0, T_s=20.0)
    with pytest.raises(ValueError, match="spacing_chips"):
        simulate_accumulations(0.0, 0.0, 0.0, 40.0, spacing_chips=2.5)


def test_cn0_profiles() -> None:
    np.testing.assert_allclose(cn0_from_elevation([0.0, np.pi / 2, -0.1], 45.0, 35.0),
                               [35.0, 45.0, 35.0])
    att = attenuation_db([0.0, 19.5, 20.0, 35.0, 50.5, 60.0], [19.0, 20.0, 50.0, 51.0],
                         [0.0, 25.0, 25.0, 0.0])
    np.testing.assert_allclose(att, [0.0, 12.5, 25.0, 25.0, 12.5, 0.0])


def test_signal_truth_rate_is_the_derivative_of_the_pseudorange() -> None:
    # with an OCXO (white frequency noise 9e-9 m^2/s) the pseudorange's rate is the
    # modelled range rate to the central difference's error (a T^2 / 6 ~ 1e-4 m/s)
    traj = Trajectory.stationary(np.radians(48.78), np.radians(9.18), 300.0, 5.0)
    t = np.arange(0.0, 2.0, 0.02)
    truth = signal_truth(traj, t, nominal_constellation(2300, 345600.0, 31), [3, 7, 12],
                         tow0=356400.0, clock=OCXO, rng=8)
    num_rate = (truth.pseudorange_m[2:] - truth.pseudorange_m[:-2]) / 0.04
    np.testing.assert_allclose(num_rate, truth.range_rate_mps[1:-1], atol=2e-3)
    assert truth.carrier_doppler_hz.shape == (len(t), 3)
    assert CA_CHIP_M == pytest.approx(293.052, abs=1e-3)
