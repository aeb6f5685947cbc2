"""The front door: a user's IMU data and GNSS solution to a filtered trajectory, in one call.

:func:`loosely_coupled` does what ``examples/real_drive.py`` used to spell out:
the mounting applied once, standstills found in the IMU data, the initial state
found (at rest: levelling, then gyrocompassing or the first course carried back
through the gyros; in motion: GNSS velocity and the specific force), the
GNSS, zero-velocity, zero-rate and non-holonomic measurements built, the filter
run, and a summary of every choice made and what came of it. Each step is a
public function of its own module, for users who need to change one:

======================  ============================================================
step                    function
======================  ============================================================
mounting                :meth:`insgnss.mounting.Mounting.apply`
standstills             :func:`insgnss.align.standstill_intervals`
accelerometer scale     :func:`insgnss.workflows.realdata.accel_scale_from_standstill`
initial state           :func:`insgnss.align.static_initialisation`,
                        :func:`insgnss.align.moving_initialisation`
GNSS measurements       :func:`insgnss.workflows.realdata.gnss_measurements`
ZUPT, ZARU, NHC         :func:`~insgnss.workflows.realdata.zupt_measurements`,
                        :func:`~insgnss.workflows.realdata.zaru_measurements`,
                        :func:`~insgnss.workflows.realdata.nhc_measurements`
the run                 :meth:`insgnss.ekf.ErrorStateEKF.run`
======================  ============================================================
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array, positive, time_windows
from ..align import (
    GnssTrack,
    Initialisation,
    StandstillTest,
    moving_initialisation,
    standstill_intervals,
    static_initialisation,
)
from ..analysis.latency import LatencyEstimate, estimate_latency
from ..ekf import ErrorStateEKF, FilterConfig
from ..errors import StateLayout
from ..imu import DEG, ImuSpec
from ..imu_data import ImuData
from ..io.solution import Q_FIX, Q_FLOAT, GnssSolution
from ..measurements import Measurement
from ..mounting import Mounting
from ..results import FilterResult
from .realdata import (
    IDLING_VEHICLE,
    GnssUsage,
    accel_scale_from_standstill,
    gnss_measurements,
    nhc_measurements,
    prepare_imu,
    zaru_measurements,
    zupt_measurements,
)

__all__ = ["loosely_coupled", "LooselyCoupled", "gnss_track", "confirmed_standstills"]


@dataclass(frozen=True, eq=False)
class LooselyCoupled:
    """What :func:`loosely_coupled` did and what came of it.

    Attributes
    ----------
    result : FilterResult
        The run (``result.health`` per measurement kind).
    imu : ImuData
        The IMU data the filter ran on: body axes, the accelerometer scale applied.
    initialisation : Initialisation
        The initial state, its sigmas and how it was found.
    standstills : list of (float, float)
        The standstills found in the IMU data [s].
    accel_scale : float
        The factor applied to the velocity increments (1 when not asked for).
    gnss_usage : GnssUsage
        The GNSS epochs used and not used, per quality flag.
    n_measurements : dict of str to int
        Measurements built, per kind.
    measurements : list of Measurement
        All of them, in the order built (before the outages withheld some).
    lever_arm_p : ndarray, shape (3,)
        IMU to antenna, body axes [m].
    latency : LatencyEstimate or None
        The GNSS fixes' latency against the IMU that the run's data show
        (:func:`insgnss.analysis.latency.estimate_latency`; ``latency=True``),
        reported, not applied: pass ``gnss_time_offset_s=-tau_pos_s`` (and
        ``gnss_velocity_time_offset_s``) to apply it (``docs/latency.md`` says
        when that helped).
    settings : dict
        Every choice of the call, as used (defaults filled in).
    """

    result: FilterResult
    imu: ImuData
    initialisation: Initialisation
    standstills: list[tuple[float, float]]
    accel_scale: float
    gnss_usage: GnssUsage
    n_measurements: dict[str, int]
    measurements: list[Measurement]
    lever_arm_p: NDArray[np.float64]
    latency: LatencyEstimate | None = None
    settings: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        """A printable account of the run: inputs, choices, initial state, health."""
        still = sum(b - a for a, b in self.standstills)
        lines = [
            f"IMU: {self.imu!r}",
            f"GNSS: {self.gnss_usage.summary()}",
            f"standstills: {len(self.standstills)}, {still:.1f} s in all; accelerometer "
            f"scale {self.accel_scale:.5f}",
            f"initial state: {self.initialisation.summary()}",
            "measurements built: " + ", ".join(f"{k} {v}" for k, v in self.n_measurements.items()),
            str(self.result.health),
        ]
        if self.latency is not None:
            lines.append(f"GNSS latency against the IMU (reported, not applied): {self.latency}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        h = self.result.health.kinds if self.result.health is not None else {}
        used = sum(k.n - k.rejected for k in h.values())
        return (f"LooselyCoupled({self.result.t_epoch.size} records, "
                f"{self.imu.n} IMU intervals, {used} measurements applied, "
                f"{sum(k.rejected for k in h.values())} rejected, "
                f"initial state {self.initialisation.method!r})")


def gnss_track(gnss: GnssSolution, qualities: Sequence[int] = (Q_FIX, Q_FLOAT), *,
               sigma_r_m: float = 10.0, sigma_v_mps: float = 1.0,
               velocity_time_offset_s: float = 0.0, time_offset_s: float = 0.0) -> GnssTrack:
    """The epochs of a GNSS solution that the initialisation may use, as arrays.

    Epochs whose quality flag is in ``qualities`` and whose position is finite.
    Sigmas the solution lacks (NMEA without GST, a velocity without
    accuracies) are ``sigma_r_m`` and ``sigma_v_mps``; a missing vertical
    velocity is 0 with a sigma of 10 m/s. ``velocity_time_offset_s`` as for
    :class:`~insgnss.align.GnssTrack`; ``time_offset_s`` is added to the stamps.
    """
    if not isinstance(gnss, GnssSolution):
        raise TypeError(f"Expected `gnss` to be a GnssSolution, got {type(gnss).__name__}")
    keep = np.isin(gnss.q, list(qualities)) & np.all(np.isfinite(gnss.r_e), axis=1)
    if gnss.v_n is not None:
        keep &= np.all(np.isfinite(gnss.v_n[:, :2]), axis=1)
    if not keep.any():
        raise ValueError(f"Expected epochs of quality {list(qualities)} with finite positions in "
                         f"{gnss.source}, found flags {gnss.quality_counts}")
    n = int(keep.sum())
    sr = np.sqrt(np.abs(np.diagonal(gnss.cov_r_n[keep], axis1=1, axis2=2)))
    sr = np.where(np.isfinite(sr) & (sr > 0), sr, sigma_r_m)
    if gnss.v_n is None:
        v, sv = np.zeros((n, 3)), np.full((n, 3), 100.0)
    else:
        v = np.array(gnss.v_n[keep])
        sv = np.full((n, 3), float(sigma_v_mps))
        if gnss.cov_v_n is not None:
            d = np.sqrt(np.abs(np.diagonal(gnss.cov_v_n[keep], axis1=1, axis2=2)))
            sv = np.where(np.isfinite(d) & (d > 0), d, sv)
        down = ~np.isfinite(v[:, 2])
        v[down, 2], sv[down, 2] = 0.0, 10.0
    return GnssTrack(gnss.t_gps[keep] + float(time_offset_s), gnss.r_e[keep], v, sr, sv,
                     velocity_time_offset_s=velocity_time_offset_s)


def confirmed_standstills(stills: list[tuple[float, float]], gnss: GnssSolution,
                          max_speed_mps: float) -> list[tuple[float, float]]:
    """The standstills during which no GNSS epoch moves faster than ``max_speed_mps``.

    Parameters
    ----------
    stills : list of (float, float)
        Stretches at rest as the IMU shows them [s]
        (:func:`insgnss.align.standstill_intervals`).
    gnss : GnssSolution
        With velocities (``v_n``).
    max_speed_mps : float
        Horizontal GNSS speed above which a stretch is not at rest [m/s].

    Returns
    -------
    list of (float, float)
        The stretches kept.
    """
    if gnss.v_n is None:
        raise ValueError("Expected a GNSS solution with velocities (`v_n`) to confirm the "
                         "standstills, got none")
    speed = np.hypot(gnss.v_n[:, 0], gnss.v_n[:, 1])
    keep = []
    for a, b in stills:
        inside = (gnss.t_gps >= a) & (gnss.t_gps <= b) & np.isfinite(speed)
        if not np.any(speed[inside] > max_speed_mps):
            keep.append((a, b))
    return keep


def loosely_coupled(
    imu: ImuData,
    gnss: GnssSolution,
    spec: ImuSpec,
    *,
    mounting: Mounting | None = None,
    lever_arm_p: ArrayLike | None = None,
    zupt: bool | Literal["auto"] = "auto",
    zaru: bool = True,
    nhc: bool = False,
    outages: Sequence[tuple[float, float]] = (),
    init: Literal["auto", "static", "moving"] | Initialisation = "auto",
    standstill_test: StandstillTest = IDLING_VEHICLE,
    accel_scale: bool | float = False,
    quality_scale: Mapping[int, float] | None = None,
    gnss_sigma_scale: float = 1.0,
    gnss_sigma_floor_m: float = 0.01,
    gnss_sigma_floor_mps: float = 0.03,
    gnss_velocity: bool = True,
    gnss_velocity_sigma_mps: float | None = None,
    gnss_velocity_time_offset_s: float = 0.0,
    gnss_time_offset_s: float = 0.0,
    zupt_rate_hz: float = 4.0,
    zupt_sigma_mps: float = 0.02,
    zaru_rate_hz: float = 1.0,
    zaru_sigma_radps: float = 0.05 * DEG,
    nhc_rate_hz: float = 4.0,
    nhc_at_gnss_epochs: bool = True,
    nhc_sigma_mps: tuple[float, float] = (0.1, 0.1),
    nhc_max_yaw_rate_radps: float = 30.0 * DEG,
    nhc_lever_arm_p: ArrayLike = (0.0, 0.0, 0.0),
    course_min_speed_mps: float = 0.3,
    moving_min_speed_mps: float = 5.0,
    t_end: float | None = None,
    layout: StateLayout | None = None,
    frame: str = "e",
    gates: Mapping[str, float] | None = None,
    gate_recover_after: int = 2,
    cov_step_s: float = 0.25,
    record_interval_s: float = 1.0,
    zupt_max_gnss_speed_mps: float = 0.2,
    latency: bool = True,
    extra_measurements: Sequence[Measurement] = (),
    modify_measurements: Any = None,
) -> LooselyCoupled:
    """A loosely coupled GNSS/INS run on a user's data, every step chosen and reported.

    1. **Mounting**: sensor-axes data (``imu.frame == "s"``) go through
       ``mounting`` (rotation, IMU time offset; the antenna lever arm from it);
       body-axes data need ``lever_arm_p`` (IMU to antenna) instead.
    2. **Standstills** from the IMU alone (``standstill_test``); with
       ``accel_scale=True`` the specific force is scaled so that its mean at
       the first standstill is normal gravity (a float: that factor).
    3. **Initial state** (``init``): "static" at the first standstill if it
       begins within 1 s of the data (levelling; gyrocompassing if the gyro
       grade allows, else the first GNSS course carried back through the
       gyros), "moving" at the first straight run above
       ``moving_min_speed_mps`` (GNSS velocity and the specific force);
       "auto" takes "static" when the data start at rest, else "moving". An
       :class:`~insgnss.align.Initialisation` is used as given.
    4. **Measurements**: the GNSS solution (:func:`gnss_measurements`: its own
       covariances scaled and floored, quality flags per ``quality_scale``,
       horizontal-only velocities as such), ZUPT and windowed ZARU at the
       standstills (``zupt``: True at every standstill the IMU shows; "auto"
       only at those where no GNSS epoch is faster than
       ``zupt_max_gnss_speed_mps``: an IMU without vibration cannot tell
       cruising straight from standing, see below), the non-holonomic
       constraint of a wheeled vehicle while moving (``nhc``, off by default:
       a pedestrian or an aircraft does not obey it).
    5. **The run**: :meth:`~insgnss.ekf.ErrorStateEKF.run` from the initial
       state with its covariance, GNSS withheld in ``outages``.

    Parameters
    ----------
    imu : ImuData
        In sensor axes with ``mounting``, or in body axes.
    gnss : GnssSolution
        From any reader of :mod:`insgnss.io`, on the IMU's time base (GPS time).
    spec : ImuSpec
        The IMU's error model (e.g. ``ImuSpec.from_datasheet``).
    mounting, lever_arm_p
        See step 1.
    zupt, zaru, nhc, outages, init, standstill_test, accel_scale
        See the steps above.
    quality_scale, gnss_sigma_scale, gnss_sigma_floor_m, gnss_sigma_floor_mps,
    gnss_velocity, gnss_velocity_sigma_mps, gnss_velocity_time_offset_s, gnss_time_offset_s
        Passed to :func:`~insgnss.workflows.realdata.gnss_measurements`
        (``quality_scale``, ``sigma_scale``, the floors, ``velocity``,
        ``velocity_sigma_mps``, ``velocity_time_offset_s``, ``time_offset_s``:
        added to the fixes' stamps, e.g. minus a latency that
        :func:`insgnss.analysis.latency.estimate_latency` measured).
    zupt_rate_hz, zupt_sigma_mps, zaru_rate_hz, zaru_sigma_radps, nhc_rate_hz,
    nhc_at_gnss_epochs, nhc_sigma_mps, nhc_max_yaw_rate_radps, nhc_lever_arm_p
        The pseudo-measurements' rates [Hz] and sigmas (``realdata``'s builders).
    course_min_speed_mps, moving_min_speed_mps : float
        Speed thresholds [m/s] of the static start's first course and of an
        in-motion start.
    t_end : float, optional
        Stop the run here [s]; default the end of the IMU data.
    layout, gates, gate_recover_after, cov_step_s
        Of :class:`~insgnss.ekf.FilterConfig`.
    frame : {"e", "n"}
        The filter's mechanisation and error model (``FilterConfig.frame``): the
        e-frame psi-angle one (default) or the local-level (NED) phi-angle one
        (``docs/nframe.md``).
    record_interval_s : float
        Of the run.
    zupt_max_gnss_speed_mps : float
        With ``zupt="auto"``: a standstill the IMU shows is kept only if the
        GNSS speed at every epoch inside it is below this [m/s] (epochs in
        outages are not consulted). Simulated or very smooth data at constant
        velocity look like rest to the detector; a real engine's vibration
        does not (``docs/real_data.md``).
    latency : bool
        Estimate the latency of the GNSS fixes after the run and report it
        (:attr:`LooselyCoupled.latency`; it needs turns above 2 m/s).
    extra_measurements : sequence of Measurement
        More measurements to apply (odometer, heading, ...).
    modify_measurements : callable, optional
        ``f(list of Measurement, initialisation) -> list of Measurement``,
        applied to everything built before the run (fault injection, studies).

    Returns
    -------
    LooselyCoupled
        ``.result`` the FilterResult; ``.summary()`` what was done.

    Raises
    ------
    ValueError
        Sensor-axes data without a mounting, body-axes data without a lever
        arm, no standstill for a static start, no usable GNSS fix (the message
        lists the quality flags found and how to accept them).
    """
    if not isinstance(imu, ImuData):
        raise TypeError(f"Expected `imu` to be an ImuData, got {type(imu).__name__}")
    if not isinstance(gnss, GnssSolution):
        raise TypeError(f"Expected `gnss` to be a GnssSolution, got {type(gnss).__name__}")
    if not isinstance(spec, ImuSpec):
        raise TypeError(f"Expected `spec` to be an ImuSpec, got {type(spec).__name__}")
    if imu.frame == "s":
        if mounting is None:
            raise ValueError("Expected a `mounting` for IMU data in sensor axes (frame 's'): "
                             "the rotation to the body axes and the antenna lever arm")
        body = mounting.apply(imu)
        lever = np.array(mounting.antenna_lever_arm_p) if lever_arm_p is None else \
            as_array(lever_arm_p, "lever_arm_p", (3,))
    else:
        if mounting is not None:
            raise ValueError("Expected no `mounting` for IMU data already in body axes "
                             "(frame 'p'): it is applied once")
        if lever_arm_p is None:
            raise ValueError("Expected `lever_arm_p` (IMU to antenna, body axes [m]) for IMU "
                             "data in body axes")
        body = imu
        lever = as_array(lever_arm_p, "lever_arm_p", (3,))
    if zupt not in (True, False, "auto"):
        raise ValueError(f"Expected `zupt` to be True, False or 'auto', got {zupt!r}")
    for name, flag in (("zaru", zaru), ("nhc", nhc), ("latency", latency)):
        if not isinstance(flag, (bool, np.bool_)):
            raise TypeError(f"Expected `{name}` to be True or False, got {flag!r}")
    outages = time_windows(outages, "outages")

    stills = standstill_intervals(body.t, body.f, body.omega, standstill_test)
    n_found = len(stills)
    if zupt == "auto" and gnss.v_n is not None:
        stills = confirmed_standstills(stills, gnss, zupt_max_gnss_speed_mps)
    t_lo = body.t0
    t_hi = float(body.t[-1]) if t_end is None else float(t_end)
    if not t_hi > t_lo:
        raise ValueError(f"Expected `t_end` after the start of the IMU data {t_lo!r}, got "
                         f"{t_hi!r}")
    at_start = bool(stills) and stills[0][0] <= t_lo + 1.0
    k_first = int(np.clip(np.searchsorted(gnss.t_gps, t_lo), 0, gnss.n_epochs - 1))
    if isinstance(accel_scale, bool):
        scale = 1.0
        if accel_scale:
            if not stills:
                raise ValueError("Expected a standstill for accel_scale=True, found none")
            a1, b1 = stills[0]
            s1 = (body.t >= a1) & (body.t <= b1)
            scale = accel_scale_from_standstill(body.f, s1, gnss.r_e[k_first])
    else:
        scale = float(positive(accel_scale, "accel_scale"))
    body = prepare_imu(body, accel_scale=scale)

    track = gnss_track(gnss, tuple((quality_scale or {Q_FIX: 1.0, Q_FLOAT: 3.0}).keys()),
                       velocity_time_offset_s=gnss_velocity_time_offset_s,
                       time_offset_s=gnss_time_offset_s)
    first_outage = min((a for a, _ in outages), default=t_hi)
    if isinstance(init, Initialisation):
        start = init
    else:
        if init not in ("auto", "static", "moving"):
            raise ValueError(f"Expected `init` to be 'auto', 'static', 'moving' or an "
                             f"Initialisation, got {init!r}")
        how = ("static" if at_start else "moving") if init == "auto" else init
        if how == "static":
            if not stills:
                raise ValueError("Expected a standstill for a static start, found none "
                                 "(init='moving' starts in motion)")
            start = static_initialisation(
                body.t, body.dtheta, body.dv, track, spec, stills[0], lever_arm_p=lever,
                t_start=body.t0, t_nav=body.t0 if at_start else None,
                course_min_speed_mps=course_min_speed_mps, course_until_s=first_outage)
        else:
            start = moving_initialisation(
                body.t, body.dtheta, body.dv, track, spec, t_lo, lever_arm_p=lever,
                t_start=body.t0, min_speed_mps=moving_min_speed_mps)

    meas: list[Measurement] = []
    t0_run = start.nav.t
    g = gnss_measurements(
        gnss, lever, sigma_scale=gnss_sigma_scale, sigma_floor_m=gnss_sigma_floor_m,
        sigma_floor_mps=gnss_sigma_floor_mps, quality_scale=quality_scale,
        t_range=(t0_run + 1e-3, t_hi), velocity=gnss_velocity,
        velocity_sigma_mps=gnss_velocity_sigma_mps, time_offset_s=gnss_time_offset_s,
        velocity_time_offset_s=gnss_velocity_time_offset_s)
    meas += g
    in_span = [(a, b) for a, b in stills if a < t_hi]
    if zupt:
        meas += zupt_measurements(body, in_span, rate_hz=zupt_rate_hz, sigma_mps=zupt_sigma_mps)
        if zaru:
            meas += zaru_measurements(body, in_span, rate_hz=zaru_rate_hz,
                                      sigma_radps=zaru_sigma_radps)
    if nhc:
        meas += nhc_measurements(body, stills, rate_hz=nhc_rate_hz,
                                 times=gnss.t_gps if nhc_at_gnss_epochs else None,
                                 sigma_mps=nhc_sigma_mps,
                                 max_yaw_rate_radps=nhc_max_yaw_rate_radps,
                                 lever_arm_p=nhc_lever_arm_p)
    meas += list(extra_measurements)
    if modify_measurements is not None:
        meas = list(modify_measurements(meas, start))
    keep = (body.t > t0_run) & (body.t <= t_hi)
    if not keep.any():
        raise ValueError(f"Expected IMU data after the initial state's time {t0_run!r} and "
                         f"up to {t_hi!r}, got none")
    t_last = float(body.t[keep][-1])  # the run ends with the last IMU interval kept
    meas = [m for m in meas if t0_run < m.t <= t_last]
    counts: dict[str, int] = {}
    for m in meas:
        counts[m.kind] = counts.get(m.kind, 0) + 1

    config = FilterConfig(spec, layout=layout, initial=start.initial_sigmas(),
                          cov_step_s=cov_step_s, gates=dict(gates or {}),
                          gate_recover_after=gate_recover_after, frame=frame)
    kf = ErrorStateEKF(start.nav, config, start.covariance(config))
    result = kf.run(body.t[keep], body.dtheta[keep], body.dv[keep], meas,
                    outages=list(outages), record_interval_s=record_interval_s)
    settings = dict(zupt=zupt, zaru=zaru, nhc=nhc, outages=list(outages), init=init,
                    accel_scale=accel_scale, quality_scale=quality_scale,
                    gnss_sigma_scale=gnss_sigma_scale, gnss_sigma_floor_m=gnss_sigma_floor_m,
                    gnss_sigma_floor_mps=gnss_sigma_floor_mps,
                    gnss_velocity_time_offset_s=gnss_velocity_time_offset_s,
                    cov_step_s=cov_step_s, spec=spec.name,
                    standstills_found_by_the_imu=n_found)
    lat = None
    if latency:
        lat = estimate_latency(result, body.t[keep], body.dtheta[keep],
                               [m for m in meas if m.kind in ("gnss_pos", "gnss_vel")])
    return LooselyCoupled(result, body, start, stills, scale, g.usage, counts, meas, lever,
                          lat, settings)
