"""IMU error specification: one object, filled in from a datasheet, SI inside.

The same :class:`ImuSpec` drives the simulator (:mod:`insgnss.sim.trajectory`) and the
filter's error model (:mod:`insgnss.errors`), so the simulated sensors and the
model the filter assumes cannot disagree by accident.

Error model of each sensor axis (accelerometer ``a``, gyro ``w``)::

    measured = (1 + scale) * M * true + b_const + b_gm(t) + white

- ``b_const``: a random constant (turn-on bias), drawn once per run, sigma
  ``*_bias_turn_on``;
- ``b_gm``: first-order Gauss-Markov, ``b' = -b / tau + w``, steady-state sigma
  ``*_bias_sigma``, correlation time ``*_bias_tau`` (driving PSD
  ``2 sigma^2 / tau``);
- ``white``: angle / velocity random walk with densities ``gyro_arw``
  [rad/s/sqrt(Hz) = rad/sqrt(s)] and ``accel_vrw`` [m/s^2/sqrt(Hz) = m/s/sqrt(s)];
- ``scale``, ``M``: scale-factor error and misalignment (simulator only).

Unit conversions at the edge (argument names carry the units):
1 deg/sqrt(h) = pi/180/60 rad/sqrt(s); 1 m/s/sqrt(h) = 1/60 m/s/sqrt(s);
1 deg/h = pi/180/3600 rad/s; 1 micro-g = 9.80665e-6 m/s^2; 1 mGal = 1e-5 m/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._validate import num, scalar

G0 = 9.80665  #: standard gravity [m/s^2], for micro-g conversions
DEG = np.pi / 180.0
DEG_PER_HR = DEG / 3600.0  #: 1 deg/h in rad/s
DEG_PER_RT_HR = DEG / 60.0  #: 1 deg/sqrt(h) in rad/sqrt(s)
M_PER_S_PER_RT_HR = 1.0 / 60.0  #: 1 m/s/sqrt(h) in m/s/sqrt(s)
UG = G0 * 1e-6  #: 1 micro-g in m/s^2
MGAL = 1e-5  #: 1 mGal in m/s^2


_TAUS = ("gyro_bias_tau", "accel_bias_tau")
_FIELDS = (
    "gyro_arw", "accel_vrw", "gyro_bias_sigma", "gyro_bias_tau", "accel_bias_sigma",
    "accel_bias_tau", "gyro_bias_turn_on", "accel_bias_turn_on", "gyro_scale", "accel_scale",
    "misalignment",
)


def _number(value: ArrayLike, name: str, *, positive: bool = False) -> float:
    """One finite number, >= 0 (> 0 with ``positive``), named ``name`` in the error."""
    if isinstance(value, (bool, str, bytes)):
        raise TypeError(f"Expected `{name}` to be one number, got {type(value).__name__} {value!r}")
    shape = np.shape(value)
    if shape != ():
        raise TypeError(f"Expected `{name}` to be one number, got an array of shape {shape}")
    x = scalar(value, name)
    if positive and not x > 0.0:
        raise ValueError(f"Expected `{name}` to be positive, got {num(x)}")
    if x < 0.0:
        raise ValueError(f"Expected `{name}` to be non-negative, got {num(x)}")
    return x


@dataclass(frozen=True)
class ImuSpec:
    """IMU error parameters in SI units.

    Prefer :meth:`from_datasheet`, whose argument names carry datasheet units.

    Attributes
    ----------
    gyro_arw : float
        Angle random walk, white gyro noise density [rad/sqrt(s)].
    accel_vrw : float
        Velocity random walk, white accelerometer noise density [m/s/sqrt(s)].
    gyro_bias_sigma, gyro_bias_tau : float
        Gauss-Markov gyro bias: steady-state sigma [rad/s], correlation time [s].
    accel_bias_sigma, accel_bias_tau : float
        Gauss-Markov accelerometer bias: sigma [m/s^2], correlation time [s].
    gyro_bias_turn_on, accel_bias_turn_on : float
        Sigma of the random-constant bias drawn once per run [rad/s], [m/s^2].
    gyro_scale, accel_scale : float
        Sigma of the scale-factor error [-] (simulator only).
    misalignment : float
        Sigma of the axis misalignment angles [rad] (simulator only).
    name : str
        A label for reports.
    """

    gyro_arw: float
    accel_vrw: float
    gyro_bias_sigma: float
    gyro_bias_tau: float
    accel_bias_sigma: float
    accel_bias_tau: float
    gyro_bias_turn_on: float = 0.0
    accel_bias_turn_on: float = 0.0
    gyro_scale: float = 0.0
    accel_scale: float = 0.0
    misalignment: float = 0.0
    name: str = "custom"

    def __post_init__(self) -> None:
        for field in _FIELDS:
            value = _number(getattr(self, field), field, positive=field in _TAUS)
            object.__setattr__(self, field, value)
        if not isinstance(self.name, str):
            raise TypeError(f"Expected `name` to be a str, got {type(self.name).__name__}")

    @classmethod
    def from_datasheet(
        cls,
        *,
        arw_deg_per_rt_hr: float,
        vrw_m_per_s_per_rt_hr: float,
        gyro_bias_deg_per_hr: float,
        gyro_bias_corr_time_s: float,
        accel_bias_ug: float,
        accel_bias_corr_time_s: float,
        gyro_bias_turn_on_deg_per_hr: float = 0.0,
        accel_bias_turn_on_ug: float = 0.0,
        gyro_scale_ppm: float = 0.0,
        accel_scale_ppm: float = 0.0,
        misalignment_mrad: float = 0.0,
        name: str = "custom",
    ) -> ImuSpec:
        """Build a spec from datasheet units.

        Every argument is one number (a float or an int; text and arrays are a
        ``TypeError``), finite, non-negative, the correlation times positive; an
        error names the datasheet argument as passed.

        Parameters
        ----------
        arw_deg_per_rt_hr : float
            Gyro angle random walk [deg/sqrt(h)].
        vrw_m_per_s_per_rt_hr : float
            Accelerometer velocity random walk [m/s/sqrt(h)].
        gyro_bias_deg_per_hr, gyro_bias_corr_time_s : float
            Gauss-Markov gyro bias (in-run): sigma [deg/h], correlation time [s].
        accel_bias_ug, accel_bias_corr_time_s : float
            Gauss-Markov accelerometer bias: sigma [micro-g], correlation time [s].
        gyro_bias_turn_on_deg_per_hr, accel_bias_turn_on_ug : float
            Sigma of the turn-on (random constant) biases [deg/h], [micro-g].
        gyro_scale_ppm, accel_scale_ppm : float
            Sigma of the scale-factor errors [ppm].
        misalignment_mrad : float
            Sigma of the axis misalignments [mrad].
        name : str

        Examples
        --------
        >>> spec = ImuSpec.from_datasheet(arw_deg_per_rt_hr=0.1, vrw_m_per_s_per_rt_hr=0.03,
        ...     gyro_bias_deg_per_hr=1.0, gyro_bias_corr_time_s=3600.0,
        ...     accel_bias_ug=100.0, accel_bias_corr_time_s=3600.0)
        >>> round(spec.gyro_bias_sigma * 3600 * 180 / np.pi, 12)
        1.0
        """
        (
            arw_deg_per_rt_hr, vrw_m_per_s_per_rt_hr, gyro_bias_deg_per_hr, accel_bias_ug,
            gyro_bias_turn_on_deg_per_hr, accel_bias_turn_on_ug, gyro_scale_ppm,
            accel_scale_ppm, misalignment_mrad,
        ) = (
            _number(v, k)
            for k, v in (
                ("arw_deg_per_rt_hr", arw_deg_per_rt_hr),
                ("vrw_m_per_s_per_rt_hr", vrw_m_per_s_per_rt_hr),
                ("gyro_bias_deg_per_hr", gyro_bias_deg_per_hr),
                ("accel_bias_ug", accel_bias_ug),
                ("gyro_bias_turn_on_deg_per_hr", gyro_bias_turn_on_deg_per_hr),
                ("accel_bias_turn_on_ug", accel_bias_turn_on_ug),
                ("gyro_scale_ppm", gyro_scale_ppm),
                ("accel_scale_ppm", accel_scale_ppm),
                ("misalignment_mrad", misalignment_mrad),
            )
        )
        gyro_bias_corr_time_s = _number(gyro_bias_corr_time_s, "gyro_bias_corr_time_s",
                                        positive=True)
        accel_bias_corr_time_s = _number(accel_bias_corr_time_s, "accel_bias_corr_time_s",
                                         positive=True)
        return cls(
            gyro_arw=arw_deg_per_rt_hr * DEG_PER_RT_HR,
            accel_vrw=vrw_m_per_s_per_rt_hr * M_PER_S_PER_RT_HR,
            gyro_bias_sigma=gyro_bias_deg_per_hr * DEG_PER_HR,
            gyro_bias_tau=gyro_bias_corr_time_s,
            accel_bias_sigma=accel_bias_ug * UG,
            accel_bias_tau=accel_bias_corr_time_s,
            gyro_bias_turn_on=gyro_bias_turn_on_deg_per_hr * DEG_PER_HR,
            accel_bias_turn_on=accel_bias_turn_on_ug * UG,
            gyro_scale=gyro_scale_ppm * 1e-6,
            accel_scale=accel_scale_ppm * 1e-6,
            misalignment=misalignment_mrad * 1e-3,
            name=name,
        )

    @property
    def gyro_bias_total_sigma(self) -> float:
        """sqrt(turn-on^2 + Gauss-Markov^2) [rad/s]: the filter's prior on the gyro bias."""
        return float(np.hypot(self.gyro_bias_turn_on, self.gyro_bias_sigma))

    @property
    def accel_bias_total_sigma(self) -> float:
        """sqrt(turn-on^2 + Gauss-Markov^2) [m/s^2]: the filter's prior on the accel bias."""
        return float(np.hypot(self.accel_bias_turn_on, self.accel_bias_sigma))

    def exact(self) -> ImuSpec:
        """The same spec with every error set to zero (for error-free simulation)."""
        return ImuSpec(0.0, 0.0, 0.0, self.gyro_bias_tau, 0.0, self.accel_bias_tau, name="exact")


# Typical grades. Figures are representative of the classes in Groves (2013),
# "Principles of GNSS, Inertial, and Multisensor Integrated Navigation Systems",
# 2nd ed., tables 4.1 (accelerometer biases) and 4.2 (gyro biases) and sec. 4.4.3
# (random walks), cross-checked against datasheets named per grade.

#: Consumer MEMS (smartphone-class, e.g. TDK ICM-4xxxx / Bosch BMI088 datasheets):
#: ARW ~0.2-0.5 deg/sqrt(h), bias instability ~10-100 deg/h, accel ~1-10 mg.
CONSUMER_MEMS = ImuSpec.from_datasheet(
    arw_deg_per_rt_hr=0.3,
    vrw_m_per_s_per_rt_hr=0.1,
    gyro_bias_deg_per_hr=10.0,
    gyro_bias_corr_time_s=300.0,
    accel_bias_ug=500.0,
    accel_bias_corr_time_s=300.0,
    gyro_bias_turn_on_deg_per_hr=100.0,
    accel_bias_turn_on_ug=2000.0,
    name="consumer MEMS",
)

#: Industrial MEMS (e.g. ADIS16470/16490 datasheets): ARW 0.1-0.3 deg/sqrt(h),
#: in-run bias 2-8 deg/h, accel bias ~0.1-1 mg.
INDUSTRIAL = ImuSpec.from_datasheet(
    arw_deg_per_rt_hr=0.15,
    vrw_m_per_s_per_rt_hr=0.05,
    gyro_bias_deg_per_hr=3.0,
    gyro_bias_corr_time_s=600.0,
    accel_bias_ug=50.0,
    accel_bias_corr_time_s=600.0,
    gyro_bias_turn_on_deg_per_hr=10.0,
    accel_bias_turn_on_ug=500.0,
    name="industrial MEMS",
)

#: Tactical grade (FOG / high-end MEMS, e.g. Honeywell HG1700, KVH 1750):
#: ARW ~0.1 deg/sqrt(h), gyro bias 1-10 deg/h, accel bias 0.1-1 mg (Groves tab. 4.1/4.2).
TACTICAL = ImuSpec.from_datasheet(
    arw_deg_per_rt_hr=0.07,
    vrw_m_per_s_per_rt_hr=0.03,
    gyro_bias_deg_per_hr=0.3,
    gyro_bias_corr_time_s=3600.0,
    accel_bias_ug=30.0,
    accel_bias_corr_time_s=3600.0,
    gyro_bias_turn_on_deg_per_hr=1.0,
    accel_bias_turn_on_ug=300.0,
    name="tactical",
)

#: Navigation grade (RLG / FOG, e.g. Honeywell HG9900, iXblue; Groves tab. 4.1/4.2):
#: ARW ~0.002 deg/sqrt(h), gyro bias ~0.003-0.01 deg/h, accel bias ~10-30 micro-g.
NAVIGATION = ImuSpec.from_datasheet(
    arw_deg_per_rt_hr=0.002,
    vrw_m_per_s_per_rt_hr=0.0008,
    gyro_bias_deg_per_hr=0.003,
    gyro_bias_corr_time_s=3600.0,
    accel_bias_ug=10.0,
    accel_bias_corr_time_s=3600.0,
    gyro_bias_turn_on_deg_per_hr=0.005,
    accel_bias_turn_on_ug=25.0,
    name="navigation",
)

#: The IMU of the survey: navigation grade, the numbers of :data:`NAVIGATION`
#: (gyros: ARW 0.002 deg/sqrt(h), in-run bias 0.003 deg/h, turn-on 0.005 deg/h, the
#: Honeywell HG9900 class; accelerometers: VRW 0.0008 m/s/sqrt(h) = 13 ug/sqrt(Hz),
#: turn-on bias 25 ug) except the accelerometers' in-run bias: a Gauss-Markov process of
#: 1 ug over 1 h instead of 10 ug. NAVIGATION's 10 ug / 1 h drifts by about 7 ug in
#: 15 minutes, a random walk that no filter can tell from long-wavelength gravity
#: (Becker and Becker 2015, "A study of non-stochastic IMU errors in strapdown airborne
#: gravimetry", DGON ISS: in-flight accelerometer bias changes are inseparable from
#: gravity changes); gravimetry needs thermally stabilised, calibrated accelerometers
#: whose in-run stability is at the ug level (navigation-grade accelerometers span
#: 1-1000 ug bias stability, Jekeli 2001, "Inertial Navigation Systems with Geodetic
#: Applications"). ``docs/gravimetry.md`` gives the result with NAVIGATION itself.
GRAVIMETRY_IMU = ImuSpec.from_datasheet(
    arw_deg_per_rt_hr=0.002,
    vrw_m_per_s_per_rt_hr=0.0008,
    gyro_bias_deg_per_hr=0.003,
    gyro_bias_corr_time_s=3600.0,
    accel_bias_ug=1.0,
    accel_bias_corr_time_s=3600.0,
    gyro_bias_turn_on_deg_per_hr=0.005,
    accel_bias_turn_on_ug=25.0,
    name="navigation (gravimetry accelerometers)",
)

GRADES = {s.name: s for s in (CONSUMER_MEMS, INDUSTRIAL, TACTICAL, NAVIGATION)}
