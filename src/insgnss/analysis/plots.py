"""Plots of filter results (matplotlib, imported only when a plot is made).

Every function returns the :class:`matplotlib.figure.Figure` it drew and
shows nothing; save it with ``fig.savefig(path)``. The functions only read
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
from typing import TYPE_CHECKING, Any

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
    from matplotlib.figure import Figure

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
          "zaru": "rad/s", "heading": "rad", "nhc": "m/s"}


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


def plot_trajectory(
    result: Any,
    truth: NavSeries | Any = None,
    outages: Sequence[tuple[float, float]] | None = None,
) -> Figure:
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

    Returns
    -------
    matplotlib.figure.Figure
        One axes, equal aspect.
    """
    nav = as_nav_series(result, "result")
    windows = _outages(result, outages)
    r0 = nav.r_e[0]
    d = local_ned(nav.r_e, r0)
    fig = _figure(figsize=(7.0, 6.0), layout="constrained")
    ax = fig.add_subplot()
    if truth is not None:
        ref = reference_series(truth, nav.t)
        dt = local_ned(ref.r_e, r0)
        ax.plot(dt[:, 1], dt[:, 0], color="0.6", lw=3.0, label="truth", zorder=1)
    ax.plot(d[:, 1], d[:, 0], color="C0", lw=1.2, label="solution", zorder=2)
    for j, (a, b) in enumerate(windows):
        m = (nav.t >= a) & (nav.t <= b)
        if not np.any(m):
            continue
        ax.plot(d[m, 1], d[m, 0], color="C3", lw=2.5, zorder=3,
                label="GNSS outage" if j == 0 else None)
        k = np.flatnonzero(m)[-1]
        ax.plot(d[k, 1], d[k, 0], "x", color="C3", ms=8, zorder=4)
        ax.annotate(f"{a:.0f}-{b:.0f} s", (d[k, 1], d[k, 0]), textcoords="offset points",
                    xytext=(5, 5), fontsize=8, color="C3")
    ax.plot(d[0, 1], d[0, 0], "o", color="k", ms=5, label="start", zorder=4)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Track (north/east from the start)")
    return fig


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


def _shade(ax: Any, windows: Sequence[tuple[float, float]]) -> None:
    for a, b in windows:
        ax.axvspan(a, b, color="C3", alpha=0.12, lw=0)


def plot_errors(
    result: Any,
    truth: NavSeries | Any,
    outages: Sequence[tuple[float, float]] | None = None,
    *,
    errors: NavigationErrors | None = None,
) -> Figure:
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

    Returns
    -------
    matplotlib.figure.Figure
        Nine axes.
    """
    windows = _outages(result, outages)
    err = navigation_errors(result, truth) if errors is None else errors
    ts, sp, sv, sa = sigma_ned(result)
    rows = [
        ("position [m]", err.pos_err_n, sp, 1.0),
        ("velocity [m/s]", err.vel_err_n, sv, 1.0),
        ("attitude psi [deg]", err.att_err_n, sa, np.degrees(1.0)),
    ]
    fig = _figure(figsize=(12.0, 8.0), layout="constrained")
    axes = fig.subplots(3, 3, sharex=True)
    for i, (label, e, s, scale) in enumerate(rows):
        for j in range(3):
            ax = axes[i, j]
            _shade(ax, windows)
            ax.fill_between(ts, -3 * scale * s[:, j], 3 * scale * s[:, j], color="C1",
                            alpha=0.25, lw=0, label="+-3 sigma")
            ax.plot(err.t, scale * e[:, j], color="C0", lw=0.8, label="error")
            lim = scale * _robust_limit(e[:, j], 3.0 * s[:, j])
            ax.set_ylim(-lim, lim)
            ax.grid(True, alpha=0.3)
            if i == 0:
                ax.set_title(_AXES[j])
            if j == 0:
                ax.set_ylabel(label)
            if i == 2:
                ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.suptitle("Errors against the reference (computed minus true)")
    return fig


def _c_ne_at(result: Any, t: NDArray) -> NDArray:
    """C_ne of the posterior solution at the record nearest each time."""
    sol = result.solution_epoch
    k = np.clip(np.searchsorted(sol.t, t), 0, len(sol.t) - 1)
    return sol.C_ne[k]


def plot_innovations(result: Any) -> Figure:
    """Innovations of each measurement kind with their +-sqrt(S) bounds.

    One axes per kind (in the order of ``result.innovations``), one colour per
    component, the bounds ``+-sqrt(S_ii)`` dashed in the same colour, rejected
    measurements as black crosses; the y-limits cover the 99.5th percentile of
    the innovations and of the 3-sigma bounds. The ECEF kinds (GNSS position and velocity,
    ZUPT, known points) are rotated into NED at the solution's position
    (``C_ne^T nu``, ``C_ne^T S C_ne``), so their components read north, east, down.

    Returns
    -------
    matplotlib.figure.Figure
        ``len(result.innovations)`` axes (one, empty, if there are none).
    """
    kinds = list(result.innovations)
    fig = _figure(figsize=(10.0, 2.6 * max(1, len(kinds)) + 0.6), layout="constrained")
    if not kinds:
        ax = fig.add_subplot()
        ax.text(0.5, 0.5, "no measurements", ha="center", va="center", transform=ax.transAxes)
        return fig
    axes = np.atleast_1d(fig.subplots(len(kinds), 1, sharex=True, squeeze=False)[:, 0])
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
        tb, bb = _break_gaps(rec.t, bound)
        for i in range(nu.shape[1]):
            col = f"C{i}"
            ax.plot(rec.t, nu[:, i], ".", ms=2, color=col, label=names[i])
            ax.plot(tb, bb[:, i], "--", lw=0.7, color=col)
            ax.plot(tb, -bb[:, i], "--", lw=0.7, color=col)
        bad = ~rec.accepted
        if np.any(bad):
            for i in range(nu.shape[1]):
                ax.plot(rec.t[bad], nu[bad, i], "x", color="k", ms=6,
                        label="rejected" if i == 0 else None)
        lim = _robust_limit(nu, 3.0 * bound)
        ax.set_ylim(-lim, lim)
        ax.set_ylabel(f"{kind} [{_UNITS[kind]}]" if kind in _UNITS else kind)
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{kind}: {len(rec.t)} updates, {rec.n_rejected} rejected, "
                     f"mean NIS {np.mean(rec.nis):.2f} (dim {nu.shape[1]})", fontsize=9)
        ax.legend(loc="upper right", fontsize=7, ncol=nu.shape[1] + 1)
    axes[-1].set_xlabel("t [s]")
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
