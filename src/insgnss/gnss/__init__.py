"""GNSS wing: satellites, receiver observables, RINEX, single-point and tight coupling.

- :mod:`~insgnss.gnss.time` - GPS week, epoch, seconds;
- :mod:`~insgnss.gnss.satellites` - broadcast ephemerides, satellite states,
  Sagnac-corrected geometry, pseudorange and range-rate models;
- :mod:`~insgnss.gnss.rinex` - RINEX navigation and observation files;
- :mod:`~insgnss.gnss.observables` - raw observables per epoch and satellite;
- :mod:`~insgnss.gnss.spp` - single-point least-squares solutions;
- :mod:`~insgnss.gnss.tight` - receiver clock states, pseudorange and
  range-rate measurements of the tightly coupled filter.

The wing imports the core (:mod:`insgnss.ekf`, :mod:`insgnss.measurements`, ...),
never the other way round.
"""
