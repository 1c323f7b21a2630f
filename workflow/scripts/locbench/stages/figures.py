"""Stages of workflow/rules/figures.smk: the paper's figures from the run's tables."""
from __future__ import annotations

import logging

log = logging.getLogger("locbench")


def _done(pdf: str, figure) -> None:
    log.info("%s: %d panels", pdf, len(figure.axes))


def figure_retrieval(*, retrieval: str, pdf: str, png: str, descriptors: list[str],
                     relevance: str) -> None:
    """P@k and R@k per dataset and subset, one line per descriptor."""
    from ..analysis.figures import plot_retrieval

    _done(pdf, plot_retrieval(retrieval, pdf, png, relevance=relevance, descriptors=descriptors))


def figure_relevance(*, retrieval: str, pdf: str, png: str, descriptors: list[str]) -> None:
    """P@k and R@k under both relevance definitions."""
    from ..analysis.figures import plot_relevance

    _done(pdf, plot_relevance(retrieval, pdf, png, descriptors=descriptors))


def figure_task1(*, localization: str, pdf: str, png: str, descriptors: list[str],
                 methods: list[str], threshold: str) -> None:
    """Task 1 accuracy at one threshold against k, one row per method."""
    from ..analysis.figures import plot_task1

    _done(pdf, plot_task1(localization, pdf, png, threshold=threshold, methods=tuple(methods),
                          descriptors=descriptors))


def figure_task2(*, localization: str, pdf: str, png: str, descriptors: list[str], task: str,
                 feature: str, thresholds: list[str]) -> None:
    """Task 2a or 2b accuracy against k for one local feature, one row per threshold."""
    from ..analysis.figures import plot_task2

    _done(pdf, plot_task2(localization, task, feature, pdf, png, thresholds=tuple(thresholds),
                          descriptors=descriptors))


def figure_correlation(*, localization: str, retrieval: str, correlation: str, pdf: str,
                       png: str, descriptors: list[str], bounds: list[str], relevance: str,
                       threshold: str, feature: str | None) -> None:
    """Each task's accuracy against P@k and R@k, with the correlation coefficients; the
    bounds drawn as references."""
    from ..analysis.figures_correlation import plot_correlation

    _done(pdf, plot_correlation(localization, retrieval, correlation, pdf, png,
                                relevance=relevance, threshold=threshold, feature=feature,
                                descriptors=descriptors, bounds=tuple(bounds)))


def figure_predictiveness(*, predictiveness: str, pdf: str, png: str, threshold: str) -> None:
    """AUC of each per-query retrieval measure for each task's localization, with its CI."""
    from ..analysis.figures_analysis import plot_predictiveness

    _done(pdf, plot_predictiveness(predictiveness, pdf, png, threshold=threshold))


def figure_failures(*, failures: str, pdf: str, png: str, threshold: str, relevance: str
                    ) -> None:
    """The cause of each query of Tasks 2a and 2b not localized, per descriptor and k."""
    from ..analysis.figures_analysis import plot_failures

    _done(pdf, plot_failures(failures, pdf, png, threshold=threshold, relevance=relevance))


def figure_oracle_gap(*, oracle_gap: str, pdf: str, png: str, threshold: str, relevance: str
                      ) -> None:
    """Each descriptor's gap to the oracle, split into retrieval- and downstream-caused parts."""
    from ..analysis.figures_analysis import plot_oracle_gap

    _done(pdf, plot_oracle_gap(oracle_gap, pdf, png, threshold=threshold, relevance=relevance))


def figure_cost_accuracy(*, cost_per_query: str, pdf: str, png: str, threshold: str,
                         bounds: list[str]) -> None:
    """Accuracy against cost per query, per dataset and task, with the Pareto front."""
    from ..analysis.figures_cost import plot_cost_accuracy

    _done(pdf, plot_cost_accuracy(cost_per_query, pdf, png, threshold=threshold, bounds=bounds))


def figure_difficulty(*, curves: str, pdf: str, png: str, descriptors: list[str]) -> None:
    """Each task's accuracy against each sweep's level, one line per descriptor with its band."""
    from ..analysis.figures_difficulty import plot_difficulty

    _done(pdf, plot_difficulty(curves, pdf, png, descriptors=descriptors))
