"""The batch runner: a whole data set through the filter's step API.

:func:`run` (what :meth:`insgnss.ekf.ErrorStateEKF.run` calls) validates the
data once, withholds the measurements that fall in outage windows, and
schedules *events*: the measurement times and a regular record grid. The IMU
intervals that contain an event are split there (:func:`split_at`, increments
shared in proportion to the time), so that every measurement is applied at its
own time. Between events the filter predicts over the IMU samples; at each event
it records the prior, applies the event's measurements without feedback, feeds
back once and records the posterior (:class:`Recorder`). The step API does the
filtering; this module only drives it and collects the :class:`FilterResult`.

Times: the run works on its own time axis, ``t - t0`` with ``t0`` the filter's
time at the start, so that :data:`~insgnss.measurements.TIME_TOLERANCE_S`
means the same with GPS seconds (1.4e9 s, float resolution 2.4e-7 s) as with
seconds from zero: the record grid is exact multiples of ``record_interval_s``,
and an event within the tolerance of an IMU sample is that sample. The result's
times are in the caller's time base; the IMU samples keep their own time stamps.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_array, increasing_times, num, positive, time_windows
from .errors import StateLayout
from .errors_n import is_n_layout, nav_blocks
from .gating import Gate, known_kinds
from .measurements import TIME_TOLERANCE_S, Measurement, correct_state
from .results import FilterResult, Health, InnovationRecord, SmootherRecords, UpdateResult
from .strapdown import NavSeries, NavState, check_increments, gap_limit

__all__ = ["StepFilter", "Split", "split_at", "Bridged", "bridge_gaps", "Recorder", "run",
           "Chunk", "run_chunks", "stream", "concatenate", "GAP_FORCE_SIGMA_MPS2",
           "GAP_RATE_SIGMA_RADPS"]

#: Default floors of the sigmas of the interpolated input over a bridged IMU gap:
#: how far the true specific force [m/s^2] and rate [rad/s] of a road vehicle may
#: stray from a linear interpolation over a few seconds (0.03 g; 1.1 deg/s).
GAP_FORCE_SIGMA_MPS2 = 0.3
GAP_RATE_SIGMA_RADPS = 0.02


class StepFilter(Protocol):
    """The step API the runner drives (that of :class:`insgnss.ekf.ErrorStateEKF`)."""

    layout: StateLayout
    x: NDArray[np.float64]
    aux_nominal: dict[str, NDArray[np.float64]]
    last_transition: NDArray[np.float64] | None

    @property
    def t(self) -> float: ...

    @property
    def closed_loop(self) -> bool: ...

    @property
    def gate(self) -> Gate: ...

    @property
    def P(self) -> NDArray[np.float64]: ...

    @property
    def solution(self) -> NavState: ...

    @property
    def sensor_errors(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...

    def predict_unchecked(self, t: NDArray, dtheta_p: NDArray, dv_p: NDArray) -> NavSeries: ...

    def flush(self) -> None: ...

    def update(self, measurement: Measurement, *, feedback: bool = True) -> UpdateResult: ...

    def feedback(self) -> None: ...

    def add_input_uncertainty(self, force_sigma_mps2: float, rate_sigma_radps: float) -> None: ...


class Split(NamedTuple):
    """IMU intervals split at event times (the result of :func:`split_at`)."""

    t: NDArray[np.float64]  #: (n',) end times of the intervals, events included
    dtheta_p: NDArray[np.float64]  #: (n', 3) their angle increments [rad]
    dv_p: NDArray[np.float64]  #: (n', 3) their velocity increments [m/s]
    inserted: NDArray[np.bool_]  #: (n',) the ends that are events, not IMU samples
    events: NDArray[np.float64]  #: the event times, each now one of ``t``, sorted, unique


def _snap(events: NDArray, t0: float, t: NDArray) -> NDArray:
    """Events within the time tolerance of a sample time (or of ``t0``) moved onto it;
    sorted, and an event within the tolerance after the previous one dropped."""
    grid = np.concatenate([[t0], t])
    k = np.clip(np.searchsorted(grid, events), 1, len(grid) - 1)
    after, before = grid[k], grid[k - 1]
    snapped = np.where(after - events <= TIME_TOLERANCE_S, after,
                       np.where(events - before <= TIME_TOLERANCE_S, before, events))
    out = np.unique(snapped)
    if out.size > 1 and np.any(np.diff(out) <= TIME_TOLERANCE_S):
        kept = [out[0]]
        for e in out[1:]:
            if e - kept[-1] > TIME_TOLERANCE_S:
                kept.append(e)
        out = np.array(kept)
    return out


def split_at(
    t: NDArray, dtheta_p: NDArray, dv_p: NDArray, events: NDArray, t0: float = 0.0
) -> Split:
    """Insert event times into the IMU time grid, sharing increments pro rata.

    Parameters
    ----------
    t : ndarray, shape (n,)
        End times of the IMU intervals [s], strictly increasing; the first
        interval starts at ``t0``.
    dtheta_p, dv_p : ndarray, shape (n, 3)
        Their increments.
    events : ndarray, shape (k,)
        Event times in ``(t0, t[-1]]``. An event within
        :data:`~insgnss.measurements.TIME_TOLERANCE_S` of a sample is moved onto
        it; one within the tolerance after another is dropped.
    t0 : float
        Start of the first interval.

    Returns
    -------
    Split
        The intervals with each remaining event as the end of one: an interval
        ``(a, b]`` cut at ``e`` becomes ``(a, e]`` and ``(e, b]`` with the
        fractions ``(e - a) / (b - a)`` and ``(b - e) / (b - a)`` of its increments.

    Examples
    --------
    >>> s = split_at(np.array([1.0, 2.0]), np.ones((2, 3)), np.ones((2, 3)),
    ...              np.array([0.25, 2.0]))
    >>> s.t, s.dv_p[:, 0], s.inserted
    (array([0.25, 1.  , 2.  ]), array([0.25, 0.75, 1.  ]), array([ True, False, False]))
    """
    events = _snap(events, t0, t)
    k = np.searchsorted(t, events)  # first t[k] >= event
    # after snapping an event is a sample time, or more than the tolerance from all
    inside = t[np.minimum(k, len(t) - 1)] != events
    if not np.any(inside):
        return Split(t, dtheta_p, dv_p, np.zeros(len(t), dtype=bool), events)
    k, e = k[inside], events[inside]
    # several events in one interval: split successively
    t_out = np.insert(t, k, e)
    # the increments of an interval are shared in proportion to the time
    dt_full = t - np.concatenate([[t0], t[:-1]])
    dt_new = t_out - np.concatenate([[t0], t_out[:-1]])
    owner = np.searchsorted(t, t_out)  # interval index each new piece belongs to
    frac = dt_new / dt_full[owner]
    inserted = np.ones(len(t_out), dtype=bool)
    inserted[np.searchsorted(t_out, t)] = False
    return Split(t_out, dtheta_p[owner] * frac[:, None], dv_p[owner] * frac[:, None],
                 inserted, events)


class Bridged(NamedTuple):
    """IMU data with their gaps filled (:func:`bridge_gaps`)."""

    t: NDArray[np.float64]
    dtheta_p: NDArray[np.float64]
    dv_p: NDArray[np.float64]
    #: (start, end) [s] of each bridged stretch: the held interval, in the data's time base
    gaps: list[tuple[float, float]]
    #: the change of the mean angular rate [rad/s] and specific force [m/s^2] across
    #: each gap (after minus before), shape (number of gaps, 3) each
    rate_change_radps: NDArray[np.float64]
    force_change_mps2: NDArray[np.float64]


#: Samples averaged on each side of a gap for the rate and force held across it.
BRIDGE_SAMPLES = 10


def bridge_gaps(
    t0: float, t: NDArray, dtheta_p: NDArray, dv_p: NDArray, max_gap_s: float | None = None
) -> Bridged:
    """Fill each gap in IMU data with one interval of the rate and force around it.

    An interval ``(t[k-1], t[k]]`` longer than :func:`insgnss.strapdown.gap_limit`
    (default the larger of 1 s and 50 median intervals) is a dropout: samples
    were lost, and sample ``k`` is taken to hold its own nominal (median)
    interval only. The stretch before it, ``(t[k-1], t[k] - dt_median]``, gets
    one inserted interval whose increments are those of the mean of the rates
    (and specific forces) just before and just after the gap, each the mean of
    up to :data:`BRIDGE_SAMPLES` samples: a linear interpolation across the
    gap, in its integral. The filter's
    :meth:`~insgnss.ekf.ErrorStateEKF.add_input_uncertainty` then accounts for
    what the interpolation cannot know.

    Parameters
    ----------
    t0 : float
        Start of the first interval [s].
    t : ndarray, shape (n,)
        End times of the intervals [s], strictly increasing from above ``t0``.
    dtheta_p, dv_p : ndarray, shape (n, 3)
        Angle [rad] and velocity [m/s] increments.
    max_gap_s : float or None
        The gap limit; None for the default.

    Returns
    -------
    Bridged
        The data with one interval inserted per gap, the gaps as (start, end),
        and the change of rate and force across each.

    Examples
    --------
    >>> t = np.r_[0.01 * np.arange(1, 101), 3.0 + 0.01 * np.arange(1, 101)]
    >>> dv = np.tile([0.0, 0.0, -0.0981], (200, 1))
    >>> b = bridge_gaps(0.0, t, np.zeros((200, 3)), dv)
    >>> b.gaps, len(b.t), round(float(b.dv_p[100, 2]), 9)
    ([(1.0, 3.0)], 201, -19.62)
    """
    dt = np.diff(np.concatenate([[t0], t]))
    limit = gap_limit(dt, max_gap_s)
    ks = np.flatnonzero(dt > limit)
    if ks.size == 0:
        z = np.zeros((0, 3))
        return Bridged(t, dtheta_p, dv_p, [], z, z)
    med = float(np.median(dt))
    edges = np.concatenate([[0], ks, [len(t)]])
    w = dtheta_p / dt[:, None]
    f = dv_p / dt[:, None]
    w[ks], f[ks] = dtheta_p[ks] / med, dv_p[ks] / med  # sample k holds one nominal interval
    hold_w, hold_f, dw, df = [], [], [], []
    for j, k in enumerate(ks):
        before = slice(max(edges[j], k - BRIDGE_SAMPLES), k)
        after = slice(k, min(edges[j + 2], k + BRIDGE_SAMPLES))
        wb = w[before].mean(axis=0) if k > edges[j] else w[after].mean(axis=0)
        fb = f[before].mean(axis=0) if k > edges[j] else f[after].mean(axis=0)
        wa, fa = w[after].mean(axis=0), f[after].mean(axis=0)
        hold_w.append(0.5 * (wb + wa))
        hold_f.append(0.5 * (fb + fa))
        dw.append(wa - wb)
        df.append(fa - fb)
    start = np.where(ks > 0, t[np.maximum(ks - 1, 0)], t0)
    end = t[ks] - med
    T = (end - start)[:, None]
    return Bridged(np.insert(t, ks, end), np.insert(dtheta_p, ks, np.array(hold_w) * T, axis=0),
                   np.insert(dv_p, ks, np.array(hold_f) * T, axis=0),
                   [(float(a), float(b)) for a, b in zip(start, end, strict=True)],
                   np.array(dw), np.array(df))


class _Rows:
    """A growing stack of equal-shaped rows, kept in blocks of :data:`_BLOCK` rows (no
    object per row, no reallocation of what is stored)."""

    __slots__ = ("_blocks", "_k", "n")

    def __init__(self) -> None:
        self._blocks: list[NDArray] = []
        self._k = _BLOCK  # rows used in the last block
        self.n = 0

    def append(self, row: ArrayLike) -> None:
        r = np.asarray(row)
        if self._k == _BLOCK:
            self._blocks.append(np.empty((_BLOCK,) + r.shape, dtype=r.dtype))
            self._k = 0
        self._blocks[-1][self._k] = r
        self._k += 1
        self.n += 1

    def last(self) -> NDArray:
        return self._blocks[-1][self._k - 1]

    def array(self, shape: tuple[int, ...] = (0,), dtype: Any = float) -> NDArray:
        """The rows as one array; ``shape`` and ``dtype`` of an empty stack. The stack
        hands its rows over and starts afresh."""
        blocks, k = self._blocks, self._k
        self._blocks, self._k, self.n = [], _BLOCK, 0
        if not blocks:
            return np.zeros(shape, dtype=dtype)
        if len(blocks) == 1:
            return blocks[0][:k]
        out = np.empty((_BLOCK * (len(blocks) - 1) + k,) + blocks[0].shape[1:],
                       dtype=blocks[0].dtype)
        for i in range(len(blocks)):  # block by block, each freed once copied
            b = blocks[i]
            blocks[i] = None  # type: ignore[call-overload]
            out[i * _BLOCK : i * _BLOCK + (len(b) if i < len(blocks) - 1 else k)] = (
                b if i < len(blocks) - 1 else b[:k])
        return out


#: Rows per block of a :class:`_Rows` store
_BLOCK = 1024


class _Innovations:
    """The innovations of one kind, row by row."""

    __slots__ = ("t", "nu", "S", "nis", "accepted", "action")

    def __init__(self) -> None:
        self.t, self.nu, self.S, self.nis = _Rows(), _Rows(), _Rows(), _Rows()
        self.accepted, self.action = _Rows(), _Rows()

    def append(self, u: UpdateResult) -> None:
        self.t.append(u.t)
        self.nu.append(u.nu)
        self.S.append(u.S)
        self.nis.append(u.nis)
        self.accepted.append(bool(u.accepted))
        self.action.append(np.array(u.action, dtype="<U8"))

    def record(self) -> InnovationRecord:
        return InnovationRecord(self.t.array(), self.nu.array(), self.S.array(),
                                self.nis.array(), self.accepted.array(dtype=bool),
                                self.action.array(dtype="<U8"))


class Recorder:
    """Collects the arrays of a :class:`FilterResult` while :func:`run` drives a filter.

    Parameters
    ----------
    kf : StepFilter
        The filter being run.
    output_every : int
        Keep every ``output_every``-th IMU sample of the navigation output
        (counted over the original samples; with 1 the event samples are kept too).
    store_smoother : bool
        Keep the full covariances and transitions (:class:`SmootherRecords`).
    output_interval_s : float
        0: the navigation output at IMU rate (``output_every``); > 0: only the
        solution at the records whose time since ``t0`` is a multiple of it.
    t0 : float or None
        The run's time origin (for ``output_interval_s``); default the filter's time.

    The records are kept row by row in growing arrays; :meth:`take` hands over
    those made since the last call (a streamed run), :meth:`finish` all of them.
    """

    def __init__(self, kf: StepFilter, output_every: int, store_smoother: bool,
                 output_interval_s: float = 0.0, t0: float | None = None) -> None:
        self.kf = kf
        self.every = output_every
        self.store = store_smoother
        self.interval = float(output_interval_s)
        self.t0 = kf.t if t0 is None else float(t0)
        lay = kf.layout
        self._T_a = lay.sensor_sum("accel")
        self._T_w = lay.sensor_sum("gyro")
        self._nav_ix = [np.arange(lay[b].start, lay[b].stop) for b in nav_blocks(lay)]
        self._ned_turn = not is_n_layout(lay)
        self.count = 0
        self.min_eig = np.inf
        self._dx_acc = np.zeros(lay.dim)
        self._phi_acc = np.eye(lay.dim)
        self._reset()

    def _reset(self) -> None:
        """Empty record stores (the start, or after :meth:`take`)."""
        self.nav_t: list[NDArray] = []
        self.nav_r: list[NDArray] = []
        self.nav_v: list[NDArray] = []
        self.nav_C: list[NDArray] = []
        # the output at the records (output_interval_s > 0), row by row
        self.out_t, self.out_r, self.out_v, self.out_C = _Rows(), _Rows(), _Rows(), _Rows()
        self.t_ep = _Rows()
        self.sig = _Rows()
        self.sig_prior = _Rows()
        self.sig_ned = _Rows()
        self.sig_a = _Rows()
        self.sig_w = _Rows()
        self.aux: dict[str, _Rows] = {}
        self.ba = _Rows()
        self.bw = _Rows()
        self.xs = _Rows()
        self.sol_t, self.sol_r, self.sol_v, self.sol_C = _Rows(), _Rows(), _Rows(), _Rows()
        self.innov: dict[str, _Innovations] = {}
        self.P_prior = _Rows()
        self.P_post = _Rows()
        self.x_prior = _Rows()
        self.Phi = _Rows()
        self.dx = _Rows()

    def start(self) -> None:
        """Record the filter's state at the start of the run."""
        s = self.kf.solution
        self._append_nav(np.array([s.t]), s.r_e[None], s.v_e[None], s.C_pe[None], force=True)
        self._phi_acc = np.eye(self.kf.layout.dim)

    def _append_nav(self, t: NDArray, r: NDArray, v: NDArray, C: NDArray,
                    inserted: NDArray | None = None, force: bool = False) -> None:
        # decimate by a running count of the original IMU samples, so that neither
        # chunk boundaries nor samples inserted at event times shift the phase;
        # without decimation the inserted samples are output too
        if self.interval > 0.0 and not force:
            return  # the output is the solution at the records (posterior)
        if self.every == 1 or self.interval > 0.0:
            sel = np.ones(len(t), dtype=bool)
        else:
            orig = np.ones(len(t), dtype=bool) if inserted is None else ~inserted
            k = self.count + np.cumsum(orig) - 1
            sel = orig & (k % self.every == 0)
            self.count += int(orig.sum())
        if np.any(sel):
            self.nav_t.append(t[sel])
            self.nav_r.append(r[sel])
            self.nav_v.append(v[sel])
            self.nav_C.append(C[sel])

    def chunk(self, series: NavSeries, x_before: NDArray, inserted: NDArray) -> None:
        """Record the strapdown states of one prediction (``series``, its first state the
        previous event's) after the filter has propagated over it."""
        kf = self.kf
        if kf.last_transition is not None:
            self._phi_acc = kf.last_transition @ self._phi_acc
        if self.interval > 0.0:
            return
        out = NavSeries(series.t[1:], series.r_e[1:], series.v_e[1:], series.C_pe[1:])
        if not kf.closed_loop:
            # free solution corrected by the error estimate, interpolated in time
            # between the posterior at the chunk start and the prior at its end
            w = (out.t - series.t[0]) / (out.t[-1] - series.t[0])
            xs = (1.0 - w)[:, None] * x_before + w[:, None] * kf.x
            out = correct_state(out, xs, kf.layout)
        # the chunk's last state is replaced by the posterior in posterior()
        self._append_nav(out.t, out.r_e, out.v_e, out.C_pe, inserted)

    def prior(self) -> None:
        """Record the state before the updates of an event."""
        kf = self.kf
        P = kf.P
        self.sig_prior.append(np.sqrt(np.diag(P)))
        if self.store:
            self.P_prior.append(P)
            self.x_prior.append(kf.x)
            self.Phi.append(self._phi_acc)
        self._phi_acc = np.eye(kf.layout.dim)
        self._dx_acc = np.zeros(kf.layout.dim)

    def update(self, res: UpdateResult) -> None:
        """Record one update of the event."""
        inn = self.innov.get(res.kind)
        if inn is None:
            inn = self.innov[res.kind] = _Innovations()
        inn.append(res)
        if self.store and res.widening is not None:
            # the smoother must see the prior a fading update was computed from
            self.P_prior.last()[...] += res.widening
        self._dx_acc = self._dx_acc + res.dx

    def posterior(self) -> None:
        """Record the state after the updates and the feedback of an event."""
        kf = self.kf
        P = kf.P
        self.t_ep.append(kf.t)
        self.sig.append(np.sqrt(np.diag(P)))
        s = kf.solution
        # the NED sigmas of position, velocity and attitude: diag(C_ne^T P_b C_ne) (the
        # n-frame blocks are NED already: C_ne = I for them)
        Cne = s.C_ne if self._ned_turn else np.eye(3)
        ned = np.empty(9)
        for i, ix in enumerate(self._nav_ix):
            ned[3 * i : 3 * i + 3] = np.einsum("ji,jk,ki->i", Cne, P[np.ix_(ix, ix)], Cne)
        self.sig_ned.append(np.sqrt(ned))
        # the total sensor error is the sum of its blocks (correlated)
        self.sig_a.append(np.sqrt(np.einsum("ij,jk,ik->i", self._T_a, P, self._T_a)))
        self.sig_w.append(np.sqrt(np.einsum("ij,jk,ik->i", self._T_w, P, self._T_w)))
        da, dw = kf.sensor_errors
        self.ba.append(da)
        self.bw.append(dw)
        self.xs.append(kf.x)
        lay = kf.layout
        for block, nom in kf.aux_nominal.items():
            rows = self.aux.get(block)
            if rows is None:
                rows = self.aux[block] = _Rows()
            rows.append(nom - kf.x[lay[block]])
        self.sol_t.append(s.t)
        self.sol_r.append(s.r_e)
        self.sol_v.append(s.v_e)
        self.sol_C.append(s.C_pe)
        if self.interval > 0.0:
            k = (s.t - self.t0) / self.interval
            if abs(k - round(k)) * self.interval <= TIME_TOLERANCE_S:
                self.out_t.append(s.t)
                self.out_r.append(s.r_e)
                self.out_v.append(s.v_e)
                self.out_C.append(s.C_pe)
        # replace the last output sample (same time) by the posterior solution
        elif self.nav_t and self.nav_t[-1][-1] == s.t:
            self.nav_r[-1][-1] = s.r_e
            self.nav_v[-1][-1] = s.v_e
            self.nav_C[-1][-1] = s.C_pe
        self.min_eig = min(self.min_eig, float(np.linalg.eigvalsh(P)[0]))
        if self.store:
            self.P_post.append(P)
            self.dx.append(self._dx_acc)

    def finish(self, withheld: int, windows: list[tuple[float, float]],
               imu_gaps: Sequence[tuple[float, float]] = ()) -> FilterResult:
        """The :class:`FilterResult` of everything recorded (since the last :meth:`take`);
        the record stores are handed over to it (call once, or use :meth:`take`)."""
        kf = self.kf
        dim = kf.layout.dim
        if self.out_t.n:  # the start, then the output at the records
            self.nav_t.append(self.out_t.array())
            self.nav_r.append(self.out_r.array((0, 3)))
            self.nav_v.append(self.out_v.array((0, 3)))
            self.nav_C.append(self.out_C.array((0, 3, 3)))
        if self.nav_t:
            nav = NavSeries(*(p[0] if len(p) == 1 else np.concatenate(p)
                              for p in (self.nav_t, self.nav_r, self.nav_v, self.nav_C)))
        else:
            nav = NavSeries(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3)))
        sol = NavSeries(self.sol_t.array(), self.sol_r.array((0, 3)), self.sol_v.array((0, 3)),
                        self.sol_C.array((0, 3, 3)))
        innov = {kind: rows.record() for kind, rows in self.innov.items()}
        t_ep = self.t_ep.array()
        xs = self.xs.array((0, dim))
        smoother = None
        if self.store:
            smoother = SmootherRecords(
                t=t_ep.copy(),
                P_prior=self.P_prior.array((0, dim, dim)),
                P_post=self.P_post.array((0, dim, dim)),
                Phi=self.Phi.array((0, dim, dim)),
                x_prior=self.x_prior.array((0, dim)),
                x_post=xs.copy(),
                dx=self.dx.array((0, dim)),
            )
        return FilterResult(
            nav=nav,
            t_epoch=t_ep,
            sigma=self.sig.array((0, dim)),
            sigma_prior=self.sig_prior.array((0, dim)),
            sigma_ned=self.sig_ned.array((0, 9)),
            accel_error_sigma=self.sig_a.array((0, 3)),
            gyro_error_sigma=self.sig_w.array((0, 3)),
            aux={k: v.array() for k, v in self.aux.items()},
            accel_error=self.ba.array((0, 3)),
            gyro_error=self.bw.array((0, 3)),
            x=xs,
            solution_epoch=sol,
            innovations=innov,
            withheld=withheld,
            outages=windows,
            smoother=smoother,
            layout=kf.layout,
            closed_loop=kf.closed_loop,
            health=Health(kf.gate.health(), self.min_eig, tuple(imu_gaps)),
        )

    def take(self, withheld: int, windows: list[tuple[float, float]],
             imu_gaps: Sequence[tuple[float, float]] = ()) -> FilterResult:
        """:meth:`finish` of the records since the last call, and forget them."""
        out = self.finish(withheld, windows, imu_gaps)
        self._reset()
        return out



class Chunk(NamedTuple):
    """One piece of a data set for :func:`run_chunks` and :func:`stream`: consecutive
    IMU intervals and the measurements that fall in their span."""

    t: ArrayLike  #: (n,) end times of the intervals [s], after the previous chunk's
    dtheta_p: ArrayLike  #: (n, 3) angle increments [rad]
    dv_p: ArrayLike  #: (n, 3) velocity increments [m/s]
    #: measurements with times in (the previous chunk's last time, t[-1]]
    measurements: Iterable[Measurement] = ()


class _Run:
    """A run over consecutive chunks of data (:func:`run`, :func:`run_chunks`,
    :func:`stream`): the options validated once, the record grid on the time axis of
    the filter's time at the start, and the IMU intervals after the last event of a
    chunk carried into the next, so that the events, predictions and records are
    those of one run over all the data."""

    def __init__(
        self,
        kf: StepFilter,
        *,
        record_interval_s: float,
        output_every: int,
        output_interval_s: float,
        outages: Sequence[tuple[float, float]],
        outage_kinds: Sequence[str],
        store_smoother: bool,
        check_units: bool,
        max_gap_s: float | None,
        imu_gaps: str,
        gap_force_sigma_mps2: float,
        gap_rate_sigma_radps: float,
    ) -> None:
        if imu_gaps not in ("raise", "bridge"):
            raise ValueError(f"Expected `imu_gaps` to be 'raise' or 'bridge', got {imu_gaps!r}")
        if imu_gaps == "bridge":
            positive(gap_force_sigma_mps2, "gap_force_sigma_mps2", allow_zero=True)
            positive(gap_rate_sigma_radps, "gap_rate_sigma_radps", allow_zero=True)
            if max_gap_s is not None:
                positive(max_gap_s, "max_gap_s")
        positive(record_interval_s, "record_interval_s", allow_zero=True)
        positive(output_interval_s, "output_interval_s", allow_zero=True)
        if isinstance(output_every, bool) or not isinstance(output_every, int | np.integer) \
                or output_every < 1:
            raise ValueError(f"Expected `output_every` to be an int >= 1, got {output_every!r}")
        self.windows = time_windows(outages, "outages")
        if isinstance(outage_kinds, str):
            raise TypeError(
                f"Expected `outage_kinds` to be a sequence of kinds, got {outage_kinds!r}")
        self.kf = kf
        self.outage_kinds = tuple(outage_kinds)
        self.record_interval_s = float(record_interval_s)
        self.check_units = check_units
        self.max_gap_s = max_gap_s
        self.bridge = imu_gaps == "bridge"
        self.gap_floor = (float(gap_force_sigma_mps2), float(gap_rate_sigma_radps))
        self.t0 = kf.t  # the run's time origin: tolerances apply to times relative to it
        self.rec = Recorder(kf, output_every, store_smoother, output_interval_s, self.t0)
        self.rec.start()
        self.withheld = 0
        self.gaps: list[tuple[float, float]] = []
        self.gap_rel = np.zeros((0, 2))
        self.gap_sf = np.zeros((0, 3))
        self.gap_sw = np.zeros((0, 3))
        #: the intervals after the last event, not yet predicted: caller's times, times
        #: relative to t0, increments, inserted flags
        self.tail: tuple[NDArray, NDArray, NDArray, NDArray, NDArray] | None = None
        self.first = True

    def _measurements(self, measurements: Iterable[Measurement], t_end: float
                      ) -> list[Measurement]:
        if isinstance(measurements, Measurement) or not isinstance(measurements, Iterable):
            raise TypeError(
                "Expected `measurements` to be a list (or other iterable) of Measurement, got "
                f"{type(measurements).__name__}"
            )
        meas = list(measurements)
        for i, m in enumerate(meas):
            if not isinstance(m, Measurement):
                raise TypeError(
                    f"Expected `measurements` to hold Measurement objects, got "
                    f"{type(m).__name__} at index {i}"
                )
        meas.sort(key=lambda m: m.t)
        kf, t0 = self.kf, self.t0
        lo = -TIME_TOLERANCE_S if self.first else kf.t - t0 + TIME_TOLERANCE_S
        for m in meas:
            if not lo <= m.t - t0 <= t_end - t0 + TIME_TOLERANCE_S:
                if self.first:
                    raise ValueError(
                        f"Expected measurement times inside the IMU span [{t0}, {t_end}], "
                        f"got a {m.kind} at t = {m.t!r}"
                    )
                raise ValueError(
                    f"Expected the measurements of a chunk after the last record time "
                    f"{kf.t!r} and at most at the chunk's last time {t_end!r}, got a "
                    f"{m.kind} at t = {m.t!r} (give each measurement with the chunk whose "
                    "span holds it)"
                )
        known = known_kinds() | {m.kind for m in meas}
        unknown = sorted(set(self.outage_kinds) - known)
        if unknown:
            raise ValueError(
                f"Expected `outage_kinds` to be measurement kinds ({', '.join(sorted(known))}), "
                f"got {', '.join(map(repr, unknown))}"
            )
        if self.windows:
            keep = []
            for m in meas:
                if m.kind in self.outage_kinds and any(a <= m.t <= b for a, b in self.windows):
                    self.withheld += 1
                else:
                    keep.append(m)
            meas = keep
        return meas

    def feed(self, t: ArrayLike, dtheta_p: ArrayLike, dv_p: ArrayLike,
             measurements: Iterable[Measurement], last: bool) -> None:
        """Process one chunk; ``last``: the end of the data (recorded there)."""
        kf, t0 = self.kf, self.t0
        t = increasing_times(np.atleast_1d(as_array(t, "t")), "t")
        n = len(t)
        dth = as_array(dtheta_p, "dtheta_p", (n, 3))
        dv = as_array(dv_p, "dv_p", (n, 3))
        if n == 0:
            raise ValueError("Expected at least one IMU interval, got none")
        tail = self.tail
        t_prev = kf.t if tail is None else float(tail[0][-1])
        if t[0] <= t_prev:
            what = "the filter time" if tail is None else "the previous chunk's last time"
            raise ValueError(f"Expected `t[0]` > {what} {num(t_prev)}, got {num(t[0])}")
        max_gap_s = self.max_gap_s
        if self.bridge:
            t, dth, dv, gaps, gap_dw, gap_df = bridge_gaps(t_prev, t, dth, dv, max_gap_s)
            n = len(t)
            if gaps:
                # per gap and axis: the floor, and half the change across it (what the
                # linear interpolation may miss of a motion that does not change linearly)
                self.gaps += gaps
                self.gap_rel = np.concatenate([self.gap_rel, np.array(gaps) - t0])
                self.gap_sw = np.concatenate([self.gap_sw,
                                              np.hypot(self.gap_floor[1], 0.5 * gap_dw)])
                self.gap_sf = np.concatenate([self.gap_sf,
                                              np.hypot(self.gap_floor[0], 0.5 * gap_df)])
                max_gap_s = float(np.inf)  # the held intervals are data now
        check_increments(t_prev, t, dth, dv, check_units=self.check_units, max_gap_s=max_gap_s)
        t_end = float(t[-1])
        meas = self._measurements(measurements, t_end)
        m_rel = np.array([m.t for m in meas]) - t0
        # the data: the carried intervals, then the chunk's
        t_rel = t - t0
        if tail is not None:
            t_call = np.concatenate([tail[0], t])
            t_rel = np.concatenate([tail[1], t_rel])
            dth = np.concatenate([tail[2], dth])
            dv = np.concatenate([tail[3], dv])
            carried = np.concatenate([tail[4], np.zeros(n, dtype=bool)])
        else:
            t_call = t
            carried = np.zeros(n, dtype=bool)
        start_rel = kf.t - t0
        end_rel = float(t_rel[-1])
        # events: the measurements and the record grid; the IMU intervals are split there
        ev = np.concatenate([m_rel, self.gap_rel.ravel()])  # a held stretch is a chunk
        ri = self.record_interval_s
        if ri > 0:
            k_lo = int(np.floor((start_rel + TIME_TOLERANCE_S) / ri)) + 1
            k_hi = int(np.floor((end_rel + TIME_TOLERANCE_S) / ri))
            ev = np.concatenate([ev, ri * np.arange(k_lo, k_hi + 1)])
        ev = np.minimum(ev[ev > start_rel + TIME_TOLERANCE_S], end_rel)
        if last:
            ev = np.concatenate([ev, [end_rel]])
        split = split_at(t_rel, dth, dv, ev, start_rel)
        idx = np.searchsorted(split.t, split.events)
        inserted = split.inserted.copy()
        if carried.any():
            inserted[np.searchsorted(split.t, t_rel[carried])] = True
        # the filter runs on the caller's times: the samples' own, the events' shifted back
        t_all = np.empty(len(split.t))
        t_all[~split.inserted] = t_call
        t_all[split.inserted] = t0 + split.t[split.inserted]
        rec, gap_rel = self.rec, self.gap_rel
        mi = 0
        start = 0
        if self.first and len(meas) and m_rel[0] <= TIME_TOLERANCE_S:
            rec.prior()  # measurements at the start time
            while mi < len(meas) and m_rel[mi] <= TIME_TOLERANCE_S:
                rec.update(kf.update(meas[mi], feedback=False))
                mi += 1
            kf.feedback()
            rec.posterior()
        self.first = False
        for e, k in zip(split.events, idx, strict=True):
            stop = int(k) + 1
            if stop > start:
                x_before = kf.x.copy()
                series = kf.predict_unchecked(t_all[start:stop], split.dtheta_p[start:stop],
                                              split.dv_p[start:stop])
                kf.flush()
                a = split.t[start - 1] if start else start_rel
                held = np.flatnonzero((gap_rel[:, 0] <= a + TIME_TOLERANCE_S)
                                      & (split.t[stop - 1] <= gap_rel[:, 1] + TIME_TOLERANCE_S))
                if held.size:
                    kf.add_input_uncertainty(self.gap_sf[held[0]], self.gap_sw[held[0]])
                rec.chunk(series, x_before, inserted[start:stop])
                start = stop
            rec.prior()
            while mi < len(meas) and m_rel[mi] <= e + TIME_TOLERANCE_S:
                rec.update(kf.update(meas[mi], feedback=False))
                mi += 1
            kf.feedback()
            rec.posterior()
        self.tail = None
        if start < len(split.t):
            self.tail = (t_all[start:], split.t[start:], split.dtheta_p[start:],
                         split.dv_p[start:], inserted[start:])

    def finish(self) -> FilterResult:
        """The result of the whole run."""
        self.kf.gate.finish()
        return self.rec.finish(self.withheld, self.windows, self.gaps)


def run(
    kf: StepFilter,
    t: ArrayLike,
    dtheta_p: ArrayLike,
    dv_p: ArrayLike,
    measurements: Iterable[Measurement] = (),
    *,
    record_interval_s: float = 1.0,
    output_every: int = 1,
    output_interval_s: float = 0.0,
    outages: Sequence[tuple[float, float]] = (),
    outage_kinds: Sequence[str] = ("gnss_pos", "gnss_vel", "gnss_vel_h"),
    store_smoother: bool = False,
    check_units: bool = True,
    max_gap_s: float | None = None,
    imu_gaps: str = "raise",
    gap_force_sigma_mps2: float = GAP_FORCE_SIGMA_MPS2,
    gap_rate_sigma_radps: float = GAP_RATE_SIGMA_RADPS,
) -> FilterResult:
    """Process a whole data set with a filter, from its current time.

    The parameters are those of :meth:`insgnss.ekf.ErrorStateEKF.run` (which
    documents them), after the filter ``kf``.

    Returns
    -------
    FilterResult
        In the time base of ``t``.

    Raises
    ------
    ValueError
        No IMU interval, times not increasing or not after the filter's time,
        non-finite or implausible IMU data (:func:`insgnss.strapdown.check_increments`),
        a measurement outside the IMU span, ``output_every`` not an int >= 1, a
        negative ``record_interval_s``, outage windows that are not increasing
        pairs, an unknown kind in ``outage_kinds``, ``imu_gaps`` neither "raise"
        nor "bridge".
    TypeError
        A measurement that is not a :class:`~insgnss.measurements.Measurement`.
    """
    r = _Run(kf, record_interval_s=record_interval_s, output_every=output_every,
             output_interval_s=output_interval_s, outages=outages, outage_kinds=outage_kinds,
             store_smoother=store_smoother, check_units=check_units, max_gap_s=max_gap_s,
             imu_gaps=imu_gaps, gap_force_sigma_mps2=gap_force_sigma_mps2,
             gap_rate_sigma_radps=gap_rate_sigma_radps)
    r.feed(t, dtheta_p, dv_p, measurements, last=True)
    return r.finish()


def _chunks(chunks: Iterable[Chunk | tuple]) -> Iterator[tuple[Chunk, bool]]:
    """The chunks with a flag for the last one (one chunk of look-ahead)."""
    if isinstance(chunks, Chunk) or not isinstance(chunks, Iterable):
        raise TypeError(f"Expected `chunks` to be an iterable of Chunk (t, dtheta_p, dv_p[, "
                        f"measurements]), got {type(chunks).__name__}")
    held: Chunk | None = None
    for i, c in enumerate(chunks):
        if not isinstance(c, tuple) or len(c) not in (3, 4):
            raise TypeError(f"Expected each chunk to be a Chunk or a tuple (t, dtheta_p, dv_p[, "
                            f"measurements]), got {type(c).__name__} at index {i}")
        if held is not None:
            yield held, False
        held = Chunk(*c)
    if held is None:
        raise ValueError("Expected at least one chunk, got none")
    yield held, True


def run_chunks(kf: StepFilter, chunks: Iterable[Chunk | tuple], **options: Any) -> FilterResult:
    """:func:`run` over data that come in consecutive chunks (files, or a generator).

    The filter continues from chunk to chunk: the result is that of :func:`run` on
    all the data at once (the same events, predictions and records; the strapdown
    batches between two events are the same), while only one chunk (and the
    intervals since the last event of the one before) is in memory.

    Parameters
    ----------
    kf : StepFilter
        The filter, at the time before the first chunk's first interval.
    chunks : iterable of Chunk
        ``(t, dtheta_p, dv_p[, measurements])`` each, in time order; the first
        interval of a chunk starts at the last time of the one before. Each
        measurement belongs to the chunk whose span holds its time.
    **options
        The keywords of :func:`run` (``record_interval_s``, ``output_every``,
        ``output_interval_s``, ``outages``, ...).

    Returns
    -------
    FilterResult

    Raises
    ------
    ValueError, TypeError
        As :func:`run`, per chunk; a chunk that does not start after the one before;
        a measurement outside its chunk's span; no chunk.

    Examples
    --------
    >>> from insgnss import ekf
    >>> from insgnss.imu import TACTICAL
    >>> from insgnss.sim import scenarios
    >>> sc = scenarios.car_drive(20.0, TACTICAL, rng=0)
    >>> pieces = [Chunk(sc.t[k], sc.dtheta_p[k], sc.dv_p[k],
    ...                 [m for m in sc.measurements if sc.t[k][0] <= m.t <= sc.t[k][-1]])
    ...           for k in (slice(0, 1000), slice(1000, None))]
    >>> a = run_chunks(ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL)), pieces)
    >>> b = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL)).run(
    ...     sc.t, sc.dtheta_p, sc.dv_p, sc.measurements)
    >>> bool(np.abs(a.sigma - b.sigma).max() < 1e-12), len(a.t_epoch) == len(b.t_epoch)
    (True, True)
    """
    r = _Run(kf, **_options(options))
    for c, last in _chunks(chunks):
        r.feed(c.t, c.dtheta_p, c.dv_p, c.measurements, last)
    return r.finish()


def stream(kf: StepFilter, chunks: Iterable[Chunk | tuple], **options: Any
           ) -> Iterator[FilterResult]:
    """:func:`run_chunks`, yielding the records of each chunk as they are made.

    Each yielded :class:`FilterResult` holds the records (and navigation output)
    made while processing one chunk: those up to its last event (the intervals
    after it are processed with the next chunk). Write them away (``np.savez``)
    or reduce them, and the memory of a run of any length is that of one chunk;
    :func:`concatenate` of all of them is the result of :func:`run_chunks`. The
    ``health`` of each is that of the run so far (the gate's counts and the
    smallest eigenvalue of ``P`` up to the chunk's end); ``withheld`` counts the
    chunk's own.

    Parameters and errors as :func:`run_chunks`.
    """
    r = _Run(kf, **_options(options))
    withheld = 0
    for c, last in _chunks(chunks):
        r.feed(c.t, c.dtheta_p, c.dv_p, c.measurements, last)
        if last:
            kf.gate.finish()
        yield r.rec.take(r.withheld - withheld, r.windows, r.gaps)
        withheld = r.withheld


_DEFAULTS: dict[str, Any] = {
    "record_interval_s": 1.0, "output_every": 1, "output_interval_s": 0.0, "outages": (),
    "outage_kinds": ("gnss_pos", "gnss_vel", "gnss_vel_h"), "store_smoother": False,
    "check_units": True, "max_gap_s": None, "imu_gaps": "raise",
    "gap_force_sigma_mps2": GAP_FORCE_SIGMA_MPS2, "gap_rate_sigma_radps": GAP_RATE_SIGMA_RADPS,
}


def _options(options: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(options) - set(_DEFAULTS))
    if unknown:
        raise TypeError(f"Unexpected keyword argument(s) {', '.join(map(repr, unknown))}; "
                        f"expected keywords of run: {', '.join(sorted(_DEFAULTS))}")
    return {**_DEFAULTS, **options}


def concatenate(results: Sequence[FilterResult]) -> FilterResult:
    """One :class:`FilterResult` of consecutive pieces of a run (those of :func:`stream`).

    Records, navigation output, innovations and smoother records are joined in
    order; ``withheld`` is summed; ``health`` and the rest are the last piece's
    (:func:`stream` reports the health of the run so far).

    Raises
    ------
    ValueError
        No results, or pieces of different layouts.
    """
    res = list(results)
    if not res or not all(isinstance(r, FilterResult) for r in res):
        raise ValueError("Expected a non-empty sequence of FilterResult")
    lay = res[-1].layout
    if any(r.layout != lay for r in res):
        raise ValueError("Expected the pieces of one run (one state layout)")

    def cat(name: str) -> NDArray:
        return np.concatenate([getattr(r, name) for r in res])

    def nav(name: str) -> NavSeries:
        parts = [getattr(r, name) for r in res]
        return NavSeries(*(np.concatenate([getattr(p, f) for p in parts])
                           for f in ("t", "r_e", "v_e", "C_pe")))

    innov: dict[str, InnovationRecord] = {}
    for kind in dict.fromkeys(k for r in res for k in r.innovations):
        parts = [r.innovations[kind] for r in res if kind in r.innovations]
        actions = [p.action for p in parts]
        innov[kind] = InnovationRecord(
            t=np.concatenate([p.t for p in parts]), nu=np.concatenate([p.nu for p in parts]),
            S=np.concatenate([p.S for p in parts]), nis=np.concatenate([p.nis for p in parts]),
            accepted=np.concatenate([p.accepted for p in parts]),
            action=None if any(a is None for a in actions)
            else np.concatenate([a for a in actions if a is not None]))
    smoother = None
    if all(r.smoother is not None for r in res):
        smoother = SmootherRecords(*(
            np.concatenate([getattr(r.smoother, f) for r in res])
            for f in ("t", "P_prior", "P_post", "Phi", "x_prior", "x_post", "dx")))
    last = res[-1]
    return FilterResult(
        nav=nav("nav"), t_epoch=cat("t_epoch"), sigma=cat("sigma"),
        sigma_prior=cat("sigma_prior"), sigma_ned=cat("sigma_ned"),
        accel_error_sigma=cat("accel_error_sigma"), gyro_error_sigma=cat("gyro_error_sigma"),
        aux={k: np.concatenate([r.aux[k] for r in res if k in r.aux]) for k in last.aux},
        accel_error=cat("accel_error"), gyro_error=cat("gyro_error"), x=cat("x"),
        solution_epoch=nav("solution_epoch"), innovations=innov,
        withheld=sum(r.withheld for r in res), outages=last.outages, smoother=smoother,
        layout=lay, closed_loop=last.closed_loop, health=last.health,
    )
