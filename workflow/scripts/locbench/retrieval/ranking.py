"""Image retrieval: rank the database for every query, and the oracle / random bounds.

Retrieval file, ``results/{dataset}/retrieval/{descriptor}.h5``::

    query_names  utf-8 strings (Q,)    dataset query order
    db_names     utf-8 strings (N,)    dataset mapping order
    indices      int32 (Q, K)          database rows, best first, K = min(top_k, N)
    scores       float32 (Q, K)        similarity of each retrieved image (higher is better)
    query_k      int32 (Q,), optional  an adaptive ranking's per-query k (kind ``adaptive``):
                                       query q retrieves only its top ``query_k[q]`` images,
                                       so that at a nominal k every stage reads the top
                                       ``min(k, query_k[q])`` (``Retrieval.depths``)
    attrs        descriptor, top_k, ... (whatever the caller passes)

Ranking rule (every ranking in the benchmark uses it, so results never depend on the order
numpy's selection happens to return): descending score, ties broken by the lower database
index.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import h5py
import numpy as np

from ..geometry.rigid import viewing_direction
from ..infra.io_utils import atomic_path

STRING = h5py.string_dtype("utf-8")

# The column value of a ranked position a query did not retrieve (beyond its adaptive k), in
# ``Retrieval.cut_indices``: counted as not relevant by the retrieval metrics.
NOT_RETRIEVED = -1

# Oracle for pose relevance: metres of "distance" charged per degree between optical axes.
# Small enough that position dominates (10 deg weigh like 10 cm), large enough that cameras of a
# rig at one position are ordered by how similarly they look (a rear camera costs 1.8 m).
ORACLE_ANGLE_WEIGHT_M_PER_DEG = 0.01


class RetrievalError(ValueError):
    """Bad retrieval input or file; the message names the file or parameter."""


@dataclass
class Retrieval:
    query_names: list[str]
    db_names: list[str]
    indices: np.ndarray  # (Q, K) int32
    scores: np.ndarray  # (Q, K) float32
    attrs: dict = field(default_factory=dict)
    # Per-query k of an adaptive ranking (Q,), None for a ranking that retrieves its whole list.
    query_k: np.ndarray | None = None

    @property
    def top_k(self) -> int:
        return int(self.indices.shape[1])

    def depths(self, k: int | None = None) -> np.ndarray:
        """How many images each query retrieves at a nominal k (None: the whole list), int
        (Q,): ``min(k, K)``, and for an adaptive ranking ``min(k, K, query_k[q])``."""
        width = self.top_k if k is None else min(int(k), self.top_k)
        depth = np.full(len(self.query_names), width, np.int64)
        if self.query_k is not None:
            depth = np.minimum(depth, self.query_k.astype(np.int64))
        return depth

    def retrieved_names(self, query: int | str, k: int | None = None) -> list[str]:
        """Names of the top-k database images of a query (by row or name); fewer where an
        adaptive ranking's per-query k is smaller."""
        row = self.query_names.index(query) if isinstance(query, str) else int(query)
        depth = self.top_k if k is None else int(k)
        if self.query_k is not None:
            depth = min(depth, int(self.query_k[row]))
        return [self.db_names[i] for i in self.indices[row, :depth]]

    def cut_indices(self) -> np.ndarray:
        """``indices`` with every position beyond a query's adaptive k set to NOT_RETRIEVED
        (the same array where the ranking has no per-query k): what the retrieval metrics and
        the per-query analyses read, so that a query counts only the images it retrieved."""
        if self.query_k is None:
            return self.indices
        beyond = np.arange(self.top_k)[None, :] >= self.query_k[:, None]
        return np.where(beyond, NOT_RETRIEVED, self.indices).astype(np.int32)


# -- ranking --------------------------------------------------------------------------------

def _check_matrix(array, name: str) -> np.ndarray:
    array = np.asarray(array)
    if array.ndim != 2:
        raise RetrievalError(f"{name}: expected a 2-D array, got shape {array.shape}")
    if not np.issubdtype(array.dtype, np.number) or not np.all(np.isfinite(array)):
        raise RetrievalError(f"{name}: contains non-finite or non-numeric values")
    return array


def top_k_rows(scores: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Top-k columns of every row of a score matrix: descending, ties by lower column index.

    Selection is O(rows x N): the k-th largest value of each row is found by partitioning; the
    columns strictly above it are all in, and of the columns equal to it the lowest indices fill
    the remaining places. Only the k selected columns are then sorted.
    """
    scores = np.asarray(scores)
    n_rows, n = scores.shape
    k = min(int(k), n)
    if n_rows == 0 or k == 0:
        return np.zeros((n_rows, k), np.int64), np.zeros((n_rows, k), scores.dtype)
    kth = np.partition(scores, n - k, axis=1)[:, n - k][:, None]
    above = scores > kth
    equal = scores == kth
    needed = k - above.sum(axis=1, keepdims=True)
    selected = above | (equal & (np.cumsum(equal, axis=1) <= needed))
    # nonzero walks row-major, so each row's k columns come out in increasing index order and
    # the stable sort below keeps the lower index first among equal scores.
    columns = np.nonzero(selected)[1].reshape(n_rows, k)
    values = np.take_along_axis(scores, columns, axis=1)
    order = np.argsort(-values, axis=1, kind="stable")
    return np.take_along_axis(columns, order, axis=1), np.take_along_axis(values, order, axis=1)


def rank_database(query_desc, db_desc, top_k: int, chunk_size: int = 1024
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Top-K database images of every query by dot-product similarity.

    Returns ``indices`` (Q, K) int32 and ``scores`` (Q, K) float32 with K = min(top_k, N),
    best first, ties broken by the lower database index. Similarities are float32 products
    (the precision of the stored descriptors and scores), ``chunk_size`` queries at a time
    (memory O(chunk_size x N)), at the rate of the machine's float32 matrix product: with the
    same descriptors and chunk size the scores are the same bits (the configuration fixes the
    chunk size); another chunking can change their last bit, since BLAS picks its kernels by
    shape, and so reorder near-exact ties. Duplicate database descriptors give bit-equal
    scores and tie exactly.
    """
    query_desc = _check_matrix(query_desc, "query descriptors")
    db_desc = _check_matrix(db_desc, "database descriptors")
    if query_desc.shape[1] != db_desc.shape[1]:
        raise RetrievalError(f"query descriptors have dimension {query_desc.shape[1]} but database "
                             f"descriptors {db_desc.shape[1]}")
    if len(db_desc) == 0:
        raise RetrievalError("the database has no descriptors")
    if int(top_k) < 1:
        raise RetrievalError(f"top_k must be >= 1, got {top_k}")
    if int(chunk_size) < 1:
        raise RetrievalError(f"chunk_size must be >= 1, got {chunk_size}")
    n_queries, n_db = len(query_desc), len(db_desc)
    k = min(int(top_k), n_db)
    db32 = np.ascontiguousarray(db_desc, dtype=np.float32)
    indices = np.empty((n_queries, k), np.int32)
    scores = np.empty((n_queries, k), np.float32)
    for start in range(0, n_queries, int(chunk_size)):
        stop = min(start + int(chunk_size), n_queries)
        similarity = np.ascontiguousarray(query_desc[start:stop], dtype=np.float32) @ db32.T
        idx, val = top_k_rows(similarity, k)
        indices[start:stop] = idx
        scores[start:stop] = val
    return indices, scores


def rank_scores(scores, top_k: int, chunk_size: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """Top-K of a precomputed (Q, N) score matrix (oracle, random), same rule as rank_database."""
    scores = _check_matrix(scores, "score matrix")
    if scores.shape[1] == 0:
        raise RetrievalError("the score matrix has no database columns")
    if int(top_k) < 1:
        raise RetrievalError(f"top_k must be >= 1, got {top_k}")
    k = min(int(top_k), scores.shape[1])
    indices = np.empty((len(scores), k), np.int32)
    values = np.empty((len(scores), k), np.float32)
    for start in range(0, len(scores), int(chunk_size)):
        idx, val = top_k_rows(scores[start:start + int(chunk_size)].astype(np.float64), k)
        indices[start:start + len(idx)] = idx
        values[start:start + len(idx)] = val
    return indices, values


# -- bounds ---------------------------------------------------------------------------------

def _relevant_matrix(relevance):
    """Accept a bool array or a Relevance (from locbench.retrieval.relevance.read_relevance)."""
    if relevance is None:
        return None, {}
    if hasattr(relevance, "relevant"):
        return np.asarray(relevance.relevant, bool), dict(getattr(relevance, "extra", {}) or {})
    return np.asarray(relevance, bool), {}


def _pose_cost(dataset) -> np.ndarray:
    queries, mapping = dataset.queries, dataset.mapping
    qc, dc = dataset.centers(queries), dataset.centers(mapping)
    qd = np.array([viewing_direction(im.qvec) for im in queries]).reshape(-1, 3)
    dd = np.array([viewing_direction(im.qvec) for im in mapping]).reshape(-1, 3)
    cost = np.empty((len(qc), len(dc)))
    step = max(1, 2_000_000 // max(1, len(dc)))  # bounds the (step, N, 3) difference array
    for start in range(0, len(qc), step):
        stop = start + step
        distance = np.linalg.norm(qc[start:stop, None, :] - dc[None, :, :], axis=2)
        angle = np.degrees(np.arccos(np.clip(qd[start:stop] @ dd.T, -1.0, 1.0)))
        cost[start:stop] = distance + ORACLE_ANGLE_WEIGHT_M_PER_DEG * angle
    return cost


def oracle_scores(dataset, relevance_kind: str, relevance=None,
                  observed: dict[str, set[int]] | None = None) -> np.ndarray:
    """Scores (Q, N) that rank the database by the ground truth (higher is better).

    ``"pose"``: ``score = -(||c_q - c_i|| + 0.01 * angle_deg(z_q, z_i))``, the camera-centre
    distance in metres plus 1 cm per degree between the optical axes (ORACLE_ANGLE_WEIGHT_M_PER_DEG).
    If ``relevance`` (bool (Q, N) or a Relevance) is given, relevant images get +1e6 so that they
    all rank before every irrelevant one, and the oracle is an upper bound of P@k / R@k for that
    relevance definition.

    ``"covisibility"``: order by IoU of the observed 3D point sets (descending), ties (notably all
    IoU = 0 images) broken by the pose cost above, then by database index. Because IoU values can
    differ by less than any fixed epsilon, the scores are ordinal: ``1 - rank / N`` (in (0, 1]).
    The IoU comes from ``relevance.extra["iou"]`` when given, else from ``observed``
    (image name -> observed point ids; images without an entry observe nothing).

    Raises ValueError naming the dataset when its queries have no ground-truth poses.
    """
    if not dataset.has_query_poses:
        raise ValueError(f"dataset {dataset.name!r}: the oracle needs ground-truth poses for every "
                         "query, and this dataset has queries without one")
    cost = _pose_cost(dataset)
    relevant, extra = _relevant_matrix(relevance)
    shape = cost.shape
    if relevant is not None and relevant.shape != shape:
        raise ValueError(f"dataset {dataset.name!r}: relevance has shape {relevant.shape}, expected "
                         f"(queries, database) = {shape}")
    if relevance_kind == "pose":
        scores = -cost
        if relevant is not None:
            scores = scores + 1e6 * relevant
        return scores
    if relevance_kind == "covisibility":
        if "iou" in extra:
            iou = np.asarray(extra["iou"], np.float64)
            if iou.shape != shape:
                raise ValueError(f"dataset {dataset.name!r}: relevance IoU has shape {iou.shape}, "
                                 f"expected {shape}")
        elif observed is not None:
            # Here, not at the top: the relevance module loads scipy.sparse (0.1 s), which the
            # many jobs that only read rankings would otherwise pay.
            from .relevance import covisibility_relevance

            empty: set[int] = set()
            _, iou = covisibility_relevance([observed.get(im.name, empty) for im in dataset.queries],
                                            [observed.get(im.name, empty) for im in dataset.mapping])
            iou = iou.astype(np.float64)
        else:
            raise ValueError(f"dataset {dataset.name!r}: the covisibility oracle needs the observed "
                             "points (observed=...) or a relevance with extra['iou']")
        n = shape[1]
        columns = np.arange(n)
        scores = np.empty(shape)
        for q in range(shape[0]):
            order = np.lexsort((columns, cost[q], -iou[q]))
            scores[q, order] = 1.0 - np.arange(n) / n
        return scores
    raise ValueError(f"relevance_kind must be 'pose' or 'covisibility', got {relevance_kind!r}")


# What an oracle entry ranks by when it names no `relevance`: covisibility, what Tasks 2a and 2b
# need of a retrieved image (a 3D point in common with the query), and the relevance of the
# retrieval figure, so that the oracle bounds covisibility P@k and R@k.
ORACLE_RELEVANCE = "covisibility"


# The Task 1 oracle's greedy choice looks at this many candidates per query (at least 4 per
# ranked position): the nearest database poses by tier and pose cost. A combination of farther
# images is never better placed than one of these, and the cost stays O(queries x depth x
# candidates) on the paper's databases.
TASK1_ORACLE_CANDIDATES = 100


def _success_key(position_error, rotation_error, thresholds):
    """(tier, distance to the next tier) of pose errors: the number of thresholds they are
    within (the thresholds are nested, tightest first), and how far, in units of the next
    threshold not met (the tightest when all are), the errors are from meeting it."""
    tiers = sum(((position_error <= m) & (rotation_error <= d)).astype(np.int64)
                for m, d in thresholds)
    metres = np.array([m for m, _ in thresholds])
    degrees = np.array([d for _, d in thresholds])
    # Within the t loosest thresholds, the next to meet is the (t+1)-th loosest.
    target = np.maximum(len(thresholds) - 1 - tiers, 0)
    gap = np.maximum(position_error / metres[target], rotation_error / degrees[target])
    return tiers, gap


def _mean_quaternions(sum_outer: np.ndarray) -> np.ndarray:
    """Markley's average (leading eigenvector) of each (4, 4) sum of q q^T."""
    _, vectors = np.linalg.eigh(sum_outer)
    return vectors[..., -1]


def task1_oracle_scores(dataset, thresholds, depth: int) -> np.ndarray:
    """Scores (Q, N) of the oracle of Task 1 (pose approximation): for each query, the ranked
    list whose every prefix of k images is chosen so that the pose Task 1 makes of it (EWB:
    mean camera centre, Markley mean rotation) meets the most accuracy thresholds, then is
    nearest to meeting the next: greedily, each position adds the candidate that does best
    with the images ranked before it. The first image is thus within a threshold whenever any
    database pose is; later ones surround the query, as interpolating methods (BDI, CSI) exploit
    when no database pose is near enough (a nearest-first oracle is beaten by them there).

    ``thresholds``: (metres, degrees) pairs, the evaluation's; ``depth``: how many positions
    are chosen (the ranking's top K); the rest follow by tier, then pose cost. Scores are
    ordinal, ``1 - rank / N``. Raises ValueError naming the dataset when its queries have no
    ground-truth poses.
    """
    if not dataset.has_query_poses:
        raise ValueError(f"dataset {dataset.name!r}: the oracle needs ground-truth poses for every "
                         "query, and this dataset has queries without one")
    thresholds = sorted((float(m), float(d)) for m, d in thresholds)  # tightest first
    if not thresholds:
        raise ValueError("task1_oracle_scores needs at least one (metres, degrees) threshold")
    cost = _pose_cost(dataset)
    query_centers = dataset.centers(dataset.queries)
    db_centers = dataset.centers(dataset.mapping)
    query_q = np.array([im.qvec for im in dataset.queries], np.float64).reshape(-1, 4)
    db_q = np.array([im.qvec for im in dataset.mapping], np.float64).reshape(-1, 4)
    query_q /= np.linalg.norm(query_q, axis=1, keepdims=True)
    db_q /= np.linalg.norm(db_q, axis=1, keepdims=True)
    n = cost.shape[1]
    columns = np.arange(n)
    scores = np.empty(cost.shape)
    for q in range(cost.shape[0]):
        distance = np.linalg.norm(db_centers - query_centers[q], axis=1)
        angle = np.degrees(2.0 * np.arccos(np.clip(np.abs(db_q @ query_q[q]), 0.0, 1.0)))
        tiers, gap = _success_key(distance, angle, thresholds)
        order = np.lexsort((columns, cost[q], gap, -tiers))
        pool = order[:max(TASK1_ORACLE_CANDIDATES, 4 * depth)]
        chosen = []
        centre_sum = np.zeros(3)
        outer_sum = np.zeros((4, 4))
        free = np.ones(len(pool), bool)
        for step in range(1, min(depth, len(pool)) + 1):
            candidates = np.flatnonzero(free)
            idx = pool[candidates]
            centres = (centre_sum + db_centers[idx]) / step
            outers = outer_sum + db_q[idx, :, None] * db_q[idx, None, :]
            means = _mean_quaternions(outers)
            position_error = np.linalg.norm(centres - query_centers[q], axis=1)
            rotation_error = np.degrees(2.0 * np.arccos(np.clip(np.abs(means @ query_q[q]),
                                                                0.0, 1.0)))
            c_tiers, c_gap = _success_key(position_error, rotation_error, thresholds)
            best = candidates[np.lexsort((idx, cost[q, idx], c_gap, -c_tiers))[0]]
            free[best] = False
            chosen.append(pool[best])
            centre_sum += db_centers[pool[best]]
            outer_sum += np.outer(db_q[pool[best]], db_q[pool[best]])
        rest = [i for i in order if i not in set(chosen)]
        ranked = np.array(chosen + rest)
        scores[q, ranked] = 1.0 - np.arange(n) / n
    return scores


def random_scores(n_queries: int, n_db: int, seed: int) -> np.ndarray:
    """Uniform random scores (Q, N) from ``seed``: the lower bound of every metric."""
    if n_queries < 0 or n_db < 1:
        raise ValueError(f"random_scores needs n_queries >= 0 and n_db >= 1, got {n_queries}, {n_db}")
    return np.random.default_rng(seed).random((int(n_queries), int(n_db)))


# -- files ----------------------------------------------------------------------------------

def _names(values) -> list[str]:
    return [v.decode() if isinstance(v, bytes) else str(v) for v in values]


def _check_query_k(where, query_k, n_queries: int) -> np.ndarray:
    query_k = np.asarray(query_k)
    if query_k.shape != (n_queries,) or not np.issubdtype(query_k.dtype, np.integer):
        raise RetrievalError(f"{where}: query_k must be {n_queries} integers (one per query), "
                             f"got {query_k.dtype} {query_k.shape}")
    if query_k.size and query_k.min() < 1:
        raise RetrievalError(f"{where}: query_k must be >= 1, got {int(query_k.min())}")
    return query_k.astype(np.int32)


def write_retrieval(path: str | os.PathLike, query_names, db_names, indices, scores,
                    attrs: dict | None = None, query_k=None) -> None:
    """Write a retrieval file (the module docstring); ``query_k``: an adaptive ranking's
    per-query k, stored beside the rows."""
    indices = np.asarray(indices)
    scores = np.asarray(scores)
    query_names, db_names = list(query_names), list(db_names)
    if indices.ndim != 2 or indices.shape != scores.shape:
        raise RetrievalError(f"{path}: indices {indices.shape} and scores {scores.shape} must be the "
                             "same (Q, K) shape")
    if len(indices) != len(query_names):
        raise RetrievalError(f"{path}: {len(query_names)} query names but {len(indices)} rows")
    if indices.size and (indices.min() < 0 or indices.max() >= len(db_names)):
        raise RetrievalError(f"{path}: indices outside [0, {len(db_names)}) database images")
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        for key, value in (attrs or {}).items():
            h5.attrs[key] = value
        h5.create_dataset("query_names", data=np.array(query_names, dtype=object), dtype=STRING)
        h5.create_dataset("db_names", data=np.array(db_names, dtype=object), dtype=STRING)
        h5.create_dataset("indices", data=indices.astype(np.int32))
        h5.create_dataset("scores", data=scores.astype(np.float32))
        if query_k is not None:
            h5.create_dataset("query_k", data=_check_query_k(path, query_k, len(query_names)))


def read_retrieval(path: str | os.PathLike) -> Retrieval:
    try:
        with h5py.File(path, "r") as h5:
            retrieval = Retrieval(_names(h5["query_names"][()]), _names(h5["db_names"][()]),
                                  h5["indices"][()].astype(np.int32),
                                  h5["scores"][()].astype(np.float32),
                                  {k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v)
                                   for k, v in h5.attrs.items()},
                                  h5["query_k"][()] if "query_k" in h5 else None)
    except (OSError, KeyError) as error:
        raise RetrievalError(f"{path}: not a readable retrieval file: {error}") from error
    if retrieval.indices.shape != retrieval.scores.shape or \
            len(retrieval.indices) != len(retrieval.query_names):
        raise RetrievalError(f"{path}: inconsistent shapes (indices {retrieval.indices.shape}, "
                             f"scores {retrieval.scores.shape}, {len(retrieval.query_names)} queries)")
    if retrieval.query_k is not None:
        retrieval.query_k = _check_query_k(path, retrieval.query_k, len(retrieval.query_names))
    return retrieval


def query_pairs_needed(ranking: Retrieval, query_k: int) -> list[tuple[str, str]]:
    """(query, database image) of each query with its top ``query_k``, grouped by query in
    the ranking's order (what Tasks 2a and 2b match a query with)."""
    return [(query, d) for qi, query in enumerate(ranking.query_names)
            for d in ranking.retrieved_names(qi, query_k)]


def database_pairs_needed(ranking: Retrieval, local_sfm_k: int) -> set[tuple[str, str]]:
    """The canonical database pairs among each query's top ``local_sfm_k`` (the k(k-1)/2 pairs
    of Task 2a's local models)."""
    from ..formats.features_io import pairs_among

    pairs: set[tuple[str, str]] = set()
    for qi in range(len(ranking.query_names)):
        pairs.update(pairs_among(ranking.retrieved_names(qi, local_sfm_k)))
    return pairs


def write_pairs_txt(path: str | os.PathLike, retrieval: Retrieval, k: int) -> None:
    """kapture-localization pairs file: ``query_image, map_image, score``, top-k per query
    (an adaptive ranking's query: its top ``min(k, query_k)``)."""
    if k < 1:
        raise RetrievalError(f"{path}: k must be >= 1, got {k}")
    lines = ["# query_image, map_image, score"]
    for q, (name, depth) in enumerate(zip(retrieval.query_names, retrieval.depths(k))):
        for i, s in zip(retrieval.indices[q, :depth], retrieval.scores[q, :depth]):
            lines.append(f"{name}, {retrieval.db_names[i]}, {float(s):.6f}")
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
