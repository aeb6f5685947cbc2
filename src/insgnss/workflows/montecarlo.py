"""Seeded Monte Carlo studies of the filter, on any executor, the same numbers everywhere.

A study is a case builder and a seed. ``make_case(rng)`` builds one simulated
case from a :class:`numpy.random.Generator` (typically a scenario of
:mod:`insgnss.sim.scenarios` and a :class:`~insgnss.ekf.FilterConfig`); the
workflow draws the initial navigation error from the filter's own initial
covariance, runs :class:`~insgnss.ekf.ErrorStateEKF` (and optionally the RTS
smoother, :func:`insgnss.smoother.smooth`), scores the estimate against the
case's truth, and keeps a small :class:`RunRecord` per run. :func:`run` does
this ``n_runs`` times and returns a :class:`MonteCarloResult` with the summary
statistics: the average NEES per block with its two-sided chi-square interval
(:meth:`MonteCarloResult.consistency`), RMS(error / sigma) per state, the
fraction of runs inside 1, 2, 3 sigma over a window such as a GNSS outage
(:meth:`MonteCarloResult.envelope`), and the NIS per measurement kind.

Random streams: run ``i`` draws from
``numpy.random.default_rng(numpy.random.SeedSequence(seed).spawn(n_runs)[i])``,
independent streams that depend on the study's seed and the run's index only,
so that a study gives the same numbers, bit for bit, serially, on a thread or
process pool, or on a dask cluster. A list of integer seeds instead gives run
``i`` the generator ``default_rng(seed[i])``, the seeding of a serial loop
``for s in seeds``, so that studies made that way reproduce.

What travels: each task is the case builder (a picklable, module-level
function, or a :func:`functools.partial` of one) and its
:class:`~numpy.random.SeedSequence`; each worker simulates its own data and
returns its :class:`RunRecord` (scores on the record grid ``record_every_s``
and the NIS of every measurement), so the caller's memory grows with the
record size, not with the IMU rate.

Scores, in the error state's own convention (``docs/conventions.md``): the
navigation blocks are computed minus true (``dx_e = r_computed - r_true``,
``psi_e`` with ``C_pe(computed) = exp(-[psi x]) C_pe(true)``); the sensor
blocks ``da_p``, ``dw_p`` are the total sensor errors (Gauss-Markov plus
turn-on blocks where the layout has both) true minus estimated, the residual
that the closed-loop filter's error state describes. With those signs the
covariance of the whole scored vector, cross terms included, is the filter's
(the NEES of all 15 states has its expected value 15; a flipped sensor sign
makes it several times larger).

This module does not import :mod:`insgnss.sim`: the case builder does. The
scenario it returns needs ``t``, ``dtheta_p``, ``dv_p``, ``measurements``,
``truth0``, ``truth(t)`` and, for the sensor scores, ``errors`` with ``t``,
``accel_bias``, ``gyro_bias`` (:class:`insgnss.sim.scenarios.Scenario` has
them all).

Examples
--------
The case builder lives in the caller's module (it imports the simulator)::

    from insgnss.ekf import FilterConfig
    from insgnss.imu import TACTICAL
    from insgnss.sim.scenarios import car_drive
    from insgnss.workflows import montecarlo

    def make_case(rng):
        return car_drive(300.0, TACTICAL, outages=[(150.0, 210.0)], rng=rng), \\
            FilterConfig(TACTICAL)

    result = montecarlo.run(make_case, 100, seed=1)
    print(result.consistency(check_every_s=60.0))
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2, norm

from ..attitude import dcm_to_rotvec
from ..ekf import ErrorStateEKF, FilterConfig, initial_covariance
from ..errors import NAV15, StateLayout
from ..measurements import Measurement, inject_error
from ..results import FilterResult
from ..smoother import smooth
from ..strapdown import NavSeries, NavState
from .batch import check_executor, check_picklable, map_tasks

__all__ = [
    "NAV_BLOCKS",
    "ScenarioLike",
    "Case",
    "Scores",
    "NisRecord",
    "RunRecord",
    "RunFailure",
    "Consistency",
    "Envelope",
    "MonteCarloResult",
    "one_run",
    "run",
]

#: The navigation blocks: drawn at the start of each run, scored in every run.
NAV_BLOCKS: tuple[str, ...] = ("dx_e", "dv_e", "psi_e")
_NAV9 = StateLayout(tuple((b, 3) for b in NAV_BLOCKS))
_SIGMA_LEVELS = (1.0, 2.0, 3.0)
_SOLUTIONS = ("filter", "smoother")


class ScenarioLike(Protocol):
    """What a case's scenario provides (:class:`insgnss.sim.scenarios.Scenario` does)."""

    t: NDArray[np.float64]
    dtheta_p: NDArray[np.float64]
    dv_p: NDArray[np.float64]
    measurements: list[Measurement]
    truth0: NavState

    def truth(self, t: NDArray[np.float64]) -> NavSeries: ...


@dataclass(frozen=True)
class Case:
    """One simulated case: the data with its truth and the filter to run on them.

    ``make_case(rng)`` returns a ``Case`` or the pair ``(scenario, config)``
    (which is ``Case(scenario, config)``).

    Attributes
    ----------
    scenario : ScenarioLike
        IMU increments, measurements and truth (e.g. a
        :class:`insgnss.sim.scenarios.Scenario`).
    config : FilterConfig
    initial_error : {"draw", "none"}
        "draw" (default): the filter starts at the true initial state plus a
        navigation error (position, velocity, attitude) drawn from ``P0``
        with the case's generator, after ``make_case`` returned
        (``cholesky(P0) @ rng.standard_normal(dim)``, the navigation blocks
        kept: the sensor errors are in the IMU data already); "none": at the
        true state.
    P0 : ndarray, shape (dim, dim), optional
        Initial covariance; default :func:`insgnss.ekf.initial_covariance`.
    run_options : mapping
        Keywords of :meth:`insgnss.ekf.ErrorStateEKF.run` (``outages``,
        ``record_interval_s``, ...; ``store_smoother`` is always on: the
        scores need the posterior covariances).
    """

    scenario: Any
    config: FilterConfig
    initial_error: Literal["draw", "none"] = "draw"
    P0: NDArray[np.float64] | None = None
    run_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        missing = [a for a in ("t", "dtheta_p", "dv_p", "measurements", "truth0", "truth")
                   if not hasattr(self.scenario, a)]
        if missing:
            raise TypeError(
                f"Expected `scenario` with t, dtheta_p, dv_p, measurements, truth0 and truth(t) "
                f"(e.g. insgnss.sim.scenarios.Scenario), got {type(self.scenario).__name__} "
                f"without {', '.join(missing)}"
            )
        if not isinstance(self.config, FilterConfig):
            raise TypeError(f"Expected `config` to be a FilterConfig, got "
                            f"{type(self.config).__name__}")
        if self.initial_error not in ("draw", "none"):
            raise ValueError(f"Expected `initial_error` 'draw' or 'none', got "
                             f"{self.initial_error!r}")
        if "store_smoother" in self.run_options:
            raise ValueError("Expected `run_options` without 'store_smoother' (always on), got "
                             f"store_smoother={self.run_options['store_smoother']!r}")


@dataclass(frozen=True, eq=False)
class Scores:
    """Estimation errors and their sigmas on a run's record grid.

    Attributes
    ----------
    err : ndarray, shape (m, s)
        Errors of the scored states (:attr:`RunRecord.layout`): navigation
        computed minus true, sensors true minus estimated (module docstring).
    sigma : ndarray, shape (m, s)
        Their standard deviations (the filter's or the smoother's covariance).
    err_ned, sigma_ned : ndarray, shape (m, 9)
        Position [m], velocity [m/s] and attitude [rad] errors and sigmas
        resolved in the true local NED frame (north, east, down each).
    nees : dict of str to ndarray, shape (m,)
        ``e_b^T P_bb^-1 e_b`` per scored block ``b``, and "all" for the whole
        scored vector (cross-covariances included).
    """

    err: NDArray[np.float64]
    sigma: NDArray[np.float64]
    err_ned: NDArray[np.float64]
    sigma_ned: NDArray[np.float64]
    nees: dict[str, NDArray[np.float64]]


@dataclass(frozen=True, eq=False)
class NisRecord:
    """The normalised innovations squared of one measurement kind in one run.

    Attributes
    ----------
    t : ndarray, shape (k,)
        Measurement times [s].
    nis : ndarray, shape (k,)
    accepted : ndarray of bool, shape (k,)
    dim : int
        Dimension of the measurement (the NIS's chi-square degrees of freedom).
    """

    t: NDArray[np.float64]
    nis: NDArray[np.float64]
    accepted: NDArray[np.bool_]
    dim: int


@dataclass(frozen=True, eq=False)
class RunRecord:
    """What one run of a study keeps (small: record grid and measurement count).

    Attributes
    ----------
    index : int
        The run's position in the study.
    seed : numpy.random.SeedSequence
        Its random stream (:func:`one_run` with it repeats the run).
    t0 : float
        Start of the run (the scenario's ``truth0.t``) [s].
    t : ndarray, shape (m,)
        Record times kept [s].
    blocks : tuple of (str, int)
        The scored states (:attr:`layout`; kept as plain pairs, which pickle).
    filter : Scores
        The filter's posterior at the records.
    smoother : Scores or None
        The RTS smoother's, when the study asked for it.
    nis : dict of str to NisRecord
        Per measurement kind, at every measurement.
    wall_s, cpu_s : float
        Time of the run in its worker (case building included) [s].
    """

    index: int
    seed: np.random.SeedSequence
    t0: float
    t: NDArray[np.float64]
    blocks: tuple[tuple[str, int], ...]
    filter: Scores
    smoother: Scores | None
    nis: dict[str, NisRecord]
    wall_s: float = float("nan")
    cpu_s: float = float("nan")

    @property
    def layout(self) -> StateLayout:
        """The scored states (``NAV15`` order: ``dx_e, dv_e, psi_e, da_p, dw_p``; the
        navigation blocks only when the filter has no sensor states or the scenario
        no sensor truth)."""
        return StateLayout(self.blocks)

    def scores(self, solution: str = "filter") -> Scores:
        """The filter's or the smoother's scores."""
        _check_choice(solution, _SOLUTIONS, "solution")
        if solution == "smoother":
            if self.smoother is None:
                raise ValueError("Expected a study run with smoother=True for "
                                 "solution='smoother', got one without the smoother")
            return self.smoother
        return self.filter


@dataclass(frozen=True)
class RunFailure:
    """A run that raised, with everything needed to repeat it.

    Attributes
    ----------
    index : int
    seed : numpy.random.SeedSequence
        ``one_run(make_case, seed)`` raises again, in this process.
    error : str
        ``"TypeName: message"``.
    traceback : str
        The traceback from the worker where it ran.
    """

    index: int
    seed: np.random.SeedSequence
    error: str
    traceback: str

    def __str__(self) -> str:
        return (f"run {self.index} (seed entropy {self.seed.entropy}, spawn key "
                f"{self.seed.spawn_key}) failed: {self.error}\n{self.traceback}")


# --- one run --------------------------------------------------------------------------


def _check_choice(value: object, choices: Sequence[str], name: str) -> None:
    if value not in choices:
        raise ValueError(f"Expected `{name}` in {tuple(choices)}, got {value!r}")


def _as_case(built: object) -> Case:
    if isinstance(built, Case):
        return built
    if isinstance(built, tuple) and len(built) == 2:
        return Case(*built)
    raise TypeError(
        f"Expected `make_case(rng)` to return a Case or a pair (scenario, config), got "
        f"{type(built).__name__}"
    )


def _on_grid(t: NDArray, t0: float, every_s: float) -> NDArray[np.bool_]:
    if every_s == 0.0:
        return np.ones(t.shape, dtype=bool)
    r = np.mod(t - t0, every_s)
    return np.isclose(r, 0.0, atol=1e-6) | np.isclose(r, every_s, atol=1e-6)


def _scored_layout(filter_layout: StateLayout, scenario: object) -> StateLayout:
    has_sensors = all(filter_layout.sensor_blocks(s) for s in ("accel", "gyro"))
    return NAV15 if has_sensors and hasattr(scenario, "errors") else _NAV9


def _score(truth: NavSeries, sol: NavSeries, accel: NDArray, gyro: NDArray, P: NDArray,
           lay: StateLayout, scored: StateLayout, biases: tuple[NDArray, NDArray] | None
           ) -> Scores:
    """Errors, sigmas, NED views and NEES of one solution against the truth."""
    m = len(truth.t)
    err = np.zeros((m, scored.dim))
    err[:, scored["dx_e"]] = sol.r_e - truth.r_e
    err[:, scored["dv_e"]] = sol.v_e - truth.v_e
    # C_est = exp(-[psi x]) C_true  ->  psi = -rotvec(C_est C_true^T)
    err[:, scored["psi_e"]] = -dcm_to_rotvec(sol.C_pe @ np.swapaxes(truth.C_pe, 1, 2))
    T = np.zeros((scored.dim, lay.dim))
    for b in NAV_BLOCKS:
        T[scored[b], lay[b]] = np.eye(3)
    if biases is not None:
        # the closed-loop residual: true minus estimated total sensor error
        err[:, scored["da_p"]] = biases[0] - accel
        err[:, scored["dw_p"]] = biases[1] - gyro
        T[scored["da_p"]] = lay.sensor_sum("accel")
        T[scored["dw_p"]] = lay.sensor_sum("gyro")
    Ps = T @ P @ T.T
    sigma = np.sqrt(np.einsum("kii->ki", Ps))
    C = truth.C_ne
    err_ned = np.empty((m, 9))
    sigma_ned = np.empty((m, 9))
    for j, b in enumerate(NAV_BLOCKS):
        s = scored[b]
        err_ned[:, 3 * j:3 * j + 3] = np.einsum("nji,nj->ni", C, err[:, s])
        Pn = np.einsum("nji,njk,nkl->nil", C, Ps[:, s, s], C)
        sigma_ned[:, 3 * j:3 * j + 3] = np.sqrt(np.einsum("kii->ki", Pn))
    nees: dict[str, NDArray[np.float64]] = {}
    for b in (*scored.names, "all"):
        s = slice(None) if b == "all" else scored[b]
        e = err[:, s]
        nees[b] = np.einsum("ki,ki->k", e, np.linalg.solve(Ps[:, s, s], e[:, :, None])[:, :, 0])
    return Scores(err, sigma, err_ned, sigma_ned, nees)


def _as_seed_sequence(seed: object, name: str = "seed") -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
        return np.random.SeedSequence(int(seed))
    also = " or a list of such ints, one per run" if name == "seed" else ""
    raise TypeError(f"Expected `{name}` to be an int >= 0 or a numpy.random.SeedSequence{also}, "
                    f"got {type(seed).__name__} {seed!r}")


def one_run(
    make_case: Callable[[np.random.Generator], Any],
    seed: int | np.random.SeedSequence,
    *,
    index: int = 0,
    smoother: bool = False,
    record_every_s: float = 1.0,
    keep_result: bool = False,
) -> RunRecord | tuple[RunRecord, FilterResult]:
    """One run of a study: build the case, run the filter, score it against the truth.

    The function every worker of :func:`run` calls; call it with a
    :class:`RunFailure`'s seed to repeat a failed run here.

    Parameters
    ----------
    make_case : callable
        ``make_case(rng) -> Case`` or ``(scenario, config)``.
    seed : int or numpy.random.SeedSequence
        The run's stream: ``rng = numpy.random.default_rng(seed)``.
    index : int
        The run's position in its study (kept in the record).
    smoother : bool
        Also score the RTS-smoothed solution.
    record_every_s : float
        Keep the records whose times since the start are multiples of this [s],
        >= 0 (0: every record, measurement times included).
    keep_result : bool
        Also return the whole :class:`~insgnss.results.FilterResult` (big: for
        looking at one run, not for studies).

    Returns
    -------
    RunRecord, or (RunRecord, FilterResult) with ``keep_result``

    Examples
    --------
    >>> from insgnss.ekf import FilterConfig
    >>> from insgnss.imu import TACTICAL
    >>> from insgnss.sim.scenarios import car_drive
    >>> def make_case(rng):
    ...     return car_drive(5.0, TACTICAL, imu_rate_hz=50.0, rng=rng), FilterConfig(TACTICAL)
    >>> rec = one_run(make_case, np.random.SeedSequence(7).spawn(2)[1], index=1)
    >>> rec.index, rec.filter.err.shape, sorted(rec.filter.nees)
    (1, (5, 15), ['all', 'da_p', 'dv_e', 'dw_p', 'dx_e', 'psi_e'])
    """
    ss = _as_seed_sequence(seed)
    rng = np.random.default_rng(ss)
    case = _as_case(make_case(rng))
    sc, cfg = case.scenario, case.config
    truth0 = sc.truth0
    P0 = initial_covariance(truth0, cfg) if case.P0 is None else np.asarray(case.P0, float)
    nav0 = truth0
    if case.initial_error == "draw":
        lay0 = cfg.state_layout
        draw = np.linalg.cholesky(P0) @ rng.standard_normal(lay0.dim)
        nav0 = inject_error(truth0, lay0.pack(**{b: draw[lay0[b]] for b in NAV_BLOCKS}), lay0)
    res = ErrorStateEKF(nav0, cfg, P0).run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements,
                                           store_smoother=True, **dict(case.run_options))
    assert res.smoother is not None  # store_smoother=True
    lay = res.layout
    scored = _scored_layout(lay, sc)
    t0 = float(truth0.t)
    keep = np.nonzero(_on_grid(res.t_epoch, t0, float(record_every_s)))[0]
    tt = res.t_epoch[keep]
    truth = sc.truth(tt)
    biases = None
    if scored is NAV15:
        e = sc.errors
        biases = (np.stack([np.interp(tt, e.t, e.accel_bias[:, i]) for i in range(3)], axis=1),
                  np.stack([np.interp(tt, e.t, e.gyro_bias[:, i]) for i in range(3)], axis=1))

    def at(nav: NavSeries) -> NavSeries:
        return NavSeries(nav.t[keep], nav.r_e[keep], nav.v_e[keep], nav.C_pe[keep])

    f_scores = _score(truth, at(res.solution_epoch), res.accel_error[keep],
                      res.gyro_error[keep], res.smoother.P_post[keep], lay, scored, biases)
    s_scores = None
    if smoother:
        sm = smooth(res)
        s_scores = _score(truth, at(sm.solution), sm.accel_error[keep], sm.gyro_error[keep],
                          sm.P[keep], lay, scored, biases)
    nis = {k: NisRecord(rec.t.copy(), rec.nis.copy(), rec.accepted.copy(),
                        int(rec.nu.shape[1]) if rec.nu.ndim == 2 else 1)
           for k, rec in res.innovations.items()}
    record = RunRecord(index, ss, t0, tt.copy(), scored.blocks, f_scores, s_scores, nis)
    return (record, res) if keep_result else record


@dataclass(frozen=True)
class _Task:
    make_case: Callable[[np.random.Generator], Any]
    seed: np.random.SeedSequence
    index: int
    smoother: bool
    record_every_s: float


def _run_task(task: _Task) -> RunRecord:
    out = one_run(task.make_case, task.seed, index=task.index, smoother=task.smoother,
                  record_every_s=task.record_every_s)
    assert isinstance(out, RunRecord)
    return out


# --- summaries ------------------------------------------------------------------------


@dataclass(frozen=True)
class Consistency:
    """Average NEES per block against its interval, and RMS(error / sigma) per state.

    Attributes
    ----------
    solution : str
        "filter" or "smoother".
    check_times : ndarray, shape (c,)
        The record times used [s].
    n_runs : int
    anees : dict of str to float
        Average NEES per scored block over runs and check times ("all": the
        whole scored vector).
    interval : dict of str to (float, float)
        Its two-sided interval at ``level``: ``chi2.ppf((1 -+ level) / 2,
        d N) / N``, ``d`` the block's size, ``N`` runs x check times (the
        samples taken as independent: check times far apart).
    rms_ratio : ndarray, shape (s,)
        RMS of error / sigma per scored state over runs and check times.
    labels : tuple of str
        The scored states.
    blocks : tuple of str
        The blocks whose ANEES :attr:`consistent` checks.
    rms_bounds : (float, float)
    level : float
    """

    solution: str
    check_times: NDArray[np.float64]
    n_runs: int
    anees: dict[str, float]
    interval: dict[str, tuple[float, float]]
    rms_ratio: NDArray[np.float64]
    labels: tuple[str, ...]
    blocks: tuple[str, ...]
    rms_bounds: tuple[float, float]
    level: float

    def inside(self, block: str) -> bool:
        """Whether a block's ANEES is inside its interval."""
        lo, hi = self.interval[block]
        return bool(lo <= self.anees[block] <= hi)

    @property
    def consistent(self) -> bool:
        """Every ANEES of :attr:`blocks` inside its interval and every RMS ratio in bounds."""
        lo, hi = self.rms_bounds
        return (all(self.inside(b) for b in self.blocks)
                and bool(np.all((self.rms_ratio >= lo) & (self.rms_ratio <= hi))))

    def __str__(self) -> str:
        n = self.n_runs * len(self.check_times)
        lines = [f"{self.solution}: {self.n_runs} runs x {len(self.check_times)} check times "
                 f"({n} samples per block), {100 * self.level:g} % intervals",
                 f"{'block':<8} {'ANEES':>8}  interval"]
        for b, a in self.anees.items():
            lo, hi = self.interval[b]
            mark = "" if self.inside(b) else "  outside"
            lines.append(f"{b:<8} {a:>8.3f}  [{lo:.3f}, {hi:.3f}]{mark}")
        lo, hi = self.rms_bounds
        lines.append(f"RMS(error/sigma) per state, bounds [{lo:g}, {hi:g}]:")
        for k in range(0, len(self.labels), 3):
            cells = [f"{lab} {r:.2f}" for lab, r in zip(self.labels[k:k + 3],
                                                         self.rms_ratio[k:k + 3], strict=True)]
            lines.append("  " + "  ".join(cells))
        lines.append("consistent" if self.consistent else "NOT consistent")
        return "\n".join(lines)


@dataclass(frozen=True)
class Envelope:
    """How many runs stay inside their own 1, 2, 3 sigma over a time window.

    Attributes
    ----------
    block : str
    frame : str
        "ned" (navigation blocks in the true local NED frame), "e" (ECEF, the
        state's own axes) or "p" (body axes, the sensor blocks).
    window : (float, float)
        [s], both ends included.
    t : ndarray, shape (w,)
        The record times in the window [s].
    k : tuple of float
        The sigma multiples (1, 2, 3).
    fraction : ndarray, shape (3, w, 3)
        Per multiple, time and axis: the fraction of runs with
        ``|error| <= k sigma``.
    samples : ndarray, shape (3, 3)
        Per multiple and axis: the fraction of all (run, time) samples inside.
    runs : ndarray, shape (3,)
        Per multiple: the fraction of runs inside on every axis at every time.
    expected : ndarray, shape (3,)
        A Gaussian's fraction inside ``k`` sigma, ``2 Phi(k) - 1``
        (0.683, 0.954, 0.997): what :attr:`samples` should be.
    """

    block: str
    frame: str
    window: tuple[float, float]
    t: NDArray[np.float64]
    k: tuple[float, ...]
    fraction: NDArray[np.float64]
    samples: NDArray[np.float64]
    runs: NDArray[np.float64]
    expected: NDArray[np.float64]

    def __str__(self) -> str:
        lines = [f"{self.block} ({self.frame}) in [{self.window[0]:g}, {self.window[1]:g}] s, "
                 f"{len(self.t)} records: fraction inside k sigma"]
        for j, k in enumerate(self.k):
            axes = ", ".join(f"{v:.3f}" for v in self.samples[j])
            lines.append(f"  {k:g} sigma: samples per axis {axes} (Gaussian "
                         f"{self.expected[j]:.3f}); runs inside throughout {self.runs[j]:.3f}")
        return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """The records of a study and its summary statistics.

    Attributes
    ----------
    runs : tuple of RunRecord
        The runs that completed, in index order.
    failures : tuple of RunFailure
        The runs that raised, with seed and traceback.
    n_runs : int
        Runs asked for.
    wall_s : float
        Wall-clock time of the study in the caller [s].
    executor : str
        Where it ran ("serial" or the executor's type).
    """

    runs: tuple[RunRecord, ...]
    failures: tuple[RunFailure, ...]
    n_runs: int
    wall_s: float
    executor: str

    def __repr__(self) -> str:
        return (f"MonteCarloResult({len(self.runs)} of {self.n_runs} runs, "
                f"{len(self.failures)} failed, {self.wall_s:.3g} s on {self.executor})")

    def _need_runs(self) -> None:
        if not self.runs:
            raise ValueError(f"Expected at least one completed run, got none of {self.n_runs} "
                             f"(failures: {[f.error for f in self.failures][:3]})")

    @property
    def t(self) -> NDArray[np.float64]:
        """The record times, common to all runs [s]."""
        self._need_runs()
        t = self.runs[0].t
        for r in self.runs[1:]:
            if r.t.shape != t.shape or not np.allclose(r.t, t, rtol=0.0, atol=1e-6):
                raise ValueError(
                    f"Expected the same record times in every run, got {t.size} records in run "
                    f"{self.runs[0].index} and {r.t.size} in run {r.index} (cases of different "
                    f"lengths cannot be stacked)"
                )
        return t

    @property
    def layout(self) -> StateLayout:
        """The scored states."""
        self._need_runs()
        return self.runs[0].layout

    @property
    def labels(self) -> tuple[str, ...]:
        return self.layout.labels

    @property
    def run_wall_s(self) -> NDArray[np.float64]:
        """Wall time of each completed run in its worker [s]."""
        return np.array([r.wall_s for r in self.runs])

    @property
    def run_cpu_s(self) -> NDArray[np.float64]:
        """CPU time of each completed run in its worker [s]."""
        return np.array([r.cpu_s for r in self.runs])

    def stacked(self, name: str, solution: str = "filter") -> NDArray[np.float64]:
        """A score of every run stacked, shape (n, m, ...).

        ``name``: "err", "sigma", "err_ned", "sigma_ned", or "nees:<block>".
        """
        _ = self.t  # the same records in every run
        if name.startswith("nees:"):
            block = name[5:]
            if block not in self.runs[0].filter.nees:
                raise ValueError(f"Expected a block of {tuple(self.runs[0].filter.nees)}, got "
                                 f"{block!r}")
            return np.stack([r.scores(solution).nees[block] for r in self.runs])
        _check_choice(name, ("err", "sigma", "err_ned", "sigma_ned"), "name")
        return np.stack([getattr(r.scores(solution), name) for r in self.runs])

    def check_indices(self, check_every_s: float, t_min: float | None = None) -> NDArray:
        """Indices of the record times that are multiples of ``check_every_s`` after the start."""
        every = float(check_every_s)
        if not every > 0.0:
            raise ValueError(f"Expected `check_every_s` > 0 s, got {every:g}")
        t = self.t
        t0 = self.runs[0].t0
        ok = _on_grid(t, t0, every) & (t > t0 + 1e-9)
        if t_min is not None:
            ok &= t >= float(t_min) - 1e-9
        idx = np.nonzero(ok)[0]
        if idx.size == 0:
            raise ValueError(f"Expected record times on multiples of check_every_s = {every:g} s "
                             f"(records from {t[0]:g} to {t[-1]:g} s), got none")
        return idx

    def consistency(
        self,
        check_every_s: float = 60.0,
        *,
        t_min: float | None = None,
        solution: str = "filter",
        blocks: Sequence[str] = NAV_BLOCKS,
        level: float = 0.95,
        rms_bounds: tuple[float, float] = (0.7, 1.3),
    ) -> Consistency:
        """ANEES per block with its chi-square interval, RMS(error / sigma) per state.

        Parameters
        ----------
        check_every_s : float
            Use the records at multiples of this after the start [s] (far apart,
            so that the samples of one run are nearly independent).
        t_min : float, optional
            And only those at or after ``t_min`` [s].
        solution : {"filter", "smoother"}
        blocks : sequence of str
            The blocks whose ANEES :attr:`Consistency.consistent` checks
            (default the navigation blocks; all are reported).
        level : float
            Of the two-sided interval, in (0, 1).
        rms_bounds : (float, float)
            Accepted range of each RMS(error / sigma).

        Returns
        -------
        Consistency
        """
        if not 0.0 < float(level) < 1.0:
            raise ValueError(f"Expected `level` in (0, 1), got {level}")
        lay = self.layout
        for b in blocks:
            if b not in lay and b != "all":
                raise ValueError(f"Expected `blocks` among {(*lay.names, 'all')}, got {b!r}")
        idx = self.check_indices(check_every_s, t_min)
        n = len(self.runs)
        N = n * idx.size
        anees: dict[str, float] = {}
        interval: dict[str, tuple[float, float]] = {}
        for b in (*lay.names, "all"):
            d = lay.dim if b == "all" else lay[b].stop - lay[b].start
            anees[b] = float(np.mean(self.stacked(f"nees:{b}", solution)[:, idx]))
            interval[b] = (float(chi2.ppf((1.0 - level) / 2.0, d * N) / N),
                           float(chi2.ppf((1.0 + level) / 2.0, d * N) / N))
        z = self.stacked("err", solution)[:, idx] / self.stacked("sigma", solution)[:, idx]
        rms = np.sqrt(np.mean(z**2, axis=(0, 1)))
        return Consistency(solution, self.t[idx], n, anees, interval, rms, lay.labels,
                           tuple(blocks), (float(rms_bounds[0]), float(rms_bounds[1])),
                           float(level))

    def envelope(self, window: tuple[float, float], block: str = "dx_e", *,
                 frame: str | None = None, solution: str = "filter") -> Envelope:
        """The fraction of runs inside 1, 2, 3 sigma over a window (e.g. a GNSS outage).

        Parameters
        ----------
        window : (float, float)
            Start and end [s], both included.
        block : str
            A scored block.
        frame : {"ned", "e"} or None
            For the navigation blocks (default "ned"); the sensor blocks are
            in body axes ("p").
        solution : {"filter", "smoother"}

        Returns
        -------
        Envelope
        """
        try:
            a, b = (float(window[0]), float(window[1]))
        except (TypeError, ValueError, IndexError):
            raise TypeError(f"Expected `window` to be (start, end) in s, got {window!r}") \
                from None
        if not b >= a:
            raise ValueError(f"Expected `window` with end >= start, got ({a:g}, {b:g})")
        lay = self.layout
        if block not in lay:
            raise ValueError(f"Expected `block` among {lay.names}, got {block!r}")
        if block in NAV_BLOCKS:
            frame = "ned" if frame is None else frame
            _check_choice(frame, ("ned", "e"), "frame")
        else:
            frame = "p" if frame is None else frame
            _check_choice(frame, ("p",), "frame")
        t = self.t
        sel = (t >= a - 1e-9) & (t <= b + 1e-9)
        if not sel.any():
            raise ValueError(f"Expected records inside `window` ({a:g}, {b:g}) s, got none "
                             f"(records from {t[0]:g} to {t[-1]:g} s)")
        if frame == "ned":
            j = NAV_BLOCKS.index(block)
            cols = slice(3 * j, 3 * j + 3)
            err = self.stacked("err_ned", solution)[:, sel, cols]
            sig = self.stacked("sigma_ned", solution)[:, sel, cols]
        else:
            err = self.stacked("err", solution)[:, sel, lay[block]]
            sig = self.stacked("sigma", solution)[:, sel, lay[block]]
        ks = _SIGMA_LEVELS
        inside = np.stack([np.abs(err) <= k * sig for k in ks])  # (3, n, w, 3)
        return Envelope(
            block, frame, (a, b), t[sel], ks,
            fraction=inside.mean(axis=1),
            samples=inside.mean(axis=(1, 2)),
            runs=inside.all(axis=(2, 3)).mean(axis=1),
            expected=np.array([2.0 * norm.cdf(k) - 1.0 for k in ks]),
        )

    def nis(self, kind: str, *, accepted_only: bool = False) -> NDArray[np.float64]:
        """The NIS of one measurement kind, all runs concatenated."""
        self._need_runs()
        kinds = sorted({k for r in self.runs for k in r.nis})
        if kind not in kinds:
            raise ValueError(f"Expected a measurement kind of this study {tuple(kinds)}, got "
                             f"{kind!r}")
        parts = [r.nis[kind].nis[r.nis[kind].accepted] if accepted_only else r.nis[kind].nis
                 for r in self.runs if kind in r.nis]
        return np.concatenate(parts)

    def nis_summary(self, level: float = 0.95) -> dict[str, tuple[float, float, float, int]]:
        """Per kind: (mean NIS, interval low, interval high, samples), all runs pooled."""
        self._need_runs()
        out = {}
        for kind in sorted({k for r in self.runs for k in r.nis}):
            v = self.nis(kind)
            d = next(r.nis[kind].dim for r in self.runs if kind in r.nis)
            N = v.size
            out[kind] = (float(v.mean()), float(chi2.ppf((1 - level) / 2, d * N) / N),
                         float(chi2.ppf((1 + level) / 2, d * N) / N), int(N))
        return out

    def table(self, check_every_s: float = 60.0, *, solution: str = "filter",
              window: tuple[float, float] | None = None) -> str:
        """A printable consistency table (and the envelope of ``window``, and the NIS)."""
        lines = [repr(self), str(self.consistency(check_every_s, solution=solution))]
        if window is not None:
            lines.append(str(self.envelope(window, "dx_e", solution=solution)))
        lines.append("NIS per kind: mean [95 % interval] (samples)")
        for k, (m, lo, hi, N) in self.nis_summary().items():
            lines.append(f"  {k:<10} {m:.3f} [{lo:.3f}, {hi:.3f}] ({N})")
        wall = self.run_wall_s
        if wall.size:
            lines.append(f"per run in its worker: wall {np.mean(wall):.3g} s, CPU "
                         f"{np.mean(self.run_cpu_s):.3g} s; study wall {self.wall_s:.3g} s")
        for f in self.failures:
            lines.append(f"run {f.index} failed: {f.error}")
        return "\n".join(lines)


# --- the study ------------------------------------------------------------------------


def _run_seeds(seed: object, n_runs: int) -> list[np.random.SeedSequence]:
    if isinstance(seed, (Sequence, range)) and not isinstance(seed, (str, bytes)):
        seeds = list(seed)
        if len(seeds) != n_runs:
            raise ValueError(f"Expected one seed per run in `seed` ({n_runs}), got {len(seeds)}")
        return [_as_seed_sequence(s, "seed[i]") for s in seeds]
    root = _as_seed_sequence(seed)
    # a fresh copy: spawning mutates the SeedSequence it is called on
    fresh = np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key,
                                   pool_size=root.pool_size)
    return fresh.spawn(n_runs)


def run(
    make_case: Callable[[np.random.Generator], Any],
    n_runs: int,
    *,
    seed: int | np.random.SeedSequence | Sequence[int],
    executor: Executor | None = None,
    progress: bool | Callable[[int, int], None] = True,
    smoother: bool = False,
    record_every_s: float = 1.0,
) -> MonteCarloResult:
    """Run a seeded Monte Carlo study of the filter, here or on any executor.

    Parameters
    ----------
    make_case : callable
        ``make_case(rng) -> Case`` or ``(scenario, config)``, building one case
        from its :class:`numpy.random.Generator` (all of its randomness from
        ``rng``). For a process pool or dask: a module-level function or a
        :func:`functools.partial` of one.
    n_runs : int
        Number of runs, >= 1.
    seed : int, numpy.random.SeedSequence or sequence of int
        The study's seed (run ``i`` gets ``SeedSequence(seed).spawn(n_runs)[i]``),
        or one integer per run (run ``i`` gets ``default_rng(seed[i])``).
    executor : concurrent.futures.Executor or None
        None: in this process. A ThreadPoolExecutor, ProcessPoolExecutor or
        ``distributed.Client(...).get_executor()``: one task per run there.
    progress : bool or callable
        True: a tqdm bar (``pip install insgnss[progress]``; a line to stderr per
        tenth without it); a callable ``f(done, total)``; False: quiet.
    smoother : bool
        Also score the RTS-smoothed solution of every run.
    record_every_s : float
        Record grid kept per run [s], >= 0: the filter's records (its record
        grid, ``run_options["record_interval_s"]``, 1 s by default, and the
        measurement times) whose times since the start are multiples of it;
        0 keeps every record.

    Returns
    -------
    MonteCarloResult
        A run that raised is in ``failures`` with its seed and the worker's
        traceback; the others complete.

    Raises
    ------
    TypeError, ValueError
        Each naming the argument: ``make_case`` not callable (or not picklable
        for a process pool), ``n_runs`` not a positive int, a bad ``seed``,
        ``executor`` without ``submit``, ``record_every_s`` negative.

    Examples
    --------
    >>> from insgnss.ekf import FilterConfig
    >>> from insgnss.imu import TACTICAL
    >>> from insgnss.sim.scenarios import car_drive
    >>> def make_case(rng):
    ...     return car_drive(5.0, TACTICAL, imu_rate_hz=50.0, rng=rng), FilterConfig(TACTICAL)
    >>> res = run(make_case, 2, seed=7, progress=False)
    >>> res.t.tolist(), res.layout.dim
    ([1.0, 2.0, 3.0, 4.0, 5.0], 15)
    """
    if not callable(make_case):
        raise TypeError(f"Expected `make_case` to be callable (rng -> (scenario, config)), got "
                        f"{type(make_case).__name__}")
    if isinstance(n_runs, bool) or not isinstance(n_runs, (int, np.integer)) or n_runs < 1:
        raise ValueError(f"Expected `n_runs` to be an int >= 1, got {n_runs!r}")
    n_runs = int(n_runs)
    try:
        every = float(record_every_s)
    except (TypeError, ValueError):
        raise TypeError(f"Expected `record_every_s` to be a number of seconds, got "
                        f"{record_every_s!r}") from None
    if not every >= 0.0 or not np.isfinite(every):
        raise ValueError(f"Expected `record_every_s` >= 0 s, got {every:g}")
    if not (isinstance(progress, bool) or callable(progress)):
        raise TypeError(f"Expected `progress` to be a bool or a callable (done, total), got "
                        f"{type(progress).__name__}")
    executor = check_executor(executor)
    check_picklable(make_case, "make_case", executor)
    seeds = _run_seeds(seed, n_runs)
    tasks = [_Task(make_case, s, i, bool(smoother), every) for i, s in enumerate(seeds)]
    w0 = time.perf_counter()
    outs = map_tasks(_run_task, tasks, executor=executor, progress=progress, desc="runs")
    wall = time.perf_counter() - w0
    runs: list[RunRecord] = []
    failures: list[RunFailure] = []
    for o in outs:
        if o.ok and isinstance(o.value, RunRecord):
            runs.append(dataclasses.replace(o.value, wall_s=o.wall_s, cpu_s=o.cpu_s))
        else:
            failures.append(RunFailure(o.index, seeds[o.index], o.error or "no record",
                                       o.traceback or ""))
    name = "serial" if executor is None else type(executor).__name__
    return MonteCarloResult(tuple(runs), tuple(failures), n_runs, wall, name)
