"""Plots of Monte Carlo studies (matplotlib, imported only when a plot is made).

The functions read a study's result (:class:`insgnss.workflows.montecarlo.MonteCarloResult`
and its :class:`~insgnss.workflows.montecarlo.Consistency`; this module takes them
by what they offer and does not import the workflow), draw into the caller's axes
(``ax=``; a new pyplot-free Figure when none is given) and return the artists
they made, so that a caller can restyle or label them:

- :func:`plot_error_spread`: one error component against time, every run's
  error (thin lines), the filter's +-k sigma envelope (the mean over the runs of
  each run's sigma) and the runs' own spread (+-k times the RMS over the runs):
  in a consistent filter the two bands coincide;
- :func:`plot_anees_time`: the average NEES of a block over the runs at each
  record, with the two-sided chi-square interval of such an average;
- :func:`plot_anees`: every block's ANEES of a consistency check, divided by
  its dimension, against its interval (so that all blocks share one axis, 1
  the expected value).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["plot_error_spread", "plot_anees_time", "plot_anees"]

_NED = ("north", "east", "down")
_NAV = ("dx_e", "dv_e", "psi_e")
_UNITS = {"dx_e": "m", "dv_e": "m/s", "psi_e": "rad", "da_p": "m/s^2", "dw_p": "rad/s"}


class _Study(Protocol):
    @property
    def t(self) -> NDArray[np.float64]: ...

    @property
    def layout(self) -> Any: ...

    def stacked(self, name: str, solution: str = "filter") -> NDArray[np.float64]: ...


class _Check(Protocol):
    anees: dict[str, float]
    interval: dict[str, tuple[float, float]]
    labels: tuple[str, ...]
    solution: str


def _axes(ax: Axes | None) -> Axes:
    if ax is not None:
        return ax
    from matplotlib.figure import Figure

    return Figure(figsize=(7.0, 3.5), layout="constrained").add_subplot()


def plot_error_spread(
    result: _Study,
    block: str = "dx_e",
    component: int = 0,
    *,
    frame: str = "ned",
    solution: str = "filter",
    k: float = 3.0,
    max_runs: int = 30,
    ax: Axes | None = None,
) -> dict[str, Any]:
    """One error component of every run, the sigma envelope and the runs' spread.

    Parameters
    ----------
    result : MonteCarloResult
    block : str
        A scored block ("dx_e", "dv_e", "psi_e", "da_p", "dw_p").
    component : int
        0, 1 or 2: north, east, down in "ned"; x, y, z otherwise.
    frame : {"ned", "e"}
        For the navigation blocks; the sensor blocks are drawn in body axes.
    solution : {"filter", "smoother"}
    k : float
        Width of the bands in sigmas.
    max_runs : int
        Draw at most this many runs' errors (the bands use all runs).
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    dict
        ``"ax"``, ``"runs"`` (list of Line2D), ``"sigma"`` and ``"spread"``
        (pairs of Line2D, +-k each).

    Examples
    --------
    >>> from matplotlib.figure import Figure
    >>> from insgnss.ekf import FilterConfig
    >>> from insgnss.imu import TACTICAL
    >>> from insgnss.sim.scenarios import car_drive
    >>> from insgnss.workflows import montecarlo
    >>> def make_case(rng):
    ...     return car_drive(5.0, TACTICAL, imu_rate_hz=50.0, rng=rng), FilterConfig(TACTICAL)
    >>> res = montecarlo.run(make_case, 3, seed=1, progress=False)
    >>> art = plot_error_spread(res, "dx_e", 2, ax=Figure().add_subplot())
    >>> len(art["runs"]), len(art["sigma"][0].get_ydata())
    (3, 5)
    """
    if component not in (0, 1, 2):
        raise ValueError(f"Expected `component` 0, 1 or 2, got {component!r}")
    if block not in result.layout:
        raise ValueError(f"Expected `block` among {result.layout.names}, got {block!r}")
    t = result.t
    if block in _NAV and frame == "ned":
        col = 3 * _NAV.index(block) + component
        err = result.stacked("err_ned", solution)[:, :, col]
        sig = result.stacked("sigma_ned", solution)[:, :, col]
        name = f"{block} {_NED[component]}"
    elif frame in ("ned", "e", "p"):
        col = result.layout.index(block, component)
        err = result.stacked("err", solution)[:, :, col]
        sig = result.stacked("sigma", solution)[:, :, col]
        name = f"{block}[{component}]"
    else:
        raise ValueError(f"Expected `frame` 'ned' or 'e', got {frame!r}")
    ax = _axes(ax)
    runs = [ax.plot(t, e, color="0.6", lw=0.5, alpha=0.6)[0] for e in err[:max_runs]]
    s_mean = sig.mean(axis=0)
    spread = np.sqrt(np.mean(err**2, axis=0))
    band = [ax.plot(t, sgn * k * s_mean, color="C0", lw=1.5,
                    label=f"+-{k:g} sigma (filter, mean over runs)" if sgn > 0 else None)[0]
            for sgn in (1.0, -1.0)]
    emp = [ax.plot(t, sgn * k * spread, color="C3", lw=1.2, ls="--",
                   label=f"+-{k:g} x RMS over {err.shape[0]} runs" if sgn > 0 else None)[0]
           for sgn in (1.0, -1.0)]
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{name} [{_UNITS.get(block, '')}]")
    ax.set_title(f"{solution}: {name} error, {err.shape[0]} runs")
    ax.legend(loc="upper left", fontsize="small")
    return {"ax": ax, "runs": runs, "sigma": band, "spread": emp}


def plot_anees_time(
    result: _Study,
    block: str = "dx_e",
    *,
    solution: str = "filter",
    level: float = 0.95,
    ax: Axes | None = None,
) -> dict[str, Any]:
    """The average NEES of a block over the runs at each record, with its interval.

    With ``n`` runs and a block of dimension ``d``, the average at one record of
    a consistent filter is ``chi2(d n) / n``; the band is its two-sided
    ``level`` interval.

    Returns
    -------
    dict
        ``"ax"``, ``"anees"`` (Line2D), ``"interval"`` (pair of Line2D),
        ``"expected"`` (Line2D at ``d``).

    Examples
    --------
    >>> from matplotlib.figure import Figure
    >>> from insgnss.ekf import FilterConfig
    >>> from insgnss.imu import TACTICAL
    >>> from insgnss.sim.scenarios import car_drive
    >>> from insgnss.workflows import montecarlo
    >>> def make_case(rng):
    ...     return car_drive(5.0, TACTICAL, imu_rate_hz=50.0, rng=rng), FilterConfig(TACTICAL)
    >>> res = montecarlo.run(make_case, 3, seed=1, progress=False)
    >>> art = plot_anees_time(res, "dv_e")
    >>> float(art["expected"].get_ydata()[0])
    3.0
    """
    t = result.t
    nees = result.stacked(f"nees:{block}", solution)
    n = nees.shape[0]
    lay = result.layout
    d = lay.dim if block == "all" else lay[block].stop - lay[block].start
    lo = chi2.ppf((1.0 - level) / 2.0, d * n) / n
    hi = chi2.ppf((1.0 + level) / 2.0, d * n) / n
    ax = _axes(ax)
    line = ax.plot(t, nees.mean(axis=0), color="C0", lw=1.2, label=f"ANEES, {n} runs")[0]
    band = [ax.axhline(v, color="C3", ls="--", lw=1.0,
                       label=f"{100 * level:g} % interval" if v == lo else None)
            for v in (lo, hi)]
    exp = ax.axhline(d, color="0.4", lw=0.8, label=f"expected ({d})")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"NEES of {block}")
    ax.set_title(f"{solution}: average NEES of {block} against its interval")
    ax.legend(loc="upper right", fontsize="small")
    return {"ax": ax, "anees": line, "interval": band, "expected": exp}


def plot_anees(consistency: _Check, *, ax: Axes | None = None) -> dict[str, Any]:
    """Every block's ANEES divided by its dimension, with its interval.

    Parameters
    ----------
    consistency : Consistency
        From :meth:`MonteCarloResult.consistency`.
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    dict
        ``"ax"``, ``"points"`` (one Line2D per block), ``"intervals"``
        (LineCollection of the intervals), ``"expected"`` (Line2D at 1).

    Examples
    --------
    >>> from matplotlib.figure import Figure
    >>> from insgnss.ekf import FilterConfig
    >>> from insgnss.imu import TACTICAL
    >>> from insgnss.sim.scenarios import car_drive
    >>> from insgnss.workflows import montecarlo
    >>> def make_case(rng):
    ...     return car_drive(5.0, TACTICAL, imu_rate_hz=50.0, rng=rng), FilterConfig(TACTICAL)
    >>> res = montecarlo.run(make_case, 3, seed=1, progress=False)
    >>> art = plot_anees(res.consistency(check_every_s=1.0))
    >>> len(art["points"])  # dx_e, dv_e, psi_e, da_p, dw_p and all
    6
    """
    blocks = list(consistency.anees)
    dims = {b: sum(1 for lab in consistency.labels if lab.startswith(b + "["))
            for b in blocks}
    dims["all"] = len(consistency.labels)
    ax = _axes(ax)
    x = np.arange(len(blocks))
    lows = [consistency.interval[b][0] / dims[b] for b in blocks]
    highs = [consistency.interval[b][1] / dims[b] for b in blocks]
    bars = ax.vlines(x, lows, highs, color="C3", lw=6, alpha=0.4, label="interval")
    points = []
    for j, b in enumerate(blocks):
        inside = consistency.interval[b][0] <= consistency.anees[b] <= consistency.interval[b][1]
        points.append(ax.plot(j, consistency.anees[b] / dims[b], "o" if inside else "x",
                              color="C0" if inside else "C3", ms=8)[0])
    exp = ax.axhline(1.0, color="0.4", lw=0.8)
    ax.set_xticks(x, blocks)
    ax.set_ylabel("ANEES / dimension")
    ax.set_title(f"{consistency.solution}: ANEES against its interval")
    return {"ax": ax, "points": points, "intervals": bars, "expected": exp}
