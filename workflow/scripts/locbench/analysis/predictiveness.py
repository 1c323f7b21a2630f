"""Per-query predictiveness: does a query's own retrieval outcome predict its localization?

The correlation table (``correlation.py``) relates *aggregate* retrieval metrics to aggregate
accuracy over a few dozen (descriptor, k) points. Here the unit is the query: for each task
(and method, local feature), dataset, subset, k, accuracy threshold and relevance definition,
every (query, descriptor) pair is a point with

- a retrieval measure of that query under that descriptor at k (:data:`MEASURES`):
  ``relevant_in_top_k`` (1 if any relevant database image is among the top k, else 0),
  ``precision_at_k`` (relevant among the top k / k) and ``top1_pose_distance_m`` (camera-centre
  distance of the top-1 database image to the query; it needs no relevance definition, so its
  rows have ``relevance = "none"``);
- a label: the query was localized within the threshold (the ``within_<threshold>`` column of
  the cell's ``errors.csv``; failures are never dropped, they are negatives).

The statistic is the ROC AUC of the measure as a score for the label, i.e. the Mann-Whitney
probability that a localized point scores higher than a non-localized one, ties counting 1/2.
Every measure is oriented so that AUC > 0.5 means "a better retrieval outcome goes with
localization": the distance is scored as its negative. AUC is NaN (not an error) when a class
is empty.

Points are the descriptors *under test* only. The oracle and random bounds (``bounds``) are
never points of that statistic; each bound gets its own rows (``points`` = the bound's name)
as a clearly labelled reference: e.g. the oracle's ``relevant_in_top_k`` is nearly constant,
so its AUC says how much of the signal survives once retrieval is perfect.

Queries without any relevant database image (under a relevance definition) stay in: their
retrieval outcome is genuinely "nothing relevant retrieved", exactly what failure attribution
(``failures.py``) calls a retrieval failure, and keeping them gives every measure of a group the
same points, so that AUCs of different measures are comparable. Their number is reported
(``n_without_relevant``). Queries without ground truth are not points.

Confidence intervals: percentile bootstrap over *queries*. A resample draws the subset's
queries with replacement; every point of a drawn query (one per descriptor) moves with it, so
the interval reflects that the D points of one query are not independent. The AUC of a
resample is the weighted Mann-Whitney statistic with the draw counts as weights. Resamples
come from ``np.random.default_rng(seed)`` afresh for every row, so a row does not depend on
which other rows are computed, and all measures (and bounds) of one (group, subset) see the
same resamples.

Inputs (plain Python, no Snakemake): :class:`QuerySet` per dataset (query names, subsets,
camera centres, relevance matrices, rankings) and :class:`Cell` per localization cell (its
``errors.csv`` as a DataFrame). :func:`read_cell` reads a cell from its path in the workflow's
layout, :func:`query_set_from_dataset` builds a QuerySet from a ``Dataset``.
"""
from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.sparse as sp

from ..retrieval.precision_recall import relevant_in_top_k
from .query_outcomes import (Cell, PredictivenessError, QuerySet, cell_labels,  # noqa: F401
                             common_thresholds, group_cells, query_set_from_dataset, read_cell)

MEASURES = ("relevant_in_top_k", "precision_at_k", "top1_pose_distance_m")
# +1: higher measure = better retrieval; -1: lower is better (scored as its negative).
ORIENTATION = {"relevant_in_top_k": 1, "precision_at_k": 1, "top1_pose_distance_m": -1}
RELEVANCE_FREE = ("top1_pose_distance_m",)
NO_RELEVANCE = "none"
DEFAULT_BOUNDS = ("oracle", "random")
DESCRIPTORS_UNDER_TEST = "descriptors"

TABLE_COLUMNS = ["dataset", "subset", "task", "method", "feature", "k", "threshold",
                 "relevance", "measure", "orientation", "points", "descriptors", "auc",
                 "ci_low", "ci_high", "confidence", "n_points", "n_positive", "n_negative",
                 "n_queries", "n_without_relevant", "n_boot", "n_boot_valid"]
BEST_KEY = ["dataset", "subset", "task", "method", "feature", "k", "threshold"]
BEST_COLUMNS = BEST_KEY + ["best_measure", "best_relevance", "best_auc", "best_ci_low",
                           "best_ci_high", "runner_up_measure", "runner_up_relevance",
                           "runner_up_auc", "runner_up_ci_low", "runner_up_ci_high",
                           "ci_overlap", "n_measures"]


# ----------------------------------------------------------------------------- statistic

def _resample_counts(rng: np.random.Generator, n_boot: int, n_queries: int) -> np.ndarray:
    """(B, Q) draw counts of a bootstrap over queries (the same draws as ``correlation.py``)."""
    sample = rng.integers(0, n_queries, size=(n_boot, n_queries))
    offsets = (np.arange(n_boot)[:, None] * n_queries + sample).ravel()
    return np.bincount(offsets, minlength=n_boot * n_queries).reshape(n_boot, n_queries)


def weighted_auc(scores, positive, weights) -> np.ndarray:
    """Mann-Whitney AUC (ties 1/2) of ``scores`` for the bool labels ``positive`` (P,), one
    value per row of ``weights`` (B, P) (a point of weight w counts as w copies); NaN where a
    class has zero weight. Exact for integer weights (all sums are of integers in float64).
    """
    scores = np.asarray(scores, np.float64)
    positive = np.asarray(positive, bool)
    weights = np.atleast_2d(np.asarray(weights, np.float64))
    if scores.ndim != 1 or positive.shape != scores.shape or weights.shape[1] != len(scores):
        raise ValueError(f"scores {scores.shape}, labels {positive.shape} and weights "
                         f"{weights.shape} must be (P,), (P,) and (B, P)")
    values, inverse = np.unique(scores, return_inverse=True)
    n_values = len(values)
    out = np.full(len(weights), np.nan)
    if n_values == 0:
        return out
    columns = np.arange(len(scores))
    # (U, P) indicators of each point's score value, split by class: times the weights they
    # give the total weight of each class at each distinct score, per resample.
    pos_t = sp.csr_matrix((positive.astype(np.float64), (inverse, columns)),
                          shape=(n_values, len(scores)))
    neg_t = sp.csr_matrix(((~positive).astype(np.float64), (inverse, columns)),
                          shape=(n_values, len(scores)))
    step = max(1, 2_000_000 // n_values)  # bounds the (rows, U) blocks below
    for start in range(0, len(weights), step):
        w_t = weights[start:start + step].T  # (P, rows)
        p = np.asarray(pos_t @ w_t).T
        n = np.asarray(neg_t @ w_t).T
        below = np.cumsum(n, axis=1) - n  # negative weight at strictly lower scores
        total_p, total_n = p.sum(axis=1), n.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            auc = (p * (below + 0.5 * n)).sum(axis=1) / (total_p * total_n)
        out[start:start + step] = np.where((total_p > 0) & (total_n > 0), auc, np.nan)
    return out


def auc(scores, positive) -> float:
    """ROC AUC = Mann-Whitney U / (n_pos n_neg), ties 1/2; NaN when a class is empty."""
    scores = np.asarray(scores, np.float64)
    return float(weighted_auc(scores, positive, np.ones((1, len(scores))))[0])


def query_auc(scores, labels, n_boot: int = 1000, seed: int = 0, confidence: float = 0.95
              ) -> dict:
    """AUC of points laid out (Q, D): row q holds the D points of query q (NaN = no point).

    The bootstrap resamples rows (queries) with replacement, so a query's points move
    together. Returns {auc, ci_low, ci_high, n_points, n_positive, n_negative, n_queries,
    n_boot, n_boot_valid}; n_queries counts the rows with at least one point.
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if int(n_boot) < 0:
        raise ValueError(f"n_boot must be >= 0, got {n_boot}")
    scores = np.asarray(scores, np.float64)
    labels = np.asarray(labels, np.float64)
    if scores.ndim == 1:
        scores, labels = scores[:, None], labels[:, None]
    if scores.shape != labels.shape or scores.ndim != 2:
        raise ValueError(f"scores {scores.shape} and labels {labels.shape} must be the same (Q, D)")
    valid = np.isfinite(scores) & np.isfinite(labels)
    rows = np.nonzero(valid.any(axis=1))[0]
    scores, labels, valid = scores[rows], labels[rows], valid[rows]
    query_of_point, column = np.nonzero(valid)
    point_scores = scores[query_of_point, column]
    point_labels = labels[query_of_point, column] > 0.5
    n_pos = int(point_labels.sum())
    result = {"auc": auc(point_scores, point_labels), "ci_low": math.nan, "ci_high": math.nan,
              "n_points": len(point_scores), "n_positive": n_pos,
              "n_negative": int(len(point_scores) - n_pos), "n_queries": len(rows),
              "n_boot": int(n_boot), "n_boot_valid": 0}
    if int(n_boot) > 0 and len(rows) > 0 and n_pos > 0 and result["n_negative"] > 0:
        counts = _resample_counts(np.random.default_rng(seed), int(n_boot), len(rows))
        boot = weighted_auc(point_scores, point_labels, counts[:, query_of_point])
        boot = boot[np.isfinite(boot)]
        result["n_boot_valid"] = len(boot)
        if len(boot):
            low, high = np.percentile(boot, [50 * (1 - confidence), 50 * (1 + confidence)])
            result["ci_low"], result["ci_high"] = float(low), float(high)
    return result


# ----------------------------------------------------------------------------- measures

def retrieval_measures(indices, relevant, k: int, query_centers, db_centers
                       ) -> dict[tuple[str, str], np.ndarray]:
    """Per-query measures of one ranking at k: {(measure, relevance kind): float (Q,)}.

    ``relevant``: kind -> bool (Q, N). The distance has the relevance kind "none"; it is NaN
    for queries without a (finite) centre.
    """
    indices = np.asarray(indices)
    out = {}
    for kind, matrix in relevant.items():
        hits = relevant_in_top_k(indices, matrix, int(k)).astype(np.float64)
        out[("relevant_in_top_k", kind)] = (hits > 0).astype(np.float64)
        out[("precision_at_k", kind)] = hits / int(k)
    top1 = np.asarray(db_centers, np.float64)[indices[:, 0]]
    out[("top1_pose_distance_m", NO_RELEVANCE)] = np.linalg.norm(
        top1 - np.asarray(query_centers, np.float64), axis=1)
    return out


def _measure_order(measure: str, relevance: str) -> tuple:
    kinds = ("covisibility", "pose", NO_RELEVANCE)
    return (MEASURES.index(measure) if measure in MEASURES else len(MEASURES),
            kinds.index(relevance) if relevance in kinds else len(kinds), relevance)


def predictiveness_table(cells: Iterable[Cell], query_sets: Mapping[str, QuerySet],
                         thresholds=None, relevance_kinds=None, bounds=DEFAULT_BOUNDS,
                         n_boot: int = 1000, seed: int = 0, confidence: float = 0.95,
                         include_all: bool = True) -> list[dict]:
    """Rows of ``predictiveness.csv`` (columns :data:`TABLE_COLUMNS`).

    ``cells``: every localization cell to analyse (any tasks); cells of one (dataset, task,
    method, feature, k) form a group whose descriptors other than ``bounds`` are the points.
    ``query_sets``: dataset name -> QuerySet (its rankings must include every cell's
    descriptor). ``thresholds``: threshold labels ("5m,10deg"; default: the ``within_*``
    columns all cells share). ``relevance_kinds``: default every kind of the query set.

    One row per (group, subset, threshold, measure, relevance) with ``points`` =
    "descriptors" (the statistic) and, for each bound present in the group, a reference row
    with ``points`` = the bound's name. ``descriptors`` lists the descriptors whose points
    made the row (``;``-joined, sorted).
    """
    cells = list(cells)
    bounds = tuple(str(b) for b in bounds)
    thresholds = common_thresholds(cells, thresholds)
    rows = []
    for (dataset, task, method, feature, k), by_descriptor in group_cells(cells).items():
        if dataset not in query_sets:
            raise PredictivenessError(f"cells of dataset {dataset!r} but no query set for it "
                                      f"(have {sorted(query_sets)})")
        qs = query_sets[dataset]
        kinds = sorted(qs.relevance) if relevance_kinds is None else [str(r) for r in relevance_kinds]
        relevant = {kind: qs.relevant(kind) for kind in kinds}
        measures, labels = {}, {}
        for descriptor, cell in by_descriptor.items():
            try:
                measures[descriptor] = retrieval_measures(qs.ranking(descriptor), relevant, k,
                                                          qs.query_centers, qs.db_centers)
            except ValueError as error:
                raise PredictivenessError(f"{cell.where}: {error}") from error
            labels[descriptor] = {t: cell.within(qs.query_names, t) for t in thresholds}
        tested = sorted(d for d in by_descriptor if d not in bounds)
        point_sets = [(DESCRIPTORS_UNDER_TEST, tested)] + [(b, [b]) for b in bounds
                                                           if b in by_descriptor]
        keys = sorted(next(iter(measures.values())), key=lambda mk: _measure_order(*mk))
        for subset in qs.analysis_subsets(include_all):
            mask = qs.subset_mask(subset)
            without = {kind: int((mask & ~relevant[kind].any(axis=1)).sum()) for kind in kinds}
            for threshold in thresholds:
                for measure, kind in keys:
                    for points, names in point_sets:
                        if names:
                            score = np.column_stack([measures[d][(measure, kind)][mask]
                                                     for d in names]) * ORIENTATION[measure]
                            label = np.column_stack([labels[d][threshold][mask] for d in names])
                        else:
                            score = label = np.zeros((int(mask.sum()), 0))
                        stat = query_auc(score, label, n_boot, seed, confidence)
                        rows.append({
                            "dataset": dataset, "subset": subset, "task": task, "method": method,
                            "feature": feature, "k": int(k), "threshold": threshold,
                            "relevance": kind, "measure": measure,
                            "orientation": "higher" if ORIENTATION[measure] > 0 else "lower",
                            "points": points, "descriptors": ";".join(names),
                            "auc": stat["auc"], "ci_low": stat["ci_low"],
                            "ci_high": stat["ci_high"], "confidence": float(confidence),
                            "n_points": stat["n_points"], "n_positive": stat["n_positive"],
                            "n_negative": stat["n_negative"], "n_queries": stat["n_queries"],
                            "n_without_relevant": (math.nan if kind == NO_RELEVANCE
                                                   else without[kind]),
                            "n_boot": stat["n_boot"], "n_boot_valid": stat["n_boot_valid"]})
    return rows


def _read_frame(table, what: str, required) -> pd.DataFrame:
    if isinstance(table, (str, os.PathLike)):
        path = Path(table)
        if not path.exists():
            raise FileNotFoundError(f"{what} table {path} does not exist")
        try:
            frame = pd.read_csv(path, keep_default_na=True,
                                dtype={c: str for c in ("dataset", "subset", "task", "method",
                                                        "feature", "threshold", "relevance",
                                                        "measure", "points", "descriptors")})
        except pd.errors.EmptyDataError:
            frame = pd.DataFrame(columns=list(required))
        source = f"{what} table {path}"
    elif isinstance(table, pd.DataFrame):
        frame, source = table.copy(), f"{what} table"
    else:
        frame, source = pd.DataFrame(list(table)), f"{what} rows"
    if len(frame) == 0:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in required})
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise PredictivenessError(f"{source}: missing column(s) {missing} (it has {list(frame.columns)})")
    return frame


def best_measures(table, points: str = DESCRIPTORS_UNDER_TEST) -> list[dict]:
    """Per (dataset, subset, task, method, feature, k, threshold): the (measure, relevance)
    with the highest AUC among the rows of ``points`` (default: the descriptors under test),
    and the runner-up; ``ci_overlap`` is True when the two confidence intervals intersect (the
    ranking is then not resolved at that confidence), None when either interval is unknown.

    Measures with a NaN AUC do not compete; equal AUCs are ordered by :data:`MEASURES` and
    relevance (covisibility, pose, none), e.g. at k = 1 relevant_in_top_k and precision_at_k
    are the same measure and the former is named. ``table``: rows, DataFrame or CSV path.
    """
    frame = _read_frame(table, "predictiveness", BEST_KEY + ["points", "measure", "relevance",
                                                             "auc", "ci_low", "ci_high"])
    frame = frame[frame["points"].astype(str) == points]
    out = []
    for key, rows in frame.groupby(BEST_KEY, sort=False):
        ranked = [r for r in rows.to_dict("records") if np.isfinite(float(r["auc"]))]
        ranked.sort(key=lambda r: (-float(r["auc"]),
                                   _measure_order(str(r["measure"]), str(r["relevance"]))))
        row = dict(zip(BEST_KEY, key))
        row["k"] = int(row["k"])
        for prefix, r in (("best", ranked[0] if ranked else None),
                          ("runner_up", ranked[1] if len(ranked) > 1 else None)):
            row[f"{prefix}_measure"] = r["measure"] if r else ""
            row[f"{prefix}_relevance"] = r["relevance"] if r else ""
            for column in ("auc", "ci_low", "ci_high"):
                row[f"{prefix}_{column}"] = float(r[column]) if r else math.nan
        bounds = [row["best_ci_low"], row["best_ci_high"], row["runner_up_ci_low"],
                  row["runner_up_ci_high"]]
        if len(ranked) < 2 or not all(np.isfinite(bounds)):
            row["ci_overlap"] = None
        else:
            row["ci_overlap"] = bool(row["runner_up_ci_high"] >= row["best_ci_low"]
                                     and row["best_ci_high"] >= row["runner_up_ci_low"])
        row["n_measures"] = len(ranked)
        out.append(row)
    return out


def write_table(rows: list[dict], path: str | os.PathLike, columns: Sequence[str]) -> None:
    """CSV through ``atomic_path`` with a fixed column order (also for zero rows)."""
    from ..infra.io_utils import atomic_path

    frame = pd.DataFrame(list(rows), columns=list(columns))
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.6g")
