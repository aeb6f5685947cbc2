"""The simulated gravimetry study: a survey through the filter and smoother, against the truth.

:func:`run_survey` runs the closed-loop filter (initial state drawn from its
covariance) and the RTS smoother over an :class:`insgnss.sim.airborne.Survey`;
:func:`assess` scores forward and smoothed estimates against the true field
with :mod:`insgnss.workflows.gravimetry`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array
from ..ekf import ErrorStateEKF, FilterConfig, FilterResult, InitialSigmas, initial_covariance
from ..errors import GRAV18, GravitySpec
from ..imu import ImuSpec
from ..measurements import inject_error
from ..sim.airborne import Survey, gravity_spec_from_field
from ..sim.gravity_field import FieldStatistics, disturbance_ned, field_statistics
from ..smoother import SmoothedResult, smooth
from ..strapdown import NavState
from .gravimetry import (
    GravimetryScore,
    GravityEstimate,
    filter_imu_model,
    gravity_output,
    line_mask,
    lowpass,
    score,
)

__all__ = [
    "SurveyRun",
    "SURVEY_INITIAL",
    "run_survey",
    "true_disturbance",
    "Assessment",
    "assess",
]


@dataclass(frozen=True)
class SurveyRun:
    """The filter run and its smoothed counterpart.

    Attributes
    ----------
    result : FilterResult
    smoothed : SmoothedResult
    gravity : GravitySpec
        The Gauss-Markov model the filter used.
    stats : FieldStatistics or None
        The field statistics it was made from.
    nav0 : NavState
        The filter's (perturbed) initial state.
    seconds_filter, seconds_smoother : float
        Wall-clock time of the forward filter and of the backward pass [s].
    """

    result: FilterResult
    smoothed: SmoothedResult
    gravity: GravitySpec
    stats: FieldStatistics | None
    nav0: NavState = field(repr=False)
    seconds_filter: float = 0.0
    seconds_smoother: float = 0.0


#: Initial uncertainty of the survey filter: PPK position and velocity, tilt and
#: heading of a navigation-grade alignment (10 arcsec, 0.05 deg).
SURVEY_INITIAL = InitialSigmas(position_m=0.05, velocity_mps=0.02,
                               tilt_rad=np.radians(10.0 / 3600.0), yaw_rad=np.radians(0.05))


def run_survey(
    survey: Survey,
    *,
    gravity: GravitySpec | None = None,
    imu: ImuSpec | None = None,
    initial: InitialSigmas = SURVEY_INITIAL,
    cov_step_s: float = 0.1,
    rng: np.random.Generator | int | None = 1,
    frame: str = "e",
) -> SurveyRun:
    """Run the 18-state closed-loop filter and the RTS smoother over a survey.

    Parameters
    ----------
    survey : Survey
    gravity : GravitySpec, optional
        Default :func:`gravity_spec_from_field` of the survey's field statistics
        (:func:`insgnss.sim.gravity_field.field_statistics` over a 60 km square at
        the flight height).
    imu : ImuSpec, optional
        The IMU model the filter assumes (default: :func:`filter_imu_model` of
        the simulated one).
    initial : InitialSigmas
        Initial uncertainty; the initial state is the truth perturbed by a draw
        from it (``rng``).
    cov_step_s : float
        Covariance sub-step (see :class:`insgnss.ekf.FilterConfig`).
    frame : {"e", "n"}
        The filter's frame (``FilterConfig.frame``; ``docs/nframe.md``); the initial
        error is the same draw (made in e) for both.

    Returns
    -------
    SurveyRun
    """
    sc = survey.scenario
    stats = None
    if gravity is None:
        stats = field_statistics(survey.field, *survey.center, extent_m=60e3,
                                 height_m=survey.height_m)
        gravity = gravity_spec_from_field(stats, survey.speed_mps)
    imu = filter_imu_model(sc.imu) if imu is None else imu
    cfg = FilterConfig(imu, layout=GRAV18, gravity=gravity, cov_step_s=cov_step_s,
                       initial=initial)
    rng = np.random.default_rng(rng)
    truth0 = sc.truth0
    P0 = initial_covariance(truth0, cfg)
    nav_blocks = slice(0, GRAV18["psi_e"].stop)
    L = np.linalg.cholesky(P0[nav_blocks, nav_blocks])
    dx0 = np.zeros(GRAV18.dim)
    dx0[nav_blocks] = L @ rng.standard_normal(nav_blocks.stop)
    nav0 = inject_error(truth0, dx0, GRAV18)
    if frame != "e":  # the same initial error (drawn in e), the filter in that frame
        cfg = replace(cfg, frame=frame)
        P0 = initial_covariance(truth0, cfg)
    kf = ErrorStateEKF(nav0, cfg, P0)
    t0 = time.perf_counter()
    res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, record_interval_s=0.0,
                 store_smoother=True)
    t1 = time.perf_counter()
    sm = smooth(res)
    t2 = time.perf_counter()
    return SurveyRun(res, sm, gravity, stats, nav0, t1 - t0, t2 - t1)


def true_disturbance(survey: Survey, t: ArrayLike) -> GravityEstimate:
    """The true disturbance at the true positions at times ``t`` [s]."""
    t = as_array(t, "t", (None,))
    r = survey.scenario.trajectory.states(t).r_e
    return GravityEstimate(t, r, disturbance_ned(survey.field, r), np.zeros((len(t), 3)))


class Assessment(NamedTuple):
    """Estimate against truth along a survey (what the example prints and the tests check).

    Attributes
    ----------
    truth, forward, smoothed : GravityEstimate
        At the filter's record times.
    mask : ndarray of bool
        Record times on the survey lines (minus ``margin_s`` at each end).
    truth_lp, forward_lp, smoothed_lp : ndarray, shape (m,)
        Down components low-passed by :func:`lowpass` (the same filter for all).
    forward_score, smoothed_score, forward_lp_score, smoothed_lp_score : GravimetryScore
        Down-component scores on the lines (:func:`score`).
    inside_3sigma : float
        Share of line epochs where ``|smoothed - truth|`` of the down component
        (no level removed) is below 3 smoothed sigmas.
    half_wavelength_m : float
    """

    truth: GravityEstimate
    forward: GravityEstimate
    smoothed: GravityEstimate
    mask: NDArray[np.bool_]
    truth_lp: NDArray[np.float64]
    forward_lp: NDArray[np.float64]
    smoothed_lp: NDArray[np.float64]
    forward_score: GravimetryScore
    smoothed_score: GravimetryScore
    forward_lp_score: GravimetryScore
    smoothed_lp_score: GravimetryScore
    inside_3sigma: float
    half_wavelength_m: float


def assess(
    survey: Survey,
    run: SurveyRun,
    *,
    half_wavelength_m: float = 2000.0,
    margin_s: float = 0.0,
    order: int = 4,
) -> Assessment:
    """Score a survey run: forward, smoothed, and both low-passed, on the lines.

    The low-pass runs over the whole record series (turns included), the same
    filter on estimate and truth; the scores use the line epochs only.
    """
    fwd = gravity_output(run.result)
    smo = gravity_output(run.smoothed)
    tru = true_disturbance(survey, fwd.t)
    m = line_mask(fwd.t, survey.lines, margin_s)

    def lp(x: NDArray) -> NDArray:
        return lowpass(x, fwd.t, half_wavelength_m, survey.speed_mps, order=order)

    t_lp, f_lp, s_lp = lp(tru.down), lp(fwd.down), lp(smo.down)
    inside = np.abs(smo.down - tru.down) < 3.0 * smo.sigma_down
    return Assessment(
        truth=tru, forward=fwd, smoothed=smo, mask=m,
        truth_lp=t_lp, forward_lp=f_lp, smoothed_lp=s_lp,
        forward_score=score(fwd.down, tru.down, m),
        smoothed_score=score(smo.down, tru.down, m),
        forward_lp_score=score(f_lp, t_lp, m),
        smoothed_lp_score=score(s_lp, t_lp, m),
        inside_3sigma=float(np.mean(inside[m])),
        half_wavelength_m=float(half_wavelength_m),
    )
