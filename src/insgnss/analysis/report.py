"""Scoring a navigation solution against a reference (simulated runs).

Pure functions on arrays: no plotting, no simulation. The errors follow the
library's sign conventions (computed minus true, :mod:`insgnss`):

- position and velocity errors are resolved in the local NED frame of the
  *reference* position: ``dx_n = C_ne(true)^T (r_computed - r_true)``;
- the attitude error is the psi-angle of the seed,
  ``C_pe(computed) = exp(-[psi_e x]) C_pe(true)`` (to first order
  ``(I - [psi_e x]) C_pe(true)``), resolved in NED: ``psi_n = C_ne^T psi_e``.
  Its north and east components are the tilt errors, its down component the
  heading error with the opposite sign: for a level vehicle
  ``yaw(computed) - yaw(true) = -psi_n[2]``, and for a level, north-facing one
  ``roll error = -psi_n[0]``, ``pitch error = -psi_n[1]``.

:class:`NavigationErrors` holds the series and gives RMS and maxima over any
time window; :func:`outage_drift` scores the GNSS outages; :func:`bias_estimates`
compares the estimated sensor errors of a :class:`insgnss.ekf.FilterResult`
with the simulated ones; :func:`sigma_ned` splits the filter's exact NED sigmas
by block.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..attitude import dcm_to_rotvec
from ..measurements import wrap_angle
from ..strapdown import NavSeries

__all__ = [
    "ErrorSummary",
    "NavigationErrors",
    "as_nav_series",
    "reference_series",
    "navigation_errors",
    "OutageDrift",
    "outage_drift",
    "BiasEstimates",
    "bias_estimates",
    "sigma_ned",
]


@dataclass(frozen=True)
class ErrorSummary:
    """RMS and maximum absolute errors over a time window, per NED axis.

    Attributes
    ----------
    pos_rms_n, pos_max_n : ndarray, shape (3,)
        Position error [m], north, east, down.
    vel_rms_n, vel_max_n : ndarray, shape (3,)
        Velocity error [m/s].
    att_rms_n, att_max_n : ndarray, shape (3,)
        Attitude error ``psi_n`` [rad] (north and east: tilt, down: heading).
    horizontal_rms, horizontal_max : float
        Horizontal position error ``hypot(dN, dE)`` [m].
    n : int
        Number of samples scored.
    """

    pos_rms_n: NDArray[np.float64]
    pos_max_n: NDArray[np.float64]
    vel_rms_n: NDArray[np.float64]
    vel_max_n: NDArray[np.float64]
    att_rms_n: NDArray[np.float64]
    att_max_n: NDArray[np.float64]
    horizontal_rms: float
    horizontal_max: float
    n: int


def _rms(a: NDArray) -> NDArray[np.float64]:
    return np.sqrt(np.mean(a * a, axis=0))


@dataclass(frozen=True)
class NavigationErrors:
    """Errors of a navigation solution against a reference, as series.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times [s].
    pos_err_n : ndarray, shape (n, 3)
        Position error, computed minus true, NED [m].
    vel_err_n : ndarray, shape (n, 3)
        Velocity error, NED [m/s].
    att_err_n : ndarray, shape (n, 3)
        Attitude error ``psi_n`` [rad] (sign: see the module docstring).
    euler_err : ndarray, shape (n, 3)
        Roll, pitch, yaw computed minus true [rad], wrapped to (-pi, pi].
    C_ne : ndarray, shape (n, 3, 3)
        NED-to-ECEF rotation at the reference positions.
    """

    t: NDArray[np.float64]
    pos_err_n: NDArray[np.float64]
    vel_err_n: NDArray[np.float64]
    att_err_n: NDArray[np.float64]
    euler_err: NDArray[np.float64]
    C_ne: NDArray[np.float64]

    @property
    def horizontal(self) -> NDArray[np.float64]:
        """Horizontal position error ``hypot(dN, dE)`` [m], shape (n,)."""
        return np.hypot(self.pos_err_n[:, 0], self.pos_err_n[:, 1])

    def mask(
        self,
        t0: float | None = None,
        t1: float | None = None,
        exclude: Sequence[tuple[float, float]] = (),
    ) -> NDArray[np.bool_]:
        """Samples with ``t0 <= t <= t1`` outside every ``exclude`` window."""
        m = np.ones(len(self.t), dtype=bool)
        if t0 is not None:
            m &= self.t >= t0
        if t1 is not None:
            m &= self.t <= t1
        for a, b in exclude:
            m &= ~((self.t >= a) & (self.t <= b))
        return m

    def summary(
        self,
        t0: float | None = None,
        t1: float | None = None,
        exclude: Sequence[tuple[float, float]] = (),
    ) -> ErrorSummary:
        """RMS and maxima over ``[t0, t1]`` (default all), minus the ``exclude`` windows.

        Raises ``ValueError`` when no sample is left.
        """
        m = self.mask(t0, t1, exclude)
        if not np.any(m):
            raise ValueError(f"Expected samples in [{t0}, {t1}] outside {list(exclude)}, got none")
        p, v, a, hz = self.pos_err_n[m], self.vel_err_n[m], self.att_err_n[m], self.horizontal[m]
        return ErrorSummary(
            pos_rms_n=_rms(p), pos_max_n=np.abs(p).max(axis=0),
            vel_rms_n=_rms(v), vel_max_n=np.abs(v).max(axis=0),
            att_rms_n=_rms(a), att_max_n=np.abs(a).max(axis=0),
            horizontal_rms=float(np.sqrt(np.mean(hz * hz))), horizontal_max=float(hz.max()),
            n=int(m.sum()),
        )


def as_nav_series(obj: Any, name: str) -> NavSeries:
    """A NavSeries from a NavSeries or anything with a ``nav`` NavSeries (FilterResult)."""
    if isinstance(obj, NavSeries):
        return obj
    nav = getattr(obj, "nav", None)
    if isinstance(nav, NavSeries):
        return nav
    raise TypeError(
        f"Expected `{name}` to be a NavSeries or a FilterResult, got {type(obj).__name__}"
    )


def reference_series(truth: Any, t: NDArray) -> NavSeries:
    """The reference at times ``t`` from a NavSeries (same times) or a callable."""
    if isinstance(truth, NavSeries):
        ref = truth
    elif callable(truth):
        ref = truth(t)
        if not isinstance(ref, NavSeries):
            raise TypeError(f"Expected `truth(t)` to return a NavSeries, got {type(ref).__name__}")
    elif callable(getattr(truth, "truth", None)):  # a Scenario
        ref = truth.truth(t)
    else:
        raise TypeError(
            "Expected `truth` to be a NavSeries, a callable t -> NavSeries or a Scenario, "
            f"got {type(truth).__name__}"
        )
    if ref.t.shape != t.shape or not np.allclose(ref.t, t, rtol=0.0, atol=1e-9):
        raise ValueError(
            f"Expected the reference at the solution's {len(t)} times, got {len(ref.t)} "
            "samples at other times (pass a callable, e.g. scenario.truth)"
        )
    return ref


def navigation_errors(
    solution: Any, truth: NavSeries | Callable[[NDArray], NavSeries] | Any
) -> NavigationErrors:
    """Position, velocity and attitude errors of a solution against a reference.

    Parameters
    ----------
    solution : FilterResult or NavSeries
        The computed solution (a FilterResult's ``nav`` is used).
    truth : NavSeries, callable or Scenario
        The reference: a NavSeries at the same times, a callable
        ``truth(t) -> NavSeries`` (e.g. ``scenario.truth``), or a Scenario.

    Returns
    -------
    NavigationErrors

    Examples
    --------
    >>> from insgnss.strapdown import NavState
    >>> s = NavState.from_geodetic(0.0, 0.8, 0.2, 100.0, yaw=0.3)
    >>> true = NavSeries(np.array([0.0]), s.r_e[None], s.v_e[None], s.C_pe[None])
    >>> off = NavState.from_geodetic(0.0, 0.8, 0.2, 101.0, yaw=0.31)
    >>> comp = NavSeries(np.array([0.0]), off.r_e[None], off.v_e[None], off.C_pe[None])
    >>> e = navigation_errors(comp, true)
    >>> np.round(e.pos_err_n[0], 6).tolist(), round(float(e.att_err_n[0, 2]), 9)
    ([0.0, 0.0, -1.0], -0.01)
    """
    nav = as_nav_series(solution, "solution")
    ref = reference_series(truth, nav.t)
    C_ne = ref.C_ne
    C_en = np.swapaxes(C_ne, -1, -2)
    pos = np.einsum("nij,nj->ni", C_en, nav.r_e - ref.r_e)
    vel = np.einsum("nij,nj->ni", C_en, nav.v_e - ref.v_e)
    # C_comp C_true^T = exp(-[psi_e x])
    psi_e = -dcm_to_rotvec(nav.C_pe @ np.swapaxes(ref.C_pe, -1, -2))
    psi_n = np.einsum("nij,nj->ni", C_en, psi_e)
    eul = wrap_angle(nav.euler - ref.euler)
    return NavigationErrors(t=np.array(nav.t, dtype=float), pos_err_n=pos, vel_err_n=vel,
                            att_err_n=psi_n, euler_err=eul, C_ne=C_ne)


@dataclass(frozen=True)
class OutageDrift:
    """How far the solution drifted during one GNSS outage.

    Attributes
    ----------
    start, end : float
        The outage window [s].
    max_horizontal : float
        Largest horizontal position error inside the window [m].
    end_horizontal : float
        Horizontal error at the last sample at or before ``end`` [m] (before the
        first fix after the outage is applied).
    end_pos_err_n : ndarray, shape (3,)
        NED position error at that sample [m].
    max_vertical : float
        Largest absolute vertical error inside the window [m].
    t_end_sample : float
        Time of the sample scored as the end [s].
    """

    start: float
    end: float
    max_horizontal: float
    end_horizontal: float
    end_pos_err_n: NDArray[np.float64]
    max_vertical: float
    t_end_sample: float

    @property
    def duration(self) -> float:
        return self.end - self.start


def outage_drift(
    errors: NavigationErrors, outages: Sequence[tuple[float, float]]
) -> list[OutageDrift]:
    """Drift of the solution in each outage window ``(start, end)`` [s].

    Raises ``ValueError`` for a window that holds no sample.

    Examples
    --------
    >>> t = np.arange(0.0, 10.0)
    >>> p = np.zeros((10, 3)); p[:, 0] = np.maximum(t - 3.0, 0.0)
    >>> z = np.zeros((10, 3))
    >>> e = NavigationErrors(t, p, z, z, z, np.tile(np.eye(3), (10, 1, 1)))
    >>> d = outage_drift(e, [(3.0, 6.5)])[0]
    >>> d.max_horizontal, d.end_horizontal, d.t_end_sample
    (3.0, 3.0, 6.0)
    """
    out = []
    hz = errors.horizontal
    for j, w in enumerate(outages):
        a, b = (float(x) for x in w)
        if not b > a:
            raise ValueError(f"Expected `outages[{j}]` = (start, end) with end > start, got {w}")
        m = (errors.t >= a) & (errors.t <= b)
        if not np.any(m):
            raise ValueError(f"Expected samples inside the outage {w}, got none")
        k = int(np.flatnonzero(m)[-1])
        out.append(OutageDrift(
            start=a, end=b, max_horizontal=float(hz[m].max()), end_horizontal=float(hz[k]),
            end_pos_err_n=errors.pos_err_n[k].copy(),
            max_vertical=float(np.abs(errors.pos_err_n[m, 2]).max()),
            t_end_sample=float(errors.t[k]),
        ))
    return out


@dataclass(frozen=True)
class BiasEstimates:
    """Estimated against simulated sensor biases, averaged over a window.

    Attributes
    ----------
    accel_est, accel_true, accel_sigma : ndarray, shape (3,)
        Mean estimated accelerometer error, mean true bias and mean filter sigma
        over the window [m/s^2], body axes.
    gyro_est, gyro_true, gyro_sigma : ndarray, shape (3,)
        The same for the gyros [rad/s].
    t0, t1 : float
        The window [s].
    """

    accel_est: NDArray[np.float64]
    accel_true: NDArray[np.float64]
    accel_sigma: NDArray[np.float64]
    gyro_est: NDArray[np.float64]
    gyro_true: NDArray[np.float64]
    gyro_sigma: NDArray[np.float64]
    t0: float
    t1: float

    @property
    def accel_normalised(self) -> NDArray[np.float64]:
        """``(est - true) / sigma`` per accelerometer axis."""
        return (self.accel_est - self.accel_true) / self.accel_sigma

    @property
    def gyro_normalised(self) -> NDArray[np.float64]:
        """``(est - true) / sigma`` per gyro axis."""
        return (self.gyro_est - self.gyro_true) / self.gyro_sigma


def bias_estimates(
    result: Any, imu_errors: Any, t0: float | None = None, t1: float | None = None
) -> BiasEstimates:
    """Compare a filter's sensor-error estimates with the simulated biases.

    Parameters
    ----------
    result : FilterResult
        Uses ``t_epoch``, ``accel_error``, ``gyro_error`` and their sigmas
        ``accel_error_sigma``, ``gyro_error_sigma``.
    imu_errors : insgnss.sim.imu_errors.ImuErrors
        Uses ``t``, ``accel_bias``, ``gyro_bias`` (interpolated to ``t_epoch``).
    t0, t1 : float, optional
        Averaging window [s]; default the whole run.

    Notes
    -----
    The filter's error states are biases only (Gauss-Markov and turn-on
    blocks, whose sum the result's ``accel_error`` and ``gyro_error`` are);
    scale-factor and misalignment errors of the simulation (zero in the shipped
    grades) are not part of the comparison.
    """
    te = np.asarray(result.t_epoch, dtype=float)
    m = np.ones(len(te), dtype=bool)
    if t0 is not None:
        m &= te >= t0
    if t1 is not None:
        m &= te <= t1
    if not np.any(m):
        raise ValueError(f"Expected filter records in [{t0}, {t1}], got none")
    tt = np.asarray(imu_errors.t, dtype=float)

    def true_mean(b: NDArray) -> NDArray:
        return np.array([np.interp(te[m], tt, b[:, i]) for i in range(3)]).mean(axis=1)

    return BiasEstimates(
        accel_est=result.accel_error[m].mean(axis=0),
        accel_true=true_mean(imu_errors.accel_bias),
        accel_sigma=result.accel_error_sigma[m].mean(axis=0),
        gyro_est=result.gyro_error[m].mean(axis=0),
        gyro_true=true_mean(imu_errors.gyro_bias),
        gyro_sigma=result.gyro_error_sigma[m].mean(axis=0),
        t0=float(te[m][0]),
        t1=float(te[m][-1]),
    )


def sigma_ned(result: Any) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Posterior sigmas of position, velocity and attitude in local NED at ``t_epoch``.

    The values the filter recorded, ``FilterResult.sigma_ned``, split by block:
    ``sqrt(diag(C_ne^T P C_ne))`` of each 3x3 e-frame block ``P`` of the full
    posterior covariance (correlations included), ``C_ne`` at the posterior
    solution.

    Parameters
    ----------
    result : FilterResult

    Returns
    -------
    t : ndarray, shape (m,)
        ``result.t_epoch`` [s].
    pos, vel, att : ndarray, shape (m, 3)
        Sigmas [m], [m/s], [rad], north, east, down (the attitude's down
        component is the yaw uncertainty).

    Raises
    ------
    TypeError
        For a result without ``t_epoch`` and ``sigma_ned`` (the e-frame sigmas
        alone cannot give the NED ones: their correlations are missing).
    ValueError
        For ``sigma_ned`` of a shape other than ``(m, 9)``.
    """
    t = getattr(result, "t_epoch", None)
    s = getattr(result, "sigma_ned", None)
    if t is None or s is None:
        raise TypeError(
            "Expected a FilterResult (with `t_epoch` and the exact `sigma_ned`), got "
            f"{type(result).__name__}"
        )
    t = np.asarray(t, dtype=float)
    s = np.asarray(s, dtype=float)
    if s.shape != (len(t), 9):
        raise ValueError(f"Expected `sigma_ned` of shape ({len(t)}, 9), got {s.shape}")
    pos, vel, att = np.hsplit(s, 3)
    return t, pos, vel, att
