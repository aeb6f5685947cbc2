"""Strapdown mechanisation in the Earth-fixed frame (e = ECEF).

The navigation state is ``(t, r_e, v_e, C_pe)``. IMU data enter as increments
over each interval ``[t_{k-1}, t_k]``: ``dtheta_p = int omega_ip^p dt`` [rad] and
``dv_p = int f^p dt`` [m/s] (use :func:`increments_from_rates` for rate
samples). One interval of the algorithm (Savage 1998, Groves 2013 sec. 5.5 and
5.7, Jekeli 2001 sec. 4.2.3)::

    phi      = dtheta + dtheta_prev x dtheta / 12                 two-sample coning
    dv'      = dv + dtheta x dv / 2 + dtheta x (dtheta x dv) / 6   rotation
               + (dtheta_prev x dv + dv_prev x dtheta) / 12        sculling
    C_pi(k)  = C_pi(k-1) exp([phi x])
    dv_i     = C_pi(k-1) dv'
    v_i(k)   = v_i(k-1) + dv_i + gbar_i(r_mid) dt
    r_mid    = r_i(k-1) + v_i(k-1) dt/2 + (dv_i + gbar_i(r_mid) dt) dt/8   implicit midpoint
    r_i(k)   = r_i(k-1) + (v_i(k-1) + v_i(k)) dt / 2               trapezoid, 2nd order

carried out in an inertial frame ``i`` that coincides with e at the start of the
interval (step API) or of the batch (batch API), and mapped back with the exact
Earth rotation ``C_ei(t) = R_3(omega_ie (t - t_i))``
(:class:`insgnss.attitude.FrameRotationZ`)::

    r_e = C_ei r_i,   v_e = C_ei (v_i - omega_ie x r_i),   C_pe = C_ei C_pi.

This is the e-frame mechanisation with its Earth-rate, Coriolis and centrifugal
terms applied in closed form instead of to first order in ``omega_ie dt``: the
``-2 Omega v_e`` and ``-Omega Omega r_e`` of ``v_e' = C_pe f + g_e - 2 Omega v_e``
come out of the frame rotation exactly, and the attitude's Earth-rate term
``-Omega C_pe`` is the ``R_3`` factor. Gravitation ``gbar`` is the normal field of
:mod:`insgnss.earth` (or a user function).

Two APIs, one implementation of the math:

- :func:`step` (one interval; for filters and streaming),
- :func:`integrate` (whole arrays). The attitude chain is an associative
  product (:func:`insgnss.attitude.quat_cumprod`); the velocity and position
  recurrences are evaluated in blocks as a fixed point in the gravitation,
  found on a coarse grid with one fine pass and one fine evaluation of the
  field per block (and a coarse Newton step), to 1e-12 m/s^2 of the fine
  evaluation (bounded per block; the fine iteration where the bound is not met),
  so that the batch equals stepping up to rounding (tested).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import earth
from ._validate import (
    V_MAX_MPS,
    angle,
    as_array,
    ecef_position,
    import_pandas,
    increasing_times,
    norm_at_most,
    num,
    positive,
    rotation_matrix,
    row_index,
    scalar,
    time_span,
    warn,
)
from .attitude import (
    FrameRotationZ,
    cross,
    dcm_to_euler,
    euler_to_dcm,
    quat_cumprod,
    quat_from_rotvec,
    quat_rotate,
    rodrigues,
)

GravityFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]

_W = earth.OMEGA_IE
_W_E = earth.OMEGA_IE_E
_ZERO3 = np.zeros(3)
_NO_TURN = FrameRotationZ(0.0)


class _NavGeometry:
    """Derived quantities shared by :class:`NavState` and :class:`NavSeries`
    (every expression broadcasts over a leading series axis)."""

    r_e: NDArray[np.float64]
    v_e: NDArray[np.float64]
    C_pe: NDArray[np.float64]

    @property
    def geodetic(self) -> earth.Geodetic:
        """Latitude, longitude [rad] and ellipsoidal height [m]."""
        return earth.ecef_to_geodetic(self.r_e)

    @property
    def C_ne(self) -> NDArray[np.float64]:
        """NED to ECEF at the position(s)."""
        g = self.geodetic
        return earth.C_ne(g.lat, g.lon)

    @property
    def v_n(self) -> NDArray[np.float64]:
        """NED velocity [m/s], shape (3,) or (n, 3)."""
        return np.einsum("...ji,...j->...i", self.C_ne, self.v_e)

    @property
    def C_pn(self) -> NDArray[np.float64]:
        """Attitude relative to local NED, ``C_pn = C_ne^T C_pe``."""
        return np.swapaxes(self.C_ne, -1, -2) @ self.C_pe

    @property
    def euler(self) -> NDArray[np.float64]:
        """Roll, pitch, yaw [rad] relative to local NED, shape (3,) or (n, 3)."""
        return np.stack(dcm_to_euler(self.C_pn), axis=-1)


@dataclass(frozen=True)
class NavState(_NavGeometry):
    """Navigation state at one instant.

    Attributes
    ----------
    t : float
        Time [s].
    r_e : ndarray, shape (3,)
        ECEF position [m].
    v_e : ndarray, shape (3,)
        Velocity relative to the Earth, ECEF coordinates [m/s].
    C_pe : ndarray, shape (3, 3)
        Attitude: rotation from platform (body FRD) to e, ``v_e = C_pe @ v_p``.

    Raises
    ------
    ValueError
        Non-finite values; ``r_e`` closer than 6000 km to the Earth's centre (the
        centre, positions in km); ``|v_e|`` above 1e4 m/s (beyond any vehicle
        relative to the Earth: km/h or mm/s?); ``C_pe`` not a rotation
        (``|C C^T - I| > 1e-6``) or a reflection (det -1).
    """

    t: float
    r_e: NDArray[np.float64]
    v_e: NDArray[np.float64]
    C_pe: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", scalar(self.t, "t"))
        object.__setattr__(self, "r_e", ecef_position(self.r_e, "r_e", (3,)))
        v = as_array(self.v_e, "v_e", (3,))
        norm_at_most(v, "v_e", V_MAX_MPS, "m/s", "a velocity relative to the Earth: km/h or "
                     "mm/s passed?")
        object.__setattr__(self, "v_e", v)
        object.__setattr__(self, "C_pe", rotation_matrix(self.C_pe, "C_pe"))

    @classmethod
    def unchecked(cls, t: float, r_e: NDArray, v_e: NDArray, C_pe: NDArray) -> NavState:
        """Construct without validation (internal use on values already checked)."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "t", t)
        object.__setattr__(obj, "r_e", r_e)
        object.__setattr__(obj, "v_e", v_e)
        object.__setattr__(obj, "C_pe", C_pe)
        return obj

    @classmethod
    def from_geodetic(
        cls,
        t: float,
        lat: float,
        lon: float,
        h: float,
        v_n: ArrayLike = (0.0, 0.0, 0.0),
        roll: float = 0.0,
        pitch: float = 0.0,
        yaw: float = 0.0,
    ) -> NavState:
        """State from latitude, longitude [rad], height [m], NED velocity, roll/pitch/yaw [rad].

        The angles are radians: ``lat`` within +-pi/2, ``lon``, ``roll``, ``pitch``
        and ``yaw`` within +-2 pi (beyond that they were degrees: ``ValueError``).

        Examples
        --------
        >>> s = NavState.from_geodetic(0.0, np.radians(45.0), 0.0, 100.0, yaw=np.radians(90))
        >>> bool(np.allclose(np.degrees(s.euler), [0.0, 0.0, 90.0], rtol=0.0, atol=1e-9))
        True
        """
        Cne = earth.C_ne(lat, lon)
        r = earth.geodetic_to_ecef(lat, lon, h)
        v = Cne @ as_array(v_n, "v_n", (3,))
        angles = (angle(roll, "roll"), angle(pitch, "pitch"), angle(yaw, "yaw"))
        return cls(t, r, v, Cne @ euler_to_dcm(*angles))


@dataclass(frozen=True)
class NavSeries(_NavGeometry):
    """A sequence of navigation states (the batch API's result).

    Attributes
    ----------
    t : ndarray, shape (n,)
    r_e, v_e : ndarray, shape (n, 3)
    C_pe : ndarray, shape (n, 3, 3)
    """

    t: NDArray[np.float64]
    r_e: NDArray[np.float64]
    v_e: NDArray[np.float64]
    C_pe: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.t)

    @overload
    def __getitem__(self, k: int | np.integer) -> NavState: ...

    @overload
    def __getitem__(self, k: slice | ArrayLike) -> NavSeries: ...

    def __getitem__(self, k: Any) -> NavState | NavSeries:
        """One sample (an int: a :class:`NavState`), or the samples of a slice, an
        index array or a boolean mask (a :class:`NavSeries`)."""
        if isinstance(k, (int, np.integer)) and not isinstance(k, bool):
            return NavState.unchecked(float(self.t[k]), self.r_e[k], self.v_e[k], self.C_pe[k])
        rows = row_index(k, len(self.t), "k")
        return NavSeries(self.t[rows], self.r_e[rows], self.v_e[rows], self.C_pe[rows])

    def between(self, t0_s: float, t1_s: float) -> NavSeries:
        """The samples with ``t0_s <= t <= t1_s`` [s] (both ends included, as pandas' ``loc``)."""
        a, b = time_span(t0_s, t1_s)
        return self[(self.t >= a) & (self.t <= b)]

    def to_frame(self, *, ecef: bool = False) -> Any:
        """The series as a :class:`pandas.DataFrame`, one row a sample.

        Index ``t_s`` [s]; columns :data:`NAV_COLUMNS` (WGS84 latitude and
        longitude [deg], ellipsoidal height [m], NED velocity [m/s], roll, pitch,
        yaw of the body relative to NED [deg], ZYX), with ``ecef=True`` also the
        ECEF position and velocity (``x_e_m ... vz_e_mps``). pandas is imported
        only here.
        """
        pd = import_pandas()
        index = pd.Index(np.asarray(self.t, dtype=float), name="t_s")
        return pd.DataFrame(nav_columns(self, ecef=ecef), index=index)

    @property
    def final(self) -> NavState:
        return self[len(self.t) - 1]


#: Columns of :meth:`NavSeries.to_frame` (the index is ``t_s``), the same names and units
#: as :meth:`insgnss.results.FilterResult.save_csv` and the GNSS solution CSV
#: (:mod:`insgnss.io.solution_csv`).
NAV_COLUMNS: tuple[str, ...] = ("lat_deg", "lon_deg", "h_m", "vn_mps", "ve_mps", "vd_mps",
                                "roll_deg", "pitch_deg", "yaw_deg")
_ECEF_COLUMNS = ("x_e_m", "y_e_m", "z_e_m", "vx_e_mps", "vy_e_mps", "vz_e_mps")


def nav_columns(nav: NavSeries, prefix: str = "", *, ecef: bool = False) -> dict[str, Any]:
    """The table columns of a series (:data:`NAV_COLUMNS`, optionally ECEF), names prefixed."""
    g = nav.geodetic
    v_n = nav.v_n
    eul = np.degrees(nav.euler)
    cols: dict[str, Any] = {
        "lat_deg": np.degrees(g.lat), "lon_deg": np.degrees(g.lon), "h_m": g.h,
        "vn_mps": v_n[:, 0], "ve_mps": v_n[:, 1], "vd_mps": v_n[:, 2],
        "roll_deg": eul[:, 0], "pitch_deg": eul[:, 1], "yaw_deg": eul[:, 2],
    }
    if ecef:
        for i, name in enumerate(_ECEF_COLUMNS[:3]):
            cols[name] = nav.r_e[:, i]
        for i, name in enumerate(_ECEF_COLUMNS[3:]):
            cols[name] = nav.v_e[:, i]
    return {prefix + k: v for k, v in cols.items()}


# --- plausibility of IMU data ------------------------------------------------------------
_G0 = 9.80665  # standard gravity [m/s^2], the unit of the thresholds below
#: Largest plausible specific force [m/s^2]: 100 g, beyond any navigation accelerometer.
MAX_SPECIFIC_FORCE_MPS2 = 100.0 * _G0
#: Range of the mean specific force over the first seconds [m/s^2]: 0.2 g to 5 g. At
#: rest it is g (9.8 m/s^2); data in g give 1, rates passed as increments 1/dt times it.
REST_FORCE_RANGE_MPS2 = (0.2 * _G0, 5.0 * _G0)
#: Length of the stretch at the start whose mean specific force is tested [s].
UNIT_CHECK_WINDOW_S = 2.0
#: shortest span of data the mean-specific-force check (b) is applied to [s]: a
#: single sample of a stream may be a shock or a dip, a mean over 0.5 s is not
UNIT_CHECK_MIN_SPAN_S = 0.5
#: Default largest angular rate [rad/s]: 30 rad/s = 1720 deg/s, beyond nearly every
#: navigation gyro's range; deg/s passed as rad/s exceed it at 30 deg/s.
MAX_RATE_RADPS = 30.0
#: Default gap limit: an interval longer than the larger of ``MIN_GAP_S`` and
#: ``GAP_MEDIANS`` median intervals is a gap in the data, not an interval.
MIN_GAP_S = 1.0
GAP_MEDIANS = 50.0


def gap_limit(dt: NDArray, max_gap_s: float | None = None) -> float:
    """The longest interval [s] taken as data, not as a gap.

    ``max_gap_s`` if given, else the larger of :data:`MIN_GAP_S` (1 s) and
    :data:`GAP_MEDIANS` (50) times the median of the intervals ``dt`` [s].

    Examples
    --------
    >>> gap_limit(np.full(10, 0.01)), gap_limit(np.full(10, 0.1)), gap_limit([0.01], 0.5)
    (1.0, 5.0, 0.5)
    """
    if max_gap_s is not None:
        return float(max_gap_s)
    return max(MIN_GAP_S, GAP_MEDIANS * float(np.median(dt)))


def increments_from_rates(
    t: ArrayLike,
    omega_ip_p: ArrayLike,
    f_p: ArrayLike,
    *,
    check_units: bool = True,
    max_rate_radps: float = MAX_RATE_RADPS,
    max_gap_s: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Convert rate samples to increments by the trapezoidal rule.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], strictly increasing.
    omega_ip_p : array_like, shape (n, 3)
        Angular rate [rad/s].
    f_p : array_like, shape (n, 3)
        Specific force [m/s^2].
    check_units, max_rate_radps, max_gap_s
        The plausibility checks of :func:`check_increments`, on the rates: the
        mean ``|f_p|`` over the first 2 s in [0.2 g, 5 g] (when not exactly zero),
        no ``|f_p|`` above 100 g, ``|omega_ip_p|`` at most ``max_rate_radps``,
        no interval longer than ``max_gap_s``.

    Returns
    -------
    t_end : ndarray, shape (n - 1,)
        End time of each interval (``t[1:]``).
    dtheta_p, dv_p : ndarray, shape (n - 1, 3)
        ``(omega[k-1] + omega[k]) / 2 * dt`` and likewise for ``f``.

    Raises
    ------
    ValueError
        Bad shapes, non-finite values, times not increasing, and the checks above
        (``f_p`` in g or increments passed as rates, ``omega_ip_p`` in deg/s, a gap
        in ``t``), each naming the argument.
    """
    t = increasing_times(t, "t")
    w = as_array(omega_ip_p, "omega_ip_p", (len(t), 3))
    f = as_array(f_p, "f_p", (len(t), 3))
    check_rates(t, w, f, check_units=check_units, max_rate_radps=max_rate_radps,
                max_gap_s=max_gap_s)
    dt = np.diff(t)[:, None]
    return t[1:], 0.5 * (w[1:] + w[:-1]) * dt, 0.5 * (f[1:] + f[:-1]) * dt


def check_rates(
    t: NDArray,
    omega: NDArray,
    f: NDArray,
    *,
    names: tuple[str, str, str] = ("t", "omega_ip_p", "f_p"),
    check_units: bool = True,
    max_rate_radps: float = MAX_RATE_RADPS,
    max_gap_s: float | None = None,
) -> None:
    """The checks of :func:`check_increments` in their rates form.

    On samples of the angular rate [rad/s] and specific force [m/s^2] at
    strictly increasing times ``t`` (n,) (validated by the caller): no ``|f|``
    above 100 g, no gap between samples beyond the gap limit, the mean ``|f|``
    over the first 2 s in [0.2 g, 5 g] (unless exactly 0), no ``|omega|`` above
    ``max_rate_radps``; each error names the argument from ``names``.
    """
    if len(t) > 1:
        _check_plausible(
            t, np.diff(t), _norms(omega), _norms(f), names, rates=True,
            max_rate_radps=max_rate_radps, max_gap_s=max_gap_s, check_units=check_units,
        )


def _norms(x: NDArray) -> NDArray[np.float64]:
    """Row norms of an (n, 3) array, without overflow for rows near 1e300."""
    out = np.sqrt(np.einsum("ij,ij->i", x, x))
    big = np.flatnonzero(~np.isfinite(out))
    for k in big:
        out[k] = math.hypot(*x[k])
    return out


def _first_above(x: NDArray, limit: float) -> int | None:
    """Index of the first element above ``limit``, or None."""
    above = x > limit
    return int(np.argmax(above)) if above.any() else None


def _at(names: tuple[str, str, str], t: NDArray, k: int) -> str:
    return f"at {names[0]}[{k}] = {t[k]:.12g} s"


def _check_plausible(
    t: NDArray,
    dt: NDArray,
    w: NDArray,
    f: NDArray,
    names: tuple[str, str, str],
    *,
    rates: bool,
    max_rate_radps: float,
    max_gap_s: float | None,
    check_units: bool,
    t_prev: float | None = None,
) -> None:
    """The checks of :func:`check_increments` on per-sample magnitudes.

    ``w``, ``f``: the angular rate and specific force of each sample [rad/s], [m/s^2]
    (``|dtheta|/dt``, ``|dv|/dt`` for increments, ``|omega|``, ``|f|`` for rates);
    ``dt`` the intervals, ``dt[k]`` ending at ``t[k]`` (increments) or at
    ``t[k + 1]`` (rates).
    """
    n_t, n_w, n_f = names
    what_f = f"specific force |{n_f}|" if rates else f"specific force |{n_f}|/dt"
    what_w = f"angular rate |{n_w}|" if rates else f"angular rate |{n_w}|/dt"
    verb = "to hold" if rates else "to imply"
    # (a) one absurd sample: no override, no instrument measures it
    k = _first_above(f, MAX_SPECIFIC_FORCE_MPS2)
    if k is not None:
        cause = "a corrupt sample?" if rates else "rates passed as increments, or a corrupt sample?"
        raise ValueError(
            f"Expected `{n_f}` {verb} a {what_f} of at most 100 g "
            f"({MAX_SPECIFIC_FORCE_MPS2:.4g} m/s^2), got {f[k]:.4g} m/s^2 {_at(names, t, k)} "
            f"({cause} Beyond the range of any navigation accelerometer: repair or drop "
            "the sample)"
        )
    # (d) gaps in the time stamps
    limit = gap_limit(dt, max_gap_s)
    k = _first_above(dt, limit)
    if k is not None:
        if rates:
            t0, span = t[k], f"{n_t}[{k}] to {n_t}[{k + 1}] = {t[k + 1]:.12g} s"
        elif k:
            t0, span = t[k - 1], f"{n_t}[{k - 1}] to {n_t}[{k}] = {t[k]:.12g} s"
        else:
            t0, span = float(t_prev or 0.0), f"the start to {n_t}[0] = {t[0]:.12g} s"
        rule = " (default: the larger of 1 s and 50 median intervals)" if max_gap_s is None else ""
        raise ValueError(
            f"Expected `{n_t}` without gaps longer than max_gap_s = {limit:.4g} s{rule}, got "
            f"a gap of {dt[k]:.4g} s at t = {t0:.12g} s ({span}), which would be integrated "
            "as one interval: split the data, pass max_gap_s, or let a filter run coast "
            "over it (run(..., imu_gaps='bridge'))"
        )
    if not check_units:
        return
    # (b) the mean specific force over the first seconds: about g, unless exactly zero
    t_first = t[0] if rates or t_prev is None else t_prev
    m = max(1, int(np.searchsorted(t, t_first + UNIT_CHECK_WINDOW_S, side="right")))
    m = min(m, len(f))
    mean = float(np.mean(f[:m]))
    seconds = float(t[m - 1] - t_first)
    if seconds >= UNIT_CHECK_MIN_SPAN_S:
        check_mean_specific_force(mean, seconds, n_f, rates=rates)
    # (c) the angular rate
    k = _first_above(w, max_rate_radps)
    if k is not None:
        cause = (
            "degrees per second passed as rad/s?" if rates
            else "degrees, or rates passed as increments?"
        )
        raise ValueError(
            f"Expected `{n_w}` {verb} an {what_w} of at most max_rate_radps = "
            f"{max_rate_radps:.4g} rad/s, got {w[k]:.4g} rad/s {_at(names, t, k)}: {cause} "
            "For a faster rotation pass max_rate_radps (or check_units=False)"
        )


def check_mean_specific_force(mean_mps2: float, seconds: float, name: str, *,
                              rates: bool = False) -> None:
    """Raise ``ValueError`` when a mean specific force is not that of a vehicle.

    The one home of check (b) of :func:`check_increments` (also used by
    :meth:`insgnss.ekf.ErrorStateEKF.predict` on a stream's first seconds).

    Parameters
    ----------
    mean_mps2 : float
        Mean ``|f|`` [m/s^2] over the first ``seconds`` of the data; 0 passes
        (free fall, the zero data of unit tests).
    seconds : float
        The span it was averaged over [s] (for the message).
    name : str
        The argument the user passed (``dv_p``, ``f_p``, ...).
    rates : bool
        The data are rates (``f``), not increments (``dv``).

    Examples
    --------
    >>> check_mean_specific_force(9.81, 2.0, "dv_p")  # at rest: passes
    >>> check_mean_specific_force(1.0, 2.0, "dv_p")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: Expected `dv_p` in m/s ... is 1 m/s^2, outside [1.961, 49.03] m/s^2 ...
    """
    lo, hi = REST_FORCE_RANGE_MPS2
    if mean_mps2 == 0.0 or lo <= mean_mps2 <= hi:
        return
    what = f"specific force |{name}|" if rates else f"specific force |{name}|/dt"
    cause = (
        "accelerations in g, or increments passed as rates?" if rates
        else "velocity increments in g, or rates passed as increments?"
    )
    raise ValueError(
        f"Expected `{name}` in {'m/s^2' if rates else 'm/s (increments over each interval)'}: "
        f"the mean {what} over the first {seconds:.4g} s is {mean_mps2:.4g} m/s^2, outside "
        f"[{lo:.4g}, {hi:.4g}] m/s^2 (0.2 g to 5 g; the specific force at rest is about "
        f"9.8 m/s^2): {cause} For exotic data (free fall, a centrifuge) pass "
        "check_units=False"
    )


def check_increments(
    t_prev: float,
    t: NDArray,
    dtheta_p: NDArray,
    dv_p: NDArray,
    *,
    names: tuple[str, str, str] = ("t", "dtheta_p", "dv_p"),
    max_rate_radps: float = MAX_RATE_RADPS,
    max_gap_s: float | None = None,
    check_units: bool = True,
) -> None:
    """Raise ``ValueError`` for IMU increments that cannot be what they claim to be.

    Catches data that pass every shape check: increments in degrees, velocity
    increments in g, rates passed as increments, a corrupt sample, a gap in the
    time stamps. The error names the argument (from ``names``), says what was
    expected and what came, and how to override the check.

    Parameters
    ----------
    t_prev : float
        Start time of the first interval [s] (the state's time).
    t : ndarray, shape (n,)
        End time of each interval [s], strictly increasing, ``t[0] > t_prev``.
    dtheta_p, dv_p : ndarray, shape (n, 3)
        Angle [rad] and velocity [m/s] increments, finite (validated by the caller).
    names : (str, str, str)
        The names of ``t``, ``dtheta_p``, ``dv_p`` as the caller's user passed them.
    max_rate_radps : float
        Largest plausible ``|dtheta|/dt`` [rad/s] (default 30 rad/s, 1720 deg/s).
    max_gap_s : float or None
        Longest plausible interval [s]; None: the larger of 1 s and 50 times the
        median interval (for a single interval, only an explicit value applies).
    check_units : bool
        False skips the unit checks (b) and (c) below, for exotic data.

    Raises
    ------
    ValueError
        In this order:

        (a) any ``|dv|/dt`` above 100 g (981 m/s^2): a corrupt sample, or rates
            passed as increments (no override);
        (d) an interval longer than ``max_gap_s`` (names ``t``);
        (b) the mean ``|dv|/dt`` over the first 2 s outside [0.2 g, 5 g] =
            [1.961, 49.03] m/s^2, when the data cover at least 0.5 s
            (:data:`UNIT_CHECK_MIN_SPAN_S`: one sample of a stream may be a shock;
            :class:`insgnss.ekf.ErrorStateEKF` checks a stream over its first
            seconds instead) and unless the mean is exactly zero (free
            fall, the legal zero data of unit tests): velocity increments in g
            (mean 1), or rates passed as increments (mean g/dt);
        (c) any ``|dtheta|/dt`` above ``max_rate_radps``: degrees, or rates passed
            as increments.

    Examples
    --------
    >>> t = 0.01 * np.arange(1, 101)
    >>> dv = np.tile([0.0, 0.0, -9.81 * 0.01], (100, 1))
    >>> check_increments(0.0, t, np.zeros((100, 3)), dv)  # at rest: passes
    >>> import textwrap
    >>> try:  # velocity increments in g
    ...     check_increments(0.0, t, np.zeros((100, 3)), dv / 9.81)
    ... except ValueError as e:
    ...     print(textwrap.fill(str(e), 88))
    Expected `dv_p` in m/s (increments over each interval): the mean specific force
    |dv_p|/dt over the first 1 s is 1 m/s^2, outside [1.961, 49.03] m/s^2 (0.2 g to 5 g; the
    specific force at rest is about 9.8 m/s^2): velocity increments in g, or rates passed as
    increments? For exotic data (free fall, a centrifuge) pass check_units=False
    """
    n = len(t)
    if n == 0:
        return
    if not max_rate_radps > 0.0:
        positive(max_rate_radps, "max_rate_radps")
    if max_gap_s is not None and not max_gap_s > 0.0:
        positive(max_gap_s, "max_gap_s")
    if n == 1:  # the step API: scalar arithmetic, the array path only to raise
        dt1 = float(t[0]) - float(t_prev)
        if dt1 > 0.0 and (max_gap_s is None or dt1 <= max_gap_s):
            a0, a1, a2 = float(dv_p[0, 0]), float(dv_p[0, 1]), float(dv_p[0, 2])
            f1 = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2) / dt1
            lo, hi = REST_FORCE_RANGE_MPS2
            if f1 <= MAX_SPECIFIC_FORCE_MPS2 and (
                not check_units or f1 == 0.0 or lo <= f1 <= hi or dt1 < UNIT_CHECK_MIN_SPAN_S
            ):
                b0, b1, b2 = float(dtheta_p[0, 0]), float(dtheta_p[0, 1]), float(dtheta_p[0, 2])
                w1 = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2) / dt1
                if not check_units or w1 <= max_rate_radps:
                    return
    dt = np.empty(n)
    dt[0] = t[0] - t_prev
    np.subtract(t[1:], t[:-1], out=dt[1:])
    if not dt[0] > 0.0:
        raise ValueError(
            f"Expected `{names[0]}[0]` > {num(t_prev)} (the start of the first interval), "
            f"got {num(t[0])}"
        )
    _check_plausible(
        t, dt, _norms(dtheta_p) / dt, _norms(dv_p) / dt, names, rates=False,
        max_rate_radps=max_rate_radps, max_gap_s=max_gap_s, check_units=check_units,
        t_prev=float(t_prev),
    )


def _corrected(
    dtheta: NDArray, dv: NDArray, dtheta_prev: NDArray, dv_prev: NDArray
) -> tuple[NDArray, NDArray]:
    """Coning-corrected rotation vector and rotation/sculling-corrected dv, (3, ...)."""
    if dtheta.ndim == 1 or dtheta.shape[1] < _PASS:  # one interval, or a short series
        phi = dtheta + cross(dtheta_prev, dtheta) / 12.0
        th_x_dv = cross(dtheta, dv)
        dvc = (
            dv
            + 0.5 * th_x_dv
            + cross(dtheta, th_x_dv) / 6.0
            + (cross(dtheta_prev, dv) + cross(dv_prev, dtheta)) / 12.0
        )
        return phi, dvc
    # a series: the same sums, accumulated in place (no temporaries of the series' size
    # but one row)
    row = np.empty(dtheta.shape[1:])
    row2 = np.empty(dtheta.shape[1:])

    def add_cross(a: NDArray, b: NDArray, scale: float, out: NDArray) -> None:
        """out += scale (a x b), component by component."""
        for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            np.multiply(a[j], b[k], out=row)
            np.multiply(a[k], b[j], out=row2)
            np.subtract(row, row2, out=row)
            np.multiply(row, scale, out=row)
            out[i] += row

    phi = dtheta.copy()
    add_cross(dtheta_prev, dtheta, 1.0 / 12.0, phi)
    th_x_dv = cross(dtheta, dv)
    dvc = dv.copy()
    add_cross(dtheta, th_x_dv, 1.0 / 6.0, dvc)
    add_cross(dtheta_prev, dv, 1.0 / 12.0, dvc)
    add_cross(dv_prev, dtheta, 1.0 / 12.0, dvc)
    th_x_dv *= 0.5
    dvc += th_x_dv
    return phi, dvc


def coning_sculling(
    dtheta: NDArray, dv: NDArray, dtheta_prev: NDArray, dv_prev: NDArray
) -> tuple[NDArray, NDArray]:
    """The two-sample coning and sculling corrections of one or more intervals.

    ``phi = dtheta + dtheta_prev x dtheta / 12`` and
    ``dv' = dv + dtheta x dv / 2 + dtheta x (dtheta x dv) / 6
    + (dtheta_prev x dv + dv_prev x dtheta) / 12`` (module docstring); arrays
    component-first, (3, ...). The one home of these formulas, shared with the
    local-level mechanisation :mod:`insgnss.strapdown_n`. Not validated.

    Examples
    --------
    >>> phi, dvc = coning_sculling(np.zeros(3), np.ones(3), np.zeros(3), np.zeros(3))
    >>> phi, dvc
    (array([0., 0., 0.]), array([1., 1., 1.]))
    """
    return _corrected(dtheta, dv, dtheta_prev, dv_prev)


def _gravity_i(gravitation: GravityFn | None, r_i: NDArray, C_ei: FrameRotationZ) -> NDArray:
    """Gravitation at i-frame positions ``r_i`` (3, m), with e = ``C_ei`` i; (3, m).

    ``gravitation=None`` is the normal field, which is symmetric about the z axis,
    so that ``R_3^T g(R_3 r) = g(r)`` and no rotation is needed.
    """
    if gravitation is None:
        return np.array(earth.gravitation_xyz(r_i[0], r_i[1], r_i[2]))
    g_e = np.asarray(gravitation(C_ei.apply(r_i.T, axis=-1)), dtype=float)
    return C_ei.inverse().apply(g_e.T)


#: Samples per pass of the closing conversions of :func:`integrate_unchecked`: the
#: temporaries of a pass stay in the CPU caches
_PASS = 8192


def _quat_of_dcm(C: NDArray) -> NDArray:
    """The unit quaternion ``[x, y, z, w]`` of a rotation matrix (3, 3), Shepperd's
    method (the largest of the four squared components first); unchecked."""
    (a, b, c), (d, e, f), (g, h, i) = C.tolist()
    tr = a + e + i
    k = max(tr, a, e, i)
    if k == tr:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = [(h - f) / (4 * w), (c - g) / (4 * w), (d - b) / (4 * w), w]
    elif k == a:
        x = 0.5 * math.sqrt(1.0 + a - e - i)
        q = [x, (b + d) / (4 * x), (c + g) / (4 * x), (h - f) / (4 * x)]
    elif k == e:
        y = 0.5 * math.sqrt(1.0 - a + e - i)
        q = [(b + d) / (4 * y), y, (f + h) / (4 * y), (c - g) / (4 * y)]
    else:
        z = 0.5 * math.sqrt(1.0 - a - e + i)
        q = [(c + g) / (4 * z), (f + h) / (4 * z), z, (d - b) / (4 * z)]
    out = np.array(q)
    out /= math.sqrt(float(out @ out))
    return out


def quat_of_dcm(C: NDArray) -> NDArray[np.float64]:
    """The unit quaternion ``[x, y, z, w]`` of a rotation matrix (3, 3), unchecked.

    Shepperd's method, the home of the batch strapdowns' first attitude (this one's
    and :mod:`insgnss.strapdown_n`'s); :func:`insgnss.attitude.dcm_to_quat` is the
    checked, stacked one.

    Examples
    --------
    >>> quat_of_dcm(np.eye(3))
    array([0., 0., 0., 1.])
    """
    return _quat_of_dcm(C)


def turned_dcm(q: NDArray, C_ei: FrameRotationZ) -> NDArray[np.float64]:
    """``R_3(theta_k) C(q_k)`` (n, 3, 3) of unit quaternions ``q`` (4, n, scalar last),
    in closed form, unchecked: the batch strapdowns' attitudes in e.

    Examples
    --------
    >>> q = np.array([[0.0], [0.0], [0.0], [1.0]])
    >>> turned_dcm(q, FrameRotationZ(np.array([0.0])))[0]
    array([[1., 0., 0.],
           [0., 1., 0.],
           [0., 0., 1.]])
    """
    out = np.empty((q.shape[1], 3, 3))
    _turned_dcm(q, C_ei.cos, C_ei.sin, out)
    return out


def _turned(C_ei: FrameRotationZ, x_i: NDArray) -> NDArray:
    """``C_ei x_i`` of a component-first series (3, n), as an (n, 3) series."""
    c, s = C_ei.cos, C_ei.sin
    out = np.empty((x_i.shape[1], 3))
    np.multiply(c, x_i[0], out=out[:, 0])
    out[:, 0] += s * x_i[1]
    np.multiply(c, x_i[1], out=out[:, 1])
    out[:, 1] -= s * x_i[0]
    out[:, 2] = x_i[2]
    return out


def _turned_dcm(q: NDArray, cos: NDArray, sin: NDArray, out: NDArray) -> None:
    """``out[k] = R_3(theta_k) C(q_k)``: the rotation matrices (n, 3, 3) of unit
    quaternions ``q`` (4, n, scalar last) turned by the frame rotations of
    ``cos``, ``sin`` (n,) (:class:`insgnss.attitude.FrameRotationZ`), in closed form,
    in passes of :data:`_PASS` samples."""
    n = q.shape[1]
    C = np.empty((9, min(n, _PASS)))  # C(q), row-major elements
    tmp = np.empty(C.shape[1])
    sq = np.empty((3, C.shape[1]))
    for a in range(0, n, _PASS):
        b = min(n, a + _PASS)
        k = b - a
        x, y, z, w = q[0, a:b], q[1, a:b], q[2, a:b], q[3, a:b]
        c, s = cos[a:b], sin[a:b]
        Ck, t, qq = C[:, :k], tmp[:k], sq[:, :k]
        np.multiply(x, x, out=qq[0])
        np.multiply(y, y, out=qq[1])
        np.multiply(z, z, out=qq[2])
        for d, (i, j) in ((0, (1, 2)), (4, (0, 2)), (8, (0, 1))):
            np.add(qq[i], qq[j], out=Ck[d])
            Ck[d] *= -2.0
            Ck[d] += 1.0
        # (1, 3) = 2 (xy -+ zw), (6, 2) = 2 (xz -+ yw), (5, 7) = 2 (yz -+ xw)
        for minus, plus, u, v, p, r in ((1, 3, x, y, z, w), (6, 2, x, z, y, w),
                                        (5, 7, y, z, x, w)):
            np.multiply(u, v, out=Ck[minus])
            np.multiply(p, r, out=t)
            np.add(Ck[minus], t, out=Ck[plus])
            Ck[minus] -= t
            Ck[minus] *= 2.0
            Ck[plus] *= 2.0
        # turned: rows 0 and 1 of R_3(theta) C; written element-major into (k, 3, 3)
        flat = out[a:b].reshape(k, 9).T
        for j in range(3):
            np.multiply(c, Ck[j], out=flat[j])
            np.multiply(s, Ck[3 + j], out=t)
            flat[j] += t
            np.multiply(c, Ck[3 + j], out=flat[3 + j])
            np.multiply(s, Ck[j], out=t)
            flat[3 + j] -= t
            flat[6 + j] = Ck[6 + j]


def resolve_gravitation(gravitation: GravityFn | None) -> GravityFn | None:
    """``None`` for the normal field (the fast symmetric path), else the model itself."""
    return None if gravitation is None or gravitation is earth.gravitation_e else gravitation


def _check_state_and_field(state: object, gravitation: object) -> None:
    if not isinstance(state, NavState):
        raise TypeError(f"Expected `state` to be a NavState, got {type(state).__name__}")
    if gravitation is not None and not callable(gravitation):
        raise TypeError(
            "Expected `gravitation` to be None (the normal field) or a function "
            f"g(r_e (n, 3)) -> (n, 3) [m/s^2], got {type(gravitation).__name__} {gravitation!r}"
        )


def step(
    state: NavState,
    t_next: float,
    dtheta_p: ArrayLike,
    dv_p: ArrayLike,
    dtheta_prev_p: ArrayLike | None = None,
    dv_prev_p: ArrayLike | None = None,
    gravitation: GravityFn | None = None,
    *,
    check_units: bool = True,
    max_rate_radps: float = MAX_RATE_RADPS,
    max_gap_s: float | None = None,
) -> NavState:
    """Advance the navigation state over one IMU interval.

    Parameters
    ----------
    state : NavState
        State at the start of the interval.
    t_next : float
        End time of the interval [s], ``> state.t``.
    dtheta_p, dv_p : array_like, shape (3,)
        Angle [rad] and velocity [m/s] increments over the interval, platform axes.
    dtheta_prev_p, dv_prev_p : array_like, shape (3,), optional
        The previous interval's increments, for the coning and sculling
        corrections (zero if not given, e.g. at the first sample).
    gravitation : callable, optional
        ``g(r_e (n,3)) -> (n,3)`` gravitation [m/s^2] without centrifugal;
        default the normal field :func:`insgnss.earth.gravitation_e`.
    check_units, max_rate_radps, max_gap_s
        The plausibility checks of :func:`check_increments` on this one interval:
        ``|dv_p|/dt`` in [0.2 g, 5 g] or exactly zero, at most 100 g,
        ``|dtheta_p|/dt`` at most ``max_rate_radps``, ``dt`` at most ``max_gap_s``
        (only when given).

    Returns
    -------
    NavState
        State at ``t_next``.

    Raises
    ------
    ValueError
        ``t_next <= state.t``, bad shapes or non-finite increments, and the checks
        above (velocity increments in g, angle increments in degrees), each naming
        the argument.
    TypeError
        ``state`` not a NavState, ``gravitation`` not callable.

    Examples
    --------
    >>> s0 = NavState.from_geodetic(0.0, 0.5, 0.1, 0.0)
    >>> s1 = step(s0, 0.01, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    >>> round(float(s1.t), 3)
    0.01
    """
    _check_state_and_field(state, gravitation)
    t_next = scalar(t_next, "t_next")
    dt = t_next - state.t
    if not dt > 0:
        raise ValueError(f"Expected `t_next` > state.t = {num(state.t)}, got {num(t_next)}")
    dth = as_array(dtheta_p, "dtheta_p", (3,))
    dv = as_array(dv_p, "dv_p", (3,))
    check_increments(
        state.t, np.array([t_next]), dth[None], dv[None], names=("t_next", "dtheta_p", "dv_p"),
        max_rate_radps=max_rate_radps, max_gap_s=max_gap_s, check_units=check_units,
    )
    dthp = _ZERO3 if dtheta_prev_p is None else as_array(dtheta_prev_p, "dtheta_prev_p", (3,))
    dvp = _ZERO3 if dv_prev_p is None else as_array(dv_prev_p, "dv_prev_p", (3,))
    grav = resolve_gravitation(gravitation)
    phi, dvc = _corrected(dth, dv, dthp, dvp)
    r_i = state.r_e
    v_i = state.v_e + cross(_W_E, state.r_e)
    dv_i = state.C_pe @ dvc
    # implicit midpoint r_mid = r + v dt/2 + (dv_i + g(r_mid) dt) dt/8: two fixed-point
    # passes leave an error ~ Gamma^2 dt^4 |r_mid| / 64, below 1e-20 m/s^2
    r_mid0 = r_i + v_i * (0.5 * dt) + dv_i * (dt / 8.0)
    # the normal field is symmetric about z: any rotation serves it, the identity is free
    C_ei_mid = _NO_TURN if grav is None else FrameRotationZ(0.5 * _W * dt)
    g_i = _gravity_i(grav, r_mid0[:, None], C_ei_mid)[:, 0]
    g_i = _gravity_i(grav, (r_mid0 + g_i * (dt * dt / 8.0))[:, None], C_ei_mid)[:, 0]
    v_i1 = v_i + dv_i + g_i * dt
    r_i1 = r_i + 0.5 * (v_i + v_i1) * dt
    C_ei = FrameRotationZ(_W * dt).as_matrix()
    return NavState.unchecked(
        t_next,
        C_ei @ r_i1,
        C_ei @ (v_i1 - cross(_W_E, r_i1)),
        C_ei @ (state.C_pe @ rodrigues(phi)),
    )


_GM_SAFE = 1.1 * earth.GM  # bound on |Gamma| r^3, J2 included with margin
_G_TOL = 1e-12  # m/s^2: gravitation fixed-point tolerance (1e-7 mGal; <1e-5 m in 1 h)
#: |c| <= sqrt(3) max_i |c_i| for c in R^3: the largest per-sample component of a
#: change of the gravitation, times this, bounds the norm of that change
_NORM_PER_MAX_COMPONENT = np.sqrt(3.0)


def _point_mass_gradient(r: NDArray) -> NDArray:
    rr = float(np.sqrt(r @ r))
    u = r / rr
    return earth.GM / rr**3 * (3.0 * np.outer(u, u) - np.eye(3))


def _kinematics(
    r0: NDArray, v0: NDArray, w: NDArray, half_dt: NDArray, dt_8: NDArray, V: NDArray,
    R: NDArray,
) -> NDArray:
    """The velocity and position recurrences of one block for the velocity increments
    ``w = dv_i + g dt`` (3, m): fills ``V``, ``R`` (3, m + 1; column 0 the start
    ``v0``, ``r0``) and returns the midpoints ``r_mid`` (3, m) of the intervals.

    ``v_k = v_{k-1} + w_k``, ``r_k = r_{k-1} + (v_{k-1} + v_k) dt_k / 2``,
    ``r_mid,k = r_{k-1} + v_{k-1} dt_k / 2 + w_k dt_k / 8``; the sums run on the
    displacements from ``r0``, which is added last (no rounding of 6e6 m per step).
    """
    V[:, 0] = 0.0
    np.cumsum(w, axis=1, out=V[:, 1:])
    V += v0[:, None]
    inc = np.add(V[:, :-1], V[:, 1:])
    inc *= half_dt
    R[:, 0] = 0.0
    np.cumsum(inc, axis=1, out=R[:, 1:])
    r_mid = np.multiply(V[:, :-1], half_dt, out=inc)
    r_mid += R[:, :-1]
    r_mid += w * dt_8
    r_mid += r0[:, None]
    R += r0[:, None]
    return r_mid


#: Intervals per node of the coarse grid of the gravitation fixed point
#: (:func:`_picard_block`): 10 samples, 0.05 s at 200 Hz
GRAVITY_NODE_SAMPLES = 10
#: Bound on the relative error of the coarse-grid Newton term of :func:`_picard_block`:
#: the gradient at the block's start instead of along the path (the point moves up to
#: 10 km in i over a block: 0.5 %) and the coarse double integral (measured below 2e-4)
_COARSE_REL_ERR = 1e-2
#: Fixed-point passes on the coarse grid (from the last block's gravitation held): the
#: error falls from ~1e-2 m/s^2 (the field turns 1.5e-3 rad in i over 20 s) to
#: ~1e-9 m/s^2 in two, below the interpolation to the midpoints (~5e-9 m/s^2)
_COARSE_PASSES = 2


class _Nodes:
    """The coarse grid of a block: boundaries every :data:`GRAVITY_NODE_SAMPLES`
    intervals, their times from the block start, and linear interpolation from the
    boundaries to the interval midpoints and ends."""

    __slots__ = ("b", "tb", "h", "tau_end", "_mid", "_end", "_n")

    def __init__(self, dt: NDArray) -> None:
        m = len(dt)
        M = GRAVITY_NODE_SAMPLES
        self.b = np.append(np.arange(0, m, M), m)  # boundary samples
        self.tau_end = np.cumsum(dt)
        self.tb = np.empty(len(self.b))
        self.tb[0] = 0.0
        self.tb[1:] = self.tau_end[self.b[1:] - 1]
        self.h = np.diff(self.tb)
        nn = len(self.h)
        # the weight of the later boundary of its node, for each interval's midpoint and
        # end, padded to whole nodes: (nodes, M)
        node = np.minimum(np.arange(nn * M) // M, nn - 1)
        tau = np.zeros(nn * M)
        tau[:m] = self.tau_end
        start = self.tb[node]
        self._end = ((tau - start) / self.h[node]).reshape(nn, M)
        tau[:m] -= 0.5 * dt
        self._mid = ((tau - start) / self.h[node]).reshape(nn, M)
        self._n = m

    def integrals(self, d: NDArray, dt: NDArray) -> tuple[NDArray, NDArray]:
        """Single and double integrals of ``d`` (3, m) at the boundaries (3, nodes + 1):
        ``d`` held at its mean over each node (its integral over a node is exact)."""
        dd = np.add.reduceat(d * dt, self.b[:-1], axis=1)
        nb = len(self.tb)
        v = np.zeros((3, nb))
        np.cumsum(dd, axis=1, out=v[:, 1:])
        inc = v[:, :-1] * self.h
        inc += dd * (0.5 * self.h)
        r = np.zeros((3, nb))
        np.cumsum(inc, axis=1, out=r[:, 1:])
        return v, r

    def to_fine(self, x_b: NDArray, at_end: bool = False) -> NDArray:
        """Boundary values (3, nodes + 1) interpolated linearly in time to the interval
        midpoints (or ends); (3, m)."""
        w = self._end if at_end else self._mid
        out = np.diff(x_b, axis=1)[:, :, None] * w
        out += x_b[:, :-1, None]
        return out.reshape(3, -1)[:, : self._n]


def _normal_value_and_gradient(r: NDArray) -> tuple[NDArray, NDArray]:
    """The normal gravitation (3,) [m/s^2] and its gradient (3, 3) [1/s^2] at one
    position ``r`` (3,): one complex-step evaluation of
    :func:`insgnss.earth.gravitation_xyz` (the gradient exact to float precision, as
    :func:`insgnss.earth.gravitation_gradient_e`, without its input checks)."""
    h = 1e-20 * earth.A
    rc = np.empty((3, 3), dtype=np.complex128)
    rc[:] = r[:, None]  # column j: r + i h e_j
    rc[[0, 1, 2], [0, 1, 2]] += 1j * h
    g = np.array(earth.gravitation_xyz(rc[0], rc[1], rc[2]))
    return g[:, 0].real.copy(), g.imag / h


def _normal_gradient(r: NDArray) -> NDArray:
    """The gradient (3, 3) of the normal gravitation at one position ``r`` (3,) [1/s^2]."""
    return _normal_value_and_gradient(r)[1]


#: Largest contraction bound ``kappa`` (:func:`_picard_block`) of a block integrated on
#: the fine grid alone (:func:`_short_block`): 1e-4, blocks up to 7.7 s
_SHORT_KAPPA = 1e-4


def _short_block(
    r0: NDArray, v0: NDArray, dv_i: NDArray, dt: NDArray, g_ref: NDArray, kappa: float
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray] | None:
    """:func:`_normal_block` for a short block (``kappa`` below :data:`_SHORT_KAPPA`),
    on the fine grid: a pass with the gravitation ``g_ref`` of the start, the field
    linearised about the middle midpoint of that pass, a pass with it, the fine
    gravitation there, and (if needed) the Newton step; then the final pass."""
    m = len(dt)
    V = np.empty((3, m + 1))
    R = np.empty((3, m + 1))
    half_dt = 0.5 * dt
    dt_8 = dt * dt / 8.0
    w = g_ref[:, None] * dt  # the gravitation at (or half an interval before) the start
    w += dv_i
    r_mid = _kinematics(r0, v0, w, half_dt, dt_8, V, R)
    p = r_mid[:, m // 2].copy()
    g_p, G = _normal_value_and_gradient(p)
    r_mid -= p[:, None]
    g = G @ r_mid
    g += g_p[:, None]
    w = g * dt
    w += dv_i
    r_mid = _kinematics(r0, v0, w, half_dt, dt_8, V, R)
    g_b = np.array(earth.gravitation_xyz(r_mid[0], r_mid[1], r_mid[2]))
    g -= g_b  # -d
    change = float(np.abs(g).max()) * _NORM_PER_MAX_COMPONENT
    if kappa * change <= _G_TOL:
        g = g_b
    else:  # the Newton step on the fine grid
        V2 = np.empty((3, m + 1))
        R2 = np.empty((3, m + 1))
        g *= dt
        c = G @ _kinematics(_ZERO3, _ZERO3, g, half_dt, dt_8, V2, R2)
        change = float(np.abs(c).max()) * _NORM_PER_MAX_COMPONENT
        if (kappa / (1.0 - kappa) + _COARSE_REL_ERR) * change > _G_TOL:
            return None
        g = g_b
        g -= c
    w = g * dt
    w += dv_i
    r_mid = _kinematics(r0, v0, w, half_dt, dt_8, V, R)
    return R[:, 1:], V[:, 1:], g[:, -1].copy(), r_mid[:, -1].copy(), g


def _normal_block(
    r0: NDArray, v0: NDArray, dv_i: NDArray, dt: NDArray, g_ref: NDArray
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray] | None:
    """The fixed point of :func:`_picard_block` for the normal field, on a coarse grid
    plus one fine pass; None if its error bound is not met.

    The normal field is symmetric about z, so in the batch's i frame it is the
    e-frame formula at i-frame positions, without a rotation. Returns r, v (3, m),
    the last midpoint gravitation and position, and the gravitation at the
    midpoints (3, m).
    """
    m = len(dt)
    nodes = _Nodes(dt)
    h = nodes.h
    # 1. the fixed point on the node boundaries: the kinematics with the node sums of
    # dv_i and the gravitation of the boundaries (trapezoid), from g_ref held
    dV0 = np.add.reduceat(dv_i, nodes.b[:-1], axis=1)
    Vb = np.empty((3, len(nodes.tb)))
    Rb = np.empty_like(Vb)
    gb = np.empty_like(Vb)
    gb[:] = g_ref[:, None]
    for _ in range(_COARSE_PASSES):
        dV = (gb[:, :-1] + gb[:, 1:]) * (0.5 * h)
        dV += dV0
        Vb[:, 0] = 0.0
        np.cumsum(dV, axis=1, out=Vb[:, 1:])
        Vb += v0[:, None]
        inc = Vb[:, :-1] * h
        inc += dV * (0.5 * h)
        Rb[:, 0] = 0.0
        np.cumsum(inc, axis=1, out=Rb[:, 1:])
        Rb += r0[:, None]
        gb = np.array(earth.gravitation_xyz(Rb[0], Rb[1], Rb[2]))
    g_a = nodes.to_fine(gb)
    # 2. one fine pass with the guess, and the fine gravitation at its midpoints
    V = np.empty((3, m + 1))
    R = np.empty((3, m + 1))
    w = g_a * dt
    w += dv_i
    r_mid = _kinematics(r0, v0, w, 0.5 * dt, dt * dt / 8.0, V, R)
    g = np.array(earth.gravitation_xyz(r_mid[0], r_mid[1], r_mid[2]))
    g_last, r_last = g[:, -1].copy(), r_mid[:, -1].copy()
    # 3. d = g - g_a; a converged fixed-point step, or a Newton step on the coarse grid
    d = g - g_a
    T = float(nodes.tau_end[-1])
    kappa = _GM_SAFE / float(r0 @ r0) ** 1.5 * T * T
    change = float(np.abs(d).max()) * _NORM_PER_MAX_COMPONENT
    if kappa * change > _G_TOL:
        _, ld = nodes.integrals(d, dt)
        c = _normal_gradient(r_mid[:, m // 2]) @ nodes.to_fine(ld)
        change = float(np.abs(c).max()) * _NORM_PER_MAX_COMPONENT
        if (kappa / (1.0 - kappa) + _COARSE_REL_ERR) * change > _G_TOL:
            return None
        g += c
        d += c
    # 4. the pass with g: the pass with g_a plus the integrals of the small, smooth
    # difference d on the coarse grid
    vd, rd = nodes.integrals(d, dt)
    V[:, 1:] += nodes.to_fine(vd, at_end=True)
    R[:, 1:] += nodes.to_fine(rd, at_end=True)
    return R[:, 1:], V[:, 1:], g_last, r_last, g


def _picard_block(
    gravitation: GravityFn | None,
    r0: NDArray,
    v0: NDArray,
    dv_i: NDArray,
    dt: NDArray,
    theta_mid: NDArray,
    g_ref: NDArray,
    r_ref: NDArray,
    theta_ref: float,
) -> tuple[NDArray, NDArray, NDArray, NDArray, int]:
    """Velocity and position recurrences of one block, a fixed point in the gravitation.

    Arrays are (3, m); ``theta_mid`` (m,) is the Earth rotation angle at the
    interval midpoints (e = ``R_3(theta)`` i). The recurrences (:func:`_kinematics`)
    are linear in the gravitation ``g``: the midpoints move by ``L dg`` (a double
    sum) when ``g`` changes by ``dg``. ``g_ref`` at ``r_ref`` (i-frame, angle
    ``theta_ref``) is the gravitation at the last midpoint of the previous block.

    For the normal field (:func:`_normal_block`) the fixed point is found on a
    coarse grid of :data:`GRAVITY_NODE_SAMPLES` intervals and one fine pass:

    1. the first guess ``g_a``: the field linearised about ``r_ref`` in e (where it
       does not move; in i the Earth rotation alone carries a point 7 km in 20 s),
       with the exact gradient there, at the node positions of the kinematics with
       ``g_ref`` turned with the Earth, interpolated to the midpoints (its error,
       some 1e-7 m/s^2, is what step 3 removes);
    2. one fine pass with ``g_a`` and ``g_b = gbar(r_mid(g_a))`` at every midpoint,
       ``d = g_b - g_a``;
    3. accepted as it is if ``kappa |d| < 1e-12 m/s^2`` (short blocks), where
       ``kappa = 1.1 GM / r^3 T^2`` bounds the contraction of ``g -> gbar(r_mid(g))``
       over a block of length T; else one Newton step ``g_c = g_b + Gamma L d``,
       ``Gamma`` the gradient at ``r_ref``, ``L d`` on the coarse grid (the step is
       about ``kappa |d|``, some 1e-11 m/s^2, and smooth), accepted if
       ``(kappa / (1 - kappa) + 0.01) |g_c - g_b| < 1e-12 m/s^2``: that bounds the
       remaining terms of the Neumann series ``sum (Gamma L)^k d`` and the relative
       error of the coarse term (:data:`_COARSE_REL_ERR`); the linearisation,
       ``GM/r^4 |L d|^2``, is far below;
    4. the velocities and positions of ``g`` are those of ``g_a`` plus the single
       and double integrals of ``g - g_a`` (below 1e-6 m/s^2) on the coarse grid,
       interpolated (error below 1e-10 m).

    Otherwise (a user field, or a block that fails the test in 3), the fixed-point
    iteration ``g <- gbar(r_mid(g))`` runs on the fine grid, from a first guess made
    in the same way on it, until the change ``c`` satisfies ``kappa c < 1e-12 m/s^2``
    (so the remaining error is below 1e-12 m/s^2).

    Returns r, v (3, m), the last midpoint gravitation and position (3,), and the
    number of fine gravitation evaluations (-1 if not converged in 30).
    """
    if gravitation is None:
        T = float(dt.sum())
        kappa = _GM_SAFE / float(r0 @ r0) ** 1.5 * T * T
        if kappa <= _SHORT_KAPPA:
            out = _short_block(r0, v0, dv_i, dt, g_ref, kappa)
        else:
            out = _normal_block(r0, v0, dv_i, dt, g_ref)
        if out is not None:
            return out[0], out[1], out[2], out[3], 1
    C_ei_mid = FrameRotationZ(theta_mid)
    C_ei_ref = FrameRotationZ(theta_ref)
    m = dt.shape[0]
    half_dt = 0.5 * dt
    dt_8 = dt * dt / 8.0
    V = np.empty((3, m + 1))
    R = np.empty((3, m + 1))

    def r_mid_of(g: NDArray) -> NDArray:
        w = g * dt
        w += dv_i
        return _kinematics(r0, v0, w, half_dt, dt_8, V, R)

    T = float(dt.sum())
    kappa = _GM_SAFE / float(r0 @ r0) ** 1.5 * T * T
    # first guess, in e: g_ref turned with the Earth, then linearised about r_ref
    g_ref_e = C_ei_ref.apply(g_ref)
    r_ref_e = C_ei_ref.apply(r_ref)
    C_ie_mid = C_ei_mid.inverse()
    r_mid = r_mid_of(C_ie_mid.apply(g_ref_e[:, None]))
    r_mid_e = C_ei_mid.apply(r_mid)
    r_mid_e -= r_ref_e[:, None]
    gradient = (_point_mass_gradient(r_ref_e) if gravitation is not None
                else _normal_gradient(r_ref_e))
    r_mid_e = gradient @ r_mid_e
    r_mid_e += g_ref_e[:, None]
    g = C_ie_mid.apply(r_mid_e)
    iters = -1
    for it in range(1, 31):
        r_mid = r_mid_of(g)
        g_new = _gravity_i(gravitation, r_mid, C_ei_mid)
        change = float(np.abs(g_new - g).max()) * _NORM_PER_MAX_COMPONENT
        g = g_new
        if kappa * change <= _G_TOL:
            iters = it
            break
    r_mid = r_mid_of(g)
    return R[:, 1:], V[:, 1:], g[:, -1], r_mid[:, -1], iters


def integrate(
    state: NavState,
    t: ArrayLike,
    dtheta_p: ArrayLike,
    dv_p: ArrayLike,
    dtheta_prev_p: ArrayLike | None = None,
    dv_prev_p: ArrayLike | None = None,
    gravitation: GravityFn | None = None,
    *,
    block_seconds: float = 20.0,
    check_units: bool = True,
    max_rate_radps: float = MAX_RATE_RADPS,
    max_gap_s: float | None = None,
) -> NavSeries:
    """Integrate a whole array of IMU increments (batch API).

    Parameters
    ----------
    state : NavState
        Initial state, at ``state.t < t[0]``.
    t : array_like, shape (n,)
        End time of each interval [s], strictly increasing; the first interval
        is ``[state.t, t[0]]``.
    dtheta_p, dv_p : array_like, shape (n, 3)
        Angle [rad] and velocity [m/s] increments, platform axes.
    dtheta_prev_p, dv_prev_p : array_like, shape (3,), optional
        Increments of the interval before ``t[0]`` (coning/sculling memory).
    gravitation : callable, optional
        As in :func:`step`.
    block_seconds : float
        Length ``T`` of the blocks of the fixed-point iteration on the
        gravitation [s], > 0. The iteration contracts by about ``GM/r^3 T^2``
        per pass (6e-4 for 20 s), so longer blocks need more passes and shorter
        ones more Python steps (``docs/strapdown.md`` has the timings). A block
        that does not converge in 30 passes issues an
        :class:`insgnss.NumericalWarning`.
    check_units, max_rate_radps, max_gap_s
        The plausibility checks of :func:`check_increments`: the mean
        ``|dv_p|/dt`` over the first 2 s in [0.2 g, 5 g] (when not exactly zero),
        no ``|dv_p|/dt`` above 100 g, ``|dtheta_p|/dt`` at most ``max_rate_radps``
        (30 rad/s), no interval longer than ``max_gap_s`` (default the larger of
        1 s and 50 median intervals). ``check_units=False`` skips the first and
        the third, for exotic data.

    Returns
    -------
    NavSeries
        ``n + 1`` states: the initial one, then one at each ``t[k]``.

    Raises
    ------
    ValueError
        Bad shapes, non-finite values, times not increasing or not after
        ``state.t``, and the checks above (velocity increments in g, angle
        increments in degrees, rates passed as increments, a gap), each naming
        the argument.
    TypeError
        ``state`` not a NavState, ``gravitation`` not callable.

    Examples
    --------
    >>> s0 = NavState.from_geodetic(0.0, 0.5, 0.1, 0.0)
    >>> out = integrate(s0, [0.01, 0.02], np.zeros((2, 3)), np.zeros((2, 3)))
    >>> out.r_e.shape
    (3, 3)
    """
    _check_state_and_field(state, gravitation)
    t = increasing_times(t, "t")
    n = len(t)
    dth = as_array(dtheta_p, "dtheta_p", (n, 3))
    dv = as_array(dv_p, "dv_p", (n, 3))
    if n and t[0] <= state.t:
        raise ValueError(f"Expected `t[0]` > state.t = {num(state.t)}, got {num(t[0])}")
    check_increments(
        state.t, t, dth, dv, max_rate_radps=max_rate_radps, max_gap_s=max_gap_s,
        check_units=check_units,
    )
    dthp = _ZERO3 if dtheta_prev_p is None else as_array(dtheta_prev_p, "dtheta_prev_p", (3,))
    dvp = _ZERO3 if dv_prev_p is None else as_array(dv_prev_p, "dv_prev_p", (3,))
    positive(block_seconds, "block_seconds")
    return integrate_unchecked(state, t, dth, dv, dthp, dvp, resolve_gravitation(gravitation),
                               float(block_seconds))


def integrate_unchecked(
    state: NavState,
    t: NDArray,
    dth: NDArray,
    dv: NDArray,
    dthp: NDArray,
    dvp: NDArray,
    grav: GravityFn | None,
    block_seconds: float = 20.0,
) -> NavSeries:
    """:func:`integrate` without input checks, for callers that validated already
    (the filter); ``grav`` as returned by :func:`resolve_gravitation`."""
    n = len(t)
    t_all = np.empty(n + 1)
    t_all[0] = state.t
    t_all[1:] = t
    if n == 0:
        return NavSeries(t_all, state.r_e[None], state.v_e[None], state.C_pe[None])
    dt = np.diff(t_all)
    # component-first (3, n) arrays from here on: contiguous rows
    dthT = np.empty((3, n + 1))
    dthT[:, 0] = dthp
    dthT[:, 1:] = dth.T
    dvT = np.empty((3, n + 1))
    dvT[:, 0] = dvp
    dvT[:, 1:] = dv.T
    phi, dvc = _corrected(dthT[:, 1:], dvT[:, 1:], dthT[:, :-1], dvT[:, :-1])

    # attitude chain in the batch's inertial frame (i = e at state.t)
    q = np.empty((4, n + 1))
    q[:, 0] = _quat_of_dcm(state.C_pe)
    q[:, 1:] = quat_from_rotvec(phi)
    q = quat_cumprod(q)
    q /= np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    dv_i = quat_rotate(q[:, :-1], dvc)  # (3, n)

    theta = _W * (t_all - state.t)
    theta_mid = theta[:-1] + 0.5 * _W * dt
    r_i = np.empty((3, n + 1))
    v_i = np.empty((3, n + 1))
    r_i[:, 0] = state.r_e
    v_i[:, 0] = state.v_e + cross(_W_E, state.r_e)
    r_ref = r_i[:, 0].copy()
    theta_ref = float(theta[0])
    g_ref = _gravity_i(grav, r_ref[:, None], FrameRotationZ(theta_ref))[:, 0]
    edges = np.searchsorted(t_all, np.arange(t_all[0], t_all[-1], block_seconds)[1:], "right")
    edges = np.unique(np.concatenate([[0], edges - 1, [n]]))
    for start, stop in zip(edges[:-1], edges[1:], strict=True):
        sl = slice(start, stop)
        r_b, v_b, g_ref, r_ref, iters = _picard_block(
            grav, r_i[:, start], v_i[:, start], dv_i[:, sl], dt[sl], theta_mid[sl], g_ref,
            r_ref, theta_ref,
        )
        theta_ref = float(theta_mid[stop - 1])
        if iters < 0:
            warn(
                f"strapdown.integrate: gravitation fixed point did not converge in the block "
                f"starting at t = {t_all[start]:.3f} s; reduce `block_seconds`"
            )
        r_i[:, start + 1 : stop + 1] = r_b
        v_i[:, start + 1 : stop + 1] = v_b

    # back to e: r_e = C_ei r_i, v_e = C_ei (v_i - w x r_i), q_pe = q(C_ei) * q_pi
    C_ei = FrameRotationZ(theta)
    v_i -= cross(_W_E, r_i)
    r_e = _turned(C_ei, r_i)
    v_e = _turned(C_ei, v_i)
    C_pe = np.empty((n + 1, 3, 3))
    _turned_dcm(q, C_ei.cos, C_ei.sin, C_pe)
    C_pe[0] = state.C_pe
    return NavSeries(t_all, r_e, v_e, C_pe)
