"""Rankings computed from other rankings: the fusion of several descriptors, a diverse top k,
a spatial re-ranking, and an adaptive top k.

A post-processed descriptor (kinds ``fusion``, ``diverse``, ``rerank``, ``adaptive``) has no vectors: it reads the
retrieval files of its base descriptors (``of``) and writes one in the same format
(``locbench.retrieval.ranking``), so every task, metric, table and figure reads it as any other
descriptor's. Scores are written higher-is-better and descending, as the format asks. What
an entry reads (its bases, transitively) is the configuration's: ``locbench.infra.config``.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..geometry.rigid import viewing_direction
from .ranking import Retrieval, RetrievalError, top_k_rows

FUSION_OPERATORS = ("mean", "max", "rrf")


def _check_same_images(rankings: Sequence[Retrieval], names: Sequence[str]) -> None:
    first = rankings[0]
    for ranking, name in zip(rankings[1:], names[1:]):
        if list(ranking.query_names) != list(first.query_names) or \
                list(ranking.db_names) != list(first.db_names):
            raise RetrievalError(f"{name}: its ranking holds other images than {names[0]}'s; "
                                 "re-run the retrieval of both")


def fuse_rankings(rankings: Sequence[Retrieval], operator: str, *, top_k: int,
                  rrf_k: float = 60.0, names: Sequence[str] | None = None,
                  chunk_size: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """Fuse the top-K lists of several descriptors into one ranking (indices, scores).

    Only each base's stored top K is known, not its full similarity row, so the fusion ranks
    the union of the lists:

    - ``rrf`` (reciprocal rank fusion, Cormack et al. 2009): ``sum_b 1 / (rrf_k + rank_b)``
      with 1-based ranks; an image missing from a list contributes 0 (rank infinity), which is
      RRF's own convention for lists of unequal depth. It needs no score normalisation, which
      is why it is the default: the bases' cosines live on different scales.
    - ``mean`` / ``max`` (CombSUM / CombMAX): per query, each list's scores are min-max
      normalised over its own top K to [0, 1] (a list whose scores are all equal gives 1), then
      averaged over the bases (mean divides by their number) or maxed. Without the
      normalisation the descriptor whose cosines spread widest would decide alone (DenseVLAD's
      cosines and NetVLAD's differ by an order of magnitude in spread). An image missing from a
      list gets 0 there: its unknown score is at most the list's K-th, which normalises to 0,
      so 0 is the most a missing image can have had there (the optimistic bound, and so no
      image is penalised below what its list allows).

    Ties: descending fused score, then the lower database index (the format's rule). The
    fused list holds ``min(top_k, the longest base list)`` images, all from the union (never an
    image no base retrieved). ``names`` label the bases in errors.
    """
    if len(rankings) < 2:
        raise RetrievalError(f"a fusion needs at least two base rankings, got {len(rankings)}")
    if operator not in FUSION_OPERATORS:
        raise RetrievalError(f"fusion operator must be one of {FUSION_OPERATORS}, got "
                             f"{operator!r}")
    if operator == "rrf" and not rrf_k >= 0:
        raise RetrievalError(f"rrf_k must be >= 0, got {rrf_k}")
    names = list(names) if names is not None else [f"base {i}" for i in range(len(rankings))]
    _check_same_images(rankings, names)
    n_queries, n_db = len(rankings[0].query_names), len(rankings[0].db_names)
    width = min(int(top_k), max(r.top_k for r in rankings))
    indices = np.empty((n_queries, width), np.int32)
    scores = np.empty((n_queries, width), np.float32)
    for start in range(0, n_queries, int(chunk_size)):
        stop = min(start + int(chunk_size), n_queries)
        rows = np.arange(stop - start)[:, None]
        fused = np.zeros((stop - start, n_db))
        listed = np.zeros((stop - start, n_db), bool)
        for ranking in rankings:
            idx = ranking.indices[start:stop].astype(np.int64)
            if operator == "rrf":
                contribution = np.broadcast_to(1.0 / (rrf_k + np.arange(1, idx.shape[1] + 1)),
                                               idx.shape)
            else:
                s = ranking.scores[start:stop].astype(np.float64)
                low, high = s.min(axis=1, keepdims=True), s.max(axis=1, keepdims=True)
                spread = high - low
                contribution = np.where(spread > 0, (s - low) / np.where(spread > 0, spread, 1),
                                        1.0)
            if operator == "max":
                fused[rows, idx] = np.maximum(fused[rows, idx], contribution)
            else:
                fused[rows, idx] += contribution
            listed[rows, idx] = True
        if operator == "mean":
            fused /= len(rankings)
        # Every listed image scores >= 0; the unlisted ones go below all of them.
        fused[~listed] = -1.0
        idx, val = top_k_rows(fused, width)
        indices[start:stop] = idx
        scores[start:stop] = val
    return indices, scores


def pose_redundancy(centers: np.ndarray, directions: np.ndarray, distance_m: float,
                    angle_deg: float) -> np.ndarray:
    """How much database images duplicate each other's view, (C, C) in [0, 1]:
    ``max(0, 1 - d / distance_m) * max(0, 1 - angle / angle_deg)`` with ``d`` the distance of
    the camera centres and ``angle`` the angle of the optical axes (the pose relevance's
    angle). 1 for the same pose; 0 from ``distance_m`` apart or ``angle_deg`` turned away, so
    that a pose far from every chosen one pays nothing."""
    distance = np.linalg.norm(centers[:, None, :] - centers[None, :, :], axis=2)
    cosine = np.clip(directions @ directions.T, -1.0, 1.0)
    angle = np.degrees(np.arccos(cosine))
    return (np.maximum(0.0, 1.0 - distance / distance_m)
            * np.maximum(0.0, 1.0 - angle / angle_deg))


def diverse_ranking(ranking: Retrieval, db_centers: np.ndarray, db_qvecs: np.ndarray, *,
                    trade_off: float, candidates: int, distance_m: float, angle_deg: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Re-rank each query's top ``candidates`` of a base ranking by maximal marginal relevance
    (Carbonell & Goldstein 1998), against the poses of the database images already chosen.

    Greedily, each position takes the candidate of the largest
    ``trade_off * relevance - (1 - trade_off) * max_{chosen j} redundancy(i, j)``, where
    relevance is the base's score min-max normalised over the query's candidates to [0, 1]
    (all equal: 1), so that ``trade_off`` (the entry's ``lambda``) weighs the same for every
    base (cosines, fused scores), and redundancy is ``pose_redundancy`` of the two database
    images (their poses are known to the database; the query's pose is never read). 1 keeps the
    base's order; 0 spreads the list over the database's poses as far as the candidates allow.

    Returns (indices, scores) of ``min(candidates, base top K)`` columns; the scores are each
    image's marginal relevance when chosen, which never grows from one position to the next
    (the penalty of a remaining image only grows as the chosen set does), so they are
    descending as the format asks. Ties: the lower database index.
    """
    if not 0.0 <= trade_off <= 1.0:
        raise RetrievalError(f"lambda must be in [0, 1], got {trade_off}")
    if int(candidates) < 1:
        raise RetrievalError(f"candidates must be >= 1, got {candidates}")
    if not (distance_m > 0 and angle_deg > 0):
        raise RetrievalError(f"distance_m and angle_deg must be > 0, got {distance_m}, "
                             f"{angle_deg}")
    db_centers = np.asarray(db_centers, np.float64).reshape(-1, 3)
    directions = np.array([viewing_direction(q) for q in np.asarray(db_qvecs, np.float64)]
                          ).reshape(-1, 3)
    if len(db_centers) != len(ranking.db_names) or len(directions) != len(ranking.db_names):
        raise RetrievalError(f"the ranking has {len(ranking.db_names)} database images, the "
                             f"poses {len(db_centers)}")
    width = min(int(candidates), ranking.top_k)
    n_queries = len(ranking.query_names)
    indices = np.empty((n_queries, width), np.int32)
    scores = np.empty((n_queries, width), np.float32)
    for q in range(n_queries):
        pool = ranking.indices[q, :width].astype(np.int64)
        s = ranking.scores[q, :width].astype(np.float64)
        spread = s.max() - s.min()
        relevance = (s - s.min()) / spread if spread > 0 else np.ones(width)
        redundancy = pose_redundancy(db_centers[pool], directions[pool], distance_m, angle_deg)
        penalty = np.zeros(width)  # max redundancy to the chosen images so far
        free = np.ones(width, bool)
        for position in range(width):
            value = trade_off * relevance - (1.0 - trade_off) * penalty
            open_ = np.flatnonzero(free)
            # Largest value first, ties by the lower database index.
            best = open_[np.lexsort((pool[open_], -value[open_]))[0]]
            indices[q, position] = pool[best]
            scores[q, position] = value[best]
            free[best] = False
            penalty = np.maximum(penalty, redundancy[best])
    return indices, scores


def rerank_by_inliers(ranking: Retrieval, inliers: np.ndarray, candidates: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Spatial re-ranking: each query's top ``candidates`` of a base ranking re-ordered by the
    number of verified inlier matches between the query and each candidate (``inliers``,
    (Q, candidates'), column j for the base's j-th image), ties kept in the base's order; the
    rest of the base's list after them, in its order. The list keeps the base's length.

    Scores, descending as the format asks: a re-ranked candidate's is its inlier count (>= 0),
    the rest's -1, -2, ... in the base's order, so every candidate is above every image that
    was not re-ranked and the counts stay readable in the file. Equal counts are equal scores,
    listed in the base's order (not by database index: the base's order is the better guess
    between two equally verified images, and it is what the ranking says)."""
    if int(candidates) < 1:
        raise RetrievalError(f"candidates must be >= 1, got {candidates}")
    width = min(int(candidates), ranking.top_k)
    inliers = np.asarray(inliers)
    if inliers.shape != (len(ranking.query_names), width):
        raise RetrievalError(f"inlier counts of shape {inliers.shape}, expected "
                             f"{(len(ranking.query_names), width)} (queries, candidates)")
    if inliers.size and inliers.min() < 0:
        raise RetrievalError("inlier counts must be >= 0")
    # A stable sort on the negated counts keeps equal counts in the base's order.
    order = np.argsort(-inliers, axis=1, kind="stable")
    head = np.take_along_axis(ranking.indices[:, :width], order, axis=1)
    indices = np.concatenate([head, ranking.indices[:, width:]], axis=1).astype(np.int32)
    rest = -np.arange(1, ranking.top_k - width + 1, dtype=np.float32)
    scores = np.concatenate([np.take_along_axis(inliers, order, axis=1).astype(np.float32),
                             np.broadcast_to(rest, (len(indices), len(rest)))], axis=1)
    return indices, scores


def adaptive_query_k(ranking: Retrieval, ratio: float, min_k: int,
                     max_k: int | None = None) -> np.ndarray:
    """An adaptive top k: per query, how many of a base ranking's images to retrieve, from its
    similarity profile, int32 (Q,).

    A query keeps its ranked images while their score is at least ``ratio`` times its top
    score (``s_i >= ratio * s_1``, scores descending), so it stops before the first image whose
    similarity has fallen that far below the best one; the count is then clipped to
    ``[min_k, max_k]`` (``max_k`` None: the base's stored length; both capped by it). A
    query whose top score is not positive has no ratio to take and keeps ``max_k``. With
    ``ratio`` 0 every query keeps ``max_k`` (for non-negative scores); with 1 only the images
    tied with the best, at least ``min_k``.
    """
    if not 0.0 <= ratio <= 1.0:
        raise RetrievalError(f"ratio must be in [0, 1], got {ratio}")
    if int(min_k) < 1:
        raise RetrievalError(f"min_k must be >= 1, got {min_k}")
    width = ranking.top_k if max_k is None else min(int(max_k), ranking.top_k)
    if max_k is not None and int(max_k) < int(min_k):
        raise RetrievalError(f"max_k ({max_k}) must be >= min_k ({min_k})")
    if width < 1:
        raise RetrievalError("the base ranking retrieves no image")
    scores = ranking.scores[:, :width].astype(np.float64)
    top = scores[:, :1]
    kept = (scores >= ratio * top).sum(axis=1)  # descending: the kept ones are a prefix
    kept = np.where(top[:, 0] > 0, kept, width)
    return np.clip(kept, min(int(min_k), width), width).astype(np.int32)
