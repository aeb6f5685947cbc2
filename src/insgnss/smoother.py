"""Rauch-Tung-Striebel smoother for the error-state filter, open and closed loop.

The forward filter (:class:`insgnss.ekf.ErrorStateEKF` run with
``store_smoother=True``) records at each record time ``t_k`` the prior and
posterior covariances ``P_prior(k)``, ``P_post(k)``, the transition ``Phi(k)``
from record ``k - 1`` to ``k``, the error-state estimates ``x_prior(k)``,
``x_post(k)`` and the sum ``dx(k)`` of the corrections ``K nu`` applied at
``t_k``. This module runs the backward pass on those arrays.

Derivation (closed loop)
------------------------
Let ``e(k)`` be the true error (computed minus true, :mod:`insgnss.errors`)
of the filter's *posterior* reference at ``t_k`` (closed loop: the strapdown
after feedback; open loop: the free strapdown), and ``e-(k)`` that of the
reference just *before* the update at ``t_k``. Between records the reference
is integrated without feedback, so to first order::

    e-(k+1) = Phi(k+1) e(k) + w(k),      w ~ N(0, Qd(k+1))

At ``t_k`` the filter feeds back ``c(k)`` (closed loop: the navigation and
sensor-error parts of its estimate; ``dg_e`` is kept in ``x``, open loop
feeds back nothing), so the reference's error changes by a *known* amount::

    e(k) = e-(k) - c(k),      c(k) = x_prior(k) + dx(k) - x_post(k)

(the filter's estimate before the reset, ``x_prior + dx``, minus what it
keeps, ``x_post``). The filtered moments are ``E[e(k) | Z_k] = x_post(k)``
with covariance ``P_post(k)`` and ``E[e-(k+1) | Z_k] = x_prior(k+1) =
Phi(k+1) x_post(k)`` with ``P_prior(k+1)``; a known shift changes no
covariance. The RTS step for the pair ``(e(k), e-(k+1))`` (Rauch, Tung and
Striebel 1965; Gelb 1974, sec. 5.3) is::

    A(k)    = P_post(k) Phi(k+1)^T P_prior(k+1)^-1
    x_s(k)  = x_post(k) + A(k) (E[e-(k+1) | Z_N] - x_prior(k+1))
    P_s(k)  = P_post(k) + A(k) (P_s(k+1) - P_prior(k+1)) A(k)^T

and ``E[e-(k+1) | Z_N] = x_s(k+1) + c(k+1)``. Writing the smoothed estimate
as the filtered one plus a correction, ``x_s(k) = x_post(k) + s(k)``, every
filtered mean cancels::

    s(N) = 0,      s(k) = A(k) (s(k+1) + dx(k+1))

The same recursion holds in open loop (``c = 0``, ``x_post = x_prior + dx``).
The smoothed state at ``t_k`` is the filtered one corrected by ``s(k)``:
navigation ``correct_state(nav_post(k), s(k))`` (closed loop ``nav_post`` is
the fed-back strapdown, whose own error estimate is zero; open loop it is the
free solution already corrected by ``x_post``, and corrections compose to
first order), sensor errors ``filtered + s``, gravity error
``x_post[dg_e] + s[dg_e]``.

Why not filterpy's ``rts_smoother``: it recomputes the prediction
``F x(k)`` and ``F P F^T + Q`` from the filtered means and a process noise,
which is right only for a filter that never resets its state. In closed loop
the reset ``c(k)`` sits between ``x_post(k)`` and the next prior, and the
filter does not keep ``Qd`` (backing it out as ``P_prior - Phi P_post Phi^T``
cancels digits). It also inverts ``P_prior`` with ``inv``. The tests use
filterpy's smoother as an independent check on an open-loop linear problem.

Between records the smoothed navigation at IMU rate (:func:`smooth_nav`)
interpolates the smoothed error linearly in time; the records should be dense
(GNSS epochs, or ``record_interval_s`` of about 1 s).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import LinAlgError, cho_factor, cho_solve

from ._validate import NumericalWarning, as_array
from .errors import StateLayout
from .measurements import TIME_TOLERANCE_S, correct_state
from .results import FilterResult, SmootherRecords
from .strapdown import NavSeries

__all__ = ["SmootherWarning", "SmoothedResult", "rts_backward", "smooth", "smooth_nav"]


class SmootherWarning(NumericalWarning):
    """Issued when a prior covariance is not positive definite (pseudo-inverse used)."""


def rts_backward(
    P_prior: ArrayLike, P_post: ArrayLike, Phi: ArrayLike, dx: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """The RTS backward pass on recorded filter arrays (see the module docstring).

    Parameters
    ----------
    P_prior, P_post : array_like, shape (m, n, n)
        Prior and posterior covariances at the records.
    Phi : array_like, shape (m, n, n)
        ``Phi[k]``: transition from record ``k - 1`` to ``k`` (``Phi[0]`` unused).
    dx : array_like, shape (m, n)
        Sum of the corrections ``K nu`` applied at each record.

    Returns
    -------
    s : ndarray, shape (m, n)
        Smoothed minus filtered (posterior) error estimate; ``s[-1] = 0``.
    P_s : ndarray, shape (m, n, n)
        Smoothed covariances.
    n_pinv : int
        Number of steps where ``P_prior`` was not positive definite and a
        pseudo-inverse was used (a :class:`SmootherWarning` is issued).

    Examples
    --------
    >>> P = np.array([[[1.0]], [[2.0]]]); Pp = np.array([[[1.0]], [[3.0]]])
    >>> s, Ps, _ = rts_backward(Pp, 0.5 * Pp, np.ones((2, 1, 1)), [[0.0], [0.6]])
    >>> round(float(s[0, 0]), 6)  # A = 0.5 / 3
    0.1
    """
    P_prior = as_array(P_prior, "P_prior", (-1, None, None))
    m, n = P_prior.shape[0], P_prior.shape[1]
    if P_prior.shape[2] != n:
        raise ValueError(f"Expected square covariances, got P_prior of shape {P_prior.shape}")
    P_post = as_array(P_post, "P_post", (m, n, n))
    Phi = as_array(Phi, "Phi", (m, n, n))
    dx = as_array(dx, "dx", (m, n))
    if m == 0:
        raise ValueError("Expected at least one record, got none")
    s = np.zeros((m, n))
    P_s = np.empty((m, n, n))
    P_s[-1] = P_post[-1]
    n_pinv = 0
    for k in range(m - 2, -1, -1):
        Pp = P_prior[k + 1]
        B = Phi[k + 1] @ P_post[k]  # = (P_post Phi^T)^T
        # diagonal scaling: position variances ~1e-4 m^2 next to gyro-bias ~1e-16
        # (rad/s)^2; Cholesky of the scaled matrix keeps the digits
        d = np.sqrt(np.abs(np.diag(Pp)))
        d[d == 0.0] = 1.0
        try:
            c = cho_factor(Pp / np.outer(d, d), lower=True, check_finite=False)
            A = (cho_solve(c, B / d[:, None], check_finite=False) / d[:, None]).T
        except LinAlgError:
            n_pinv += 1
            A = (np.linalg.pinv(Pp, hermitian=True) @ B).T
        s[k] = A @ (s[k + 1] + dx[k + 1])
        Pk = P_post[k] + A @ (P_s[k + 1] - Pp) @ A.T
        P_s[k] = 0.5 * (Pk + Pk.T)
    if n_pinv:
        warnings.warn(
            f"RTS smoother: {n_pinv} prior covariances were not positive definite "
            "(pseudo-inverse used)", SmootherWarning, stacklevel=2,
        )
    return s, P_s, n_pinv


@dataclass(frozen=True)
class SmoothedResult:
    """The smoothed solution at the filter's record times.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Record times [s] (``FilterResult.t_epoch``).
    correction : ndarray, shape (m, dim)
        ``s``: smoothed minus filtered error-state estimate.
    x : ndarray, shape (m, dim)
        Smoothed error-state estimate ``x_post + s`` in the filter's meaning
        (closed loop: the error of the fed-back solution; ``dg_e``: the
        smoothed gravity-model error).
    P : ndarray, shape (m, dim, dim)
        Smoothed covariances.
    sigma : ndarray, shape (m, dim)
        Their standard deviations.
    solution : NavSeries
        Smoothed navigation states at ``t``.
    accel_error, gyro_error : ndarray, shape (m, 3)
        Smoothed total sensor errors ``da_p`` [m/s^2], ``dw_p`` [rad/s].
    layout : StateLayout
    n_pinv : int
        Backward steps that needed a pseudo-inverse.
    """

    t: NDArray[np.float64]
    correction: NDArray[np.float64]
    x: NDArray[np.float64]
    P: NDArray[np.float64]
    sigma: NDArray[np.float64]
    solution: NavSeries
    accel_error: NDArray[np.float64]
    gyro_error: NDArray[np.float64]
    layout: StateLayout
    n_pinv: int

    def block_sigma(self, name: str) -> NDArray[np.float64]:
        """Smoothed sigmas of one block, shape (m, size)."""
        return self.sigma[:, self.layout[name]]


def _records(result: FilterResult) -> SmootherRecords:
    if not isinstance(result, FilterResult):
        raise TypeError(f"Expected a FilterResult, got {type(result).__name__}")
    if result.smoother is None:
        raise ValueError("Expected a FilterResult run with `store_smoother=True`, got none "
                         "stored (ErrorStateEKF.run(..., store_smoother=True))")
    return result.smoother


def smooth(result: FilterResult) -> SmoothedResult:
    """RTS-smooth a filter run (closed or open loop) at its record times.

    Parameters
    ----------
    result : FilterResult
        From :meth:`insgnss.ekf.ErrorStateEKF.run` with ``store_smoother=True``.

    Returns
    -------
    SmoothedResult

    Examples
    --------
    >>> from insgnss import ekf
    >>> from insgnss.sim import scenarios
    >>> from insgnss.imu import TACTICAL
    >>> sc = scenarios.car_drive(30.0, TACTICAL, rng=0)
    >>> kf = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL))
    >>> res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, store_smoother=True)
    >>> sm = smooth(res)
    >>> bool(np.all(sm.sigma[:-1, 0] <= res.sigma[:-1, 0] + 1e-12))
    True
    """
    rec = _records(result)
    lay = result.layout
    s, P_s, n_pinv = rts_backward(rec.P_prior, rec.P_post, rec.Phi, rec.dx)
    nav = correct_state(result.solution_epoch, s, lay)
    sig = np.sqrt(np.maximum(np.einsum("kii->ki", P_s), 0.0))
    return SmoothedResult(
        t=result.t_epoch.copy(),
        correction=s,
        x=rec.x_post + s,
        P=P_s,
        sigma=sig,
        solution=nav,
        accel_error=result.accel_error + lay.sensor_error(s, "accel"),
        gyro_error=result.gyro_error + lay.sensor_error(s, "gyro"),
        layout=lay,
        n_pinv=n_pinv,
    )


def smooth_nav(result: FilterResult, smoothed: SmoothedResult) -> NavSeries:
    """The smoothed navigation solution at the filter's output rate (``result.nav``).

    Between records ``t_k < t < t_k+1`` the output sample is corrected by the
    smoothed error, interpolated linearly in time between its values at the
    two ends of the interval: ``s(k) (+ x_post(k))`` just after ``t_k`` and
    ``s(k+1) + dx(k+1) (+ x_prior(k+1))`` just before the update at ``t_k+1``
    (the parts in brackets in closed loop only: there the output is the
    uncorrected strapdown, whose filtered error estimate is ``x``; open loop's
    output already holds the filtered estimate). Samples at a record time get
    ``s(k)``. Samples before the first record get the first interval's end
    value (there is no smoothed state at the filter's start).

    Returns
    -------
    NavSeries
    """
    rec = _records(result)
    if not isinstance(smoothed, SmoothedResult):
        raise TypeError(f"Expected a SmoothedResult, got {type(smoothed).__name__}")
    lay = result.layout
    s = smoothed.correction
    te = result.t_epoch
    closed = result.closed_loop
    start = s + (rec.x_post if closed else 0.0)
    end = s + rec.dx + (rec.x_prior if closed else 0.0)
    nav = result.nav
    t = nav.t
    k1 = np.searchsorted(te, t, side="left")  # first record at or after t
    k1c = np.minimum(k1, len(te) - 1)
    at_record = (k1 < len(te)) & (np.abs(te[k1c] - t) <= TIME_TOLERANCE_S)
    corr = np.empty((len(t), lay.dim))
    inside = (~at_record) & (k1 > 0) & (k1 < len(te))
    k = k1[inside]
    w = (t[inside] - te[k - 1]) / (te[k] - te[k - 1])
    corr[inside] = (1.0 - w)[:, None] * start[k - 1] + w[:, None] * end[k]
    corr[at_record] = s[k1c[at_record]]
    corr[(~at_record) & (k1 == 0)] = end[0]
    after = (~at_record) & (k1 >= len(te))
    corr[after] = s[-1]
    return correct_state(nav, corr, lay)
