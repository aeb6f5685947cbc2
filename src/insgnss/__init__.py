"""insgnss: GNSS/INS integration by error-state Kalman filtering.

Conventions (the full page is ``docs/conventions.md``):

- Frames: i inertial, e Earth-fixed (ECEF, WGS84), n local North-East-Down,
  p = b the platform / body frame (Forward-Right-Down).
- ``C_pe`` maps p-coordinates to e: ``v_e = C_pe @ v_p``. Every rotation matrix
  ``C_ab`` maps b to a.
- Errors are computed minus true: ``dx_e = r_computed - r_true``; the attitude
  error is the psi-angle of the seed (Jekeli's convention):
  ``C_pe(computed) = (I - [psi_e x]) C_pe(true)``.
- Sensor errors: ``measured = true + error`` (``da_p``, ``dw_p``).
- Roll, pitch, yaw: ZYX Euler angles of the body relative to NED,
  ``C_nb = R_z(yaw) R_y(pitch) R_x(roll)``. Quaternions (internal only) are
  scalar-last ``[x, y, z, w]``.
- SI units and radians everywhere inside; datasheet units only in argument
  names at the edges (``arw_deg_per_rt_hr``, ``accel_bias_ug``).
- Vectors are ``(3,)``, series ``(n, 3)``, rotation matrices ``(3, 3)`` or
  ``(n, 3, 3)``.

- The gravity-model error is ``dg_e = g(model) - g(true)``, minus the gravity
  disturbance.

Layout (``docs/architecture.md``): a flat core, :mod:`~insgnss.earth`,
:mod:`~insgnss.attitude`, :mod:`~insgnss.imu`, :mod:`~insgnss.mounting`,
:mod:`~insgnss.strapdown`, :mod:`~insgnss.errors`, :mod:`~insgnss.measurements`,
:mod:`~insgnss.ekf`, :mod:`~insgnss.smoother`, :mod:`~insgnss.align`; and the
wings that import it: :mod:`insgnss.gnss` (GPS time, satellites, RINEX,
single-point positioning, tight coupling), :mod:`insgnss.sim` (synthetic data),
:mod:`insgnss.io` (file formats, shipped data), :mod:`insgnss.workflows` (the
real-data pipeline, gravimetry) and :mod:`insgnss.analysis` (scoring, plots).
"""

from ._validate import InsGnssWarning, NumericalWarning

__version__ = "0.1.0"

__all__ = ["InsGnssWarning", "NumericalWarning", "__version__"]
