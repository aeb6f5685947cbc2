"""Plots of filter results (matplotlib, imported only when a plot is made).

Without ``ax`` every function draws a new :class:`matplotlib.figure.Figure`
(pyplot-free: no window, no global figure registry), returns it and shows
nothing; save it with ``fig.savefig(path)``. With ``ax=`` (a user's own axes, e.g.
from ``plt.subplots``) it draws into those axes and returns the artists it made,
a dict of name to artist (or list of artists), for the user to restyle. The
functions only read
results (:class:`insgnss.ekf.FilterResult`, :class:`insgnss.strapdown.NavSeries`)
and the error series of :mod:`insgnss.analysis.report`.

- :func:`plot_trajectory`: the north/east track in metres from the start,
  GNSS outages drawn over it;
- :func:`plot_errors`: NED position, velocity and attitude errors against a
  reference, with the filter's +-3 sigma envelopes, outages shaded;
- :func:`plot_innovations`: each measurement kind's innovations with their
  +-sqrt(S) bounds, rejected measurements marked.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, overload

import numpy as np
from numpy.typing import NDArray

from .. import earth
from ..strapdown import NavSeries
from .report import (
    NavigationErrors,
    as_nav_series,
    navigation_errors,
    reference_series,
    sigma_ned,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: what a plot function returns when it drew into the caller's axes: name -> artist(s)
Artists = dict[str, Any]

__all__ = [
    "local_ned",
    "plot_trajectory",
    "plot_errors",
    "plot_innovations",
    "save_figures",
]


_AXES = ("north", "east", "down")


#: measurement kinds whose vectors are ECEF 3-vectors (shown rotated into NED)
_E_FRAME_KINDS = frozenset({"gnss_pos", "gnss_vel", "known_point", "zupt"})


_UNITS = {"gnss_pos": "m", "gnss_vel": "m/s", "known_point": "m", "zupt": "m/s",
          "zaru": "rad/s", "heading": "rad", "nhc": "m/s", "pseudorange": "m", "gnss_vel_h": "m/s",
          "range_rate": "m/s", "odometer": "m/s"}


_COMPONENTS = {"zaru": ["x", "y", "z"], "heading": ["yaw"], "nhc": ["lateral", "vertical"]}


def _figure(**kw: Any) -> Figure:
    # pyplot-free: no GUI backend, no global figure registry to leak into
    from matplotlib.figure import Figure

    return Figure(**kw)


def local_ned(r_e: NDArray, r0_e: NDArray | None = None) -> NDArray[np.float64]:
    """Positions as NED offsets [m] from ``r0_e`` (default the first), in the NED of ``r0_e``.

    A plotting convenience (a tangent plane), not a geodetic conversion: the
    curvature of the Earth makes ``down`` grow by ``d^2 / 2R`` (8 cm at 1 km).
    """
    r = np.asarray(r_e, dtype=float)
    r0 = r[0] if r0_e is None else np.asarray(r0_e, dtype=float)
    g = earth.ecef_to_geodetic(r0)
    C = earth.C_ne(g.lat, g.lon)
    return (r - r0) @ C


def _outages(result: Any, outages: Sequence[tuple[float, float]] | None) -> list:
    if outages is None:
        outages = getattr(result, "outages", ())
    return [(float(a), float(b)) for a, b in outages]


@overload
def plot_trajectory(result: Any, truth: NavSeries | Any = ...,
                    outages: Sequence[tuple[float, float]] | None = ..., *,
                    ax: None = ...) -> Figure: ...
@overload
def plot_trajectory(result: Any, truth: NavSeries | Any = ...,
                    outages: Sequence[tuple[float, float]] | None = ..., *,
                    ax: Axes) -> Artists: ...
def plot_trajectory(
    result: Any,
    truth: NavSeries | Any = None,
    outages: Sequence[tuple[float, float]] | None = None,
    *,
    ax: Axes | None = None,
) -> Figure | Artists:
    """North/east track in metres from the start, outages marked.

    Parameters
    ----------
    result : FilterResult or NavSeries
        The solution to draw.
    truth : NavSeries, callable or Scenario, optional
        A reference track drawn underneath (see :func:`insgnss.analysis.report.navigation_errors`).
    outages : sequence of (start, end), optional
        GNSS outage windows [s]; default ``result.outages``. The solution is drawn
        thick and red inside them, with the end of each outage marked.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure or dict
        Without ``ax``: a new figure, one axes, equal aspect. With ``ax``: the
        artists, ``"solution"`` (Line2D), ``"truth"`` (Line2D, if drawn),
        ``"outages"`` (list of Line2D), ``"start"`` (Line2D).
    """
    nav = as_nav_series(result, "result")
    windows = _outages(result, outages)
    r0 = nav.r_e[0]
    d = local_ned(nav.r_e, r0)
    fig = None
    if ax is None:
        fig = _figure(figsize=(7.0, 6.0), layout="constrained")
        ax = fig.add_subplot()
    art: Artists = {"outages": []}
    if truth is not None:
        ref = reference_series(truth, nav.t)
        dt = local_ned(ref.r_e, r0)
        (art["truth"],) = ax.plot(dt[:, 1], dt[:, 0], color="0.6", lw=3.0, label="truth",
                                  zorder=1)
    (art["solution"],) = ax.plot(d[:, 1], d[:, 0], color="C0", lw=1.2, label="solution",
                                 zorder=2)
    for j, (a, b) in enumerate(windows):
        m = (nav.t >= a) & (nav.t <= b)
        if not np.any(m):
            continue
        art["outages"] += ax.plot(d[m, 1], d[m, 0], color="C3", lw=2.5, zorder=3,
                                  label="GNSS outage" if j == 0 else None)
        k = np.flatnonzero(m)[-1]
        ax.plot(d[k, 1], d[k, 0], "x", color="C3", ms=8, zorder=4)
        ax.annotate(f"{a:.0f}-{b:.0f} s", (d[k, 1], d[k, 0]), textcoords="offset points",
                    xytext=(5, 5), fontsize=8, color="C3")
    (art["start"],) = ax.plot(d[0, 1], d[0, 0], "o", color="k", ms=5, label="start",
                              zorder=4)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Track (north/east from the start)")
    return art if fig is None else fig


def _robust_limit(*arrays: NDArray, q: float = 99.5) -> float:
    """A symmetric y-limit from the ``q``-th percentile of the absolute values, so that
    a start-up transient does not flatten the rest of the plot."""
    vals = [np.abs(a[np.isfinite(a)]) for a in arrays]
    vals = [v for v in vals if v.size]
    if not vals:
        return 1.0
    lim = max(float(np.percentile(v, q)) for v in vals)
    return 1.15 * lim if lim > 0 else 1.0


def _break_gaps(t: NDArray, y: NDArray, factor: float = 5.0) -> tuple[NDArray, NDArray]:
    """Insert NaN where the time step exceeds ``factor`` times the median (no lines
    drawn across outages)."""
    if len(t) < 3:
        return t, y
    dt = np.diff(t)
    gaps = np.flatnonzero(dt > factor * np.median(dt))
    if not gaps.size:
        return t, y
    t2 = np.insert(t.astype(float), gaps + 1, np.nan)
    y2 = np.insert(y.astype(float), gaps + 1, np.nan, axis=0)
    return t2, y2


def _shade(ax: Any, windows: Sequence[tuple[float, float]]) -> list:
    return [ax.axvspan(a, b, color="C3", alpha=0.12, lw=0) for a, b in windows]


_QUANTITIES = ("position", "velocity", "attitude")


@overload
def plot_errors(result: Any, truth: NavSeries | Any,
                outages: Sequence[tuple[float, float]] | None = ..., *,
                errors: NavigationErrors | None = ..., ax: None = ...,
                panels: Sequence[tuple[str, str]] | None = ...) -> Figure: ...
@overload
def plot_errors(result: Any, truth: NavSeries | Any,
                outages: Sequence[tuple[float, float]] | None = ..., *,
                errors: NavigationErrors | None = ..., ax: Any,
                panels: Sequence[tuple[str, str]] | None = ...) -> Artists: ...
def plot_errors(
    result: Any,
    truth: NavSeries | Any,
    outages: Sequence[tuple[float, float]] | None = None,
    *,
    errors: NavigationErrors | None = None,
    ax: Any = None,
    panels: Sequence[tuple[str, str]] | None = None,
) -> Figure | Artists:
    """NED position, velocity and attitude errors with +-3 sigma envelopes.

    A 3 x 3 grid: rows position [m], velocity [m/s], attitude [deg] (the
    psi-angle in NED, :mod:`insgnss.analysis.report`); columns north, east, down. The
    y-limits cover the 99.5th percentile of the errors and of the envelope, so
    a start-up transient may run off the axes.

    The envelopes are the filter's posterior sigmas in NED at ``result.t_epoch``
    (:func:`insgnss.analysis.report.sigma_ned`: the exact ``FilterResult.sigma_ned``,
    from the full covariance blocks).

    Parameters
    ----------
    result : FilterResult
    truth : NavSeries, callable or Scenario
        The reference (see :func:`insgnss.analysis.report.navigation_errors`).
    outages : sequence of (start, end), optional
        Windows shaded in every panel; default ``result.outages``.
    errors : NavigationErrors, optional
        Precomputed errors of ``result.nav`` (skips the comparison).
    ax : matplotlib.axes.Axes or array of Axes, optional
        Draw into these axes instead of a new figure: one per panel, in the
        order of ``panels`` (any array shape; a single Axes for one panel).
    panels : sequence of (str, str), optional
        The panels to draw, (quantity, axis) with quantity ``"position"``,
        ``"velocity"`` or ``"attitude"`` and axis ``"north"``, ``"east"`` or
        ``"down"``; default all nine, row by row.

    Returns
    -------
    matplotlib.figure.Figure or dict
        Without ``ax``: a new figure, the nine panels as a 3 x 3 grid (or the
        chosen panels in a column). With ``ax``: for each panel ``"quantity
        axis"`` (e.g. ``"position north"``) a dict with ``"error"`` (Line2D),
        ``"envelope"`` (the +-3 sigma band, PolyCollection) and ``"outages"``
        (the shaded windows).
    """
    chosen = [(q, a) for q in _QUANTITIES for a in _AXES] if panels is None else list(panels)
    for q, a in chosen:
        if q not in _QUANTITIES or a not in _AXES:
            raise ValueError(f"Expected each panel to be (quantity, axis) with quantity in "
                             f"{_QUANTITIES} and axis in {_AXES}, got {(q, a)!r}")
    fig = None
    if ax is None:
        grid = panels is None
        fig = _figure(figsize=(12.0, 8.0) if grid else (8.0, 2.6 * len(chosen) + 0.6),
                      layout="constrained")
        axes = np.asarray(fig.subplots(3, 3, sharex=True) if grid else
                          fig.subplots(len(chosen), 1, sharex=True, squeeze=False))
    else:
        axes = np.asarray(ax, dtype=object)
    flat = axes.ravel()
    if flat.size != len(chosen):
        raise ValueError(f"Expected `ax` to hold one Axes per panel ({len(chosen)}), "
                         f"got {flat.size}")
    windows = _outages(result, outages)
    err = navigation_errors(result, truth) if errors is None else errors
    ts, sp, sv, sa = sigma_ned(result)
    rows = {
        "position": ("position [m]", err.pos_err_n, sp, 1.0),
        "velocity": ("velocity [m/s]", err.vel_err_n, sv, 1.0),
        "attitude": ("attitude psi [deg]", err.att_err_n, sa, np.degrees(1.0)),
    }
    art: Artists = {}
    for k, (q, a) in enumerate(chosen):
        label, e, s, scale = rows[q]
        j = _AXES.index(a)
        axk = flat[k]
        shaded = _shade(axk, windows)
        band = axk.fill_between(ts, -3 * scale * s[:, j], 3 * scale * s[:, j], color="C1",
                                alpha=0.25, lw=0, label="+-3 sigma")
        (line,) = axk.plot(err.t, scale * e[:, j], color="C0", lw=0.8, label="error")
        art[f"{q} {a}"] = {"error": line, "envelope": band, "outages": shaded}
        lim = scale * _robust_limit(e[:, j], 3.0 * s[:, j])
        axk.set_ylim(-lim, lim)
        axk.grid(True, alpha=0.3)
        if panels is None and axes.shape == (3, 3):
            if q == "position":
                axk.set_title(a)
            if a == "north":
                axk.set_ylabel(label)
            if q == "attitude":
                axk.set_xlabel("t [s]")
        else:
            axk.set_ylabel(f"{a} {label}")
            if k == len(chosen) - 1:
                axk.set_xlabel("t [s]")
    flat[0].legend(loc="upper left", fontsize=8)
    if fig is None:
        return art
    fig.suptitle("Errors against the reference (computed minus true)")
    return fig


def _c_ne_at(result: Any, t: NDArray) -> NDArray:
    """C_ne of the posterior solution at the record nearest each time."""
    sol = result.solution_epoch
    k = np.clip(np.searchsorted(sol.t, t), 0, len(sol.t) - 1)
    return sol.C_ne[k]


@overload
def plot_innovations(result: Any, kinds: Sequence[str] | None = ..., *,
                     ax: None = ...) -> Figure: ...
@overload
def plot_innovations(result: Any, kinds: Sequence[str] | None = ..., *,
                     ax: Any) -> Artists: ...
def plot_innovations(result: Any, kinds: Sequence[str] | None = None, *,
                     ax: Any = None) -> Figure | Artists:
    """Innovations of each measurement kind with their +-sqrt(S) bounds.

    One axes per kind (in the order of ``result.innovations``), one colour per
    component, the bounds ``+-sqrt(S_ii)`` dashed in the same colour, rejected
    measurements as black crosses; the y-limits cover the 99.5th percentile of
    the innovations and of the 3-sigma bounds. The ECEF kinds (GNSS position and velocity,
    ZUPT, known points) are rotated into NED at the solution's position
    (``C_ne^T nu``, ``C_ne^T S C_ne``), so their components read north, east, down.

    Parameters
    ----------
    result : FilterResult
    kinds : sequence of str, optional
        The measurement kinds to draw, default all of ``result.innovations``.
    ax : matplotlib.axes.Axes or sequence of Axes, optional
        Draw into these axes (one per kind) instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure or dict
        Without ``ax``: a new figure, one axes per kind (one, empty, if there are
        none). With ``ax``: for each kind a dict with ``"innovations"`` and
        ``"bounds"`` (lists of Line2D, one and two per component) and
        ``"rejected"`` (list of Line2D, empty if none).
    """
    kinds = list(result.innovations) if kinds is None else list(kinds)
    for kind in kinds:
        if kind not in result.innovations:
            raise ValueError(f"Expected each of `kinds` to be a measurement kind of the run "
                             f"{sorted(result.innovations)}, got {kind!r}")
    fig = None
    if ax is None:
        fig = _figure(figsize=(10.0, 2.6 * max(1, len(kinds)) + 0.6), layout="constrained")
        if not kinds:
            ax0 = fig.add_subplot()
            ax0.text(0.5, 0.5, "no measurements", ha="center", va="center",
                     transform=ax0.transAxes)
            return fig
        axes = np.atleast_1d(fig.subplots(len(kinds), 1, sharex=True, squeeze=False)[:, 0])
    else:
        axes = np.asarray(ax, dtype=object).ravel()
        if axes.size != len(kinds):
            raise ValueError(f"Expected `ax` to hold one Axes per kind ({len(kinds)}), "
                             f"got {axes.size}")
    art: Artists = {}
    for ax, kind in zip(axes, kinds, strict=True):
        rec = result.innovations[kind]
        nu, S = rec.nu, rec.S
        names = _COMPONENTS.get(kind, [f"[{i}]" for i in range(nu.shape[1])])
        if len(names) != nu.shape[1]:
            names = [f"[{i}]" for i in range(nu.shape[1])]
        if kind in _E_FRAME_KINDS and nu.shape[1] == 3:
            C = _c_ne_at(result, rec.t)
            nu = np.einsum("nji,nj->ni", C, nu)
            S = np.swapaxes(C, -1, -2) @ S @ C
            names = ["N", "E", "D"]
        bound = np.sqrt(np.maximum(np.einsum("nii->ni", S), 0.0))
        # several measurements of a kind at one time (one per satellite): each has its
        # own S, so the bounds are marks at each measurement, not a line through them
        shared = len(rec.t) > 1 and bool(np.any(np.diff(rec.t) == 0.0))
        tb, bb = (rec.t, bound) if shared else _break_gaps(rec.t, bound)
        style: dict[str, Any] = ({"ls": "none", "marker": "_", "ms": 4, "mew": 0.6}
                                 if shared else {"ls": "--", "lw": 0.7})
        drawn: dict[str, list] = {"innovations": [], "bounds": [], "rejected": []}
        for i in range(nu.shape[1]):
            col = f"C{i}"
            drawn["innovations"] += ax.plot(rec.t, nu[:, i], ".", ms=2, color=col,
                                            label=names[i], zorder=3)
            drawn["bounds"] += ax.plot(tb, bb[:, i], color=col, alpha=0.6, **style)
            drawn["bounds"] += ax.plot(tb, -bb[:, i], color=col, alpha=0.6, **style)
        bad = ~rec.accepted
        if np.any(bad):
            for i in range(nu.shape[1]):
                drawn["rejected"] += ax.plot(rec.t[bad], nu[bad, i], "x", color="k", ms=6,
                                             label="rejected" if i == 0 else None)
        art[kind] = drawn
        lim = _robust_limit(nu, 3.0 * bound)
        ax.set_ylim(-lim, lim)
        ax.set_ylabel(f"{kind} [{_UNITS[kind]}]" if kind in _UNITS else kind)
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{kind}: {len(rec.t)} updates, {rec.n_rejected} rejected, "
                     f"mean NIS {np.mean(rec.nis):.2f} (dim {nu.shape[1]})", fontsize=9)
        ax.legend(loc="upper right", fontsize=7, ncol=nu.shape[1] + 1)
    axes[-1].set_xlabel("t [s]")
    if fig is None:
        return art
    fig.suptitle("Innovations z - H x with +-sqrt(S)")
    return fig


def save_figures(figures: dict[str, Figure], out_dir: str | Any, *, dpi: int = 120) -> list:
    """Save figures as ``<out_dir>/<name>.png`` (the folder is created); return the paths."""
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        p = out / f"{name}.png"
        fig.savefig(p, dpi=dpi)
        paths.append(p)
    return paths
