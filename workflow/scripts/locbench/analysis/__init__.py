"""Analyses of the results: how retrieval relates to localization, and the figures.

``query_outcomes`` (the per-query inputs of the analyses), ``correlation``, ``predictiveness``,
``failures`` (failure attribution), ``descriptor_comparison``, ``gallery`` (the worst queries),
``run_comparison`` (two runs side by side), ``figures``, ``figures_analysis``,
``figures_correlation``.
"""
