"""I/O wing: file formats only, and the loaders of the data shipped with the package.

- :mod:`~insgnss.io.pos` - RTKLIB ``.pos`` solutions;
- :mod:`~insgnss.io.imu_csv` - IMU logs (this library's CSV and the drive's logger format);
- :mod:`~insgnss.io.datasets` - the shipped car drive.

Readers return small frozen dataclasses of plain arrays in SI units and radians,
on GPS time (:mod:`insgnss.gnss.time`). RINEX is read by :mod:`insgnss.gnss.rinex`.
"""
