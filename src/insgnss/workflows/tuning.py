"""The filter's white-noise levels set from the user's own data.

A datasheet's noise densities describe the sensor on a bench. On a vehicle the
engine and the road shake it, and the filter that trusts the datasheet trusts
its IMU ten times too much (``docs/real_data.md``). :func:`tune_noise` sets the
angular and velocity random walks from the data in two steps
(``docs/own_data.md`` has the procedure and what it gave on the shipped drive):

1. **Shape, at rest**: the white-noise densities of the gyros and the
   accelerometers from the Allan deviation of the standstills the IMU shows
   (:func:`insgnss.analysis.allan.imu_noise`; with GNSS velocities, only the
   standstills the GNSS confirms, as the front door's ``zupt="auto"``), so
   with whatever vibration the vehicle has standing; without a standstill, or
   when the standstills are too short to resolve the white noise, the spec's
   own densities.
2. **Level, while moving**: one common factor ``s`` on both densities, found by
   running the front door (:func:`insgnss.workflows.loosely.loosely_coupled`)
   and requiring the GNSS innovations at the epochs where the vehicle moves to be
   consistent: the median NIS of the chosen kind divided by the median of the
   chi-square distribution of its dimension equal to 1 within ``tolerance``
   (the median, so that a few bad fixes do not move it). The factor is searched
   on ``log s`` by the secant rule, each step at most a factor of 10, and by
   bisection of the bracket once the ratio has been seen on both sides of 1.

The bias models, turn-on biases and everything else of the spec are kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from .._validate import positive
from ..align import standstill_intervals
from ..analysis.allan import imu_noise
from ..imu import ImuSpec
from ..imu_data import ImuData
from ..io.solution import GnssSolution
from .loosely import LooselyCoupled, confirmed_standstills, loosely_coupled
from .realdata import IDLING_VEHICLE

__all__ = ["tune_noise", "NoiseTuning", "TuningStep", "consistency_ratio"]

DEG = np.pi / 180.0


@dataclass(frozen=True)
class TuningStep:
    """One run of the search.

    Attributes
    ----------
    scale : float
        The common factor on the starting densities.
    gyro_arw, accel_vrw : float
        The densities of the run [rad/sqrt(s)], [m/s/sqrt(s)].
    ratio : dict of str to float
        Consistency ratio (median NIS over the chi-square median) per GNSS
        measurement kind (``gnss_pos``, ``gnss_vel``, ``gnss_vel_h``), at the
        moving epochs.
    rejected : dict of str to int
        Updates the gate rejected at the moving epochs, per kind.
    """

    scale: float
    gyro_arw: float
    accel_vrw: float
    ratio: dict[str, float]
    rejected: dict[str, int]


@dataclass(frozen=True, eq=False)
class NoiseTuning:
    """What :func:`tune_noise` found.

    Attributes
    ----------
    spec : ImuSpec
        The spec with the tuned densities: pass it to the front door.
    start : ImuSpec
        The spec of step 1 (densities from the standstills, or the user's).
    start_from : str
        Where the starting densities came from: "standstills", or "spec" (with
        the reason when standstills were there but not used).
    scale : float
        The common factor of step 2 (``spec = start * scale`` in both densities).
    converged : bool
        The ratio of ``kind`` is within the tolerance of 1.
    kind : str
        The measurement kind whose innovations set the level.
    steps : list of TuningStep
        Every run of the search, in order.
    run : LooselyCoupled
        The front door's run with ``spec`` (the step closest to consistency).
    standstills : list of (float, float)
        The stretches at rest used in step 1 [s].
    """

    spec: ImuSpec
    start: ImuSpec
    start_from: str
    scale: float
    converged: bool
    kind: str
    steps: list[TuningStep] = field(default_factory=list)
    run: LooselyCoupled | None = None
    standstills: list[tuple[float, float]] = field(default_factory=list)

    def summary(self) -> str:
        """A printable account of the search."""
        per = 1.0 / (DEG / 60.0)
        lines = [f"noise from the data: start from the {self.start_from} "
                 f"(ARW {self.start.gyro_arw * per:.3g} deg/sqrt(h), "
                 f"VRW {self.start.accel_vrw * 60.0:.3g} m/s/sqrt(h)); "
                 f"level set by the {self.kind} innovations while moving"]
        for s in self.steps:
            r = ", ".join(f"{k} {v:.2f}" for k, v in s.ratio.items())
            n = sum(s.rejected.values())
            lines.append(f"  scale {s.scale:8.3f}: ARW {s.gyro_arw * per:.3g} deg/sqrt(h), "
                         f"VRW {s.accel_vrw * 60.0:.3g} m/s/sqrt(h); ratio {r}; "
                         f"{n} rejected")
        state = "converged" if self.converged else "NOT converged"
        lines.append(f"scale {self.scale:.3f} ({state})")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (f"NoiseTuning(scale={self.scale:.3f}, {len(self.steps)} runs, "
                f"converged={self.converged}, kind={self.kind!r})")


def consistency_ratio(nis: NDArray[np.float64], dim: int) -> float:
    """Median NIS over the median of the chi-square distribution of ``dim`` degrees.

    1 for a consistent filter; above 1 the innovations are larger than the
    filter expects (its noise too low), below 1 smaller. The median rather than
    the mean, so that a few gross innovations (a bad fix) do not set it.

    Parameters
    ----------
    nis : ndarray, shape (m,)
        Normalised innovations squared.
    dim : int
        Their dimension.

    Returns
    -------
    float

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> round(consistency_ratio(rng.chisquare(3, 100000), 3), 2)
    1.0
    """
    nis = np.asarray(nis, dtype=float)
    if nis.ndim != 1 or nis.size == 0:
        raise ValueError(f"Expected `nis` to be a non-empty 1-D array, got shape {nis.shape}: "
                         "at least one innovation")
    if not np.all(np.isfinite(nis)) or np.any(nis < 0.0):
        raise ValueError("Expected `nis` to be finite and non-negative")
    if not (isinstance(dim, (int, np.integer)) and dim >= 1):
        raise ValueError(f"Expected `dim` to be a positive integer, got {dim!r}")
    return float(np.median(nis) / stats.chi2.median(dim))


def _horizontal_speed(gnss: GnssSolution) -> NDArray[np.float64]:
    """GNSS horizontal speed per epoch [m/s]: the receiver's, else from the positions."""
    if gnss.v_n is not None:
        return np.hypot(gnss.v_n[:, 0], gnss.v_n[:, 1])
    v_e = np.gradient(gnss.r_e, gnss.t_gps, axis=0)
    up = gnss.r_e / np.linalg.norm(gnss.r_e, axis=1, keepdims=True)
    v_h = v_e - np.sum(v_e * up, axis=1, keepdims=True) * up
    return np.linalg.norm(v_h, axis=1)


def _moving_ratios(run: LooselyCoupled, t_gps: NDArray[np.float64],
                   speed: NDArray[np.float64], min_speed_mps: float,
                   kinds: tuple[str, ...]) -> tuple[dict[str, float], dict[str, int]]:
    res = run.result
    ratio: dict[str, float] = {}
    rejected: dict[str, int] = {}
    ok = np.isfinite(speed)
    for kind in kinds:
        rec = res.innovations.get(kind)
        if rec is None or rec.t.size == 0:
            continue
        keep = np.interp(rec.t, t_gps[ok], speed[ok]) >= min_speed_mps
        if not keep.any():
            continue
        ratio[kind] = consistency_ratio(rec.nis[keep], rec.nu.shape[1])
        rejected[kind] = int((~rec.accepted[keep]).sum())
    return ratio, rejected


def tune_noise(
    imu: ImuData,
    gnss: GnssSolution,
    spec: ImuSpec,
    *,
    start: Literal["auto", "standstills", "spec"] = "auto",
    kind: str = "gnss_pos",
    min_speed_mps: float = 5.0,
    tolerance: float = 0.05,
    max_runs: int = 8,
    axes: Literal["max", "rms"] = "max",
    **front_door: Any,
) -> NoiseTuning:
    """Set the spec's white-noise densities from the data (steps in the module docstring).

    Parameters
    ----------
    imu, gnss, spec
        As for :func:`~insgnss.workflows.loosely.loosely_coupled`; ``spec``
        gives the bias models and turn-on biases, and the starting densities when
        the data have no standstill (or ``start="spec"``).
    start : {"auto", "standstills", "spec"}
        Step 1: "standstills" takes the densities from the Allan deviation of the
        standstills (an error if there is none, or if they do not resolve the
        white noise), "spec" the spec's own, "auto" the first when it can.
    kind : str
        The measurement kind whose innovations set the level; GNSS positions by
        default (with an RTK receiver's centimetre sigmas they are the ones that
        see the IMU's noise most clearly).
    min_speed_mps : float
        Epochs count as moving at a GNSS horizontal speed from this on [m/s]
        (the receiver's velocities, interpolated to the innovation's time; from
        the differenced positions when the solution has none).
    tolerance : float
        The search stops when the ratio is within this of 1, in (0, 1).
    max_runs : int
        Front-door runs at most (each is a full run).
    axes : {"max", "rms"}
        Step 1: the spec is isotropic, so each density is the largest of the
        three axes' (as :meth:`insgnss.analysis.allan.ImuNoise.to_imu_spec`
        does by default) or their RMS.
    **front_door
        Passed to :func:`~insgnss.workflows.loosely.loosely_coupled` (mounting,
        lever arm, nhc, sigmas, ...); ``latency`` is not estimated during the
        search.

    Returns
    -------
    NoiseTuning
        ``.spec`` the tuned spec, ``.summary()`` the search.

    Raises
    ------
    ValueError
        A ``start`` or ``kind`` not recognised, no standstill for
        ``start="standstills"``, no moving epoch of ``kind``, a non-positive
        tolerance or speed.
    """
    if not isinstance(imu, ImuData):
        raise TypeError(f"Expected `imu` to be an ImuData, got {type(imu).__name__}")
    if not isinstance(spec, ImuSpec):
        raise TypeError(f"Expected `spec` to be an ImuSpec, got {type(spec).__name__}")
    if start not in ("auto", "standstills", "spec"):
        raise ValueError(f"Expected `start` to be 'auto', 'standstills' or 'spec', got {start!r}")
    if axes not in ("max", "rms"):
        raise ValueError(f"Expected `axes` to be 'max' or 'rms', got {axes!r}")
    if not 0.0 < tolerance < 1.0:
        raise ValueError(f"Expected `tolerance` in (0, 1), got {tolerance!r}")
    positive(min_speed_mps, "min_speed_mps")
    if not (isinstance(max_runs, (int, np.integer)) and max_runs >= 2):
        raise ValueError(f"Expected `max_runs` to be an integer of at least 2, got {max_runs!r}")
    for name in ("outages", "latency"):
        if name in front_door:
            raise ValueError(f"Expected no `{name}` for tune_noise: the search uses every "
                             "GNSS epoch and does not estimate the latency")

    mounting = front_door.get("mounting")
    body = mounting.apply(imu) if (imu.frame == "s" and mounting is not None) else imu
    test = front_door.get("standstill_test", IDLING_VEHICLE)
    stills = standstill_intervals(body.t, body.f, body.omega, test)
    if gnss.v_n is not None:
        stills = confirmed_standstills(stills, gnss,
                                       front_door.get("zupt_max_gnss_speed_mps", 0.2))
    start_from = "spec"
    start_spec = spec
    if start == "standstills" and not stills:
        raise ValueError("Expected a standstill for start='standstills', found none "
                         "(start='spec' starts from the spec's densities)")
    if start != "spec" and stills:
        try:
            white = imu_noise(body.t, body.omega, body.f, intervals=stills).to_imu_spec(
                bias_model="none", axes=axes)
        except ValueError as exc:
            if start == "standstills":
                raise ValueError(f"The standstills do not give the white noise: {exc}") from exc
            start_from = f"spec (the standstills do not give the white noise: {exc})"
        else:
            start_spec = replace(spec, gyro_arw=white.gyro_arw, accel_vrw=white.accel_vrw,
                                 name=f"{spec.name} (densities from the standstills)")
            start_from = "standstills"
    t_gps = np.asarray(gnss.t_gps, dtype=float)
    speed = _horizontal_speed(gnss)

    def attempt(s: float) -> tuple[TuningStep, LooselyCoupled]:
        trial = replace(start_spec, gyro_arw=start_spec.gyro_arw * s,
                        accel_vrw=start_spec.accel_vrw * s,
                        name=f"{spec.name} (noise from the data, x{s:.3g})")
        run = loosely_coupled(imu, gnss, trial, latency=False, **front_door)
        kinds = tuple(dict.fromkeys((kind, "gnss_pos", "gnss_vel", "gnss_vel_h")))
        ratio, rejected = _moving_ratios(run, t_gps, speed, min_speed_mps, kinds)
        if kind not in ratio:
            raise ValueError(f"Expected updates of kind {kind!r} at epochs moving faster than "
                             f"{min_speed_mps} m/s, found none (kinds run: "
                             f"{sorted(run.result.innovations)})")
        if not ratio[kind] > 0.0:
            raise ValueError(f"The {kind} innovations at the moving epochs are all zero: the "
                             "consistency ratio cannot set the noise level")
        return TuningStep(s, trial.gyro_arw, trial.accel_vrw, ratio, rejected), run

    steps: list[TuningStep] = []
    runs: list[LooselyCoupled] = []
    # a starting guess of the slope of log(ratio) against log(s); the step is capped
    # at a factor of 10 and the fitted slope kept in [-3, -0.3]
    s, slope = 1.0, -1.0
    lo: TuningStep | None = None  # largest scale with the ratio above 1
    hi: TuningStep | None = None  # smallest scale with the ratio below 1
    while True:
        step, run = attempt(s)
        steps.append(step)
        runs.append(run)
        r = step.ratio[kind]
        if r > 1.0 and (lo is None or step.scale > lo.scale):
            lo = step
        if r < 1.0 and (hi is None or step.scale < hi.scale):
            hi = step
        if abs(r - 1.0) <= tolerance or len(steps) >= max_runs:
            break
        if len(steps) >= 2:
            a, b = steps[-2], steps[-1]
            dl = np.log(b.scale) - np.log(a.scale)
            if abs(dl) > 1e-12:
                fitted = (np.log(b.ratio[kind]) - np.log(a.ratio[kind])) / dl
                slope = float(np.clip(fitted, -3.0, -0.3))
        dlog = float(np.clip(-np.log(r) / slope, -np.log(10.0), np.log(10.0)))
        s_next = float(np.exp(np.log(s) + dlog))
        if lo is not None and hi is not None and not lo.scale < s_next < hi.scale:
            s_next = float(np.sqrt(lo.scale * hi.scale))  # bisection of the bracket
        s = s_next
    i_best = min(range(len(steps)), key=lambda i: abs(np.log(steps[i].ratio[kind])))
    step, run = steps[i_best], runs[i_best]
    spec_out = replace(start_spec, gyro_arw=step.gyro_arw, accel_vrw=step.accel_vrw,
                       name=f"{spec.name} (noise from the data)")
    used = start_from == "standstills"
    return NoiseTuning(spec_out, start_spec, start_from, step.scale,
                       abs(step.ratio[kind] - 1.0) <= tolerance, kind, steps, run,
                       list(stills) if used else [])

