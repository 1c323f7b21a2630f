"""Difficulty sweeps: families of datasets derived from one base dataset, one per level.

A sweep entry of the configuration (``format: sweep``, ``of: <base>``, ``sweep: <kind>``,
``levels: [...]``) becomes one dataset per level, named ``<base>@<label>``
(``synthetic-handheld@gap4``), so that every task, metric, table and analysis applies to a
level as to any dataset and each level rebuilds on its own. Only the database subset or the
query images change; what is learned stays fitted on the training split.

Modules: ``levels`` (the kinds, their levels and labels, and the expansion of sweep entries
into level datasets: configuration only, no images), ``derive`` (a level's dataset made from
its base's: which database images are withheld, which queries are degraded and how).
"""
