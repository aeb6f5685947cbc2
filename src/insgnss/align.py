"""Initialisation helpers: standstill detection, coarse levelling, gyrocompassing.

- :func:`detect_standstill` flags IMU samples at rest, :func:`standstill_intervals`
  gives the stretches at rest as ``(start, end)`` times; both apply one test,
  :class:`StandstillTest`: windowed statistics of the specific force and the
  angular rate (a windowed variant of the SHOE/GLRT detectors of Skog et al.
  2010, "Zero-velocity detection - an algorithm evaluation"), either of their
  magnitudes or of each axis after a low-pass.
- :func:`level` gives roll and pitch from the mean specific force at rest
  (Groves 2013, eq. 5.101), :func:`gyrocompass` the yaw from the mean angular
  rate once levelled (Groves eq. 5.103), :func:`heading_from_velocity` the yaw
  of a moving vehicle from its NED velocity (assumes no side slip).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import uniform_filter1d

from ._validate import as_array, increasing_times, positive
from .attitude import euler_to_dcm

__all__ = [
    "StandstillTest",
    "detect_standstill",
    "standstill_intervals",
    "level",
    "gyrocompass",
    "heading_from_velocity",
    "coarse_alignment",
]


@dataclass(frozen=True)
class StandstillTest:
    """The test of :func:`detect_standstill` and :func:`standstill_intervals`.

    A sample is at rest when, over the window of ``window_s`` around it, the
    specific force is steady and the angular rate small or steady:

    - ``std(f) < accel_std_mps2``,
    - ``mean(|omega|) < gyro_mean_radps`` (unless None),
    - ``std(omega) < gyro_std_radps`` (unless None),

    where the statistics are of the magnitudes ``|f_p|``, ``|omega_ip_p|``, or
    with ``per_axis`` of each axis (the largest of the three counts). With
    ``lowpass_s`` each axis is first low-passed by a moving mean over that time,
    which removes vibration (engine, road) and keeps the motion of the vehicle.
    The defaults are a magnitude test for a resting IMU without vibration.

    Attributes
    ----------
    window_s : float
        Length of the detection window [s], > 0.
    accel_std_mps2 : float
        Threshold on the standard deviation of the specific force [m/s^2], > 0.
    gyro_mean_radps, gyro_std_radps : float or None
        Thresholds on the mean absolute value and on the standard deviation of
        the angular rate [rad/s], > 0; None leaves the statistic out.
    per_axis : bool
        Statistics of each axis instead of the magnitudes.
    lowpass_s : float
        Length of the moving mean applied to each axis first [s], >= 0 (0: none).
    centred_windows : bool
        True: both windows hold an odd number of samples, centred on the
        sample; False: the nearest number of samples (at least 3 for the
        detection window), an even window then reaching half a sample further
        back than ahead.
    min_duration_s, shrink_s : float
        For :func:`standstill_intervals`: each stretch at rest is shortened by
        ``shrink_s`` at both ends (the first and last moments of motion are not
        declared at rest) and kept if it still lasts ``min_duration_s`` [s], >= 0.

    Raises
    ------
    ValueError
        A threshold or length that is not positive (naming the field).
    """

    window_s: float = 1.0
    accel_std_mps2: float = 0.05
    gyro_mean_radps: float | None = float(np.radians(0.5))
    gyro_std_radps: float | None = None
    per_axis: bool = False
    lowpass_s: float = 0.0
    centred_windows: bool = True
    min_duration_s: float = 0.0
    shrink_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("window_s", "accel_std_mps2", "gyro_mean_radps", "gyro_std_radps"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, float(positive(value, name)))
        for name in ("lowpass_s", "min_duration_s", "shrink_s"):
            object.__setattr__(self, name, float(positive(getattr(self, name), name,
                                                          allow_zero=True)))

    def _samples(self, seconds: float, dt: float, least: int) -> int:
        n = int(round(seconds / dt))
        return max(least, n | 1 if self.centred_windows else n)


def _moving_std(x: NDArray, size: int) -> NDArray:
    """Standard deviation over a moving window of ``size`` samples along axis 0."""
    m = uniform_filter1d(x, size, axis=0, mode="nearest")
    v = uniform_filter1d(x * x, size, axis=0, mode="nearest") - m * m
    return np.sqrt(np.maximum(v, 0.0))


def _flags(t: NDArray, f: NDArray, w: NDArray, test: StandstillTest) -> NDArray[np.bool_]:
    """:func:`detect_standstill` on checked arrays."""
    if len(t) < 2:
        return np.zeros(len(t), dtype=bool)
    dt = float(np.median(np.diff(t)))
    if test.lowpass_s > 0.0:
        n_lp = test._samples(test.lowpass_s, dt, 1)
        f = uniform_filter1d(f, n_lp, axis=0, mode="nearest")
        w = uniform_filter1d(w, n_lp, axis=0, mode="nearest")
    if not test.per_axis:
        f, w = np.linalg.norm(f, axis=1), np.linalg.norm(w, axis=1)
    size = test._samples(test.window_s, dt, 3)

    def largest(x: NDArray) -> NDArray:
        return x if x.ndim == 1 else x.max(axis=1)

    still = largest(_moving_std(f, size)) < test.accel_std_mps2
    if test.gyro_mean_radps is not None:
        mean = uniform_filter1d(np.abs(w), size, axis=0, mode="nearest")
        still &= largest(mean) < test.gyro_mean_radps
    if test.gyro_std_radps is not None:
        still &= largest(_moving_std(w, size)) < test.gyro_std_radps
    return still


def _checked(
    t: ArrayLike, f_p: ArrayLike, omega_ip_p: ArrayLike, test: StandstillTest | None
) -> tuple[NDArray, NDArray, NDArray, StandstillTest]:
    t = increasing_times(t, "t")
    f = as_array(f_p, "f_p", (len(t), 3))
    w = as_array(omega_ip_p, "omega_ip_p", (len(t), 3))
    if test is None:
        test = StandstillTest()
    elif not isinstance(test, StandstillTest):
        raise TypeError(f"Expected `test` to be a StandstillTest, got {type(test).__name__}")
    return t, f, w, test


def detect_standstill(
    t: ArrayLike,
    f_p: ArrayLike,
    omega_ip_p: ArrayLike,
    test: StandstillTest | None = None,
) -> NDArray[np.bool_]:
    """Flag IMU samples taken at a standstill.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], strictly increasing.
    f_p : array_like, shape (n, 3)
        Specific force [m/s^2].
    omega_ip_p : array_like, shape (n, 3)
        Angular rate [rad/s].
    test : StandstillTest, optional
        The test and its thresholds (tune them to the IMU's noise and the
        vehicle's vibration); default ``StandstillTest()``.

    Returns
    -------
    ndarray of bool, shape (n,)
        True where the sample's window passes the test (windows at the ends of
        the record are padded by repeating the first and last samples). Fewer
        than two samples are never flagged.

    Raises
    ------
    ValueError
        Times that do not increase, shapes that do not match, non-finite samples.

    Examples
    --------
    >>> t = np.arange(200) * 0.01
    >>> f = np.tile([0.0, 0.0, -9.8], (200, 1)); f[100:, 2] += np.sin(np.arange(100))
    >>> still = detect_standstill(t, f, np.zeros((200, 3)), StandstillTest(window_s=0.2))
    >>> bool(still[:80].all()), bool(still[120:].any())
    (True, False)
    """
    return _flags(*_checked(t, f_p, omega_ip_p, test))


def standstill_intervals(
    t: ArrayLike,
    f_p: ArrayLike,
    omega_ip_p: ArrayLike,
    test: StandstillTest | None = None,
) -> list[tuple[float, float]]:
    """The stretches at rest, as ``(start, end)`` times [s].

    The runs of samples that :func:`detect_standstill` flags, each shortened by
    ``test.shrink_s`` at both ends, those lasting at least ``test.min_duration_s``.

    Parameters
    ----------
    t, f_p, omega_ip_p, test
        As in :func:`detect_standstill`.

    Returns
    -------
    list of (float, float)
        In time order.

    Examples
    --------
    A vibrating IMU at rest, then moving: the per-axis test on low-passed data
    sees through the vibration.

    >>> t = np.arange(600) * 0.01
    >>> f = np.tile([0.0, 0.0, -9.8], (600, 1)); f[300:, 0] += np.sin(np.arange(300) / 20)
    >>> w = 0.03 * np.sin(np.arange(600)[:, None] * 2.0) * np.ones(3)  # vibration
    >>> test = StandstillTest(per_axis=True, lowpass_s=0.2, accel_std_mps2=0.06,
    ...     gyro_mean_radps=None, gyro_std_radps=np.radians(0.25), min_duration_s=1.0,
    ...     shrink_s=0.25, centred_windows=False)
    >>> [(round(a, 2), round(b, 2)) for a, b in standstill_intervals(t, f, w, test)]
    [(0.25, 2.32)]
    """
    t, f, w, test = _checked(t, f_p, omega_ip_p, test)
    still = _flags(t, f, w, test)
    d = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    out = []
    for a, b in zip(starts, stops, strict=True):
        ta, tb = float(t[a]) + test.shrink_s, float(t[b]) - test.shrink_s
        if tb - ta >= test.min_duration_s:
            out.append((ta, tb))
    return out


def level(f_p_mean: ArrayLike) -> tuple[float, float]:
    """Roll and pitch [rad] from the mean specific force of an IMU at rest.

    At rest ``f_p = -C_pn^T g_n = C_np [0, 0, -g]``, so
    ``roll = atan2(-f_y, -f_z)``, ``pitch = atan2(f_x, sqrt(f_y^2 + f_z^2))``.

    Examples
    --------
    Right side down by about 5.8 deg, level in pitch:

    >>> [round(float(np.degrees(a)), 3) for a in level([0.0, -1.0, -9.8])]
    [5.826, 0.0]
    """
    f = as_array(f_p_mean, "f_p_mean", (3,))
    norm = np.linalg.norm(f)
    if not 5.0 < norm < 15.0:
        raise ValueError(
            f"Expected `f_p_mean` of an IMU at rest in m/s^2 (|f| ~ 9.8), got |f| = {norm:.4g}"
            " (g passed where m/s^2 are expected?)"
        )
    roll = float(np.arctan2(-f[1], -f[2]))
    pitch = float(np.arctan2(f[0], np.hypot(f[1], f[2])))
    return roll, pitch


def gyrocompass(f_p_mean: ArrayLike, omega_ip_p_mean: ArrayLike) -> float:
    """Yaw [rad] from the mean angular rate at rest, after levelling.

    The rate, rotated into the levelled frame, has the horizontal Earth-rate
    component ``W cos(lat)`` pointing north: ``yaw = atan2(-w_y', w_x')``.
    Needs gyros whose bias is well below ``W cos(lat)`` (15 deg/h at the equator):
    tactical grade or better.
    """
    roll, pitch = level(f_p_mean)
    w = as_array(omega_ip_p_mean, "omega_ip_p_mean", (3,))
    w_l = euler_to_dcm(roll, pitch, 0.0) @ w  # levelled, heading still unknown
    return float(np.arctan2(-w_l[1], w_l[0]))


def heading_from_velocity(v_n: ArrayLike, *, min_speed_mps: float = 2.0) -> float:
    """Yaw [rad] of a vehicle moving forward, from its NED velocity.

    Raises if the horizontal speed is below ``min_speed_mps``.
    """
    v = as_array(v_n, "v_n", (3,))
    speed = float(np.hypot(v[0], v[1]))
    if speed < min_speed_mps:
        raise ValueError(
            f"Expected a horizontal speed of at least {min_speed_mps} m/s for a heading, "
            f"got {speed:.3g} m/s"
        )
    return float(np.arctan2(v[1], v[0]))


def coarse_alignment(
    f_p: ArrayLike, omega_ip_p: ArrayLike, *, yaw: float | None = None
) -> tuple[float, float, float]:
    """Roll, pitch and yaw [rad] from samples at rest: levelling, then gyrocompassing
    unless ``yaw`` is given (e.g. from GNSS velocity or a known orientation)."""
    f = as_array(f_p, "f_p", (None, 3)).mean(axis=0)
    w = as_array(omega_ip_p, "omega_ip_p", (None, 3)).mean(axis=0)
    roll, pitch = level(f)
    return roll, pitch, gyrocompass(f, w) if yaw is None else float(yaw)
