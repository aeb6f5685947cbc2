"""Discriminators (S-curves, variances), loop filters, C/N0 estimator, lock detectors.

Variances are checked against the formulas of :mod:`insgnss.gnss.tracking`
within 10 % (the Monte Carlo error of a variance from N samples is
sqrt(2 / N) = 1 % here); the loops' jitter against the Kaplan & Hegarty
thermal-noise formulas within 20 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from insgnss.gnss.satellites import L1_WAVELENGTH
from insgnss.gnss.tracking import (
    CA_CHIP_M,
    CarrierLoop,
    Cn0Estimator,
    CodeLoop,
    LockDetector,
    code_discriminator,
    code_discriminator_variance,
    costas_discriminator,
    costas_discriminator_variance,
    dbhz_to_hz,
    dll_jitter_chips,
    frequency_discriminator,
    frequency_discriminator_variance,
    phase_lock_indicator,
    pll_jitter_rad,
)
from insgnss.sim.correlators import CorrelatorBank, autocorrelation, simulate_accumulations

N = 20_000
T = 0.020


def test_code_s_curve_is_linear_within_half_the_spacing_then_the_analytic_curve() -> None:
    d = 0.5
    x = np.linspace(-1.6, 1.6, 321)
    c = 1e4
    A = np.sqrt(2.0 * c * T)
    E = A * autocorrelation(x + d / 2)  # early replica advanced by d/2
    L = A * autocorrelation(x - d / 2)
    s = code_discriminator(E + 0j, L + 0j, c, T, d)
    inside = np.abs(x) <= d / 2 + 1e-12
    np.testing.assert_allclose(s[inside], x[inside], atol=1e-12)  # slope 1, linear range d/2
    # outside: (R(x - d/2)^2 - R(x + d/2)^2) / (4 (1 - d/2)), e.g. 2 d (1 - x) / (4 (1 - d/2))
    mid = (x > d / 2) & (x < 1 - d / 2)
    np.testing.assert_allclose(s[mid], 2 * d * (1 - x[mid]) / (4 * (1 - d / 2)), atol=1e-12)
    assert np.all(s[np.abs(x) >= 1 + d / 2] == 0.0)
    # the simulator's noise-free taps give the same curve (sign convention pinned)
    acc = simulate_accumulations(x, 0.0, 0.0, 200.0, spacing_chips=d, rng=0)
    s_sim = code_discriminator(acc.early, acc.late, dbhz_to_hz(200.0), T, d)
    np.testing.assert_allclose(s_sim, s, atol=1e-6)


def test_phase_and_frequency_s_curves() -> None:
    phi = np.linspace(-1.5, 1.5, 31)
    np.testing.assert_allclose(costas_discriminator(5.0 * np.exp(1j * phi)), phi, atol=1e-12)
    np.testing.assert_allclose(costas_discriminator(-5.0 * np.exp(1j * phi)), phi, atol=1e-12)
    # frequency: linear to +-1 / (2 T) = 25 Hz, whatever the data bit and the sinc loss
    df = np.linspace(-24.0, 24.0, 25)
    acc = simulate_accumulations(np.zeros_like(df), df, 0.7, 200.0, data_bit=-1.0, rng=0)
    np.testing.assert_allclose(frequency_discriminator(acc.prompt_halves, T), df, atol=1e-6)
    # beyond 25 Hz it wraps by 1 / T = 50 Hz (the atan's period)
    acc = simulate_accumulations(0.0, 30.0, 0.0, 200.0, rng=0)
    assert float(frequency_discriminator(acc.prompt_halves, T)) == pytest.approx(-20.0, abs=1e-6)


@pytest.mark.parametrize("cn0_dbhz", [25.0, 35.0, 45.0])
def test_code_discriminator_variance_matches_formula(cn0_dbhz: float) -> None:
    d = 0.5
    c = dbhz_to_hz(cn0_dbhz)
    acc = simulate_accumulations(np.zeros(N), 0.0, 0.0, cn0_dbhz, spacing_chips=d, rng=1)
    v = np.var(code_discriminator(acc.early, acc.late, c, T, d))
    assert v / code_discriminator_variance(c, T, d) == pytest.approx(1.0, abs=0.10)


@pytest.mark.parametrize("cn0_dbhz", [30.0, 35.0, 45.0])
def test_costas_and_frequency_variances_match_formulas(cn0_dbhz: float) -> None:
    c = dbhz_to_hz(cn0_dbhz)
    acc = simulate_accumulations(np.zeros(N), 0.0, 0.0, cn0_dbhz, data_bit=-1.0, rng=2)
    vp = np.var(costas_discriminator(acc.prompt))
    assert vp / costas_discriminator_variance(c, T) == pytest.approx(1.0, abs=0.10)
    vf = np.var(frequency_discriminator(acc.prompt_halves, T))
    assert vf / frequency_discriminator_variance(c, T) == pytest.approx(1.0, abs=0.10)


def test_jitter_formulas_are_the_discriminator_variance_times_2BT() -> None:
    # sigma_DLL^2 = 2 B_n T var(code discriminator) (Kaplan & Hegarty's DLL formula)
    for cn0 in (20.0, 30.0, 40.0):
        c = dbhz_to_hz(cn0)
        assert dll_jitter_chips(cn0, 1.0, T, 0.5) ** 2 == pytest.approx(
            2 * 1.0 * T * code_discriminator_variance(c, T, 0.5), rel=1e-12)
        assert pll_jitter_rad(cn0, 6.0, T) ** 2 == pytest.approx(
            2 * 6.0 * T * costas_discriminator_variance(c, T), rel=1e-12)


@pytest.mark.parametrize(("method", "cn0", "tol_db"),
                         [("noise_floor", 20.0, 0.3), ("noise_floor", 40.0, 0.1),
                          ("moments", 30.0, 0.5)])
def test_cn0_estimator_converges_to_the_true_value(method: str, cn0: float,
                                                   tol_db: float) -> None:
    bank = CorrelatorBank(T, 0.5)
    rng = np.random.default_rng(3)
    n = 300
    est = Cn0Estimator(n, T, tau_s=1.0, cn0_init_dbhz=cn0, method=method)
    z = np.zeros(n)
    for _ in range(150):  # 3 s = 3 time constants: the average's scatter at steady state
        acc = bank.accumulate(z, z, z, z + cn0, z + 1.0, rng)
        est.update(acc.prompt)
    # noise floor: the average of ~50 powers (2 cT + 2, sd 2 sqrt(2 cT + 1)) has a
    # relative sd of ~0.1 / sqrt(cT): 0.06 dB per channel at 40, 0.6 dB at 20 dB-Hz;
    # the median over 300 channels is 17 times tighter (the moments method: biased low
    # by a few tenths of a dB at 30 dB-Hz with 1 s averaging)
    assert abs(np.median(est.cn0_dbhz) - cn0) < tol_db
    with pytest.raises(ValueError, match="method"):
        Cn0Estimator(1, T, method="nwpr")


def test_lock_detector_and_indicator() -> None:
    det = LockDetector(lose_dbhz=20.0, regain_dbhz=23.0, pli_threshold=0.5)
    locked = det.code_lock(np.array([19.9, 20.0, 22.9, 23.0]), np.array([True, True, False,
                                                                         False]))
    assert locked.tolist() == [False, True, False, True]
    phi = np.radians([0.0, 20.0, 40.0])
    pli = phase_lock_indicator(np.cos(phi), np.sin(phi))
    np.testing.assert_allclose(pli, np.cos(2 * phi), atol=1e-15)
    assert det.phase_lock(pli, np.array([True, True, True])).tolist() == [True, True, False]
    with pytest.raises(ValueError, match="regain_dbhz"):
        LockDetector(lose_dbhz=25.0, regain_dbhz=20.0)


def test_code_loop_discrete_bandwidth_and_carrier_loop_settles() -> None:
    loop = CodeLoop(1.0, T)
    K = 4.0 * T
    assert loop.discrete_bandwidth_hz == pytest.approx(K / (2 * T * (2 - K)))
    # noise-free: a constant 20 Hz frequency offset is pulled in and the phase settles
    carrier = CarrierLoop(np.zeros(1), 6.0, 4.0, pll_order=3, T_s=T)
    f_true, f, phase = 20.0, 0.0, 0.0
    for _ in range(500):
        df = f_true - f
        pe = (phase + np.pi * df * T + np.pi / 2) % np.pi - np.pi / 2
        fe = (df + 25.0) % 50.0 - 25.0
        f = float(carrier.update(np.array([pe]), np.array([fe]))[0])
        phase += 2 * np.pi * df * T
    assert abs(f - f_true) < 1e-6
    with pytest.raises(ValueError, match="pll_order"):
        CarrierLoop(np.zeros(1), 6.0, 4.0, pll_order=4)


def _static_loops(cn0: float, n: int, steps: int, seed: int) -> tuple[float, float]:
    """Scalar loops on a 100 m/s range rate: code jitter [chips], phase jitter [rad]."""
    lam, d = L1_WAVELENGTH, 0.5
    rng = np.random.default_rng(seed)
    bank = CorrelatorBank(T, d)
    e_car = rng.uniform(-0.02, 0.02, n)
    rate_car = np.full(n, 100.0)
    rho_c = np.zeros(n)
    rate_c = rate_car.copy()
    loop = CarrierLoop(rate_car / lam, 6.0, 4.0, pll_order=3, T_s=T)
    dll = CodeLoop(1.0, T)
    est = Cn0Estimator(n, T, cn0_init_dbhz=cn0)
    code, phase = [], []
    for k in range(steps):
        dtau = (100.0 * k * T + 50.0 * T) - (rho_c + 0.5 * T * rate_c)
        dph = 100.0 * T
        acc = bank.accumulate(dtau / CA_CHIP_M, (dph / T - rate_car) / lam,
                              2 * np.pi * e_car / lam, np.full(n, cn0),
                              np.where(rng.random(n) < 0.5, 1.0, -1.0), rng)
        e_mid = e_car + 0.5 * (dph - rate_car * T)
        e_car = e_car + dph - rate_car * T
        c = est.update(acc.prompt)
        disc = code_discriminator(acc.early, acc.late, c, T, d) * CA_CHIP_M
        f = loop.update(costas_discriminator(acc.prompt), frequency_discriminator(
            acc.prompt_halves, T), fll_on=np.zeros(n, dtype=bool))
        rho_c = rho_c + T * rate_c
        rate_car = lam * f
        rate_c = rate_car + dll.rate_correction(disc)
        code.append(dtau)
        ph = 2 * np.pi * e_mid / lam
        phase.append((ph + np.pi / 2) % np.pi - np.pi / 2)
    c_err = np.array(code)[250:] / CA_CHIP_M
    p_err = np.array(phase)[250:]
    return float(c_err.std()), float(np.sqrt(np.mean(p_err**2)))


@pytest.mark.slow
@pytest.mark.parametrize("cn0", [40.0, 30.0])
def test_scalar_loop_jitter_matches_thermal_noise_formulas(cn0: float) -> None:
    # DLL 1 Hz (discrete bandwidth 1.04 Hz), third-order PLL 6 Hz (B_n T = 0.12; the
    # digital loop's jitter is ~16 % above the analog formula, docs/deep_coupling.md)
    code, phase = _static_loops(cn0, 100, 800, seed=int(cn0))
    B_dll = CodeLoop(1.0, T).discrete_bandwidth_hz
    assert code / dll_jitter_chips(cn0, B_dll, T, 0.5) == pytest.approx(1.0, abs=0.20)
    assert phase / pll_jitter_rad(cn0, 6.0, T) == pytest.approx(1.0, abs=0.20)
