"""GNSS tracking: discriminators and their variances, scalar loop filters, lock detectors, C/N0.

Everything works on arrays of any shape (one element per satellite, or per
satellite and run), on correlator outputs scaled to unit noise variance per
component (as made by :func:`insgnss.sim.correlators.simulate_accumulations`
or by a receiver that divides by its noise floor). ``docs/deep_coupling.md``
derives the variances and checks them.

**Discriminators.** ``c`` is the linear C/N0 [Hz], ``T`` the coherent time [s], ``d`` the early-late
spacing [chips].

- Code, early-minus-late power normalised by the estimated signal power,
  ``(|L|^2 - |E|^2) / (4 (1 - d/2) A^2)`` with ``A^2 = 2 c T``: the code error
  [chips], exactly linear for ``|dtau| <= d/2``; variance at ``dtau = 0``
  (derived in the docs page)::

      var = d / (4 c T) * (1 + 2 / (c T (2 - d)))          [chip^2]

- Carrier phase, Costas ``atan(Q / I)`` [rad] (insensitive to the data bit);
  variance ``1 / (2 c T) * (1 + 1 / (2 c T))`` (exact for the ``I Q / A^2``
  product form, the atan's to within a few per cent above ``c T = 20``).
- Frequency, from the two half-interval prompts ``P1, P2``:
  ``atan(Im(P1^* P2) / Re(P1^* P2)) / (pi T)`` [Hz] (half-period spacing
  ``T / 2``; atan, not atan2, so the data bit does not matter; pull-in
  +-1 / (2 T)); variance ``2 / (c T) * (1 + 1 / (c T)) / (pi T)^2`` [Hz^2].

Thermal-noise tracking jitter (Kaplan & Hegarty, *Understanding GPS/GNSS*, 3rd
ed. 2017, ch. 8, the DLL and PLL thermal-noise formulas; the same in ch. 5 of
the 2nd ed.), loop noise bandwidth ``B_n`` [Hz]::

    sigma_DLL = sqrt(B_n d / (2 c) * (1 + 2 / (T c (2 - d))))   [chips]
                (early-minus-late power, infinite front-end bandwidth)
    sigma_PLL = sqrt(B_n / c * (1 + 1 / (2 T c)))                 [rad]

(the DLL formula is ``2 B_n T`` times the discriminator variance above).

Loops
-----
:class:`CarrierLoop`, an FLL-assisted PLL (second-order PLL with first-order
FLL, or third-order PLL with second-order FLL: Kaplan & Hegarty 2017 ch. 8,
the loop-filter coefficients ``a2 = 1.414``, ``a3 = 1.1``, ``b3 = 2.4``,
``omega_0 = B_n / 0.53`` (2nd order), ``B_n / 0.7845`` (3rd order), ``B_n / 0.25``
(1st order)); :class:`CodeLoop`, a first-order carrier-aided DLL; the C/N0
estimator :class:`Cn0Estimator` (prompt power over a known noise floor, or the
moments method); :class:`LockDetector`
(phase lock indicator ``cos 2 phi`` and C/N0 with hysteresis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array, num, positive
from .satellites import C_LIGHT

__all__ = [
    "CA_CHIP_RATE_HZ",
    "CA_CHIP_M",
    "code_discriminator",
    "code_discriminator_variance",
    "costas_discriminator",
    "costas_discriminator_variance",
    "frequency_discriminator",
    "frequency_discriminator_variance",
    "dll_jitter_chips",
    "pll_jitter_rad",
    "dbhz_to_hz",
    "CarrierLoop",
    "CodeLoop",
    "Cn0Estimator",
    "LockDetector",
    "phase_lock_indicator",
]

CA_CHIP_RATE_HZ = 1.023e6  #: GPS C/A code chipping rate [chip/s] (IS-GPS-200)
CA_CHIP_M = C_LIGHT / CA_CHIP_RATE_HZ  #: length of one C/A chip [m] (293.05 m)

_A2, _A3, _B3 = 1.414, 1.1, 2.4  # loop-filter coefficients (Kaplan & Hegarty, ch. 8)
_BN_OVER_W0 = {1: 0.25, 2: 0.53, 3: 0.7845}


def dbhz_to_hz(cn0_dbhz: ArrayLike) -> NDArray[np.float64]:
    """``10^(C/N0 / 10)``: dB-Hz to the linear ratio [Hz].

    Examples
    --------
    >>> float(dbhz_to_hz(30.0))
    1000.0
    """
    return np.asarray(10.0 ** (as_array(cn0_dbhz, "cn0_dbhz") / 10.0))


def _T(T_s: float) -> float:
    T = float(T_s) if isinstance(T_s, float) else float(as_array(T_s, "T_s", ()))
    if not 0.0 < T <= 0.1:
        raise ValueError(f"Expected a coherent integration time `T_s` in (0, 0.1] s, got "
                         f"{num(T)} (milliseconds passed as seconds?)")
    return T


def _d(spacing_chips: float) -> float:
    d = float(spacing_chips) if isinstance(spacing_chips, float) else \
        float(as_array(spacing_chips, "spacing_chips", ()))
    if not 0.0 < d < 2.0:
        raise ValueError(f"Expected `spacing_chips` in (0, 2) chips, got {num(d)}")
    return d


def code_discriminator(
    early: ArrayLike, late: ArrayLike, cn0_hz: ArrayLike, T_s: float, spacing_chips: float = 0.5
) -> NDArray[np.float64]:
    """Early-minus-late power normalised by the signal power: the code error [chips].

    ``(|L|^2 - |E|^2) / (4 (1 - d/2) A^2)`` with ``A^2 = 2 c T`` (``c`` the
    estimated C/N0): ``dtau`` exactly for ``|dtau| <= d/2`` when ``c`` is right.

    Parameters
    ----------
    early, late : array_like, complex
        Accumulations (unit noise variance per component).
    cn0_hz : array_like
        Estimated C/N0, linear [Hz] (:func:`dbhz_to_hz`), > 0.
    T_s : float
        Coherent integration time [s].
    spacing_chips : float
        Early-late spacing ``d`` [chips].

    Returns
    -------
    ndarray
        Code error estimate, true minus NCO [chips].

    Examples
    --------
    >>> A = np.sqrt(2 * 1e4 * 0.02)
    >>> E, L = A * (1 - 0.25 - 0.1), A * (1 - 0.25 + 0.1)  # dtau = 0.1 chip, d = 0.5
    >>> round(float(code_discriminator(E, L, 1e4, 0.02)), 12)
    0.1
    """
    T = _T(T_s)
    d = _d(spacing_chips)
    E = np.asarray(early)
    L = np.asarray(late)
    c = np.asarray(cn0_hz, dtype=float)
    p = (L.real**2 + L.imag**2) - (E.real**2 + E.imag**2)
    return np.asarray(p / (4.0 * (1.0 - d / 2.0) * 2.0 * c * T))


def code_discriminator_variance(cn0_hz: ArrayLike, T_s: float,
                                spacing_chips: float = 0.5) -> NDArray[np.float64]:
    """``d / (4 c T) (1 + 2 / (c T (2 - d)))`` [chip^2]: :func:`code_discriminator` at ``dtau = 0``.

    Examples
    --------
    >>> round(float(code_discriminator_variance(1e4, 0.02, 0.5)), 8)
    0.00062917
    """
    T = _T(T_s)
    d = _d(spacing_chips)
    cT = np.asarray(cn0_hz, dtype=float) * T
    return np.asarray(d / (4.0 * cT) * (1.0 + 2.0 / (cT * (2.0 - d))))


def costas_discriminator(prompt: ArrayLike) -> NDArray[np.float64]:
    """Costas ``atan(Q / I)`` [rad], in (-pi/2, pi/2): the carrier phase error modulo pi.

    Examples
    --------
    >>> round(float(costas_discriminator(-3.0 * np.exp(0.2j))), 12)  # a -1 data bit
    0.2
    """
    P = np.asarray(prompt)
    return np.asarray(np.arctan(P.imag / np.where(P.real == 0.0, 1e-300, P.real)))


def costas_discriminator_variance(cn0_hz: ArrayLike, T_s: float) -> NDArray[np.float64]:
    """``1 / (2 c T) (1 + 1 / (2 c T))`` [rad^2].

    Examples
    --------
    >>> round(float(costas_discriminator_variance(1e3, 0.02)), 6)
    0.025625
    """
    cT = np.asarray(cn0_hz, dtype=float) * _T(T_s)
    return np.asarray(1.0 / (2.0 * cT) * (1.0 + 1.0 / (2.0 * cT)))


def frequency_discriminator(prompt_halves: ArrayLike, T_s: float) -> NDArray[np.float64]:
    """Frequency error [Hz] from the two half-interval prompts: ``atan(cross / dot) / (pi T)``.

    Parameters
    ----------
    prompt_halves : array_like, complex, shape (..., 2)
        Prompt over the first and second half of the interval.
    T_s : float
        The whole interval ``T`` [s] (the halves are ``T / 2`` apart).

    Returns
    -------
    ndarray, shape (...)
        True minus NCO frequency [Hz], linear range +-1 / (4 T) for small noise
        (pull-in +-1 / (2 T)).

    Examples
    --------
    >>> T = 0.02
    >>> halves = np.exp(1j * 2 * np.pi * 5.0 * np.array([0.0, T / 2]))
    >>> round(float(frequency_discriminator(halves, T)), 9)
    5.0
    """
    T = _T(T_s)
    h = np.asarray(prompt_halves)
    z = np.conj(h[..., 0]) * h[..., 1]
    dot = np.where(z.real == 0.0, 1e-300, z.real)
    return np.asarray(np.arctan(z.imag / dot) / (np.pi * T))


def frequency_discriminator_variance(cn0_hz: ArrayLike, T_s: float) -> NDArray[np.float64]:
    """``2 / (c T) (1 + 1 / (c T)) / (pi T)^2`` [Hz^2] at zero frequency error.

    Examples
    --------
    >>> round(float(frequency_discriminator_variance(1e4, 0.02)), 4)
    2.5457
    """
    T = _T(T_s)
    cT = np.asarray(cn0_hz, dtype=float) * T
    return np.asarray(2.0 / cT * (1.0 + 1.0 / cT) / (np.pi * T) ** 2)


def dll_jitter_chips(cn0_dbhz: ArrayLike, bandwidth_hz: float, T_s: float,
                     spacing_chips: float = 0.5) -> NDArray[np.float64]:
    """Thermal-noise DLL jitter, early-minus-late power (Kaplan & Hegarty 2017, ch. 8) [chips].

    ``sqrt(B_n d / (2 c) (1 + 2 / (T c (2 - d))))``.

    Examples
    --------
    >>> round(float(dll_jitter_chips(30.0, 1.0, 0.02, 0.5)), 4)
    0.0163
    """
    c = dbhz_to_hz(cn0_dbhz)
    B = float(positive(bandwidth_hz, "bandwidth_hz"))
    T = _T(T_s)
    d = _d(spacing_chips)
    return np.asarray(np.sqrt(B * d / (2.0 * c) * (1.0 + 2.0 / (T * c * (2.0 - d)))))


def pll_jitter_rad(cn0_dbhz: ArrayLike, bandwidth_hz: float, T_s: float) -> NDArray[np.float64]:
    """Thermal-noise PLL jitter (Kaplan & Hegarty 2017, ch. 8) [rad]:
    ``sqrt(B_n / c (1 + 1 / (2 T c)))``.

    Examples
    --------
    >>> round(float(np.degrees(pll_jitter_rad(35.0, 10.0, 0.02))), 2)
    3.23
    """
    c = dbhz_to_hz(cn0_dbhz)
    B = float(positive(bandwidth_hz, "bandwidth_hz"))
    T = _T(T_s)
    return np.asarray(np.sqrt(B / c * (1.0 + 1.0 / (2.0 * T * c))))


def phase_lock_indicator(i_mean: ArrayLike, q_mean: ArrayLike) -> NDArray[np.float64]:
    """``(I^2 - Q^2) / (I^2 + Q^2)`` of averaged prompts: ``cos 2 phi`` (1 in phase lock).

    Examples
    --------
    >>> float(phase_lock_indicator(1.0, 0.0))
    1.0
    """
    i = np.asarray(i_mean, dtype=float)
    q = np.asarray(q_mean, dtype=float)
    return np.asarray((i * i - q * q) / np.maximum(i * i + q * q, 1e-300))


class CarrierLoop:
    """FLL-assisted Costas PLL, one channel per element, NCO frequency in Hz.

    Third order (``pll_order=3``, with a second-order FLL)::

        a <- a + T (w0p^3 e_phi + w0f^2 e_f)                      [Hz/s]
        w <- w + T (a + a3 w0p^2 e_phi + a2 w0f e_f)               [Hz]
        f_nco = f_aid + w + b3 w0p e_phi

    Second order (``pll_order=2``, first-order FLL)::

        w <- w + T (w0p^2 e_phi + w0f e_f),   f_nco = f_aid + w + a2 w0p e_phi

    with ``e_phi`` the Costas phase error in cycles, ``e_f`` the frequency
    error [Hz]; ``f_aid`` an external (navigation-filter) Doppler, zero for an
    unaided loop. The coefficients and ``w0`` from ``B_n`` are Kaplan &
    Hegarty's (2017, ch. 8). ``pll_bandwidth_hz = 0`` gives a pure FLL.

    Parameters
    ----------
    f0_hz : array_like, shape (m,)
        Initial NCO frequency [Hz] (e.g. from acquisition).
    pll_bandwidth_hz, fll_bandwidth_hz : float
        Loop noise bandwidths [Hz].
    pll_order : {2, 3}
    T_s : float
        Update interval (the coherent time) [s].

    Examples
    --------
    >>> loop = CarrierLoop(np.zeros(2), 10.0, 2.0, pll_order=3, T_s=0.02)
    >>> loop.update(np.zeros(2), np.array([1.0, -1.0])).round(4).tolist()
    [0.1124, -0.1124]
    """

    def __init__(self, f0_hz: ArrayLike, pll_bandwidth_hz: float, fll_bandwidth_hz: float,
                 *, pll_order: int = 3, T_s: float = 0.02) -> None:
        if pll_order not in (2, 3):
            raise ValueError(f"Expected `pll_order` 2 or 3, got {pll_order!r}")
        self.T = _T(T_s)
        self.order = pll_order
        bp = float(positive(pll_bandwidth_hz, "pll_bandwidth_hz", allow_zero=True))
        bf = float(positive(fll_bandwidth_hz, "fll_bandwidth_hz", allow_zero=True))
        self.w0p = bp / _BN_OVER_W0[pll_order]
        self.w0f = bf / _BN_OVER_W0[pll_order - 1]
        self.w = np.array(as_array(f0_hz, "f0_hz"), dtype=float, copy=True)
        self.a = np.zeros_like(self.w)

    def update(self, phase_err_rad: NDArray, freq_err_hz: NDArray,
               f_aid_hz: NDArray | float = 0.0,
               fll_on: NDArray | None = None) -> NDArray[np.float64]:
        """One loop update; returns the NCO frequency for the next interval [Hz].

        ``fll_on`` (bool per channel, default all): where False the FLL input is
        ignored (a pure PLL once phase lock is declared, as receivers switch the
        FLL assist off in phase lock: its frequency noise would otherwise
        dominate the phase jitter)."""
        e = phase_err_rad / (2.0 * np.pi)
        if fll_on is not None:
            freq_err_hz = np.where(fll_on, freq_err_hz, 0.0)
        T, wp, wf = self.T, self.w0p, self.w0f
        if self.order == 3:
            self.a = self.a + T * (wp**3 * e + wf**2 * freq_err_hz)
            self.w = self.w + T * (self.a + _A3 * wp**2 * e + _A2 * wf * freq_err_hz)
            return np.asarray(f_aid_hz + self.w + _B3 * wp * e)
        self.w = self.w + T * (wp**2 * e + wf * freq_err_hz)
        return np.asarray(f_aid_hz + self.w + _A2 * wp * e)


class CodeLoop:
    """First-order carrier-aided DLL in the range domain.

    The code NCO runs at the carrier-aided range rate plus
    ``omega_0 dtau_hat`` with ``omega_0 = 4 B_n`` (first-order loop,
    ``B_n = omega_0 / 4``), ``dtau_hat`` the code discriminator in metres::

        rho_nco(k+1) = rho_nco(k) + T (rate_aid + 4 B_n dtau_hat)

    Its discrete noise bandwidth is ``K / (2 T (2 - K))`` with ``K = 4 B_n T``
    (4 % above ``B_n`` at ``B_n T = 0.02``).

    Parameters
    ----------
    bandwidth_hz : float
        [Hz].
    T_s : float
        [s].

    Examples
    --------
    >>> CodeLoop(1.0, 0.02).rate_correction(np.array([2.0])).tolist()  # 2 m error
    [8.0]
    """

    def __init__(self, bandwidth_hz: float, T_s: float = 0.02) -> None:
        self.B = float(positive(bandwidth_hz, "bandwidth_hz"))
        self.T = _T(T_s)

    def rate_correction(self, dtau_m: NDArray) -> NDArray[np.float64]:
        """The code-rate correction ``4 B_n dtau`` [m/s] for a code error [m]."""
        return np.asarray(4.0 * self.B * dtau_m)

    @property
    def discrete_bandwidth_hz(self) -> float:
        """``K / (2 T (2 - K))``, ``K = 4 B_n T``: the noise bandwidth of the discrete loop."""
        K = 4.0 * self.B * self.T
        return K / (2.0 * self.T * (2.0 - K))


class Cn0Estimator:
    """C/N0 from averaged prompt powers, exponentially averaged over ``tau_s``.

    ``method="noise_floor"`` (default): with the accumulations scaled to a known
    noise floor (unit variance per component, measured by a receiver on a
    noise-only correlator), ``C/N0 = (<|P|^2> - 2) / (2 T)``.
    ``method="moments"``: no noise floor needed; with ``M2 = <|P|^2>`` and
    ``M4 = <|P|^4>``, ``Pd = sqrt(2 M2^2 - M4)``, ``Pn = M2 - Pd``,
    ``C/N0 = Pd / (Pn T)`` (Pauluzzi & Beaulieu 2000; Groves 2013, sec. 9.2.6),
    which is noisy at high C/N0 (``Pn`` is the small difference of two large
    averages). The tracking loss (code, frequency, phase errors) lowers either
    estimate, as in a receiver.

    Parameters
    ----------
    n : int or tuple of int
        Shape of the channel array.
    T_s : float
        [s].
    tau_s : float
        Averaging time constant [s].
    cn0_init_dbhz : float
        Starting value (as from acquisition) [dB-Hz].
    floor_dbhz : float
        Lowest value reported [dB-Hz].
    method : {"noise_floor", "moments"}

    Examples
    --------
    >>> est = Cn0Estimator(1, 0.02, cn0_init_dbhz=40.0)
    >>> round(float(est.cn0_dbhz[0]), 6)
    40.0
    """

    def __init__(self, n: int | tuple[int, ...], T_s: float, tau_s: float = 1.0,
                 cn0_init_dbhz: float = 45.0, floor_dbhz: float = 5.0,
                 method: str = "noise_floor") -> None:
        if method not in ("noise_floor", "moments"):
            raise ValueError(f"Expected `method` 'noise_floor' or 'moments', got {method!r}")
        self.method = method
        self.T = _T(T_s)
        tau = float(positive(tau_s, "tau_s"))
        self.alpha = min(1.0, self.T / tau)
        cT = 10.0 ** (cn0_init_dbhz / 10.0) * self.T
        pd = 2.0 * cT  # |A|^2 with unit noise per component, Pn = 2
        self.m2 = np.full(n, pd + 2.0)
        self.m4 = np.full(n, pd * pd + 8.0 * pd + 8.0)  # E|P|^4 = Pd^2 + 4 Pd Pn + 2 Pn^2
        self.floor = 10.0 ** (floor_dbhz / 10.0)

    def update(self, prompt: NDArray) -> NDArray[np.float64]:
        """Add one prompt per channel; returns the linear C/N0 [Hz]."""
        p2 = prompt.real**2 + prompt.imag**2
        a = self.alpha
        self.m2 = self.m2 + a * (p2 - self.m2)
        if self.method == "moments":
            self.m4 = self.m4 + a * (p2 * p2 - self.m4)
        return self.cn0_hz

    @property
    def cn0_hz(self) -> NDArray[np.float64]:
        if self.method == "noise_floor":
            return np.asarray(np.maximum((self.m2 - 2.0) / (2.0 * self.T), self.floor))
        pd = np.sqrt(np.maximum(2.0 * self.m2**2 - self.m4, 0.0))
        pn = np.maximum(self.m2 - pd, 1e-6)
        return np.asarray(np.maximum(pd / (pn * self.T), self.floor))

    @property
    def cn0_dbhz(self) -> NDArray[np.float64]:
        return np.asarray(10.0 * np.log10(self.cn0_hz))


@dataclass(frozen=True)
class LockDetector:
    """Lock decisions from the estimated C/N0 (code lock) and the phase lock indicator.

    Code lock is lost when the C/N0 estimate falls below ``lose_dbhz`` and
    regained above ``regain_dbhz`` (hysteresis); phase lock needs the
    indicator ``cos 2 phi`` (of prompts averaged over ``pli_tau_s``) above
    ``pli_threshold`` as well.

    Attributes
    ----------
    lose_dbhz, regain_dbhz : float
        [dB-Hz], ``regain >= lose``.
    pli_threshold : float
        In (-1, 1); 0.5 is a phase error of 30 deg.

    Examples
    --------
    >>> det = LockDetector(lose_dbhz=20.0, regain_dbhz=23.0)
    >>> det.code_lock(np.array([25.0, 21.0, 19.0]), np.array([False, True, True])).tolist()
    [True, True, False]
    """

    lose_dbhz: float = 20.0
    regain_dbhz: float = 23.0
    pli_threshold: float = 0.5

    def __post_init__(self) -> None:
        if not self.regain_dbhz >= self.lose_dbhz:
            raise ValueError(f"Expected `regain_dbhz` >= `lose_dbhz`, got {num(self.regain_dbhz)} "
                             f"< {num(self.lose_dbhz)}")
        if not -1.0 < self.pli_threshold < 1.0:
            raise ValueError(f"Expected `pli_threshold` in (-1, 1), got {num(self.pli_threshold)}")

    def code_lock(self, cn0_dbhz: NDArray, locked: NDArray) -> NDArray[np.bool_]:
        """New code-lock flags from the C/N0 estimate and the previous flags."""
        return np.asarray(np.where(locked, cn0_dbhz >= self.lose_dbhz,
                                   cn0_dbhz >= self.regain_dbhz))

    def phase_lock(self, pli: NDArray, code_locked: NDArray) -> NDArray[np.bool_]:
        """Phase lock: code lock and the indicator above its threshold."""
        return np.asarray(code_locked & (pli > self.pli_threshold))
