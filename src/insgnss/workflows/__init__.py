"""Workflows: the core composed for one job.

- :mod:`~insgnss.workflows.loosely` - the front door: a user's IMU data and GNSS
  solution to a filtered trajectory (:func:`~insgnss.workflows.loosely.loosely_coupled`);
- :mod:`~insgnss.workflows.realdata` - a recorded IMU log and GNSS solution to filter inputs;
- :mod:`~insgnss.workflows.gravimetry` - gravity-disturbance output of the 18-state filter;
- :mod:`~insgnss.workflows.tuning` - the filter's white noise set from the user's data
  (:func:`~insgnss.workflows.tuning.tune_noise`);
- :mod:`~insgnss.workflows.montecarlo` - seeded Monte Carlo studies of the filter on any
  executor, the same numbers everywhere (:func:`~insgnss.workflows.montecarlo.run`);
- :mod:`~insgnss.workflows.batch` - many recorded logs through a pipeline on any executor
  (:func:`~insgnss.workflows.batch.process_many`, :class:`~insgnss.workflows.batch.FrontDoor`);
- :mod:`~insgnss.workflows.survey_study` - the simulated gravimetry study, and
  :mod:`~insgnss.workflows.deep` - deeply coupled tracking on simulated correlators
  (the two workflows here that import :mod:`insgnss.sim`).
"""
