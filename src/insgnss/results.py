"""What the filter returns: one update, the innovations of a kind, a whole run.

Plain frozen dataclasses of arrays, made by :class:`insgnss.ekf.ErrorStateEKF`
(:meth:`~insgnss.ekf.ErrorStateEKF.update` returns an :class:`UpdateResult`,
:meth:`~insgnss.ekf.ErrorStateEKF.run` a :class:`FilterResult`) and read by the
smoother, the workflows, reports and plots. Times are in the caller's time base.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, replace
from typing import Any, TextIO

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import import_pandas, row_index, time_span
from .errors import StateLayout
from .gating import KindHealth
from .strapdown import NAV_COLUMNS, NavSeries, nav_columns

__all__ = [
    "UpdateResult",
    "InnovationRecord",
    "SmootherRecords",
    "Health",
    "FilterResult",
    "NAV_COLUMNS",
    "nav_frame",
    "nav_select",
    "nav_between",
]

def nav_frame(nav: NavSeries, *, ecef: bool = False) -> Any:
    """A navigation series as a :class:`pandas.DataFrame`, one row a sample.

    pandas is imported only here (it is an optional dependency).

    Parameters
    ----------
    nav : NavSeries
        The series (e.g. ``FilterResult.nav``).
    ecef : bool, default False
        Also the ECEF position and velocity, columns ``x_e_m, y_e_m, z_e_m,
        vx_e_mps, vy_e_mps, vz_e_mps``.

    Returns
    -------
    pandas.DataFrame
        Index ``t_s``: the sample times [s]; columns :data:`NAV_COLUMNS`: WGS84
        latitude and longitude [deg], ellipsoidal height [m], NED velocity [m/s],
        roll, pitch, yaw of the body relative to NED [deg] (ZYX).

    Examples
    --------
    >>> from insgnss.strapdown import NavState
    >>> s = NavState.from_geodetic(0.0, np.radians(48.0), np.radians(9.0), 300.0)
    >>> nav = NavSeries(np.array([0.0, 1.0]), np.stack([s.r_e] * 2), np.zeros((2, 3)),
    ...                 np.stack([s.C_pe] * 2))
    >>> df = nav_frame(nav)
    >>> df.index.name, list(df.columns[:3]), round(float(df["lat_deg"].iloc[1]), 9)
    ('t_s', ['lat_deg', 'lon_deg', 'h_m'], 48.0)
    """
    return nav.to_frame(ecef=ecef)


def nav_select(nav: NavSeries, rows: slice | ArrayLike) -> NavSeries:
    """The samples ``rows`` of a series (a slice, an index array or a boolean mask).

    Examples
    --------
    >>> nav = NavSeries(np.arange(5.0), np.zeros((5, 3)), np.zeros((5, 3)),
    ...                 np.tile(np.eye(3), (5, 1, 1)))
    >>> nav_select(nav, slice(1, 3)).t, nav_select(nav, nav.t > 2.5).t
    (array([1., 2.]), array([3., 4.]))
    """
    k = row_index(rows, len(nav.t), "rows")
    return NavSeries(nav.t[k], nav.r_e[k], nav.v_e[k], nav.C_pe[k])


def nav_between(nav: NavSeries, t0_s: float, t1_s: float) -> NavSeries:
    """The samples with ``t0_s <= t <= t1_s`` [s] (both ends included, as pandas' ``loc``).

    Examples
    --------
    >>> nav = NavSeries(np.arange(5.0), np.zeros((5, 3)), np.zeros((5, 3)),
    ...                 np.tile(np.eye(3), (5, 1, 1)))
    >>> nav_between(nav, 1.0, 3.0).t
    array([1., 2., 3.])
    """
    a, b = time_span(t0_s, t1_s)
    return nav_select(nav, (nav.t >= a) & (nav.t <= b))


@dataclass(frozen=True)
class UpdateResult:
    """What one measurement update did."""

    kind: str
    t: float
    nu: NDArray[np.float64]  #: innovation (z - H x)
    S: NDArray[np.float64]  #: innovation covariance
    nis: float  #: normalised innovation squared
    accepted: bool
    dx: NDArray[np.float64]  #: the state correction K nu (zero when rejected)
    #: the gate's verdict: "update", "fade", "reject" or "recover" (:mod:`insgnss.gating`)
    action: str = "update"
    widening: NDArray[np.float64] | None = None  #: what a fading update added to P


@dataclass(frozen=True)
class InnovationRecord:
    """Innovations of one measurement kind."""

    t: NDArray[np.float64]  #: (m,) times
    nu: NDArray[np.float64]  #: (m, d) innovations
    S: NDArray[np.float64]  #: (m, d, d) innovation covariances
    nis: NDArray[np.float64]  #: (m,) normalised innovation squared
    accepted: NDArray[np.bool_]  #: (m,)
    #: (m,) the gate's verdicts, "update", "fade", "reject" or "recover"
    action: NDArray[np.str_] | None = None

    @property
    def n_rejected(self) -> int:
        return int((~self.accepted).sum())

    def count(self, action: str) -> int:
        """Measurements with one of the gate's verdicts."""
        return 0 if self.action is None else int((self.action == action).sum())

    def select(self, rows: slice | ArrayLike) -> InnovationRecord:
        """The measurements ``rows`` (a slice, an index array or a boolean mask)."""
        k = row_index(rows, len(self.t), "rows")
        return InnovationRecord(self.t[k], self.nu[k], self.S[k], self.nis[k],
                                self.accepted[k],
                                None if self.action is None else self.action[k])

    def to_frame(self, unit: str = "") -> Any:
        """The innovations as a :class:`pandas.DataFrame`, one row a measurement.

        Parameters
        ----------
        unit : str, optional
            Unit suffix of the innovation columns (e.g. ``"m"``: ``nu0_m``).

        Returns
        -------
        pandas.DataFrame
            Index ``t_s`` [s]; columns ``nu0, nu1, ...`` (the innovation, in the
            measurement's own frame and unit), ``sd0, sd1, ...`` (``sqrt(S_ii)``,
            same unit), ``nis`` (normalised innovation squared, dimensionless),
            ``dim`` (the measurement's dimension), ``accepted`` and ``action``.
        """
        pd = import_pandas()
        suffix = f"_{unit}" if unit else ""
        d = self.nu.shape[1] if self.nu.ndim == 2 else 1
        nu = self.nu.reshape(len(self.t), d)
        sd = np.sqrt(np.maximum(np.einsum("nii->ni", self.S.reshape(len(self.t), d, d)), 0.0))
        cols: dict[str, Any] = {f"nu{i}{suffix}": nu[:, i] for i in range(d)}
        cols.update({f"sd{i}{suffix}": sd[:, i] for i in range(d)})
        cols["nis"] = self.nis
        cols["dim"] = np.full(len(self.t), d)
        cols["accepted"] = self.accepted
        cols["action"] = (self.action if self.action is not None
                          else np.where(self.accepted, "update", "reject"))
        return pd.DataFrame(cols, index=pd.Index(np.asarray(self.t, float), name="t_s"))


@dataclass(frozen=True)
class SmootherRecords:
    """What the forward filter recorded for the RTS smoother, per record ``k``.

    The records are those of ``FilterResult.t_epoch``; :mod:`insgnss.smoother`
    derives the backward pass on these arrays.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Record times [s].
    P_prior, P_post : ndarray, shape (m, dim, dim)
        Covariance before and after the updates at ``t[k]`` (the inflation of a
        fading update, :mod:`insgnss.gating`, is part of the prior).
    Phi : ndarray, shape (m, dim, dim)
        Transition from record ``k - 1`` to ``k`` (``Phi[0]``: from the start of
        the run).
    x_prior, x_post : ndarray, shape (m, dim)
        Error-state estimate before the updates and after the feedback at ``t[k]``.
    dx : ndarray, shape (m, dim)
        Sum of the corrections ``K nu`` applied at ``t[k]``.
    """

    t: NDArray[np.float64]
    P_prior: NDArray[np.float64]
    P_post: NDArray[np.float64]
    Phi: NDArray[np.float64]
    x_prior: NDArray[np.float64]
    x_post: NDArray[np.float64]
    dx: NDArray[np.float64]


@dataclass(frozen=True)
class Health:
    """How a run went: the gate's verdicts per kind and the conditioning of ``P``.

    Attributes
    ----------
    kinds : dict of str to KindHealth
        Per measurement kind: counts of ordinary, fading, recovered and rejected
        updates, and the mean NIS against its 95 % interval
        (:class:`insgnss.gating.KindHealth`).
    min_eigenvalue_P : float
        Smallest eigenvalue of ``P`` over the records (> 0 while ``P`` stays
        positive definite).
    imu_gaps : tuple of (float, float)
        The IMU dropouts a run coasted over, (start, end) [s] of each held
        stretch (``run(..., imu_gaps="bridge")``).
    """

    kinds: dict[str, KindHealth]
    min_eigenvalue_P: float
    imu_gaps: tuple[tuple[float, float], ...] = ()

    def __str__(self) -> str:
        lines = [f"{'kind':<12} {'n':>6} {'updated':>8} {'faded':>6} {'recovered':>9} "
                 f"{'rejected':>8}  NIS mean [95 % interval]"]
        for kind, h in self.kinds.items():
            lo, hi = h.nis_interval
            flag = "" if h.consistent else "  (outside)"
            lines.append(f"{kind:<12} {h.n:>6} {h.updated:>8} {h.faded:>6} {h.recovered:>9} "
                         f"{h.rejected:>8}  {h.nis_mean:.2f} [{lo:.2f}, {hi:.2f}]{flag}")
        lines.append(f"smallest eigenvalue of P: {self.min_eigenvalue_P:.3g}")
        if self.imu_gaps:
            held = [b - a for a, b in self.imu_gaps]
            lines.append(f"IMU gaps bridged: {len(held)}, {sum(held):.3g} s in all, "
                         f"the longest {max(held):.3g} s")
        return "\n".join(lines)


#: units of the innovations of the library's measurement kinds (for the frame columns)
_KIND_UNITS = {"gnss_pos": "m", "gnss_vel": "mps", "known_point": "m", "zupt": "mps",
               "zaru": "radps", "heading": "rad", "nhc": "mps", "odometer": "mps",
               "pseudorange": "m", "range_rate": "mps"}


def _longest_run(flags: NDArray[np.bool_]) -> int:
    """Length of the longest run of True in ``flags``."""
    if not flags.any():
        return 0
    padded = np.concatenate([[False], flags, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return int((edges[1::2] - edges[::2]).max())


@dataclass(frozen=True)
class FilterResult:
    """Everything a run produced, as arrays.

    Attributes
    ----------
    nav : NavSeries
        The corrected navigation solution at IMU rate (decimated by
        ``output_every``); closed loop: the strapdown with its corrections,
        open loop: the free solution corrected by the interpolated estimate.
    t_epoch : ndarray, shape (m,)
        Times of the records (measurements and the record grid).
    sigma : ndarray, shape (m, dim)
        Posterior standard deviations of all error states at ``t_epoch``.
    sigma_prior : ndarray, shape (m, dim)
    sigma_ned : ndarray, shape (m, 9)
        Posterior sigmas of position [m], velocity [m/s] and attitude psi [rad]
        in the local NED frame, from the full covariance blocks (north, east, down
        each; the attitude's down component is the yaw uncertainty).
    accel_error, gyro_error : ndarray, shape (m, 3)
        Estimated total sensor errors ``da_p`` [m/s^2], ``dw_p`` [rad/s]
        (Gauss-Markov plus turn-on blocks where the layout has both).
    accel_error_sigma, gyro_error_sigma : ndarray, shape (m, 3)
        Their standard deviations (of the sum of the blocks, correlations included).
    x : ndarray, shape (m, dim)
        Posterior error-state estimate (open loop: the total error of the free
        solution; closed loop: zero but for ``dg_e``).
    solution_epoch : NavSeries
        The posterior navigation solution at ``t_epoch``.
    innovations : dict of str to InnovationRecord
    withheld : int
        GNSS measurements withheld in outage windows.
    outages : list of (float, float)
    smoother : SmootherRecords or None
        What the RTS smoother needs (``run(..., store_smoother=True)``); also the
        full posterior covariances ``smoother.P_post``.
    layout : StateLayout
    closed_loop : bool
    aux : dict of str to ndarray
        Estimates of the auxiliary blocks (e.g. the receiver clock) at ``t_epoch``,
        shape (m, size) each: the nominal value corrected by ``x``.
    health : Health
        What the gate did per measurement kind, and the smallest eigenvalue of
        ``P`` at the records.
    """

    nav: NavSeries
    t_epoch: NDArray[np.float64]
    sigma: NDArray[np.float64]
    sigma_prior: NDArray[np.float64]
    sigma_ned: NDArray[np.float64]
    accel_error: NDArray[np.float64]
    gyro_error: NDArray[np.float64]
    accel_error_sigma: NDArray[np.float64]
    gyro_error_sigma: NDArray[np.float64]
    x: NDArray[np.float64]
    solution_epoch: NavSeries
    innovations: dict[str, InnovationRecord]
    withheld: int
    outages: list[tuple[float, float]]
    smoother: SmootherRecords | None
    layout: StateLayout
    closed_loop: bool
    aux: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    health: Health | None = None

    # --- for people: pandas, slicing, a short repr, a summary -----------------------
    def to_frame(self, which: str = "nav", *, ecef: bool = False) -> Any:
        """The result as a :class:`pandas.DataFrame` (pandas imported only here).

        Parameters
        ----------
        which : {"nav", "records"} or a measurement kind, default "nav"
            ``"nav"``: the solution at IMU rate (``self.nav``), the columns of
            :func:`nav_frame`. ``"records"``: one row per record (``t_epoch``), the
            posterior solution (``solution_epoch``, the same columns) with its NED
            sigmas ``sd_n_m, sd_e_m, sd_d_m, sd_vn_mps, sd_ve_mps, sd_vd_mps,
            sd_psi_n_deg, sd_psi_e_deg, sd_psi_d_deg`` and the estimated sensor
            errors ``accel_err_{x,y,z}_mps2``, ``gyro_err_{x,y,z}_radps`` (body
            axes) with their sigmas (``sd_`` prefix). A kind of
            ``self.innovations`` (e.g. ``"gnss_pos"``): its innovations,
            :meth:`InnovationRecord.to_frame`.
        ecef : bool, default False
            Also the ECEF position and velocity columns (``"nav"``, ``"records"``).

        Returns
        -------
        pandas.DataFrame
            Indexed by time, ``t_s`` [s] in the caller's time base.

        Examples
        --------
        With ``result`` from :meth:`insgnss.ekf.ErrorStateEKF.run`:

        .. code-block:: python

            df = result.to_frame()
            df.loc[100.0:200.0, ["h_m", "yaw_deg"]]
            result.to_frame("gnss_pos")["nis"].describe()
        """
        pd = import_pandas()
        if which == "nav":
            return nav_frame(self.nav, ecef=ecef)
        if which == "records":
            cols = nav_columns(self.solution_epoch, ecef=ecef)
            names = ("sd_n_m", "sd_e_m", "sd_d_m", "sd_vn_mps", "sd_ve_mps", "sd_vd_mps",
                     "sd_psi_n_deg", "sd_psi_e_deg", "sd_psi_d_deg")
            for i, name in enumerate(names):
                col = self.sigma_ned[:, i]
                cols[name] = np.degrees(col) if name.endswith("_deg") else col
            for arr, sd, stem, unit in (
                (self.accel_error, self.accel_error_sigma, "accel_err", "mps2"),
                (self.gyro_error, self.gyro_error_sigma, "gyro_err", "radps"),
            ):
                for i, ax in enumerate("xyz"):
                    cols[f"{stem}_{ax}_{unit}"] = arr[:, i]
                for i, ax in enumerate("xyz"):
                    cols[f"sd_{stem}_{ax}_{unit}"] = sd[:, i]
            index = pd.Index(np.asarray(self.t_epoch, dtype=float), name="t_s")
            return pd.DataFrame(cols, index=index)
        if which in self.innovations:
            return self.innovations[which].to_frame(_KIND_UNITS.get(which, ""))
        raise ValueError(f"Expected `which` to be 'nav', 'records' or a measurement kind of "
                         f"this run {sorted(self.innovations)}, got {which!r}")

    def __getitem__(self, rows: slice | ArrayLike) -> FilterResult:
        """The records ``rows`` (of ``t_epoch``) and everything inside their time span.

        ``result[10:20]`` keeps the records 10 to 19 (a slice, an index array or a
        boolean mask over ``t_epoch``), the samples of ``nav`` and the innovations
        from the first to the last kept record's time, the outages clipped to that
        span. ``withheld`` and ``health`` still describe the whole run.
        """
        k = row_index(rows, len(self.t_epoch), "rows")
        idx = np.arange(len(self.t_epoch))[k]
        if idx.size == 0:
            raise ValueError(f"Expected `rows` to select at least one of the "
                             f"{len(self.t_epoch)} records, got none")
        return self._select(idx, float(self.t_epoch[idx].min()), float(self.t_epoch[idx].max()))

    def between(self, t0_s: float, t1_s: float) -> FilterResult:
        """Everything with ``t0_s <= t <= t1_s`` [s]: nav, the records, the innovations.

        Both ends are included (as pandas' ``loc``); the outages are clipped to the
        window. ``withheld`` and ``health`` still describe the whole run.

        Examples
        --------
        With ``result`` from :meth:`insgnss.ekf.ErrorStateEKF.run`:

        .. code-block:: python

            outage = result.between(300.0, 360.0)
            outage.to_frame()
        """
        a, b = time_span(t0_s, t1_s)
        idx = np.flatnonzero((self.t_epoch >= a) & (self.t_epoch <= b))
        return self._select(idx, a, b)

    def _select(self, idx: NDArray[np.intp], a: float, b: float) -> FilterResult:
        def inside(t: NDArray) -> NDArray[np.bool_]:
            return (t >= a) & (t <= b)

        sm = self.smoother
        if sm is not None:
            sm = SmootherRecords(sm.t[idx], sm.P_prior[idx], sm.P_post[idx], sm.Phi[idx],
                                 sm.x_prior[idx], sm.x_post[idx], sm.dx[idx])
        outages = [(max(float(o0), a), min(float(o1), b)) for o0, o1 in self.outages
                   if o1 >= a and o0 <= b]
        return replace(
            self,
            nav=nav_select(self.nav, inside(self.nav.t)),
            t_epoch=self.t_epoch[idx], sigma=self.sigma[idx],
            sigma_prior=self.sigma_prior[idx], sigma_ned=self.sigma_ned[idx],
            accel_error=self.accel_error[idx], gyro_error=self.gyro_error[idx],
            accel_error_sigma=self.accel_error_sigma[idx],
            gyro_error_sigma=self.gyro_error_sigma[idx], x=self.x[idx],
            solution_epoch=nav_select(self.solution_epoch, idx),
            innovations={kind: rec.select(inside(rec.t))
                         for kind, rec in self.innovations.items()},
            outages=outages, smoother=sm,
            aux={name: v[idx] for name, v in self.aux.items()},
        )

    def _overview(self) -> list[tuple[str, str]]:
        """(label, text) pairs of the short description shared by repr and HTML."""
        t = self.nav.t
        n = len(t)
        span = f"{t[0]:.3f} to {t[-1]:.3f} s ({t[-1] - t[0]:.1f} s)" if n else "empty"
        rate = f", {1.0 / np.median(np.diff(t)):.4g} Hz" if n > 1 else ""
        blocks = ", ".join(f"{name}({size})" for name, size in self.layout.blocks)
        out = [
            ("solution", f"{n} samples, {span}{rate}"),
            ("filter", f"{'closed' if self.closed_loop else 'open'} loop, "
                       f"{self.layout.dim} states: {blocks}"),
            ("records", f"{len(self.t_epoch)}"
                        + (", smoother records kept" if self.smoother is not None else "")),
        ]
        if self.outages:
            total = sum(b - a for a, b in self.outages)
            out.append(("outages", f"{len(self.outages)}, {total:.1f} s in all; "
                                   f"{self.withheld} GNSS measurements withheld"))
        return out

    def _kind_rows(self) -> list[tuple[str, int, int, float]]:
        return [(kind, len(rec.t), rec.n_rejected,
                 float(np.mean(rec.nis)) if len(rec.nis) else float("nan"))
                for kind, rec in self.innovations.items()]

    def __repr__(self) -> str:
        lines = ["FilterResult"]
        lines += [f"  {label + ':':<10} {text}" for label, text in self._overview()]
        rows = self._kind_rows()
        if rows:
            lines.append(f"  {'kind':<14} {'n':>7} {'rejected':>9} {'mean NIS':>9}")
            room = 15 - len(lines)
            shown = rows if len(rows) <= room else rows[:room - 1]
            for kind, n, rej, nis in shown:
                lines.append(f"  {kind:<14} {n:>7} {rej:>9} {nis:>9.2f}")
            if len(shown) < len(rows):
                lines.append(f"  ... and {len(rows) - len(shown)} more kinds")
        else:
            lines.append("  no measurements")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        from html import escape

        head = "".join(f"<tr><th style='text-align:left'>{escape(label)}</th>"
                       f"<td style='text-align:left'>{escape(text)}</td></tr>"
                       for label, text in self._overview())
        kinds = "".join(f"<tr><td style='text-align:left'>{escape(k)}</td><td>{n}</td>"
                        f"<td>{r}</td><td>{nis:.2f}</td></tr>"
                        for k, n, r, nis in self._kind_rows())
        table = ("<table><tr><th>kind</th><th>n</th><th>rejected</th><th>mean NIS</th></tr>"
                 f"{kinds}</table>") if kinds else "<p>no measurements</p>"
        return f"<div><strong>FilterResult</strong><table>{head}</table>{table}</div>"

    def summary(self, file: TextIO | None = None) -> None:
        """Print what a user checks first after a run.

        The span and rate; per measurement kind the gate's verdicts, the mean NIS
        against its 95 % interval for a consistent filter, and the longest run of
        consecutive rejections (a long run means the filter lost the measurements,
        see the troubleshooting page); the smallest eigenvalue of ``P``; the final
        NED sigmas; the estimated sensor errors at the end.

        Parameters
        ----------
        file : text stream, optional
            Where to write; default ``sys.stdout``.
        """
        out = sys.stdout if file is None else file
        lines = [label + ": " + text for label, text in self._overview()]
        if self.health is not None:
            lines.append(str(self.health))
        for kind, rec in self.innovations.items():
            longest = _longest_run(~np.asarray(rec.accepted, dtype=bool))
            if rec.n_rejected:
                lines.append(f"{kind}: {rec.n_rejected} of {len(rec.t)} rejected, the longest "
                             f"run {longest} in a row"
                             + ("  <- the filter has lost this kind" if longest >= 10 else ""))
        if len(self.t_epoch):
            s = self.sigma_ned[-1]
            lines.append(f"final sigma NED: position {s[0]:.3g} {s[1]:.3g} {s[2]:.3g} m, "
                         f"velocity {s[3]:.3g} {s[4]:.3g} {s[5]:.3g} m/s, attitude "
                         f"{np.degrees(s[6]):.3g} {np.degrees(s[7]):.3g} "
                         f"{np.degrees(s[8]):.3g} deg")
            ba = self.accel_error[-1] * 1e6 / 9.80665
            bw = np.degrees(self.gyro_error[-1]) * 3600.0
            lines.append(f"final sensor errors: accel {ba[0]:.4g} {ba[1]:.4g} {ba[2]:.4g} ug, "
                         f"gyro {bw[0]:.4g} {bw[1]:.4g} {bw[2]:.4g} deg/h")
        print("\n".join(lines), file=out)

    @property
    def rejected(self) -> list[tuple[str, float, float]]:
        """(kind, t, NIS) of every rejected measurement."""
        out = []
        for kind, rec in self.innovations.items():
            for tt, nis, ok in zip(rec.t, rec.nis, rec.accepted, strict=True):
                if not ok:
                    out.append((kind, float(tt), float(nis)))
        return sorted(out, key=lambda r: r[1])

    def n_rejected(self, kind: str | None = None) -> int:
        if kind is None:
            return sum(r.n_rejected for r in self.innovations.values())
        rec = self.innovations.get(kind)
        return 0 if rec is None else rec.n_rejected

    def block_sigma(self, name: str) -> NDArray[np.float64]:
        """Posterior sigmas of one block at ``t_epoch``, shape (m, size)."""
        return self.sigma[:, self.layout[name]]

    def save_npz(self, path: str) -> None:
        """Save all arrays to a NumPy ``.npz`` file."""
        g = self.nav.geodetic
        arrays: dict[str, Any] = {
            "t": self.nav.t, "r_e": self.nav.r_e, "v_e": self.nav.v_e, "C_pe": self.nav.C_pe,
            "lat": g.lat, "lon": g.lon, "h": g.h, "v_n": self.nav.v_n, "euler": self.nav.euler,
            "t_epoch": self.t_epoch, "sigma": self.sigma, "sigma_prior": self.sigma_prior,
            "sigma_ned": self.sigma_ned,
            "accel_error": self.accel_error, "gyro_error": self.gyro_error, "x": self.x,
            "state_labels": np.array(self.layout.labels),
        }
        for kind, rec in self.innovations.items():
            arrays[f"{kind}_t"] = rec.t
            arrays[f"{kind}_nu"] = rec.nu
            arrays[f"{kind}_nis"] = rec.nis
            arrays[f"{kind}_accepted"] = rec.accepted
        np.savez_compressed(path, **arrays)

    def save_csv(self, path: str) -> None:
        """Save the navigation solution (IMU rate) as CSV with units in the header."""
        g = self.nav.geodetic
        eul = np.degrees(self.nav.euler)
        data = np.column_stack([self.nav.t, np.degrees(g.lat), np.degrees(g.lon), g.h,
                                self.nav.v_n, eul])
        header = ("t_s,lat_deg,lon_deg,h_m,vn_mps,ve_mps,vd_mps,roll_deg,pitch_deg,yaw_deg")
        np.savetxt(path, data, delimiter=",", header=header, comments="",
                   fmt=["%.6f", "%.10f", "%.10f", "%.4f", "%.5f", "%.5f", "%.5f", "%.6f",
                        "%.6f", "%.6f"])
