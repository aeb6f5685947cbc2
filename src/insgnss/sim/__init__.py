"""Simulation wing: everything that makes synthetic data.

- :mod:`~insgnss.sim.trajectory` - true motions, exact IMU increments, coning;
- :mod:`~insgnss.sim.imu_errors` - IMU errors drawn from an :class:`~insgnss.imu.ImuSpec`;
- :mod:`~insgnss.sim.gnss` - GNSS fixes, a GPS-like constellation, raw observables;
- :mod:`~insgnss.sim.gravity_field` - synthetic gravity disturbance fields;
- :mod:`~insgnss.sim.scenarios` - ready-made car drives (loosely and tightly coupled);
- :mod:`~insgnss.sim.airborne` - an airborne gravity survey.

The wing imports the core and :mod:`insgnss.gnss` (satellite geometry); nothing in
the core imports it.
"""
