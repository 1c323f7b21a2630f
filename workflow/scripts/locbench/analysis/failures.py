"""Failure attribution: why a query was not localized, and how much of a descriptor's gap to
the oracle retrieval explains.

Every query with ground truth that is not localized within a threshold gets exactly one cause
from :data:`CAUSES`, decided in this order (the first that applies):

1. ``retrieval``: no relevant database image among its top k (relevance by covisibility by
   default, any relevance kind of the QuerySet on request). It takes precedence: with nothing
   relevant retrieved, whatever failed downstream had nothing to work with.
2. the cell's failure ``reason`` (``pose_estimation.FAILURE_REASONS``), for a query that was not
   registered: ``matching`` (too few correspondences), ``model`` (model too small / no
   retrieved image in the model), ``registration`` (pnp failed / too few inliers);
3. ``wrong pose``: registered, but outside the threshold.

Localized-within queries and queries without ground truth get no cause (""); the latter are
outside every denominator, as in the evaluation. Task 1 cells can be attributed too (they never
fail to produce a pose, so their causes are ``retrieval`` or ``wrong pose``); the tables are
about Tasks 2a and 2b by default.

Oracle gap. For one (dataset, subset, task, method, feature, k, threshold, relevance), a
descriptor's accuracy gap to the oracle is ``acc(oracle) - acc(d) = fail(d) - fail(oracle)``
(shares of the subset's queries). It splits exactly into

    retrieval part  = retrieval-failure share(d) - retrieval-failure share(oracle)
    downstream part = gap - retrieval part
                    = sum over the other causes c of share_c(d) - share_c(oracle)

(so the downstream part can be negative: queries that d loses to retrieval may be ones the
oracle loses downstream anyway). Counts are integers and the split holds exactly on counts;
``*_queries`` columns give them. Confidence intervals: percentile bootstrap over the subset's
queries, the descriptor and the oracle evaluated on the same resample (paired), seeded afresh
per row.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from ..localization.failure_reasons import (FAILURE_REASONS, FEW_CORRESPONDENCES, FEW_INLIERS,
                                            MODEL_TOO_SMALL, NOT_IN_MODEL, PNP_FAILED)
from ..retrieval.precision_recall import relevant_in_top_k
from .predictiveness import _resample_counts
from .query_outcomes import (Cell, PredictivenessError, QuerySet, _bool_column,
                             common_thresholds, group_cells)

RETRIEVAL, MATCHING, MODEL, REGISTRATION, WRONG_POSE = ("retrieval", "matching", "model",
                                                        "registration", "wrong pose")
CAUSES = (RETRIEVAL, MATCHING, MODEL, REGISTRATION, WRONG_POSE)
DOWNSTREAM = CAUSES[1:]
REASON_CAUSE = {FEW_CORRESPONDENCES: MATCHING, MODEL_TOO_SMALL: MODEL, NOT_IN_MODEL: MODEL,
                PNP_FAILED: REGISTRATION, FEW_INLIERS: REGISTRATION}
# A new failure reason in failure_reasons.py must get a cause here, not silently fall through.
if set(REASON_CAUSE) != set(FAILURE_REASONS):
    raise ImportError(f"failures.REASON_CAUSE covers {sorted(REASON_CAUSE)} but "
                      f"pose_estimation.FAILURE_REASONS is {sorted(FAILURE_REASONS)}")
DEFAULT_RELEVANCE = "covisibility"
DEFAULT_TASKS = ("task2a", "task2b")
DEFAULT_ORACLE = "oracle"

FAILURE_COLUMNS = ["dataset", "subset", "task", "method", "feature", "descriptor", "k",
                   "threshold", "relevance", "cause", "count", "share", "share_of_failures",
                   "n_queries", "n_failed", "accuracy"]
_GAP_KEY = ["dataset", "subset", "task", "method", "feature", "k", "threshold", "relevance",
            "descriptor"]
GAP_COLUMNS = (_GAP_KEY + ["n_queries", "accuracy", "oracle_accuracy", "gap", "gap_ci_low",
                           "gap_ci_high", "retrieval_part", "retrieval_ci_low", "retrieval_ci_high",
                           "downstream_part", "downstream_ci_low", "downstream_ci_high",
                           "gap_queries", "retrieval_queries", "downstream_queries"]
               + [f"downstream_{c.replace(' ', '_')}" for c in DOWNSTREAM]
               + ["confidence", "n_boot"])


def cause_column(cause: str) -> str:
    return cause.replace(" ", "_")


def attribute_causes(cell: Cell, query_set: QuerySet, threshold: str,
                     relevance: str = DEFAULT_RELEVANCE) -> np.ndarray:
    """The cause of every query of the cell, object (Q,) in the QuerySet's query order: one of
    :data:`CAUSES`, or "" when localized within ``threshold`` or without ground truth.

    A failed query whose ``reason`` is missing or not in ``pose_estimation.FAILURE_REASONS`` (and
    that is not already a retrieval failure) is an error naming the cell and the query.
    """
    names = query_set.query_names
    frame = cell.aligned(names)
    within = cell.within(names, threshold)
    has_gt = np.isfinite(within)
    localized = _bool_column(frame, "localized", cell.where)
    try:
        hits = relevant_in_top_k(query_set.ranking(cell.descriptor, cell.task),
                                 query_set.relevant(relevance), cell.k)
    except ValueError as error:
        raise PredictivenessError(f"{cell.where}: {error}") from error
    reasons = (frame["reason"].fillna("").astype(str).str.strip().to_numpy()
               if "reason" in frame.columns else np.full(len(names), ""))
    # Every failure's reason is checked, also where retrieval takes precedence: an unknown
    # reason means the localizer and this vocabulary disagree, whichever query shows it.
    for q in np.nonzero(has_gt & ~localized)[0]:
        if reasons[q] not in REASON_CAUSE:
            column = "column 'reason'" if "reason" in frame.columns else "no column 'reason'"
            raise PredictivenessError(
                f"{cell.where}: query {names[q]!r} failed with reason {reasons[q]!r} ({column}); "
                f"expected one of {list(FAILURE_REASONS)}")
    causes = np.full(len(names), "", dtype=object)
    for q in np.nonzero(has_gt & (within < 0.5))[0]:
        if hits[q] == 0:
            causes[q] = RETRIEVAL
        elif localized[q]:
            causes[q] = WRONG_POSE
        else:
            causes[q] = REASON_CAUSE[reasons[q]]
    return causes


def _analysed_cells(cells: Iterable[Cell], tasks) -> list[Cell]:
    cells = list(cells)
    return cells if tasks is None else [r for r in cells if r.task in tuple(tasks)]


def _query_set(query_sets: Mapping[str, QuerySet], dataset: str) -> QuerySet:
    if dataset not in query_sets:
        raise PredictivenessError(f"cells of dataset {dataset!r} but no query set for it "
                                  f"(have {sorted(query_sets)})")
    return query_sets[dataset]


def failure_table(cells: Iterable[Cell], query_sets: Mapping[str, QuerySet], thresholds=None,
                  relevance: str = DEFAULT_RELEVANCE, tasks=DEFAULT_TASKS,
                  include_all: bool = True) -> list[dict]:
    """Rows of ``failures.csv`` (columns :data:`FAILURE_COLUMNS`): per cell, subset and
    threshold one row per cause (zero counts included), ``share`` = count / n_queries (the
    subset's queries with ground truth, the accuracy's denominator), so that accuracy plus
    the shares of the five causes is 1; ``share_of_failures`` = count / n_failed.

    ``tasks``: which cells to attribute (default Tasks 2a and 2b; None = all given).
    """
    cells = _analysed_cells(cells, tasks)
    thresholds = common_thresholds(cells, thresholds)
    rows = []
    for (dataset, task, method, feature, k), by_descriptor in group_cells(cells).items():
        qs = _query_set(query_sets, dataset)
        for descriptor in sorted(by_descriptor):
            cell = by_descriptor[descriptor]
            for threshold in thresholds:
                causes = attribute_causes(cell, qs, threshold, relevance)
                has_gt = np.isfinite(cell.within(qs.query_names, threshold))
                for subset in qs.analysis_subsets(include_all):
                    mask = qs.subset_mask(subset) & has_gt
                    n = int(mask.sum())
                    here = causes[mask]
                    n_failed = int((here != "").sum())
                    for cause in CAUSES:
                        count = int((here == cause).sum())
                        rows.append({
                            "dataset": dataset, "subset": subset, "task": task, "method": method,
                            "feature": feature, "descriptor": descriptor, "k": int(k),
                            "threshold": threshold, "relevance": relevance, "cause": cause,
                            "count": count, "share": count / n if n else math.nan,
                            "share_of_failures": count / n_failed if n_failed else math.nan,
                            "n_queries": n, "n_failed": n_failed,
                            "accuracy": (n - n_failed) / n if n else math.nan})
    return rows


def _percentiles(values: np.ndarray, confidence: float) -> tuple[float, float]:
    if len(values) == 0:
        return math.nan, math.nan
    low, high = np.percentile(values, [50 * (1 - confidence), 50 * (1 + confidence)])
    return float(low), float(high)


def oracle_gap_table(cells: Iterable[Cell], query_sets: Mapping[str, QuerySet], thresholds=None,
                     relevance: str = DEFAULT_RELEVANCE, oracle: str = DEFAULT_ORACLE,
                     tasks=DEFAULT_TASKS, n_boot: int = 1000, seed: int = 0,
                     confidence: float = 0.95, include_all: bool = True) -> list[dict]:
    """Rows of ``oracle_gap.csv`` (columns :data:`GAP_COLUMNS`): per (dataset, subset, task,
    method, feature, k, threshold) and every descriptor other than the oracle (the random
    bound included, as a reference), the gap and its split into retrieval and downstream
    parts (shares of the subset's queries, oracle minus descriptor in accuracy), with
    bootstrap CIs, the integer query counts behind them, and the downstream part per cause.

    Groups without an ``oracle`` cell give no rows (there is nothing to compare with).
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if int(n_boot) < 0:
        raise ValueError(f"n_boot must be >= 0, got {n_boot}")
    cells = _analysed_cells(cells, tasks)
    thresholds = common_thresholds(cells, thresholds)
    rows = []
    for (dataset, task, method, feature, k), by_descriptor in group_cells(cells).items():
        if oracle not in by_descriptor:
            continue
        qs = _query_set(query_sets, dataset)
        for threshold in thresholds:
            has_gt = np.isfinite(by_descriptor[oracle].within(qs.query_names, threshold))
            causes = {d: attribute_causes(cell, qs, threshold, relevance)
                      for d, cell in by_descriptor.items()}
            for descriptor, cell in by_descriptor.items():
                if not np.array_equal(np.isfinite(cell.within(qs.query_names, threshold)), has_gt):
                    raise PredictivenessError(f"{cell.where}: other queries have ground truth "
                                              "than in the oracle's cell "
                                              f"{by_descriptor[oracle].where}")
            for subset in qs.analysis_subsets(include_all):
                mask = qs.subset_mask(subset) & has_gt
                n = int(mask.sum())
                mine_o = causes[oracle][mask]
                fail_o = (mine_o != "").astype(np.int64)
                ret_o = (mine_o == RETRIEVAL).astype(np.int64)
                counts = (_resample_counts(np.random.default_rng(seed), int(n_boot), n)
                          if int(n_boot) > 0 and n > 0 else None)
                for descriptor in sorted(d for d in by_descriptor if d != oracle):
                    mine = causes[descriptor][mask]
                    gap_q = (mine != "").astype(np.int64) - fail_o  # per-query gap contribution
                    ret_q = (mine == RETRIEVAL).astype(np.int64) - ret_o
                    gap_n, ret_n = int(gap_q.sum()), int(ret_q.sum())
                    row = {"dataset": dataset, "subset": subset, "task": task, "method": method,
                           "feature": feature, "k": int(k), "threshold": threshold,
                           "relevance": relevance, "descriptor": descriptor, "n_queries": n,
                           "accuracy": float((mine == "").mean()) if n else math.nan,
                           "oracle_accuracy": float((mine_o == "").mean()) if n else math.nan,
                           "gap": gap_n / n if n else math.nan,
                           "retrieval_part": ret_n / n if n else math.nan,
                           "downstream_part": (gap_n - ret_n) / n if n else math.nan,
                           "gap_queries": gap_n, "retrieval_queries": ret_n,
                           "downstream_queries": gap_n - ret_n,
                           "confidence": float(confidence), "n_boot": int(n_boot)}
                    for cause in DOWNSTREAM:
                        delta = int((mine == cause).sum()) - int((mine_o == cause).sum())
                        row[f"downstream_{cause_column(cause)}"] = delta / n if n else math.nan
                    if counts is not None:
                        # Integer draw counts: each resample's gap, retrieval and downstream
                        # counts are exact integers and split exactly as well.
                        boot_gap = counts @ gap_q
                        boot_ret = counts @ ret_q
                        parts = {"gap": boot_gap, "retrieval": boot_ret,
                                 "downstream": boot_gap - boot_ret}
                        for name, values in parts.items():
                            low, high = _percentiles(values / n, confidence)
                            row[f"{name}_ci_low"], row[f"{name}_ci_high"] = low, high
                    else:
                        for name in ("gap", "retrieval", "downstream"):
                            row[f"{name}_ci_low"] = row[f"{name}_ci_high"] = math.nan
                    rows.append({c: row[c] for c in GAP_COLUMNS})
    return rows
