"""Which descriptor wins, with confidence intervals: accuracies and paired differences.

The localization table gives each descriptor's accuracy; a finding needs to know whether a
difference between two descriptors is larger than the luck of the query draw. For every task
(and method, local feature), dataset, subset, k and accuracy threshold:

- ``accuracy_ci.csv``: each descriptor's accuracy (localized within the threshold, over the
  queries with ground truth; failures count as not localized) with a percentile-bootstrap
  interval over queries;
- ``comparisons.csv``: every pair of descriptors under test, the difference of their
  accuracies (first - second) with a *paired* bootstrap interval: a resample draws queries,
  and both descriptors are scored on the same drawn queries, so that the interval reflects
  the difference itself and not two independent uncertainties. ``decided`` says whether the
  interval excludes 0.

The oracle and random bounds get their accuracy rows (references) but are never one side of a
comparison (a statistic about descriptors under test never counts a bound). Resamples come
from ``np.random.default_rng([seed, crc32(group)])`` afresh per (group, subset, threshold), so
a row depends on neither the order of the cells nor which other rows are computed.
"""
from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence

import numpy as np

from .query_outcomes import Cell, QuerySet, common_thresholds, group_cells

ACCURACY_COLUMNS = ("dataset", "subset", "task", "method", "feature", "k", "threshold",
                    "descriptor", "is_bound", "accuracy", "ci_low", "ci_high", "confidence",
                    "n_queries", "n_boot")
COMPARISON_COLUMNS = ("dataset", "subset", "task", "method", "feature", "k", "threshold",
                      "first", "second", "accuracy_first", "accuracy_second", "difference",
                      "ci_low", "ci_high", "confidence", "decided", "n_queries", "n_boot")


def _rng(seed: int, key: tuple) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32("|".join(map(str, key)).encode())])


def _interval(samples: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval of each row of ``samples`` (rows: statistics, columns: resamples)."""
    tail = (1.0 - confidence) / 2.0
    return (np.quantile(samples, tail, axis=-1), np.quantile(samples, 1.0 - tail, axis=-1))


def comparison_tables(cells: Sequence[Cell], query_sets: Mapping[str, QuerySet],
                      thresholds: Sequence[str] | None = None, bounds: Sequence[str] = (),
                      order: Sequence[str] | None = None, n_boot: int = 1000, seed: int = 0,
                      confidence: float = 0.95) -> tuple[list[dict], list[dict]]:
    """(accuracy rows, comparison rows) of the cells; ``order`` (the grid's descriptor order)
    fixes which descriptor of a pair is ``first``."""
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    bounds = set(bounds)
    accuracy_rows, comparison_rows = [], []
    for group, by_descriptor in group_cells(cells).items():
        dataset, task, method, feature, k = group
        queries = query_sets[dataset]
        rank = {d: i for i, d in enumerate(order or [])}
        names = sorted(by_descriptor, key=lambda d: (rank.get(d, len(rank)), d))
        labels = common_thresholds([by_descriptor[d] for d in names], thresholds)
        for subset in queries.analysis_subsets():
            mask = queries.subset_mask(subset)
            for threshold in labels:
                within = np.stack([by_descriptor[d].within(queries.query_names, threshold)[mask]
                                   for d in names])  # (descriptors, queries); NaN: no truth
                with_truth = ~np.isnan(within).any(axis=0)
                outcome = within[:, with_truth]
                n = outcome.shape[1]
                base = {"dataset": dataset, "subset": subset, "task": task, "method": method,
                        "feature": feature, "k": k, "threshold": threshold,
                        "confidence": confidence, "n_queries": n, "n_boot": n_boot}
                if n == 0:
                    accuracy = np.full(len(names), np.nan)
                    low = high = accuracy
                    boot = np.full((len(names), n_boot), np.nan)
                else:
                    accuracy = outcome.mean(axis=1)
                    draws = _rng(seed, (*group, subset, threshold)).integers(0, n, (n_boot, n))
                    boot = outcome[:, draws].mean(axis=2)  # (descriptors, resamples)
                    low, high = _interval(boot, confidence)
                for i, d in enumerate(names):
                    accuracy_rows.append({**base, "descriptor": d, "is_bound": d in bounds,
                                          "accuracy": accuracy[i], "ci_low": low[i],
                                          "ci_high": high[i]})
                tested = [i for i, d in enumerate(names) if d not in bounds]
                for a_pos, a in enumerate(tested):
                    for b in tested[a_pos + 1:]:
                        difference = accuracy[a] - accuracy[b]
                        if n == 0:
                            d_low = d_high = np.nan
                        else:
                            d_low, d_high = _interval(boot[a] - boot[b], confidence)
                        comparison_rows.append({
                            **base, "first": names[a], "second": names[b],
                            "accuracy_first": accuracy[a], "accuracy_second": accuracy[b],
                            "difference": difference, "ci_low": d_low, "ci_high": d_high,
                            "decided": bool(n and (d_low > 0 or d_high < 0))})
    return accuracy_rows, comparison_rows


BOUND_COLUMNS = ("dataset", "subset", "task", "method", "feature", "threshold", "descriptor", "k",
                 "accuracy", "oracle", "oracle_k", "oracle_accuracy", "difference", "ci_low",
                 "ci_high", "confidence", "beats_oracle", "n_queries", "n_boot")


def _best_k(cells_by_k: Mapping[int, Cell], names, mask, threshold) -> tuple[int, float]:
    """(k, accuracy) of the k with the highest accuracy (the smallest such k)."""
    best = None
    for k in sorted(cells_by_k):
        within = cells_by_k[k].within(names, threshold)[mask]
        truth = ~np.isnan(within)
        accuracy = float(within[truth].mean()) if truth.any() else math.nan
        if best is None or (not math.isnan(accuracy) and (math.isnan(best[1]) or accuracy > best[1])):
            best = (k, accuracy)
    return best


def bound_check_table(cells: Sequence[Cell], query_sets: Mapping[str, QuerySet], oracle: str,
                      thresholds: Sequence[str] | None = None, bounds: Sequence[str] = (),
                      n_boot: int = 1000, seed: int = 0, confidence: float = 0.95) -> list[dict]:
    """Rows of ``bounds.csv`` (columns :data:`BOUND_COLUMNS`): does any descriptor beat the
    oracle? Per dataset, subset, task, local feature and threshold, each descriptor under test
    (and Task 1 method) at its best k against the oracle at its best k (EWB, its only Task 1
    method), the paired bootstrap interval of the difference (descriptor - oracle) over the
    queries with ground truth. ``beats_oracle``: the interval lies above 0, which for an upper
    bound is a bug to fix (or a bound that is not one, to call what it is). The best k of each
    side is chosen on the point estimates, as a reader of the accuracy table would."""
    bounds = set(bounds) | {oracle}
    grouped: dict[tuple, dict[tuple, dict[int, Cell]]] = {}
    for cell in cells:
        key = (cell.dataset, cell.task, cell.feature)
        grouped.setdefault(key, {}).setdefault((cell.descriptor, cell.method), {})[cell.k] = cell
    rows = []
    for (dataset, task, feature), by_side in sorted(grouped.items()):
        oracle_cells = {k: r for (d, _), by_k in by_side.items() if d == oracle
                        for k, r in by_k.items()}
        if not oracle_cells:
            continue
        queries = query_sets[dataset]
        names = queries.query_names
        labels = common_thresholds([r for by_k in by_side.values() for r in by_k.values()],
                                   thresholds)
        for subset in queries.analysis_subsets():
            mask = queries.subset_mask(subset)
            for threshold in labels:
                oracle_k, oracle_accuracy = _best_k(oracle_cells, names, mask, threshold)
                oracle_within = oracle_cells[oracle_k].within(names, threshold)[mask]
                for (descriptor, method), by_k in sorted(by_side.items()):
                    if descriptor in bounds:
                        continue
                    k, accuracy = _best_k(by_k, names, mask, threshold)
                    within = by_k[k].within(names, threshold)[mask]
                    truth = ~(np.isnan(within) | np.isnan(oracle_within))
                    n = int(truth.sum())
                    if n:
                        draws = _rng(seed, (dataset, task, feature, method, descriptor, subset,
                                            threshold)).integers(0, n, (n_boot, n))
                        difference = within[truth] - oracle_within[truth]
                        low, high = _interval(difference[draws].mean(axis=1), confidence)
                    else:
                        low = high = math.nan
                    rows.append({"dataset": dataset, "subset": subset, "task": task,
                                 "method": method, "feature": feature, "threshold": threshold,
                                 "descriptor": descriptor, "k": k, "accuracy": accuracy,
                                 "oracle": oracle, "oracle_k": oracle_k,
                                 "oracle_accuracy": oracle_accuracy,
                                 "difference": accuracy - oracle_accuracy, "ci_low": float(low),
                                 "ci_high": float(high), "confidence": confidence,
                                 "beats_oracle": bool(n and low > 0), "n_queries": n,
                                 "n_boot": n_boot})
    return rows


RETRIEVAL_COLUMNS = ("dataset", "subset", "relevance", "metric", "k", "first", "second",
                     "value_first", "value_second", "difference", "ci_low", "ci_high",
                     "confidence", "decided", "n_queries", "n_boot")


def retrieval_comparison_table(query_sets: Mapping[str, QuerySet], ks: Sequence[int],
                               bounds: Sequence[str] = (), order: Sequence[str] | None = None,
                               n_boot: int = 1000, seed: int = 0, confidence: float = 0.95
                               ) -> list[dict]:
    """P@k and R@k of every two descriptors under test, their difference (first - second)
    with a paired bootstrap interval over the queries that have a relevant image (the ones
    the metrics count), per dataset, subset, relevance definition and k."""
    from ..retrieval.precision_recall import per_query_retrieval

    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    bounds, rows = set(bounds), []
    rank = {d: i for i, d in enumerate(order or [])}
    for dataset, queries in sorted(query_sets.items()):
        names = sorted((d for d in queries.descriptors() if d not in bounds),
                       key=lambda d: (rank.get(d, len(rank)), d))
        for subset in queries.analysis_subsets():
            mask = queries.subset_mask(subset)
            for kind in sorted(queries.relevance):
                relevant = queries.relevant(kind)[mask]
                counted = relevant.any(axis=1)
                n = int(counted.sum())
                for k in ks:
                    per_query = {d: per_query_retrieval(queries.ranking(d)[mask], relevant, k)
                                 for d in names}
                    for metric in ("P@k", "R@k"):
                        values = np.stack([per_query[d][metric][counted] for d in names]) \
                            if names else np.zeros((0, n))
                        base = {"dataset": dataset, "subset": subset, "relevance": kind,
                                "metric": metric, "k": int(k), "confidence": confidence,
                                "n_queries": n, "n_boot": n_boot}
                        boot = None
                        if n:
                            draws = _rng(seed, (dataset, subset, kind, metric, k)).integers(
                                0, n, (n_boot, n))
                            boot = values[:, draws].mean(axis=2)
                        for a in range(len(names)):
                            for b in range(a + 1, len(names)):
                                va = values[a].mean() if n else np.nan
                                vb = values[b].mean() if n else np.nan
                                low = high = np.nan
                                if n:
                                    low, high = _interval(boot[a] - boot[b], confidence)
                                rows.append({**base, "first": names[a], "second": names[b],
                                             "value_first": va, "value_second": vb,
                                             "difference": va - vb, "ci_low": low,
                                             "ci_high": high,
                                             "decided": bool(n and (low > 0 or high < 0))})
    return rows
