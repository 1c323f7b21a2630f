"""Stages of workflow/rules/analysis.smk: the per-query analyses of every evaluated cell."""
from __future__ import annotations

import logging
import shutil
import tempfile
from pathlib import Path

from ..localization.evaluation import format_threshold
from ..infra.options import BootstrapOptions

log = logging.getLogger("locbench")


def _cells(outcomes: str, *record_lists: list[dict]):
    """The Cells of each list of cell records ({dataset, task, descriptor, variant, k}), from the
    gathered per-query outcomes table (read once)."""
    from ..analysis.query_outcomes import OutcomesTable

    table = OutcomesTable(outcomes)
    found = [[table.cell(r) for r in records] for records in record_lists]
    return found[0] if len(found) == 1 else found


def _query_sets(datasets: dict, relevance: dict, rankings: dict) -> dict:
    """QuerySet per dataset from its dataset, relevance (kind -> path) and ranking files."""
    from ..analysis.query_outcomes import load_query_set

    return {name: load_query_set(path, relevance[name], rankings[name])
            for name, path in datasets.items()}


def predictiveness_table(*, predictiveness: str, best: str, outcomes: str, cells: list[dict],
                         datasets: dict[str, str], rankings: dict[str, dict[str, str]],
                         relevance: dict[str, dict[str, str]], thresholds, bounds: list[str],
                         options: BootstrapOptions) -> None:
    """Does a query's own retrieval outcome predict whether it is localized? ROC AUC per task,
    dataset, subset, k, threshold and measure over the (query, descriptor) points of the
    descriptors under test (the bounds as separate references), and the best measure of each
    group (``best``)."""
    from ..analysis.predictiveness import BEST_COLUMNS, TABLE_COLUMNS, best_measures, write_table
    from ..analysis.predictiveness import predictiveness_table as auc_rows

    rows = auc_rows(_cells(outcomes, cells), _query_sets(datasets, relevance, rankings),
                    [format_threshold(m, d) for m, d in thresholds], bounds=bounds,
                    n_boot=options.bootstrap, seed=options.seed, confidence=options.confidence)
    write_table(rows, predictiveness, TABLE_COLUMNS)
    write_table(best_measures(rows), best, BEST_COLUMNS)
    log.info("%d predictiveness rows from %d cells", len(rows), len(cells))


def descriptor_comparison_table(*, accuracy: str, comparisons: str, retrieval: str,
                                bound_check: str, outcomes: str, cells: list[dict],
                                datasets: dict[str, str], rankings: dict[str, dict[str, str]],
                                relevance: dict[str, dict[str, str]], thresholds,
                                retrieval_ks: list[int], bounds: list[str], order: list[str],
                                oracles: list[str], options: BootstrapOptions) -> None:
    """Each descriptor's accuracy with a bootstrap interval over queries (``accuracy``), the
    paired difference of every two descriptors under test with its interval (``comparisons``,
    per task, dataset, subset, k and threshold), the same for P@k and R@k (``retrieval``), and
    each descriptor's best accuracy against each oracle's (``bound_check``: a descriptor that
    beats an upper bound is logged as an error)."""
    from ..analysis.descriptor_comparison import (ACCURACY_COLUMNS, BOUND_COLUMNS,
                                                  COMPARISON_COLUMNS, RETRIEVAL_COLUMNS,
                                                  bound_check_table, comparison_tables,
                                                  retrieval_comparison_table)
    from ..analysis.predictiveness import write_table

    query_sets = _query_sets(datasets, relevance, rankings)
    bootstrap = {"n_boot": options.bootstrap, "seed": options.seed,
                 "confidence": options.confidence}
    rows, pairs = comparison_tables(analysed := _cells(outcomes, cells), query_sets,
                                    [format_threshold(m, d) for m, d in thresholds],
                                    bounds=bounds, order=order, **bootstrap)
    retrieval_rows = retrieval_comparison_table(query_sets, retrieval_ks, bounds=bounds,
                                                order=order, **bootstrap)
    labels = [format_threshold(m, d) for m, d in thresholds]
    checked = [row for oracle in oracles
               for row in bound_check_table(analysed, query_sets, oracle, labels, bounds=bounds,
                                            **bootstrap)]
    for row in (r for r in checked if r["beats_oracle"]):
        log.error("%s beats the oracle %s: %s %s %s %s %s, k=%d %.3f against k=%d %.3f "
                  "(difference in [%.3f, %.3f])", row["descriptor"], row["oracle"],
                  row["dataset"], row["subset"], row["task"], row["method"], row["threshold"],
                  row["k"], row["accuracy"], row["oracle_k"], row["oracle_accuracy"],
                  row["ci_low"], row["ci_high"])
    write_table(rows, accuracy, ACCURACY_COLUMNS)
    write_table(pairs, comparisons, COMPARISON_COLUMNS)
    write_table(retrieval_rows, retrieval, RETRIEVAL_COLUMNS)
    write_table(checked, bound_check, BOUND_COLUMNS)
    log.info("%d accuracy rows, %d paired comparisons of cells, %d of retrieval", len(rows),
             len(pairs), len(retrieval_rows))


def failures_table(*, failures: str, oracle_gap: str, outcomes: str, cells: list[dict],
                   datasets: dict[str, str],
                   rankings: dict[str, dict[str, str]], relevance: dict[str, dict[str, str]],
                   thresholds, relevance_kind: str, oracle: str | None,
                   options: BootstrapOptions) -> None:
    """One cause for every query of Tasks 2a and 2b not localized within a threshold
    (``failures``), and each descriptor's gap to the oracle split into its retrieval- and
    downstream-caused parts (``oracle_gap``; no rows without an oracle)."""
    from ..analysis.failures import FAILURE_COLUMNS, GAP_COLUMNS, failure_table, oracle_gap_table
    from ..analysis.predictiveness import write_table

    analysed, query_sets = _cells(outcomes, cells), _query_sets(datasets, relevance, rankings)
    labels = [format_threshold(m, d) for m, d in thresholds]
    write_table(failure_table(analysed, query_sets, labels, relevance=relevance_kind),
                failures, FAILURE_COLUMNS)
    gap = (oracle_gap_table(analysed, query_sets, labels, relevance=relevance_kind,
                            oracle=oracle, n_boot=options.bootstrap, seed=options.seed,
                            confidence=options.confidence) if oracle else [])
    write_table(gap, oracle_gap, GAP_COLUMNS)
    log.info("failure causes of %d cells; %d oracle-gap rows", len(analysed), len(gap))


def gallery(*, gallery: str, outcomes: str, cells: list[dict], pages: list[dict], dataset: str,
            rankings: dict[str, str], relevance: dict[str, str], threshold: str,
            relevance_kind: str, queries: int) -> None:
    """The worst queries of each page's cell (one page per task, method or feature and
    descriptor): the query, its top k with relevance marks, every task's outcome; the folder
    appears complete or not at all."""
    from ..analysis.gallery import write_gallery
    from ..infra.io_utils import replace_directory
    from ..analysis.query_outcomes import load_query_set

    query_set = load_query_set(dataset, relevance, rankings)
    all_cells, page_cells = _cells(outcomes, cells, pages)
    folder = Path(gallery)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".part", dir=folder.parent))
    try:
        written = write_gallery(tmp, query_set, all_cells, page_cells, n=queries,
                                threshold=threshold, relevance=relevance_kind)
        replace_directory(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.info("%d gallery pages of %s", len(written) - 1, query_set.dataset)


def difficulty_table(*, accuracy: str, difficulty: str, curves: str, levels: list[dict],
                     thresholds: list, ks: dict, k: int) -> None:
    """The difficulty curves of the grid's sweeps (``levels``: their level datasets) at the
    loosest of ``thresholds`` and each task's k nearest to ``k``, and the level at which each
    descriptor falls below half of its easiest level's accuracy."""
    import pandas as pd

    from ..analysis.difficulty import curve_k, difficulty_curves, half_levels, loosest_threshold
    from ..infra.io_utils import atomic_path

    table = pd.read_csv(accuracy, dtype={"dataset": str, "subset": str, "descriptor": str,
                                         "feature": str, "method": str, "threshold": str})
    threshold = loosest_threshold(thresholds)
    task_ks = {task: curve_k(values, k) for task, values in ks.items()}
    points = difficulty_curves(table, levels, threshold, task_ks)
    halves = half_levels(points)
    for frame, path in ((points, curves), (halves, difficulty)):
        with atomic_path(path) as tmp:
            frame.to_csv(tmp, index=False)
    log.info("difficulty: %d curve points of %d sweeps at %s, k %s; %d descriptors fall below "
             "half of their easiest level", len(points), len({r["family"] for r in levels}),
             threshold, task_ks, int(halves["half_level"].notna().sum()) if len(halves) else 0)
