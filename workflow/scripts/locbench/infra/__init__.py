"""Infrastructure every stage leans on: configuration, options, jobs, files, logs.

``config`` (checks beyond the schema; what the grid asks for), ``options`` (typed options and
their one translation from configuration sections), ``sharding`` (how a dataset's work is
split into jobs), ``logs`` (one log file per job; its threads), ``io_utils`` (atomic,
byte-reproducible output), ``run_record`` (which configuration a run folder belongs to),
``aggregate`` (sums that the order of their values cannot change).
"""
