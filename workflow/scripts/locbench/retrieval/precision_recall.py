"""Retrieval metrics on the localization queries: Precision@k and Recall@k.

- ``P@k`` = mean over evaluated queries of (#relevant among the top k) / k  (landmark retrieval);
- ``R@k`` = share of evaluated queries with at least one relevant image among the top k
  (place recognition).

Queries that have no relevant database image at all are left out of both (the paper ignores
queries without reconstructed 3D points); their number is reported as ``n_without_relevant`` and
``n_queries`` counts only the evaluated ones.

k larger than the ranked list: when the list holds the whole database (K = N < k) the top k
*is* the whole database, so the relevant ones among the N are counted and divided by k (the
definition of P@k; it then cannot reach 1). When the list was cut (K < N) and k > K the metric
is unknown and a ValueError says so (rerun retrieval with a larger top_k).

Fewer than k retrieved (an adaptive ranking, whose query q retrieves only its top ``k_q``;
``Retrieval.cut_indices`` marks the positions beyond with NOT_RETRIEVED = -1): the positions it
did not retrieve count as not relevant, and P@k still divides by the nominal k, as trec_eval's
P@k does for a list shorter than k. So P@k = (#relevant among the min(k, k_q) retrieved) / k,
which cutting a list can only lower, never raise (the benefit of retrieving less is its cost,
reported beside, not a higher precision); R@k = share of queries with a relevant image among
the min(k, k_q) retrieved.
"""
from __future__ import annotations

import numpy as np

from ..infra.aggregate import exact_mean
from .ranking import NOT_RETRIEVED


def _check(indices, relevant) -> tuple[np.ndarray, np.ndarray]:
    indices = np.asarray(indices)
    relevant = np.asarray(relevant, bool)
    if indices.ndim != 2 or relevant.ndim != 2 or len(indices) != len(relevant):
        raise ValueError(f"retrieval indices {indices.shape} and relevance {relevant.shape} must be "
                         "(Q, K) and (Q, N) for the same queries")
    if indices.size and (indices.min() < NOT_RETRIEVED or indices.max() >= relevant.shape[1]):
        raise ValueError(f"retrieval indices outside [0, {relevant.shape[1]}) database images "
                         f"(or {NOT_RETRIEVED}, not retrieved)")
    return indices, relevant


def columns_for_k(k: int, n_ranked: int, n_db: int) -> int:
    """How many ranked columns the top k are (see the module docstring for k > K)."""
    if int(k) < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if k <= n_ranked:
        return int(k)
    if n_ranked >= n_db:
        return int(n_ranked)
    raise ValueError(f"k = {k} but the retrieval kept only the top {n_ranked} of {n_db} database "
                     "images; rerun retrieval with top_k >= k")


def relevant_in_top_k(indices, relevant, k: int) -> np.ndarray:
    """Number of relevant images among each query's top k, int (Q,); a position marked
    NOT_RETRIEVED counts as not relevant."""
    indices, relevant = _check(indices, relevant)
    cols = columns_for_k(k, indices.shape[1], relevant.shape[1])
    top = indices[:, :cols].astype(np.intp)
    retrieved = top != NOT_RETRIEVED
    hits = np.take_along_axis(relevant, np.where(retrieved, top, 0), axis=1) & retrieved
    return hits.sum(axis=1)


def per_query_retrieval(indices, relevant, k: int) -> dict[str, np.ndarray]:
    """Per-query contributions at k: {"P@k": hits / k, "R@k": 1.0 if hits else 0.0}, float (Q,).

    NaN for queries without any relevant database image, so that ``np.nanmean`` of a vector (or
    of any resample of it) is the metric with those queries left out.
    """
    indices, relevant = _check(indices, relevant)
    hits = relevant_in_top_k(indices, relevant, k).astype(np.float64)
    has_relevant = relevant.any(axis=1)
    precision = np.where(has_relevant, hits / k, np.nan)
    recall = np.where(has_relevant, (hits > 0).astype(np.float64), np.nan)
    return {"P@k": precision, "R@k": recall}


def precision_recall_at_k(indices, relevant, ks, query_mask=None) -> list[dict]:
    """One row per k: {k, "P@k", "R@k", n_queries, n_without_relevant}.

    ``query_mask`` (bool (Q,)) restricts the evaluation to a query subset (day / night);
    ``n_without_relevant`` counts the subset's queries that were left out. With no query to
    evaluate the metrics are NaN.
    """
    indices, relevant = _check(indices, relevant)
    mask = np.ones(len(indices), bool) if query_mask is None else np.asarray(query_mask, bool)
    if mask.shape != (len(indices),):
        raise ValueError(f"query_mask has shape {mask.shape}, expected ({len(indices)},)")
    has_relevant = relevant.any(axis=1)
    evaluated = mask & has_relevant
    n_eval = int(evaluated.sum())
    rows = []
    for k in ks:
        hits = relevant_in_top_k(indices[evaluated], relevant[evaluated], int(k))
        rows.append({
            "k": int(k),
            "P@k": exact_mean(hits / int(k)) if n_eval else float("nan"),
            "R@k": float(np.mean(hits > 0)) if n_eval else float("nan"),
            "n_queries": n_eval,
            "n_without_relevant": int((mask & ~has_relevant).sum()),
        })
    return rows
