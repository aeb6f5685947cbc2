"""Many independent jobs on any executor: recorded logs through a pipeline, one task each.

:func:`map_tasks` is the engine that :func:`process_many` and
:func:`insgnss.workflows.montecarlo.run` share: it ships each task to an
executor, one small picklable call per task, catches what a task raises
*inside* the worker (the error, its type and its traceback come back as text,
so that an exception that does not pickle is still reported) and what the
executor itself raises (a worker that died, a task that did not pickle), and
returns the outcomes in the order of the tasks, whatever order they finished in.

Executors: ``None`` runs in this process, one task after the other; anything
with the :class:`concurrent.futures.Executor` interface runs them there:
:class:`~concurrent.futures.ThreadPoolExecutor`,
:class:`~concurrent.futures.ProcessPoolExecutor`, or a dask cluster through
``distributed.Client(...).get_executor()`` (``pip install insgnss[dask]``;
this module never imports dask). ``docs/studies.md`` shows each.

:func:`process_many` runs a pipeline, by default :class:`FrontDoor` (read an
IMU file and a GNSS solution file, run
:func:`insgnss.workflows.loosely.loosely_coupled`, keep a
:class:`FileSummary`), on every item of a list and keeps each item's summary
or its failure.
"""

from __future__ import annotations

import os
import pickle
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..imu import ImuSpec
from .loosely import LooselyCoupled, loosely_coupled

__all__ = [
    "TaskOutcome",
    "map_tasks",
    "check_executor",
    "check_picklable",
    "FileSummary",
    "FrontDoor",
    "FileOutcome",
    "BatchResult",
    "process_many",
]

T = TypeVar("T")


@dataclass(frozen=True)
class TaskOutcome(Generic[T]):
    """What one task returned or raised, and what it cost where it ran.

    Attributes
    ----------
    index : int
        Position of the task in the list given to :func:`map_tasks`.
    value : object or None
        The task's return value (None when it failed).
    error : str or None
        ``"TypeName: message"`` of the exception, None when it succeeded.
    traceback : str or None
        The formatted traceback, from the worker where the task ran.
    wall_s, cpu_s : float
        Wall-clock and CPU time of the task in its worker [s]
        (:func:`time.perf_counter`, :func:`time.process_time`); NaN when the
        executor failed before the task ran.
    """

    index: int
    value: T | None
    error: str | None = None
    traceback: str | None = None
    wall_s: float = float("nan")
    cpu_s: float = float("nan")

    @property
    def ok(self) -> bool:
        """True when the task returned."""
        return self.error is None


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def guarded_call(fn: Callable[[Any], T], index: int, task: Any) -> TaskOutcome[T]:
    """Run ``fn(task)`` and return its value or its error as a :class:`TaskOutcome`.

    This is the function shipped to the workers; an ``Exception`` raised by
    ``fn`` is caught there and returned as text (``KeyboardInterrupt`` and
    ``SystemExit`` pass).
    """
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        value = fn(task)
    except Exception as exc:  # reported, with its traceback, in the outcome
        return TaskOutcome(index, None, _describe(exc), traceback.format_exc(),
                           time.perf_counter() - w0, time.process_time() - c0)
    return TaskOutcome(index, value, None, None, time.perf_counter() - w0,
                       time.process_time() - c0)


def check_executor(executor: object, name: str = "executor") -> Executor | None:
    """``executor`` if it is None or has the Executor interface (``submit``), else TypeError."""
    if executor is None:
        return None
    if callable(getattr(executor, "get_executor", None)) and not isinstance(executor, Executor):
        raise TypeError(
            f"Expected `{name}` to be a concurrent.futures.Executor, got a "
            f"{type(executor).__name__}: pass its .get_executor() (a dask Client's futures are "
            f"not concurrent.futures futures)"
        )
    if not callable(getattr(executor, "submit", None)):
        raise TypeError(
            f"Expected `{name}` to be None or a concurrent.futures.Executor (ThreadPoolExecutor, "
            f"ProcessPoolExecutor, distributed.Client(...).get_executor()), got "
            f"{type(executor).__name__}"
        )
    return executor  # type: ignore[return-value]


def check_picklable(obj: object, name: str, executor: Executor | None) -> None:
    """Refuse, naming ``name``, an object a process pool could not ship.

    Only for :class:`~concurrent.futures.ProcessPoolExecutor` (plain pickle);
    dask ships with cloudpickle and threads ship nothing.
    """
    if not isinstance(executor, ProcessPoolExecutor):
        return
    try:
        pickle.dumps(obj)
    except Exception as exc:
        raise TypeError(
            f"Expected `{name}` to be picklable for a ProcessPoolExecutor (a function defined "
            f"at module level of an importable module, or a functools.partial of one; not a "
            f"lambda or a nested function), got {type(obj).__name__} {obj!r}: {_describe(exc)}"
        ) from exc


class _TextProgress:
    """Fallback progress without tqdm: a line to stderr at each tenth of the tasks."""

    def __init__(self, total: int, desc: str) -> None:
        self.total, self.desc, self.n, self.t0 = total, desc, 0, time.perf_counter()
        self.next = max(1, total // 10)

    def update(self, k: int = 1) -> None:
        self.n += k
        if self.n >= self.next or self.n == self.total:
            dt = time.perf_counter() - self.t0
            print(f"{self.desc}: {self.n}/{self.total} done, {dt:.1f} s", file=sys.stderr)
            self.next = self.n + max(1, self.total // 10)

    def close(self) -> None:
        pass


def _progress_bar(progress: bool | Callable[[int, int], None], total: int, desc: str) -> Any:
    if progress is False:
        return None
    if callable(progress):
        report = progress

        class _Call:
            n = 0

            def update(self, k: int = 1) -> None:
                self.n += k
                report(self.n, total)

            def close(self) -> None:
                pass

        return _Call()
    try:
        from tqdm.auto import tqdm  # type: ignore[import-untyped]
    except ImportError:  # optional: insgnss[progress]
        return _TextProgress(total, desc)
    return tqdm(total=total, desc=desc, unit="task")


def map_tasks(
    fn: Callable[[Any], T],
    tasks: Sequence[Any],
    *,
    executor: Executor | None = None,
    progress: bool | Callable[[int, int], None] = False,
    desc: str = "tasks",
) -> list[TaskOutcome[T]]:
    """``fn(task)`` for every task, on an executor, failures kept, in task order.

    Parameters
    ----------
    fn : callable
        One argument, the task. For a process pool or dask it must be picklable
        (a module-level function); so must the tasks and the values.
    tasks : sequence
        Small, picklable descriptions of the work (a seed, a file name), not
        big arrays.
    executor : concurrent.futures.Executor or None
        None: in this process, one after the other.
    progress : bool or callable
        True: a tqdm bar (a line to stderr per tenth without tqdm); a callable
        ``f(done, total)`` is called after each task.
    desc : str
        Label of the progress bar.

    Returns
    -------
    list of TaskOutcome
        ``outcomes[i]`` belongs to ``tasks[i]``.

    Examples
    --------
    >>> from concurrent.futures import ThreadPoolExecutor
    >>> with ThreadPoolExecutor(2) as pool:
    ...     out = map_tasks(abs, [-1, 2, "x"], executor=pool)
    >>> [o.value for o in out], out[2].error
    ([1, 2, None], "TypeError: bad operand type for abs(): 'str'")
    """
    if not callable(fn):
        raise TypeError(f"Expected `fn` to be callable, got {type(fn).__name__}")
    executor = check_executor(executor)
    check_picklable(fn, "fn", executor)
    tasks = list(tasks)
    bar = _progress_bar(progress, len(tasks), desc)
    outcomes: list[TaskOutcome[T] | None] = [None] * len(tasks)
    try:
        if executor is None:
            for i, task in enumerate(tasks):
                outcomes[i] = guarded_call(fn, i, task)
                if bar is not None:
                    bar.update(1)
        else:
            futures = {executor.submit(guarded_call, fn, i, task): i
                       for i, task in enumerate(tasks)}
            try:
                for fut in as_completed(futures):
                    i = futures[fut]
                    try:
                        outcomes[i] = fut.result()
                    except Exception as exc:  # the executor failed, not the task
                        tb = "".join(traceback.format_exception(type(exc), exc,
                                                                exc.__traceback__))
                        outcomes[i] = TaskOutcome(i, None, _describe(exc), tb)
                    if bar is not None:
                        bar.update(1)
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
    finally:
        if bar is not None:
            bar.close()
    return [o for o in outcomes if o is not None]


# --- recorded logs through the front door ------------------------------------------------


@dataclass(frozen=True)
class FileSummary:
    """What :class:`FrontDoor` keeps of one run: small, whatever the IMU rate.

    Attributes
    ----------
    imu_path, gnss_path : str
        The files as given.
    n_imu : int
        IMU intervals the filter ran on.
    t_start, t_end : float
        Span of the records [s] (GPS time of the files).
    n_records : int
        Filter records (``FilterResult.t_epoch``).
    n_measurements : dict of str to int
        Measurements built per kind.
    n_rejected : dict of str to int
        Measurements the gate rejected, per kind.
    nis_mean : dict of str to float
        Mean NIS per kind (``result.health``).
    nis_consistent : dict of str to bool
        Whether that mean is inside its 95 % interval.
    final_sigma_ned : ndarray, shape (9,)
        Posterior sigmas of position [m], velocity [m/s], attitude [rad] (NED)
        at the last record.
    initialisation : str
        How the initial state was found.
    text : str
        :meth:`~insgnss.workflows.loosely.LooselyCoupled.summary` of the run.
    """

    imu_path: str
    gnss_path: str
    n_imu: int
    t_start: float
    t_end: float
    n_records: int
    n_measurements: dict[str, int]
    n_rejected: dict[str, int]
    nis_mean: dict[str, float]
    nis_consistent: dict[str, bool]
    final_sigma_ned: NDArray[np.float64]
    initialisation: str
    text: str

    @classmethod
    def of(cls, run: LooselyCoupled, imu_path: str, gnss_path: str) -> FileSummary:
        """The summary of a front-door run."""
        res = run.result
        kinds = res.health.kinds if res.health is not None else {}
        return cls(
            imu_path=imu_path,
            gnss_path=gnss_path,
            n_imu=int(run.imu.n),
            t_start=float(res.t_epoch[0]),
            t_end=float(res.t_epoch[-1]),
            n_records=int(res.t_epoch.size),
            n_measurements=dict(run.n_measurements),
            n_rejected={k: int(h.rejected) for k, h in kinds.items()},
            nis_mean={k: float(h.nis_mean) for k, h in kinds.items()},
            nis_consistent={k: bool(h.consistent) for k, h in kinds.items()},
            final_sigma_ned=np.array(res.sigma_ned[-1], dtype=float),
            initialisation=str(run.initialisation.method),
            text=run.summary(),
        )


#: GNSS readers by file name ending (a trailing ``.gz`` is ignored)
GNSS_SUFFIXES: Mapping[str, str] = {".pos": "pos", ".nmea": "nmea", ".nma": "nmea",
                                    ".csv": "csv", ".ubx": "ubx"}


def _gnss_format(path: str) -> str:
    name = path.lower()
    if name.endswith(".gz"):
        name = name[:-3]
    for suffix, fmt in GNSS_SUFFIXES.items():
        if name.endswith(suffix):
            return fmt
    raise ValueError(
        f"Expected a GNSS solution file ending in one of {sorted(GNSS_SUFFIXES)} (optionally "
        f".gz), or FrontDoor(gnss_format=...), got {path!r}"
    )


@dataclass(frozen=True)
class FrontDoor:
    """The default pipeline of :func:`process_many`: read two files, run the front door.

    Called with an item ``(imu_path, gnss_path)``: the IMU file is read with
    :func:`insgnss.io.imu_csv.read_imu_csv`, the GNSS solution with the reader
    its name asks for (``.pos``: :func:`~insgnss.io.pos.read_pos`, ``.nmea``:
    :func:`~insgnss.io.nmea.read_nmea`, ``.csv``:
    :func:`~insgnss.io.solution_csv.read_solution_csv`, ``.ubx``:
    :func:`~insgnss.io.ubx_pvt.read_ubx_pvt`, each also ``.gz``), and both go
    through :func:`insgnss.workflows.loosely.loosely_coupled` with ``spec``
    and ``options``. It returns a :class:`FileSummary`, or ``reduce(run)``
    when ``reduce`` is given (a picklable function of the
    :class:`~insgnss.workflows.loosely.LooselyCoupled`: keep it small).

    Parameters
    ----------
    spec : ImuSpec
        The IMU's error model.
    options : mapping
        Keywords of :func:`~insgnss.workflows.loosely.loosely_coupled`
        (``mounting``, ``lever_arm_p``, ``nhc``, ...).
    gnss_format : {"auto", "pos", "nmea", "csv", "ubx"}
        "auto": from the file name.
    gnss_options : mapping
        Keywords of the GNSS reader (e.g. ``height="msl"`` for ``read_pos``).
    imu_options : mapping
        Keywords of ``read_imu_csv``.
    reduce : callable, optional
        What to keep of a run instead of the :class:`FileSummary`.

    Examples
    --------
    >>> from insgnss.imu import TACTICAL
    >>> FrontDoor(TACTICAL, {"lever_arm_p": (0.0, 0.0, -1.0)}).gnss_format
    'auto'
    """

    spec: ImuSpec
    options: Mapping[str, Any] = field(default_factory=dict)
    gnss_format: str = "auto"
    gnss_options: Mapping[str, Any] = field(default_factory=dict)
    imu_options: Mapping[str, Any] = field(default_factory=dict)
    reduce: Callable[[LooselyCoupled], Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.spec, ImuSpec):
            raise TypeError(f"Expected `spec` to be an ImuSpec (e.g. ImuSpec.from_datasheet), "
                            f"got {type(self.spec).__name__}")
        formats = ("auto", *sorted(set(GNSS_SUFFIXES.values())))
        if self.gnss_format not in formats:
            raise ValueError(f"Expected `gnss_format` in {formats}, got {self.gnss_format!r}")
        for name in ("options", "gnss_options", "imu_options"):
            if not isinstance(getattr(self, name), Mapping):
                raise TypeError(f"Expected `{name}` to be a mapping of keywords, got "
                                f"{type(getattr(self, name)).__name__}")

    def read_gnss(self, path: str) -> Any:
        """The GNSS solution file through its reader."""
        fmt = _gnss_format(path) if self.gnss_format == "auto" else self.gnss_format
        opts = dict(self.gnss_options)
        if fmt == "pos":
            from ..io.pos import read_pos

            return read_pos(path, **opts)
        if fmt == "nmea":
            from ..io.nmea import read_nmea

            return read_nmea(path, **opts)
        if fmt == "csv":
            from ..io.solution_csv import read_solution_csv

            return read_solution_csv(path, **opts)
        from ..io.ubx_pvt import read_ubx_pvt

        return read_ubx_pvt(path, **opts)

    def __call__(self, item: tuple[str | os.PathLike[str], str | os.PathLike[str]]) -> Any:
        imu_path, gnss_path = _pair(item)
        from ..io.imu_csv import read_imu_csv

        imu = read_imu_csv(imu_path, **dict(self.imu_options))
        gnss = self.read_gnss(gnss_path)
        run = loosely_coupled(imu, gnss, self.spec, **dict(self.options))
        if self.reduce is not None:
            return self.reduce(run)
        return FileSummary.of(run, imu_path, gnss_path)


def _pair(item: object) -> tuple[str, str]:
    if (isinstance(item, (tuple, list)) and len(item) == 2
            and all(isinstance(p, (str, os.PathLike)) for p in item)):
        return os.fspath(item[0]), os.fspath(item[1])
    raise TypeError(
        f"Expected an item (imu_path, gnss_path) of two file names, got "
        f"{type(item).__name__} {item!r}"
    )


@dataclass(frozen=True)
class FileOutcome:
    """One item of :func:`process_many`: its summary, or why it failed.

    Attributes
    ----------
    index : int
    item : object
        As given (e.g. ``(imu_path, gnss_path)``).
    summary : object or None
        What the pipeline returned (None when it failed).
    error, traceback : str or None
        The exception (``"TypeName: message"``) and its traceback from the worker.
    wall_s, cpu_s : float
        Time spent on the item in its worker [s].
    """

    index: int
    item: Any
    summary: Any
    error: str | None
    traceback: str | None
    wall_s: float
    cpu_s: float

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class BatchResult:
    """The outcomes of :func:`process_many`, in the order of the items.

    Attributes
    ----------
    outcomes : tuple of FileOutcome
    wall_s : float
        Wall-clock time of the whole batch in the caller [s].
    """

    outcomes: tuple[FileOutcome, ...]
    wall_s: float

    @property
    def summaries(self) -> list[Any]:
        """The summaries of the items that succeeded, in item order."""
        return [o.summary for o in self.outcomes if o.ok]

    @property
    def failures(self) -> list[FileOutcome]:
        """The items that failed, with their errors and tracebacks."""
        return [o for o in self.outcomes if not o.ok]

    def __len__(self) -> int:
        return len(self.outcomes)

    def __repr__(self) -> str:
        return (f"BatchResult({len(self.outcomes)} items, {len(self.failures)} failed, "
                f"{self.wall_s:.3g} s)")

    def __str__(self) -> str:
        lines = [repr(self)]
        for o in self.outcomes:
            state = "ok" if o.ok else f"FAILED {o.error}"
            lines.append(f"  [{o.index}] {o.item!r}: {state} ({o.wall_s:.3g} s)")
        return "\n".join(lines)


def process_many(
    paths: Iterable[Any],
    pipeline: Callable[[Any], Any],
    *,
    executor: Executor | None = None,
    progress: bool | Callable[[int, int], None] = True,
) -> BatchResult:
    """Run a pipeline on many recorded logs; every log's summary, or its failure.

    Parameters
    ----------
    paths : iterable
        The items, one per log; for :class:`FrontDoor` each is a pair
        ``(imu_path, gnss_path)``. Only the items travel to the workers: each
        worker reads its own files.
    pipeline : callable
        ``pipeline(item) -> summary``; e.g. ``FrontDoor(spec, {...})``. For a
        process pool or dask it must be picklable; keep what it returns small
        (the caller holds every summary).
    executor : concurrent.futures.Executor or None
        Where to run (see :mod:`insgnss.workflows.batch`); None: here, serially.
    progress : bool or callable
        See :func:`map_tasks`.

    Returns
    -------
    BatchResult
        A log whose pipeline raised is kept with its error and traceback; the
        others still run.

    Raises
    ------
    TypeError
        ``pipeline`` not callable (or not picklable for a process pool),
        ``executor`` without ``submit``.
    ValueError
        No items.

    Examples
    --------
    >>> out = process_many([1, -2, "x"], abs, progress=False)
    >>> out.summaries, out.failures[0].index
    ([1, 2], 2)
    """
    if isinstance(paths, (str, Path)):
        raise TypeError(f"Expected `paths` to be a list of items (e.g. (imu_path, gnss_path) "
                        f"pairs), got the single {type(paths).__name__} {paths!r}")
    items = list(paths)
    if not items:
        raise ValueError("Expected at least one item in `paths`, got none")
    if not callable(pipeline):
        raise TypeError(f"Expected `pipeline` to be callable (e.g. FrontDoor(spec)), got "
                        f"{type(pipeline).__name__}")
    executor = check_executor(executor)
    check_picklable(pipeline, "pipeline", executor)
    t0 = time.perf_counter()
    outs = map_tasks(pipeline, items, executor=executor, progress=progress, desc="files")
    return BatchResult(
        tuple(FileOutcome(o.index, items[o.index], o.value, o.error, o.traceback, o.wall_s,
                          o.cpu_s) for o in outs),
        time.perf_counter() - t0,
    )
