"""Campaigns: Monte Carlo and parameter sweeps of pure-core runs on Dask.

Modules, one concern each: :mod:`~.spec` (the spec, validated in pure code), :mod:`~.plan`
(a run index to its configurations and seeds), :mod:`~.job` (one run in chunks),
:mod:`~.engine` (the Dask client), :mod:`~.results` (the Parquet rows), :mod:`~.record`
(MCAP of chosen runs), :mod:`~.report` (tables and plots). ``docs/campaigns.md``.
"""
