"""Initialisation: standstill detection, levelling, gyrocompassing, a state to start from.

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
- :func:`static_initialisation` and :func:`moving_initialisation` return an
  :class:`Initialisation`: a :class:`~insgnss.strapdown.NavState` at the IMU
  (antenna lever arm removed) with the sigmas of its errors, which the filter
  takes as :meth:`Initialisation.initial_sigmas` or
  :meth:`Initialisation.covariance`. At rest: levelling, then gyrocompassing
  where :func:`gyrocompass_sigma` allows (at most
  :data:`MAX_GYROCOMPASS_SIGMA_RAD`), else the first GNSS course carried back
  through the gyros; in motion: the GNSS course, and the tilt from the specific
  force against the GNSS acceleration. GNSS fixes come as plain arrays
  (:class:`GnssTrack`). ``docs/initialisation.md`` has the formulas, their
  sources and the measured figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import uniform_filter1d

from . import earth
from ._validate import as_array, increasing_times, lever_arm, positive, readonly, scalar
from .attitude import euler_to_dcm, quat_cumprod, quat_from_rotvec, quat_to_dcm, rodrigues
from .ekf import FilterConfig, InitialSigmas, initial_covariance
from .imu import ImuSpec
from .measurements import wrap_angle
from .strapdown import NavState

__all__ = [
    "StandstillTest",
    "detect_standstill",
    "standstill_intervals",
    "level",
    "gyrocompass",
    "heading_from_velocity",
    "coarse_alignment",
    "MAX_GYROCOMPASS_SIGMA_RAD",
    "GnssTrack",
    "Initialisation",
    "levelling_sigma",
    "gyrocompass_sigma",
    "static_initialisation",
    "moving_initialisation",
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


# --- initialisation: a navigation state and its uncertainty ----------------------------

#: Default largest predicted gyrocompassing heading sigma for which
#: :func:`static_initialisation` gyrocompasses (``heading="auto"``) [rad]: 2 deg,
#: so that the 3-sigma heading error (6 deg) stays inside the small-angle error
#: model of the filter (``sin 6 deg`` differs from 6 deg in radians by 0.2 %).
MAX_GYROCOMPASS_SIGMA_RAD = float(np.radians(2.0))


@dataclass(frozen=True, eq=False)
class GnssTrack:
    """GNSS antenna fixes as plain arrays: what the initialisation reads.

    A thin adaptor from a receiver solution (e.g. ``insgnss.io`` readers)
    belongs in the workflows; :mod:`insgnss.align` takes only arrays.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Epoch times of the positions [s], strictly increasing, on the IMU's time base.
    r_e : ndarray, shape (m, 3)
        Antenna positions, ECEF [m].
    v_n : ndarray, shape (m, 3)
        Antenna velocities relative to the Earth, local NED [m/s].
    sigma_r_n : ndarray, shape (m, 3)
        Standard deviations of the positions, NED [m], > 0 (a scalar or a
        (3,) vector is broadcast).
    sigma_v_n : ndarray, shape (m, 3)
        Standard deviations of the velocities, NED [m/s], > 0 (broadcast likewise).
    velocity_time_offset_s : float
        Added to ``t`` to get the instant each velocity describes [s] (a
        receiver whose velocity lags by ``c`` needs ``-c``; see
        :func:`insgnss.workflows.realdata.velocity_latency`).

    Raises
    ------
    ValueError
        Shapes that do not match, non-finite values, times that do not
        increase, sigmas that are not positive, an offset beyond +-10 s.
    """

    t: NDArray[np.float64]
    r_e: NDArray[np.float64]
    v_n: NDArray[np.float64]
    sigma_r_n: NDArray[np.float64]
    sigma_v_n: NDArray[np.float64]
    velocity_time_offset_s: float = 0.0

    def __post_init__(self) -> None:
        t = increasing_times(self.t, "t")
        m = len(t)
        if m == 0:
            raise ValueError("Expected `t` to hold at least one epoch, got none")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "r_e", as_array(self.r_e, "r_e", (m, 3)))
        object.__setattr__(self, "v_n", as_array(self.v_n, "v_n", (m, 3)))
        for name in ("sigma_r_n", "sigma_v_n"):
            s = positive(getattr(self, name), name)
            try:
                s = np.broadcast_to(s, (m, 3)).copy()
            except ValueError:
                raise ValueError(
                    f"Expected `{name}` of shape ({m}, 3), (3,) or a scalar, got {s.shape}"
                ) from None
            object.__setattr__(self, name, s)
        off = scalar(self.velocity_time_offset_s, "velocity_time_offset_s")
        if abs(off) > 10.0:
            raise ValueError(
                f"Expected `velocity_time_offset_s` within +-10 s, got {off:.6g} (milliseconds?)"
            )
        object.__setattr__(self, "velocity_time_offset_s", off)

    @classmethod
    def from_geodetic(
        cls,
        t: ArrayLike,
        lat: ArrayLike,
        lon: ArrayLike,
        h: ArrayLike,
        v_n: ArrayLike,
        sigma_r_n: ArrayLike,
        sigma_v_n: ArrayLike,
        *,
        velocity_time_offset_s: float = 0.0,
    ) -> GnssTrack:
        """From latitude, longitude [rad] and ellipsoidal height [m] (shape (m,) each)."""
        lat_a = as_array(lat, "lat", (None,))
        r_e = earth.geodetic_to_ecef(lat_a, as_array(lon, "lon", lat_a.shape),
                                     as_array(h, "h", lat_a.shape))
        return cls(as_array(t, "t"), r_e, as_array(v_n, "v_n"), as_array(sigma_r_n, "sigma_r_n"),
                   as_array(sigma_v_n, "sigma_v_n"), velocity_time_offset_s)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def t_v(self) -> NDArray[np.float64]:
        """The instants the velocities describe, ``t + velocity_time_offset_s`` [s]."""
        return self.t + self.velocity_time_offset_s

    @property
    def speed_mps(self) -> NDArray[np.float64]:
        """Horizontal speed [m/s], shape (m,)."""
        return np.hypot(self.v_n[:, 0], self.v_n[:, 1])


@dataclass(frozen=True, eq=False)
class Initialisation:
    """An initial navigation state with the standard deviations of its errors.

    Attributes
    ----------
    nav : NavState
        The state at ``nav.t`` (at the IMU, not the antenna).
    sigma_r_n_m : ndarray, shape (3,)
        Position sigmas, NED [m].
    sigma_v_n_mps : ndarray, shape (3,)
        Velocity sigmas, NED [m/s].
    sigma_att_rad : ndarray, shape (3,)
        Roll, pitch and yaw sigmas [rad]: roll and pitch are the tilts about the
        body's forward and right axes levelled (the horizontal axes turned by the
        yaw), yaw about down.
    method : str
        ``"static, gyrocompassing"``, ``"static, course carried back"`` or
        ``"in motion"``.
    t_heading : float
        When the heading information was taken [s]: the end of the standstill
        (gyrocompassing), the speed-weighted mean time of the course epochs, or
        the GNSS epoch of an in-motion alignment.
    gyrocompass_sigma_rad : float
        Heading sigma gyrocompassing would have given at this standstill
        [rad] (:func:`gyrocompass_sigma`; NaN in motion): the number the
        decision was made on.
    speed_mps : float
        Horizontal speed at the heading epoch(s) [m/s] (0 when gyrocompassing).
    accel_n_mps2 : ndarray, shape (3,)
        The GNSS acceleration used for the tilt, NED [m/s^2] (zeros at rest).
    """

    nav: NavState
    sigma_r_n_m: NDArray[np.float64]
    sigma_v_n_mps: NDArray[np.float64]
    sigma_att_rad: NDArray[np.float64]
    method: str
    t_heading: float
    gyrocompass_sigma_rad: float
    speed_mps: float
    accel_n_mps2: NDArray[np.float64]

    def __post_init__(self) -> None:
        if not isinstance(self.nav, NavState):
            raise TypeError(f"Expected `nav` to be a NavState, got {type(self.nav).__name__}")
        for name in ("sigma_r_n_m", "sigma_v_n_mps", "sigma_att_rad"):
            object.__setattr__(self, name, readonly(positive(
                as_array(getattr(self, name), name, (3,)), name).copy()))
        object.__setattr__(self, "accel_n_mps2",
                           readonly(as_array(self.accel_n_mps2, "accel_n_mps2", (3,)).copy()))

    def initial_sigmas(self, **sensor_sigmas: float | None) -> InitialSigmas:
        """The filter's scalar :class:`~insgnss.ekf.InitialSigmas` from these sigmas.

        Position and velocity: the largest NED component; tilt: the larger of
        roll and pitch; yaw as is (the scalar form cannot hold more). For the
        exact blocks use :meth:`covariance`.

        Parameters
        ----------
        **sensor_sigmas
            ``accel_bias_mps2``, ``gyro_bias_radps``, ``gravity_mps2`` passed on.
        """
        s = self.sigma_att_rad
        return InitialSigmas(
            position_m=float(self.sigma_r_n_m.max()),
            velocity_mps=float(self.sigma_v_n_mps.max()),
            tilt_rad=float(max(s[0], s[1])),
            yaw_rad=float(s[2]),
            **sensor_sigmas,
        )

    def covariance(self, config: FilterConfig) -> NDArray[np.float64]:
        """The initial covariance ``P0`` for ``ErrorStateEKF(self.nav, config, P0)``.

        :func:`insgnss.ekf.initial_covariance` with ``config``'s sensor and aux
        blocks, and the navigation blocks from these sigmas: position and
        velocity ``C_ne diag(sigma^2) C_ne^T``; attitude (``psi_e``, the psi
        angle of ``docs/conventions.md``) ``C_ne R_z(yaw) diag(sigma_roll^2,
        sigma_pitch^2, sigma_yaw^2) R_z(yaw)^T C_ne^T`` (the tilts about the
        levelled body axes, a small-pitch approximation). No correlations
        between the blocks.

        Parameters
        ----------
        config : FilterConfig

        Returns
        -------
        ndarray, shape (dim, dim)
            For ``config.state_layout``.
        """
        if not isinstance(config, FilterConfig):
            raise TypeError(f"Expected `config` to be a FilterConfig, got {type(config).__name__}")
        P = initial_covariance(self.nav, config)
        lay = config.state_layout
        Cne = self.nav.C_ne
        yaw = float(self.nav.euler[2])
        Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0],
                       [0.0, 0.0, 1.0]])
        if config.frame == "n":  # the n-frame blocks (dr_n, dv_n, phi_n) are NED already
            Cne = np.eye(3)
        blocks = ("dr_n", "dv_n", "phi_n") if config.frame == "n" else ("dx_e", "dv_e", "psi_e")
        for block, cov_n in zip(blocks, (np.diag(self.sigma_r_n_m**2),
                                         np.diag(self.sigma_v_n_mps**2),
                                         Rz @ np.diag(self.sigma_att_rad**2) @ Rz.T),
                                strict=True):
            P[lay[block], lay[block]] = Cne @ cov_n @ Cne.T
        return P

    def summary(self) -> str:
        """One line: method, attitude and sigmas [deg], position and velocity sigmas."""
        e = np.degrees(self.nav.euler)
        s = np.degrees(self.sigma_att_rad)
        return (f"Initialisation({self.method}, t={self.nav.t:.3f} s, roll/pitch/yaw "
                f"{e[0]:.2f}/{e[1]:.2f}/{e[2]:.2f} deg, sigma {s[0]:.2f}/{s[1]:.2f}/{s[2]:.2f} deg,"
                f" sigma_r {float(self.sigma_r_n_m.max()):.3g} m, "
                f"sigma_v {float(self.sigma_v_n_mps.max()):.3g} m/s)")

    def __repr__(self) -> str:
        return self.summary()


def levelling_sigma(spec: ImuSpec, duration_s: float, pitch: float = 0.0) -> tuple[float, float]:
    """Roll and pitch sigmas [rad] of levelling over a standstill of ``duration_s``.

    The mean specific force over ``T`` errs by the accelerometer bias (the
    spec's total prior, turn-on and in-run, ``sigma_b``) and by the mean of
    the white noise, ``vrw / sqrt(T)``: ``sigma_f^2 = sigma_b^2 + vrw^2 / T``.
    Linearising :func:`level` (``roll = atan2(-f_y, -f_z)``, ``pitch =
    atan2(f_x, sqrt(f_y^2 + f_z^2))``) gives ``sigma_pitch = sigma_f / g`` and
    ``sigma_roll = sigma_f / (g cos(pitch))``: the levelling error of Groves
    (2013, 2nd ed.) sec. 5.6.2 and Titterton and Weston (2004, 2nd ed.) ch. 10 on
    coarse ground alignment (a horizontal accelerometer bias ``b`` tilts the
    levelled frame by ``b / g``). Vibration
    beyond the spec's white noise is not in it.

    Parameters
    ----------
    spec : ImuSpec
    duration_s : float
        Length of the standstill [s], > 0.
    pitch : float
        Pitch [rad].

    Examples
    --------
    >>> from insgnss.imu import TACTICAL
    >>> [round(float(np.degrees(s)), 4) for s in levelling_sigma(TACTICAL, 60.0)]
    [0.0173, 0.0173]
    """
    if not isinstance(spec, ImuSpec):
        raise TypeError(f"Expected `spec` to be an ImuSpec, got {type(spec).__name__}")
    T = float(positive(duration_s, "duration_s"))
    sf = float(np.hypot(spec.accel_bias_total_sigma, spec.accel_vrw / np.sqrt(T)))
    g = _G_LEVEL
    return sf / (g * abs(np.cos(scalar(pitch, "pitch")))), sf / g


_G_LEVEL = 9.80665  # the sigma formulas' g [m/s^2]: |g| varies by 0.5 % over the Earth


def gyrocompass_sigma(
    spec: ImuSpec,
    lat: float,
    duration_s: float,
    *,
    tilt_sigma_rad: tuple[float, float] = (0.0, 0.0),
    yaw: float = 0.0,
) -> float:
    """Heading sigma [rad] of gyrocompassing over a standstill of ``duration_s``.

    After levelling, the yaw is the direction of the horizontal Earth rate
    ``W cos(lat)`` (:func:`gyrocompass`). The horizontal gyro error
    perpendicular to it turns the heading by ``dw / (W cos lat)``, and a tilt
    ``e`` of the levelled frame brings in ``e W sin(lat)`` of the vertical
    Earth rate (``e tan(lat)`` in heading)::

        sigma_yaw^2 = (sigma_g^2 + arw^2 / T) / (W cos lat)^2
                      + tan(lat)^2 (cos(yaw)^2 sigma_roll^2 + sin(yaw)^2 sigma_pitch^2)

    with ``sigma_g`` the spec's total gyro-bias prior and ``arw / sqrt(T)`` the
    mean of the white noise: Groves (2013, 2nd ed.) sec. 5.6.2, Titterton and
    Weston (2004, 2nd ed.) ch. 10 on coarse ground alignment (heading error
    ``dw_E / (W cos L)`` plus the tilt term).
    This is the criterion of :func:`static_initialisation`: gyrocompassing
    where the sigma is at most :data:`MAX_GYROCOMPASS_SIGMA_RAD` (2 deg). At
    48.8 deg latitude a 2 deg sigma needs a gyro good to 0.35 deg/h (bias and
    ``arw / sqrt(T)`` together): navigation grade, or a calibrated tactical
    one; a consumer MEMS gyro (100 deg/h) cannot.

    Parameters
    ----------
    spec : ImuSpec
    lat : float
        Latitude [rad], within +-pi/2.
    duration_s : float
        Length of the standstill [s], > 0.
    tilt_sigma_rad : (float, float)
        Roll and pitch sigmas of the levelling [rad] (:func:`levelling_sigma`).
    yaw : float
        Yaw [rad] (weights the two tilts).

    Returns
    -------
    float
        [rad]; ``inf`` at a pole.

    Examples
    --------
    >>> from insgnss.imu import NAVIGATION, TACTICAL
    >>> lat = np.radians(48.78)
    >>> round(float(np.degrees(gyrocompass_sigma(NAVIGATION, lat, 120.0))), 3)
    0.072
    >>> round(float(np.degrees(gyrocompass_sigma(TACTICAL, lat, 120.0))), 2)
    6.43
    """
    if not isinstance(spec, ImuSpec):
        raise TypeError(f"Expected `spec` to be an ImuSpec, got {type(spec).__name__}")
    lat = scalar(lat, "lat")
    if abs(lat) > np.pi / 2 + 1e-12:
        raise ValueError(f"Expected `lat` in radians within +-pi/2, got {lat:.6g} (degrees?)")
    T = float(positive(duration_s, "duration_s"))
    sr, sp = (float(s) for s in positive(as_array(tilt_sigma_rad, "tilt_sigma_rad", (2,)),
                                         "tilt_sigma_rad", allow_zero=True))
    horiz = earth.OMEGA_IE * np.cos(lat)
    if horiz <= 1e-12 * earth.OMEGA_IE:  # a pole (cos(pi/2) is 6e-17, not 0)
        return float("inf")
    sg2 = spec.gyro_bias_total_sigma**2 + spec.gyro_arw**2 / T
    y = scalar(yaw, "yaw")
    tilt2 = np.cos(y) ** 2 * sr**2 + np.sin(y) ** 2 * sp**2
    return float(np.sqrt(sg2 / horiz**2 + np.tan(lat) ** 2 * tilt2))


# --- internals of the initialisation ------------------------------------------------------

class _Imu:
    """Checked increments: interval edges, increments and their lengths."""

    def __init__(self, t: ArrayLike, dtheta_p: ArrayLike, dv_p: ArrayLike,
                 t_start: float | None) -> None:
        t_end = increasing_times(t, "t")
        n = len(t_end)
        if n < 2:
            raise ValueError(f"Expected at least 2 IMU increments in `t`, got {n}")
        self.dth = as_array(dtheta_p, "dtheta_p", (n, 3))
        self.dv = as_array(dv_p, "dv_p", (n, 3))
        t0 = float(2.0 * t_end[0] - t_end[1]) if t_start is None else scalar(t_start, "t_start")
        if not t0 < t_end[0]:
            raise ValueError(
                f"Expected `t_start` before t[0] = {t_end[0]:.6f} s, got {t0:.6f} s"
            )
        self.edges = np.concatenate([[t0], t_end])
        self.dt = np.diff(self.edges)

    def inside(self, a: float, b: float) -> NDArray[np.intp]:
        """Indices of the increments lying wholly in ``[a, b]``."""
        tol = 1e-9
        return np.flatnonzero((self.edges[:-1] >= a - tol) & (self.edges[1:] <= b + tol))

    def index_at(self, t: float, name: str) -> int:
        """Number of increments ending at or before ``t`` (the edge nearest ``t``)."""
        if not self.edges[0] - 1e-9 <= t <= self.edges[-1] + 1e-9:
            raise ValueError(
                f"Expected `{name}` inside the IMU data [{self.edges[0]:.3f}, "
                f"{self.edges[-1]:.3f}] s, got {t:.3f} s"
            )
        return int(np.argmin(np.abs(self.edges - t)))

    def carry(self, k0: int, k1: int, C0_nb: NDArray, bias_p: NDArray,
              omega_in_n: NDArray) -> NDArray:
        """Attitudes ``C_nb`` at the edges ``k0..k1`` (either direction) from ``C0_nb`` at k0.

        ``C_nb(t_k) = exp(-[omega_in_n (t_k - t_k0) x]) C0_nb prod exp([(dtheta_i - b dt_i) x])``:
        the body turning by the bias-corrected increments, the n frame at the
        constant ``omega_in_n`` (rotations about one axis commute, so its part
        is one rotation; no transport rate). Backwards the increments are undone.
        """
        if k1 >= k0:
            i = np.arange(k0, k1)
            phi = self.dth[i] - bias_p * self.dt[i, None]
        else:
            i = np.arange(k0 - 1, k1 - 1, -1)
            phi = -(self.dth[i] - bias_p * self.dt[i, None])
        q = np.ones((4, len(i) + 1)) * np.array([[0.0], [0.0], [0.0], [1.0]])
        if len(i):
            q[:, 1:] = quat_cumprod(quat_from_rotvec(phi.T))
        B = quat_to_dcm(q.T)
        step = 1 if k1 >= k0 else -1
        elapsed = self.edges[np.arange(k0, k1 + step, step)] - self.edges[k0]
        N = rodrigues(-elapsed[:, None] * omega_in_n)
        return np.asarray(N @ C0_nb @ B)


def _omega_in_n(lat: float, v_n: NDArray | None = None, r_e: NDArray | None = None) -> NDArray:
    """Earth rate (plus transport rate if ``v_n`` and ``r_e`` are given) in NED [rad/s]."""
    w = earth.OMEGA_IE * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    if v_n is not None and r_e is not None:
        h = float(earth.ecef_to_geodetic(r_e).h)
        M, N = (float(x) for x in earth.radii(lat))
        w = w + np.array([v_n[1] / (N + h), -v_n[0] / (M + h),
                          -v_n[1] * np.tan(lat) / (N + h)])
    return w


def _geodetic(r_e: NDArray) -> tuple[float, float, float]:
    g = earth.ecef_to_geodetic(r_e)
    return float(g.lat), float(g.lon), float(g.h)


def _check_inputs(gnss: object, spec: object, lever_arm_p: ArrayLike) -> NDArray:
    if not isinstance(gnss, GnssTrack):
        raise TypeError(f"Expected `gnss` to be a GnssTrack, got {type(gnss).__name__}")
    if not isinstance(spec, ImuSpec):
        raise TypeError(f"Expected `spec` to be an ImuSpec, got {type(spec).__name__}")
    return lever_arm(lever_arm_p, "lever_arm_p")


def _lateral_sigma(sigma_v_n: NDArray, v_n: NDArray) -> NDArray:
    """Velocity sigma across the horizontal track [m/s], per epoch."""
    psi = np.arctan2(v_n[..., 1], v_n[..., 0])
    return np.sqrt((sigma_v_n[..., 0] * np.sin(psi)) ** 2 + (sigma_v_n[..., 1] * np.cos(psi)) ** 2)


def _triad(f_p: NDArray, f_n: NDArray, x_n: NDArray) -> NDArray:
    """``C_nb`` that maps ``f_p`` onto the direction of ``f_n`` exactly and puts the body's
    forward axis in the plane of ``f_n`` and ``x_n`` (TRIAD, the force first;
    Shuster and Oh 1981)."""
    def frame(a: NDArray, b: NDArray) -> NDArray:
        t1 = a / np.linalg.norm(a)
        t2 = np.cross(a, b)
        t2 = t2 / np.linalg.norm(t2)
        return np.column_stack([t1, t2, np.cross(t1, t2)])

    return frame(f_n, x_n) @ frame(f_p, np.array([1.0, 0.0, 0.0])).T


def _circular_mean(angles: NDArray, weights: NDArray) -> tuple[float, float]:
    """Weighted mean angle and the weighted RMS of the residuals [rad]."""
    m = float(np.angle(np.sum(weights * np.exp(1j * angles))))
    res = wrap_angle(angles - m)
    return m, float(np.sqrt(np.sum(weights * res**2) / np.sum(weights)))


def _yaw(C_nb: NDArray) -> NDArray:
    return np.arctan2(C_nb[..., 1, 0], C_nb[..., 0, 0])


def static_initialisation(
    t: ArrayLike,
    dtheta_p: ArrayLike,
    dv_p: ArrayLike,
    gnss: GnssTrack,
    spec: ImuSpec,
    standstill: tuple[float, float],
    *,
    lever_arm_p: ArrayLike = (0.0, 0.0, 0.0),
    t_start: float | None = None,
    t_nav: float | None = None,
    heading: str = "auto",
    max_gyrocompass_sigma_rad: float = MAX_GYROCOMPASS_SIGMA_RAD,
    course_min_speed_mps: float = 0.5,
    course_window_s: float = 2.0,
    course_until_s: float | None = None,
    heading_extra_sigma_rad: float = float(np.radians(1.0)),
    rest_velocity_sigma_mps: float = 0.02,
) -> Initialisation:
    """Initial state of a vehicle at rest: levelling, then gyrocompassing or the first course.

    1. **Levelling** (:func:`level`) on the mean specific force of the
       increments inside ``standstill``; sigmas :func:`levelling_sigma`.
    2. **Heading.** The predicted gyrocompassing sigma
       (:func:`gyrocompass_sigma`: gyro bias and white noise over the
       standstill against the horizontal Earth rate, plus the tilt term) decides:
       with ``heading="auto"`` the yaw is gyrocompassed (:func:`gyrocompass`)
       if that sigma is at most ``max_gyrocompass_sigma_rad``, else it comes
       from the **first motion**: the GNSS course over ground of the epochs
       after the standstill whose speed is at least ``course_min_speed_mps``,
       from the first of them over ``course_window_s`` (and not after
       ``course_until_s``), each epoch's velocity taken to the IMU (lever arm,
       ``v_imu = v_ant - C_nb (omega x l)``), and the yaw the gyros turned
       between ``t_nav`` and each epoch removed (the attitude carried through
       the gyros, their bias the mean rate at rest minus the Earth rate, the n
       frame turning at the Earth rate): ``yaw0 = course_k - (yaw(t_k) -
       yaw0)``, averaged with weights ``(speed / sigma_lateral)^2``.
    3. **Position**: the mean antenna fix inside the standstill (the nearest
       fix within 1 s of it if none) minus the lever arm, ``r_imu = r_ant -
       C_ne C_nb l_p``; velocity zero.

    Sigmas: levelling as in :func:`levelling_sigma`; gyrocompassing as in
    :func:`gyrocompass_sigma`; the carried course as ``sqrt(s_c^2 + (s_b dt)^2
    + arw^2 dt + q_b dt^3 / 3 + (k_g dpsi)^2 + s_x^2)``: the course sigma
    ``s_c`` (the inverse-variance combination of ``sigma_lateral / speed``, or
    the spread of the epochs over ``sqrt(n)`` if larger), the bias left after
    the rest ``s_b = arw / sqrt(T)`` over the carry time ``dt``, the angle
    random walk, the in-run bias drift (PSD ``q_b``), the gyro scale factor
    ``k_g`` times the yaw turned, and ``heading_extra_sigma_rad`` (``s_x``:
    the body's forward axis against the direction of travel, side slip). The
    position sigma is the RMS of the fixes' sigmas (not divided by their
    number: RTK errors are correlated in time); the velocity sigma
    ``rest_velocity_sigma_mps``.

    Parameters
    ----------
    t : array_like, shape (n,)
        End times of the IMU intervals [s], strictly increasing, on the GNSS time base.
    dtheta_p, dv_p : array_like, shape (n, 3)
        Angle [rad] and velocity [m/s] increments, body axes FRD.
    gnss : GnssTrack
        Antenna fixes.
    spec : ImuSpec
        The IMU's error specification (its biases and noises make the sigmas).
    standstill : (float, float)
        Start and end of a stretch at rest [s] (e.g. from :func:`standstill_intervals`).
    lever_arm_p : array_like, shape (3,)
        From the IMU to the antenna, body axes FRD [m].
    t_start : float, optional
        Start of the first IMU interval [s]; default ``2 t[0] - t[1]``.
    t_nav : float, optional
        Time of the returned state [s] (snapped to the nearest IMU interval
        edge), at most the end of the standstill, with the vehicle at rest
        from it to the standstill; default the start of the standstill.
    heading : {"auto", "gyrocompass", "course"}
        How the yaw is found ("auto": by the criterion above).
    max_gyrocompass_sigma_rad : float
        The criterion [rad], default :data:`MAX_GYROCOMPASS_SIGMA_RAD` (2 deg).
    course_min_speed_mps, course_window_s, course_until_s : float
        The course epochs: speed threshold [m/s], window from the first
        epoch fast enough [s], and a time after which no epoch is used [s]
        (e.g. the start of a GNSS outage).
    heading_extra_sigma_rad : float
        Added in quadrature to the heading sigma from the course [rad].
    rest_velocity_sigma_mps : float
        Velocity sigma at rest [m/s] (an idling car rocks).

    Returns
    -------
    Initialisation

    Raises
    ------
    ValueError
        A standstill with fewer than 2 IMU intervals or outside the data, no
        fix near it, a mean specific force that is not about g, no epoch fast
        enough for the course (the message gives the fastest), an unknown
        ``heading``; the checks of :class:`GnssTrack` and the IMU arrays.

    Examples
    --------
    A navigation-grade IMU at rest, levelled and gyrocompassed:

    >>> from insgnss.imu import NAVIGATION
    >>> lat, yaw = np.radians(48.0), np.radians(30.0)
    >>> C_pn = euler_to_dcm(0.0, 0.0, yaw).T
    >>> r = earth.geodetic_to_ecef(lat, 0.2, 300.0)
    >>> f = C_pn @ earth.C_ne(lat, 0.2).T @ earth.gravity_e(r) * -1.0
    >>> w = C_pn @ (earth.OMEGA_IE * np.array([np.cos(lat), 0.0, -np.sin(lat)]))
    >>> t = np.arange(1, 6001) * 0.01
    >>> gnss = GnssTrack([30.0], [r], [[0.0, 0.0, 0.0]], 0.02, 0.02)
    >>> init = static_initialisation(t, np.tile(w * 0.01, (6000, 1)),
    ...     np.tile(f * 0.01, (6000, 1)), gnss, NAVIGATION, (0.0, 60.0))
    >>> init.method, round(float(np.degrees(init.nav.euler[2])), 6)
    ('static, gyrocompassing', 30.0)
    """
    lever = _check_inputs(gnss, spec, lever_arm_p)
    imu = _Imu(t, dtheta_p, dv_p, t_start)
    a, b = (float(x) for x in as_array(standstill, "standstill", (2,)))
    if not b > a:
        raise ValueError(f"Expected `standstill` (start, end) with end > start, got ({a}, {b})")
    if heading not in ("auto", "gyrocompass", "course"):
        raise ValueError(
            f"Expected `heading` 'auto', 'gyrocompass' or 'course', got {heading!r}"
        )
    for name, val in (("max_gyrocompass_sigma_rad", max_gyrocompass_sigma_rad),
                      ("course_min_speed_mps", course_min_speed_mps),
                      ("course_window_s", course_window_s),
                      ("rest_velocity_sigma_mps", rest_velocity_sigma_mps)):
        positive(val, name)
    positive(heading_extra_sigma_rad, "heading_extra_sigma_rad", allow_zero=True)
    idx = imu.inside(a, b)
    if len(idx) < 2:
        raise ValueError(
            f"Expected `standstill` ({a:.3f}, {b:.3f}) s to hold at least 2 IMU intervals, "
            f"got {len(idx)} (the IMU data span {imu.edges[0]:.3f}-{imu.edges[-1]:.3f} s)"
        )
    T = float(imu.dt[idx].sum())
    f_mean = imu.dv[idx].sum(axis=0) / T
    w_mean = imu.dth[idx].sum(axis=0) / T
    roll, pitch = level(f_mean)
    sr, sp = levelling_sigma(spec, T, pitch)

    in_win = (gnss.t >= a) & (gnss.t <= b)
    if not in_win.any():
        gap = np.minimum(np.abs(gnss.t - a), np.abs(gnss.t - b))
        k = int(np.argmin(gap))
        if gap[k] > 1.0:
            raise ValueError(
                f"Expected a GNSS fix inside or within 1 s of `standstill` ({a:.3f}, {b:.3f}) s,"
                f" got the nearest {gap[k]:.3f} s away"
            )
        in_win[k] = True
    r_ant = gnss.r_e[in_win].mean(axis=0)
    sig_r = np.sqrt(np.mean(gnss.sigma_r_n[in_win] ** 2, axis=0))
    lat, lon, _ = _geodetic(r_ant)
    w_ie_n = _omega_in_n(lat)

    yaw_gc = gyrocompass(f_mean, w_mean)
    sig_gc = gyrocompass_sigma(spec, lat, T, tilt_sigma_rad=(sr, sp), yaw=yaw_gc)
    use_gc = heading == "gyrocompass" or (heading == "auto" and sig_gc <= max_gyrocompass_sigma_rad)

    t_nav = a if t_nav is None else scalar(t_nav, "t_nav")
    if t_nav > b + 1e-9:
        raise ValueError(
            f"Expected `t_nav` at most the standstill's end {b:.3f} s, got {t_nav:.3f} s"
        )
    k_nav = imu.index_at(t_nav, "t_nav")
    speed_used = 0.0
    if use_gc:
        yaw0, sig_yaw, t_head, method = yaw_gc, sig_gc, b, "static, gyrocompassing"
    else:
        yaw0, sig_yaw, t_head, speed_used = _course_carried_back(
            imu, gnss, spec, lever, k_nav, b, (roll, pitch), w_mean, w_ie_n, T,
            course_min_speed_mps, course_window_s, course_until_s, heading_extra_sigma_rad)
        method = "static, course carried back"
    C_ne = earth.C_ne(lat, lon)
    C_nb = euler_to_dcm(roll, pitch, yaw0)
    r_imu = r_ant - C_ne @ C_nb @ lever
    nav = NavState(float(imu.edges[k_nav]), r_imu, np.zeros(3), C_ne @ C_nb)
    return Initialisation(nav, sig_r, np.full(3, rest_velocity_sigma_mps),
                          np.array([sr, sp, sig_yaw]), method, float(t_head), float(sig_gc),
                          speed_used, np.zeros(3))


def _course_carried_back(
    imu: _Imu, gnss: GnssTrack, spec: ImuSpec, lever: NDArray, k_nav: int, t_rest_end: float,
    tilt: tuple[float, float], w_rest: NDArray, w_ie_n: NDArray, T_rest: float,
    min_speed: float, window_s: float, until: float | None, extra: float,
) -> tuple[float, float, float, float]:
    """Yaw at edge ``k_nav`` from the first course epochs, its sigma, their mean time, speed."""
    tv = gnss.t_v
    speed = gnss.speed_mps
    t_hi = float(imu.edges[-1]) if until is None else min(float(imu.edges[-1]), until)
    fast = (tv > t_rest_end) & (tv <= t_hi) & (speed >= min_speed)
    if not fast.any():
        after = (tv > t_rest_end) & (tv <= t_hi)
        top = float(speed[after].max()) if after.any() else float("nan")
        raise ValueError(
            f"Expected a GNSS epoch of at least `course_min_speed_mps` = {min_speed:.3g} m/s "
            f"between the standstill's end {t_rest_end:.3f} s and {t_hi:.3f} s for the "
            f"heading, got a top speed of {top:.3g} m/s there"
        )
    t1 = float(tv[fast][0])
    sel = np.flatnonzero(fast & (tv <= t1 + window_s))
    k_ep = np.array([imu.index_at(float(x), "course epoch") for x in tv[sel]])
    k_last = int(k_ep.max())
    roll, pitch = tilt
    yaw0 = 0.0
    for _ in range(3):  # the Earth-rate terms depend (weakly) on the yaw itself
        C0 = euler_to_dcm(roll, pitch, yaw0)
        bias = w_rest - C0.T @ w_ie_n
        C = imu.carry(k_nav, k_last, C0, bias, w_ie_n)
        C_ep = C[k_ep - k_nav]
        v_imu = gnss.v_n[sel].copy()
        for i, k in enumerate(k_ep):  # antenna velocity to the IMU: v_ant - C_nb (w_eb x l)
            j = min(max(k - 1, 0), len(imu.dt) - 1)
            w_eb = imu.dth[j] / imu.dt[j] - w_rest
            v_imu[i] -= C_ep[i] @ np.cross(w_eb, lever)
        course = np.arctan2(v_imu[:, 1], v_imu[:, 0])
        sp = np.hypot(v_imu[:, 0], v_imu[:, 1])
        sig_k = _lateral_sigma(gnss.sigma_v_n[sel], v_imu) / sp
        wts = 1.0 / sig_k**2
        yaw0, spread = _circular_mean(wrap_angle(yaw0 + course - _yaw(C_ep)), wts)
    s_course = max(1.0 / float(np.sqrt(wts.sum())), spread / float(np.sqrt(len(sel))))
    t_head = float(np.sum(wts * tv[sel]) / wts.sum())
    dt = t_head - float(imu.edges[k_nav])
    turned = float(np.abs(wrap_angle(_yaw(C_ep) - yaw0)).max())
    s_b = spec.gyro_arw / np.sqrt(T_rest)
    var = (s_course**2 + (s_b * dt) ** 2 + spec.gyro_arw**2 * abs(dt)
           + spec.gyro_bias_psd * abs(dt) ** 3 / 3.0 + (spec.gyro_scale * turned) ** 2 + extra**2)
    return float(yaw0), float(np.sqrt(var)), t_head, float(np.sum(wts * sp) / wts.sum())


def moving_initialisation(
    t: ArrayLike,
    dtheta_p: ArrayLike,
    dv_p: ArrayLike,
    gnss: GnssTrack,
    spec: ImuSpec,
    t_align: float,
    *,
    lever_arm_p: ArrayLike = (0.0, 0.0, 0.0),
    t_start: float | None = None,
    min_speed_mps: float = 5.0,
    max_rate_radps: float = float(np.radians(5.0)),
    accel_window_s: float = 2.0,
    heading_extra_sigma_rad: float = float(np.radians(1.0)),
) -> Initialisation:
    """Initial state of a moving vehicle from GNSS velocity and the specific force.

    At the first GNSS epoch ``j`` whose velocity instant is at or after
    ``t_align``, whose horizontal speed is at least ``min_speed_mps``, whose
    acceleration window lies inside the data and over which the mean angular
    rate is at most ``max_rate_radps`` (not turning: in a turn the course and
    the body's forward axis part by the time tag's error times the yaw rate,
    and at a point away from the rear axle by the turn's geometry):

    1. **Acceleration**: ``a_n`` is the least-squares slope of the GNSS
       velocities (taken to the IMU, ``v_imu = v_ant - C_nb (omega x l)``) over
       the epochs within ``accel_window_s / 2`` of epoch ``j``: a centred
       (non-causal) filter without delay, exact for a constant jerk, that
       looks ``accel_window_s / 2`` ahead. Its noise is ``sigma_a^2 = sum w_i^2
       sigma_v,i^2`` for the slope's weights ``w_i = (t_i - tbar) / sum (t_k -
       tbar)^2``.
    2. **Specific force**: ``f_n = a_n - g_n + (2 omega_ie + omega_en) x v_n``
       (the navigation equation in n, normal gravity), and in the body the
       IMU's specific force averaged with the *same* kernel (the slope of the
       velocities is the integral of the acceleration weighted by ``c_i =
       sum_{k > i} w_k`` over each GNSS interval), each increment turned by the
       gyros into the body axes of epoch ``j``. Both sides see the same average,
       so the tilt has no lag.
    3. **Attitude** by TRIAD (Shuster and Oh 1981), the force first: the body's
       ``f_p`` onto ``f_n``, its forward axis into the plane of ``f_n`` and the
       velocity (a vehicle without side slip moves along its forward axis, so
       the yaw is the course over ground).
    4. **Position and velocity** at the IMU interval edge nearest the position
       epoch: ``r_imu = r_ant - C_ne C_nb l_p`` moved by ``v dt``, the velocity
       by ``a dt``.

    Sigmas: tilt ``sigma_f / |f|`` (roll over ``cos(pitch)`` too) with
    ``sigma_f^2 = sigma_b^2 + sigma_a^2 + vrw^2 sum c_i^2 dt_i`` (accelerometer
    bias prior, GNSS acceleration noise, the accelerometers' white noise through
    the kernel); yaw ``sqrt((sigma_lateral / speed)^2 +
    heading_extra_sigma_rad^2)``; position and velocity the fix's (the velocity
    with ``sigma_a`` times the shift).

    Parameters
    ----------
    t, dtheta_p, dv_p, gnss, spec, lever_arm_p, t_start
        As in :func:`static_initialisation`.
    t_align : float
        Earliest time of the alignment [s].
    min_speed_mps : float
        Speed threshold for the heading [m/s]: the course sigma is
        ``sigma_lateral / speed`` (0.03 m/s at 5 m/s: 0.34 deg).
    max_rate_radps : float
        Largest norm of the mean angular rate over the acceleration window
        [rad/s] (default 5 deg/s; the gyro biases count in it).
    accel_window_s : float
        Length of the acceleration window [s], > 0, holding at least 3 epochs.
    heading_extra_sigma_rad : float
        Added in quadrature to the heading sigma [rad] (mounting, side slip).

    Returns
    -------
    Initialisation
        ``method`` ``"in motion"``.

    Raises
    ------
    ValueError
        No epoch from ``t_align`` on that is fast enough with a full window
        (the message gives the top speed), ``t_align`` outside the data; the
        checks of :class:`GnssTrack` and the IMU arrays.

    Examples
    --------
    A car driving level at 10 m/s on a bearing of 60 deg (gyros still, the
    specific force that of gravity alone; the Coriolis term of 1e-3 m/s^2 left
    out, which tilts the answer by 0.006 deg):

    >>> from insgnss.imu import TACTICAL
    >>> lat, yaw = np.radians(45.0), np.radians(60.0)
    >>> v_n = 10.0 * np.array([np.cos(yaw), np.sin(yaw), 0.0])
    >>> r = earth.geodetic_to_ecef(lat, 0.0, 100.0)
    >>> f_p = euler_to_dcm(0.0, 0.0, yaw).T @ (earth.C_ne(lat, 0.0).T @ -earth.gravity_e(r))
    >>> gnss = GnssTrack([1.0, 2.0, 3.0, 4.0], [r] * 4, [v_n] * 4, 0.02, 0.05)
    >>> t = np.arange(1, 501) * 0.01
    >>> init = moving_initialisation(t, np.zeros((500, 3)), np.tile(f_p * 0.01, (500, 1)),
    ...                              gnss, TACTICAL, 2.0)
    >>> init.method, round(float(np.degrees(init.nav.euler[2])), 3)
    ('in motion', 60.0)
    >>> round(float(np.degrees(init.sigma_att_rad[2])), 2)  # 0.05 / 10 rad and 1 deg
    1.04
    """
    lever = _check_inputs(gnss, spec, lever_arm_p)
    imu = _Imu(t, dtheta_p, dv_p, t_start)
    t_align = scalar(t_align, "t_align")
    positive(min_speed_mps, "min_speed_mps")
    positive(max_rate_radps, "max_rate_radps")
    W = float(positive(accel_window_s, "accel_window_s"))
    positive(heading_extra_sigma_rad, "heading_extra_sigma_rad", allow_zero=True)
    if not imu.edges[0] <= t_align < imu.edges[-1]:
        raise ValueError(
            f"Expected `t_align` inside the IMU data [{imu.edges[0]:.3f}, {imu.edges[-1]:.3f}) s,"
            f" got {t_align:.3f} s"
        )
    tv, speed = gnss.t_v, gnss.speed_mps
    half = 0.5 * W + 1e-9
    cum = np.concatenate([np.zeros((1, 3)), np.cumsum(imu.dth, axis=0)])
    j = -1
    n_turning = 0
    for cand in np.flatnonzero((tv >= t_align) & (speed >= min_speed_mps)):
        lo, hi = tv[cand] - half, tv[cand] + half
        n_win = int(np.count_nonzero((tv >= lo) & (tv <= hi)))
        if not (n_win >= 3 and lo >= imu.edges[0] and hi <= imu.edges[-1]
                and imu.edges[0] <= gnss.t[cand] <= imu.edges[-1]):
            continue
        ka, kb = imu.index_at(lo, "window"), imu.index_at(hi, "window")
        rate = np.linalg.norm(cum[kb] - cum[ka]) / (imu.edges[kb] - imu.edges[ka])
        if rate > max_rate_radps:
            n_turning += 1
            continue
        j = int(cand)
        break
    if j < 0:
        after = tv >= t_align
        top = float(speed[after].max()) if after.any() else float("nan")
        raise ValueError(
            f"Expected a GNSS epoch from `t_align` = {t_align:.3f} s on with a speed of at "
            f"least `min_speed_mps` = {min_speed_mps:.3g} m/s, 3 epochs within "
            f"`accel_window_s` / 2 inside the IMU data and a mean angular rate of at most "
            f"`max_rate_radps` = {max_rate_radps:.3g} rad/s, got none (top speed "
            f"{top:.3g} m/s; {n_turning} epochs fast enough but turning)"
        )
    J = np.flatnonzero(np.abs(tv - tv[j]) <= half)
    tJ = tv[J]
    dtJ = tJ - tJ.mean()
    wJ = dtJ / float(dtJ @ dtJ)
    cJ = np.cumsum(wJ[::-1])[::-1][1:]  # kernel on the intervals between the epochs

    k_g = imu.index_at(float(tv[j]), "GNSS epoch")
    k_pos = imu.index_at(float(gnss.t[j]), "GNSS epoch")
    k_lo = min(imu.index_at(float(tJ[0]), "window"), k_pos)
    k_hi = max(imu.index_at(float(tJ[-1]), "window"), k_pos)
    # body attitudes relative to the body at epoch j: C_{b(j) b(k)} at edges k_lo..k_hi
    fwd = imu.carry(k_g, k_hi, np.eye(3), np.zeros(3), np.zeros(3))
    back = imu.carry(k_g, k_lo, np.eye(3), np.zeros(3), np.zeros(3))
    C_rel = np.concatenate([back[::-1], fwd[1:]])  # edges k_lo..k_hi

    def rel(k: int) -> NDArray:
        return C_rel[k - k_lo]

    mids = 0.5 * (imu.edges[:-1] + imu.edges[1:])
    f_p = np.zeros(3)
    noise = 0.0
    for i in range(len(J) - 1):
        ks = np.flatnonzero((mids >= tJ[i]) & (mids < tJ[i + 1]))
        C_k = np.stack([rel(int(k)) for k in ks])
        dv_b = np.einsum("kij,kj->i", C_k, np.asarray(imu.dv[ks], dtype=np.float64))
        f_p += cJ[i] * dv_b
        noise += cJ[i] ** 2 * float(imu.dt[ks].sum())

    r_ant = gnss.r_e[j]
    lat, lon, _ = _geodetic(r_ant)
    C_ne = earth.C_ne(lat, lon)
    g_n = C_ne.T @ earth.gravity_e(r_ant)
    C_nb = np.eye(3)
    for it in range(3):  # the lever arm needs the attitude: none in the first pass
        v_imu = gnss.v_n[J].copy()
        if it > 0:
            for i, x in enumerate(tJ):
                k = imu.index_at(float(x), "window")
                q = min(max(k - 1, 0), len(imu.dt) - 1)
                w_p = imu.dth[q] / imu.dt[q]
                v_imu[i] -= C_nb @ rel(k) @ np.cross(w_p, lever)
        a_n = wJ @ v_imu
        v_j = v_imu[int(np.flatnonzero(J == j)[0])]
        # f_n = dv_n/dt - g_n + (2 omega_ie + omega_en) x v_n
        f_n = a_n - g_n + np.cross(_omega_in_n(lat) + _omega_in_n(lat, v_j, r_ant), v_j)
        C_nb = _triad(f_p, f_n, v_j)

    k_nav = k_pos
    t_nav = float(imu.edges[k_nav])
    C_nav = C_nb @ rel(k_nav)
    r_imu = r_ant - C_ne @ C_nb @ rel(k_pos) @ lever
    r_nav = r_imu + C_ne @ v_j * (t_nav - gnss.t[j])
    v_nav = v_j + a_n * (t_nav - tv[j])
    nav = NavState(t_nav, r_nav, C_ne @ v_nav, C_ne @ C_nav)

    sig_vh = np.sqrt(0.5 * (gnss.sigma_v_n[J, 0] ** 2 + gnss.sigma_v_n[J, 1] ** 2))
    sig_a = float(np.sqrt(np.sum(wJ**2 * sig_vh**2)))
    sig_f = float(np.sqrt(spec.accel_bias_total_sigma**2 + sig_a**2 + spec.accel_vrw**2 * noise))
    fmag = float(np.linalg.norm(f_n))
    pitch = float(np.arcsin(np.clip(-C_nav[2, 0], -1.0, 1.0)))
    sp_h = float(np.hypot(v_j[0], v_j[1]))
    s_course = float(_lateral_sigma(gnss.sigma_v_n[j], v_j)) / sp_h
    sig_yaw = float(np.hypot(s_course, heading_extra_sigma_rad))
    sig_att = np.array([sig_f / (fmag * abs(np.cos(pitch))), sig_f / fmag, sig_yaw])
    sig_v = np.sqrt(gnss.sigma_v_n[j] ** 2 + (sig_a * (t_nav - tv[j])) ** 2)
    return Initialisation(nav, gnss.sigma_r_n[j], sig_v, sig_att, "in motion", float(tv[j]),
                          float("nan"), sp_h, a_n)
