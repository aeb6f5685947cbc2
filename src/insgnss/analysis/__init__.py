"""Analysis: scoring and plotting of results. Nothing in the core imports it.

- :mod:`~insgnss.analysis.report` - errors against a reference, outage drift, bias estimates;
- :mod:`~insgnss.analysis.outages` - GNSS outages simulated in real data, scored
  against the receiver's fixes;
- :mod:`~insgnss.analysis.plots` - matplotlib figures (imported lazily);
- :mod:`~insgnss.analysis.allan` - Allan deviation of static IMU data and the
  noise figures read from it;
- :mod:`~insgnss.analysis.latency` - GNSS fix latency against the IMU;
- :mod:`~insgnss.analysis.mc_plots` - plots of Monte Carlo studies.
"""
