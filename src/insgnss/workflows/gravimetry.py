"""Strapdown airborne gravimetry with the 18-state filter (seed ch. 6, application).

With precise GNSS positions (PPK/RTK, ~2 cm), the gravity-model error
``dg_e`` of the 18-state model (6.4) is observable: the GNSS positions fix the
kinematic acceleration, the accelerometers measure the specific force, and
their difference is gravity. This module builds a simulated survey, runs the
filter and the RTS smoother (:mod:`insgnss.smoother`) and turns the estimate
into gravity-disturbance output.

Sign: the filter's ``dg_e = g_model - g_true`` is *minus* the gravity
disturbance. The output here is the disturbance ``delta g = g_true - g_normal``
in local NED: ``down`` (positive where gravity pulls harder than normal; the
scalar "gravity disturbance"), ``north`` and ``east`` (``-gamma xi``,
``-gamma eta``, the deflections of the vertical).

Pieces:

- :data:`GRAVIMETRY_IMU`: the navigation-grade IMU used (its source below);
- :func:`survey_segments`, :func:`airborne_survey`: a survey flight (lines at
  ~70 m/s and 2.5 km, 180-degree turns between them) over a point-mass field
  (:mod:`insgnss.sim.gravity_field`), its IMU data and 10 Hz GNSS;
- :func:`gravity_spec_from_field`: the Gauss-Markov model of ``dg_e`` from the
  field's statistics;
- :func:`run_survey`: the filter and the smoother;
- :func:`gravity_output`, :func:`true_disturbance`: estimate and truth along
  the track, NED, with sigmas from ``P``;
- :func:`lowpass`: the zero-phase Butterworth along-track filter for a chosen
  half-wavelength resolution, applied identically to estimate and truth;
- :func:`score`: RMS of estimate minus truth on the survey lines.

Accelerometer bias and gravity. A constant vertical accelerometer bias and a
constant gravity disturbance are the same signal; only their different time
behaviour (the bias is nearly constant, the field changes along the track)
separates them, and only at wavelengths shorter than the survey. The filter
estimates both; the constant part of the field (the mean over the survey
lines) goes mostly into the bias estimate. :func:`score` therefore removes
*one* constant from the whole survey, the mean of estimate minus truth over
the line epochs (what a single ground tie or a crossover level adjustment
does in practice), and reports it (``level_mgal``); the unadjusted RMS is
reported too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter, sosfiltfilt

from .. import earth
from .._validate import as_array, positive
from ..ekf import FilterResult
from ..imu import MGAL, ImuSpec
from ..smoother import SmoothedResult

__all__ = [
    "filter_imu_model",
    "GravityEstimate",
    "gravity_output",
    "lowpass",
    "GravimetryScore",
    "line_mask",
    "score",
]


def filter_imu_model(spec: ImuSpec, *, max_tau_s: float = 1.0e9) -> ImuSpec:
    """The IMU model for the filter: turn-on constant and in-run drift in one GM state.

    The filter's sensor-bias blocks are one first-order Gauss-Markov state per
    axis, started with the *total* sigma (turn-on and in-run) and decaying with
    the in-run correlation time (:mod:`insgnss.errors`). For a random-constant
    turn-on bias that decay is wrong: with 25 ug turn-on and a 1 h correlation
    time the model predicts that the bias shrinks by 22 % (5.5 ug) in 15
    minutes, and the filter books the difference as a gravity change along the
    track. Here each bias is one Gauss-Markov process with the total sigma
    ``s = sqrt(s_on^2 + s_gm^2)`` (the same prior) and the correlation time
    that keeps the in-run driving noise (PSD ``2 s_gm^2 / tau``):
    ``tau' = tau s^2 / s_gm^2`` (capped at ``max_tau_s``). A random-walk bias
    (``tau = inf``) is left as it is: it does not decay. For
    :data:`GRAVIMETRY_IMU` that is 2.3e6 s for the accelerometers (the 25 ug
    decays by 0.04 % in 15 min) and 1.4e4 s for the gyros.
    """
    positive(max_tau_s, "max_tau_s")
    out: dict[str, float] = {}
    for sensor in ("accel", "gyro"):
        on = getattr(spec, f"{sensor}_bias_turn_on")
        sig = getattr(spec, f"{sensor}_bias_sigma")
        tau = getattr(spec, f"{sensor}_bias_tau")
        if np.isinf(tau):  # a random walk: no decay to undo, the filter models it exactly
            continue
        total2 = on**2 + sig**2
        tau2 = max_tau_s if sig == 0.0 else min(max_tau_s, tau * total2 / sig**2)
        out |= {f"{sensor}_bias_turn_on": 0.0, f"{sensor}_bias_sigma": float(np.sqrt(total2)),
                f"{sensor}_bias_tau": float(tau2)}
    return replace(spec, **out, name=f"{spec.name} (filter model)")


class GravityEstimate(NamedTuple):
    """Gravity disturbance along the track, local NED.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Times [s].
    r_e : ndarray, shape (m, 3)
        Positions [m] (ECEF).
    ned : ndarray, shape (m, 3)
        Disturbance ``g_true - g_normal`` north, east, down [m/s^2].
    sigma_ned : ndarray, shape (m, 3)
        Standard deviations of the components [m/s^2] (zero for the truth).
    """

    t: NDArray[np.float64]
    r_e: NDArray[np.float64]
    ned: NDArray[np.float64]
    sigma_ned: NDArray[np.float64]

    @property
    def down(self) -> NDArray[np.float64]:
        return self.ned[:, 2]

    @property
    def sigma_down(self) -> NDArray[np.float64]:
        return self.sigma_ned[:, 2]

    def deflections_arcsec(self) -> NDArray[np.float64]:
        """Deflections of the vertical ``(xi, eta) = -(north, east) / gamma`` [arcsec], (m, 2)."""
        gamma = np.linalg.norm(earth.gravity_e(self.r_e), axis=1)
        return -self.ned[:, :2] / gamma[:, None] * (180.0 / np.pi * 3600.0)


def gravity_output(est: FilterResult | SmoothedResult) -> GravityEstimate:
    """The estimated disturbance (``-dg_e``, or ``-dg_n``) in local NED with its sigmas from ``P``.

    Works on the forward filter (posterior ``x``, ``P``) or the smoother.
    """
    if isinstance(est, SmoothedResult):
        lay, x, P, nav = est.layout, est.x, est.P, est.solution
    elif isinstance(est, FilterResult):
        if est.smoother is None:
            raise ValueError("Expected a FilterResult run with `store_smoother=True` "
                             "(the posterior covariances are needed)")
        lay, x, P, nav = est.layout, est.x, est.smoother.P_post, est.solution_epoch
    else:
        raise TypeError(f"Expected a FilterResult or SmoothedResult, got {type(est).__name__}")
    if "dg_n" in lay.names:  # the n-frame filter (frame="n"): dg_n is in NED already
        g = lay["dg_n"]
        ned = -x[:, g]
        cov = P[:, g, g]
    elif "dg_e" in lay.names:
        g = lay["dg_e"]
        Cne = nav.C_ne
        ned = -np.einsum("kji,kj->ki", Cne, x[:, g])
        cov = np.einsum("kji,kjl,klm->kim", Cne, P[:, g, g], Cne)
    else:
        raise ValueError(f"Expected a layout with 'dg_e' (or 'dg_n'), got {lay.names}")
    sig = np.sqrt(np.maximum(np.einsum("kii->ki", cov), 0.0))
    return GravityEstimate(nav.t.copy(), nav.r_e.copy(), ned, sig)


def lowpass(
    values: ArrayLike,
    t: ArrayLike,
    half_wavelength_m: float,
    speed_mps: float,
    *,
    order: int = 4,
) -> NDArray[np.float64]:
    """Zero-phase along-track low-pass for a half-wavelength resolution.

    A Butterworth filter of ``order`` run forwards and backwards
    (:func:`scipy.signal.sosfiltfilt`): zero phase, amplitude response
    ``1 / (1 + (f / f_c)^(2 order))``, which is 0.5 at the cutoff
    ``f_c = speed / (2 half_wavelength)`` (the full wavelength of the
    resolved half-wavelength, crossed at ``speed``); the half-amplitude point
    is the usual definition of an airborne gravimetry resolution.

    Parameters
    ----------
    values : array_like, shape (m,) or (m, k)
        Samples along the track (one column per component).
    t : array_like, shape (m,)
        Times [s], uniformly spaced (to 1e-6 relative).
    half_wavelength_m : float
        Resolution [m] (e.g. 2000 for "2 km half-wavelength").
    speed_mps : float
        Ground speed [m/s].
    order : int
        Butterworth order (the response falls as ``f^(-2 order)``).

    Returns
    -------
    ndarray, the same shape as ``values``

    Examples
    --------
    >>> t = np.arange(0.0, 2000.0, 0.1)
    >>> y = lowpass(np.sin(2 * np.pi * 0.0175 * t), t, 2000.0, 70.0)  # at the cutoff
    >>> round(float(np.abs(y[5000:15000]).max()), 2)
    0.5
    """
    t = as_array(t, "t", (None,))
    v = as_array(values, "values")
    if v.shape[0] != len(t):
        raise ValueError(f"Expected `values` with {len(t)} rows, got shape {v.shape}")
    positive(half_wavelength_m, "half_wavelength_m")
    positive(speed_mps, "speed_mps")
    dt = np.diff(t)
    if len(t) < 3 or np.ptp(dt) > 1e-6 * np.mean(dt):
        raise ValueError("Expected at least 3 uniformly spaced times in `t`")
    fs = 1.0 / float(np.mean(dt))
    fc = speed_mps / (2.0 * half_wavelength_m)
    if fc >= 0.5 * fs:
        raise ValueError(
            f"Expected a cutoff {fc:.3g} Hz below the Nyquist frequency {fs / 2:.3g} Hz"
        )
    sos = butter(order, fc, btype="low", fs=fs, output="sos")
    return sosfiltfilt(sos, v, axis=0)


class GravimetryScore(NamedTuple):
    """Errors of the down component on the survey lines.

    Attributes
    ----------
    rms_mgal : float
        RMS of estimate minus truth after removing ``level_mgal`` [mGal].
    rms_raw_mgal : float
        RMS without the level adjustment [mGal].
    level_mgal : float
        The one constant removed: mean of estimate minus truth on the lines [mGal].
    max_mgal : float
        Largest level-adjusted error [mGal].
    n : int
        Number of epochs scored.
    """

    rms_mgal: float
    rms_raw_mgal: float
    level_mgal: float
    max_mgal: float
    n: int


def line_mask(t: ArrayLike, lines: Sequence[tuple[float, float]],
              margin_s: float = 0.0) -> NDArray[np.bool_]:
    """True at the times inside any line window, ``margin_s`` [s] in from each end."""
    t = as_array(t, "t", (None,))
    m = np.zeros(len(t), dtype=bool)
    for a, b in lines:
        m |= (t >= a + margin_s) & (t <= b - margin_s)
    return m


def score(
    estimate: ArrayLike,
    truth: ArrayLike,
    mask: ArrayLike,
) -> GravimetryScore:
    """RMS of ``estimate - truth`` [m/s^2] where ``mask``, with one level removed.

    Pass low-passed estimate and truth (:func:`lowpass`, same filter) for a
    resolution-limited figure.

    Examples
    --------
    >>> s = score(np.array([3.0, 5.0]) * MGAL, np.zeros(2), [True, True])
    >>> round(s.level_mgal, 9), round(s.rms_mgal, 9), round(s.rms_raw_mgal, 3)
    (4.0, 1.0, 4.123)
    """
    e = as_array(estimate, "estimate", (None,))
    tr = as_array(truth, "truth", (len(e),))
    m = np.asarray(mask, dtype=bool)
    if m.shape != e.shape or not m.any():
        raise ValueError("Expected a non-empty boolean `mask` of the estimate's shape")
    d = (e - tr)[m]
    level = float(d.mean())
    adj = d - level
    return GravimetryScore(
        rms_mgal=float(np.sqrt(np.mean(adj**2)) / MGAL),
        rms_raw_mgal=float(np.sqrt(np.mean(d**2)) / MGAL),
        level_mgal=level / MGAL,
        max_mgal=float(np.max(np.abs(adj)) / MGAL),
        n=int(m.sum()),
    )
