"""Task 1: approximate a query's pose from the poses of its top-k retrieved images.

``P_q = sum_i w_i P_i`` with three weightings (paper, Sec. 3.1):

- **EWB** ``w_i = 1/k``.
- **BDI** ``w = argmin ||d_q - sum_i w_i d_i||_2  s.t.  sum_i w_i = 1`` (no sign constraint).
  Solved on the affine constraint: ``w = 1/k + N z`` with N an orthonormal basis of
  ``{v : sum v = 0}`` (a Householder reflection's columns), then ``z`` by SVD least squares.
  Because 1/k is orthogonal to N, the minimum-norm ``z`` gives the minimum-norm ``w`` among all
  minimisers: identical descriptors, k > D or any rank deficiency give that unique solution
  (e.g. equal weights for k identical descriptors), never a crash or NaN. Singular values below
  ``max(k, D) * eps * ||[D; d_q]||_2`` count as zero, an absolute tolerance, so that an exactly
  rank-zero system whose rounding leaves 1e-17 entries is not inverted.
- **CSI** ``w_i = s_i^alpha / sum_j s_j^alpha``, ``s_i = d_q . d_i``, alpha = 8. Similarities
  are clipped at 0 first: the paper assumes positive similarities (L2-normalised non-negative
  descriptors); for signed descriptors (PCA-whitened ones) a raw even power would give a
  strongly *dissimilar* image a large weight and a sign-preserving power can make the
  normaliser vanish or flip sign (unbounded weights). Clipping keeps the weights convex and
  the paper's limits: alpha = 0 gives EWB (0^0 = 1), alpha -> inf the top-similarity pose. If
  no similarity is positive the weights fall back to EWB. Computed in the log domain, so large
  alpha does not underflow.

Pose combination: position = weighted mean of the camera centres (``sum w c / sum w``; every
weighting sums to 1). Rotation = Markley's weighted quaternion average: the eigenvector of the
largest eigenvalue of ``M = sum_i w_i q_i q_i^T``, i.e. the unit q maximising
``sum_i w_i (q . q_i)^2``; it is invariant to each q_i's sign, so q and -q average correctly.
BDI's signed weights can make M indefinite; the same maximiser (largest *algebraic*
eigenvalue) is used, which reduces to the usual average when all weights are positive.
k = 1 returns the top-1 pose exactly.
"""
from __future__ import annotations

import numpy as np

from ..geometry.rigid import quaternion_to_rotation

METHODS = ("ewb", "bdi", "csi")


def _descriptors(query_desc, db_descs) -> tuple[np.ndarray, np.ndarray]:
    q = np.asarray(query_desc, np.float64).reshape(-1)
    D = np.asarray(db_descs, np.float64)
    if D.ndim != 2 or D.shape[1] != q.size or len(D) == 0:
        raise ValueError(f"query descriptor of dimension {q.size} and database descriptors of shape "
                         f"{D.shape}: expected (k >= 1, {q.size})")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(D))):
        raise ValueError("descriptors contain non-finite values")
    return q, D


def ewb_weights(k: int) -> np.ndarray:
    if int(k) < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    return np.full(int(k), 1.0 / int(k))


def _sum_zero_basis(k: int) -> np.ndarray:
    """Orthonormal basis (k, k-1) of {v : sum v = 0}: columns 2..k of a Householder reflection
    that maps e_1 to the unit vector 1/sqrt(k)."""
    u = np.full(k, 1.0 / np.sqrt(k))
    v = u.copy()
    v[0] -= 1.0
    H = np.eye(k) - 2.0 * np.outer(v, v) / (v @ v)
    return H[:, 1:]


def bdi_weights(query_desc, db_descs) -> np.ndarray:
    q, D = _descriptors(query_desc, db_descs)
    k = len(D)
    if k == 1:
        return np.ones(1)
    w0 = np.full(k, 1.0 / k)
    N = _sum_zero_basis(k)
    A = D.T @ N  # (dim, k-1)
    b = q - D.T @ w0
    U, S, Vt = np.linalg.svd(A, full_matrices=False)
    scale = max(np.linalg.norm(np.vstack([D, q]), 2), np.finfo(float).tiny)
    keep = S > max(A.shape) * np.finfo(float).eps * scale
    z = Vt[keep].T @ ((U[:, keep].T @ b) / S[keep])
    return w0 + N @ z


def csi_weights(query_desc, db_descs, alpha: float) -> np.ndarray:
    q, D = _descriptors(query_desc, db_descs)
    if not np.isfinite(alpha) or alpha < 0:
        raise ValueError(f"CSI alpha must be a finite number >= 0, got {alpha}")
    k = len(D)
    if alpha == 0:
        return ewb_weights(k)
    s = D @ q
    positive = s > 0
    if not positive.any():
        return ewb_weights(k)
    log_w = np.full(k, -np.inf)
    log_w[positive] = alpha * np.log(s[positive])
    w = np.exp(log_w - log_w.max())
    return w / w.sum()


def approximate_pose(weights, db_qvecs, db_centers) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera pose (qvec wxyz, tvec) from weights (k,), quaternions (k, 4), centres (k, 3)."""
    w = np.asarray(weights, np.float64).reshape(-1)
    Q = np.asarray(db_qvecs, np.float64).reshape(-1, 4)
    C = np.asarray(db_centers, np.float64).reshape(-1, 3)
    if not (len(w) == len(Q) == len(C)) or len(w) == 0:
        raise ValueError(f"{len(w)} weights, {len(Q)} quaternions and {len(C)} centres: expected the "
                         "same k >= 1")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(Q)) and np.all(np.isfinite(C))):
        raise ValueError("pose approximation input contains non-finite values")
    Q = Q / np.linalg.norm(Q, axis=1, keepdims=True)
    if len(w) == 1:
        q = Q[0]
        return q, -quaternion_to_rotation(q) @ C[0]
    total = w.sum()
    if abs(total) < 1e-12:
        raise ValueError(f"pose weights sum to {total}; a weighted mean needs a non-zero sum")
    w = w / total
    center = w @ C
    M = (Q * w[:, None]).T @ Q
    values, vectors = np.linalg.eigh(M)
    q = vectors[:, np.argmax(values)]
    q = q / np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return q, -quaternion_to_rotation(q) @ center


def approximate_poses(method: str, indices, query_desc, db_desc, db_poses, k: int,
                      alpha: float, depths=None) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(qvec, tvec, weights) per query from its top-k retrieved database images.

    ``depths`` (Q,), where given, caps each query's k: an adaptive ranking's query combines its
    top ``min(k, depths[q])`` (``Retrieval.depths``), weighted over those images only.

    ``indices`` (Q, K) from the retrieval, ``db_poses`` (N, 7) world-to-camera. k > K is an error
    unless the ranked list is the whole database (K = N), then all N images are used (their
    weights are over N images). k = 1 copies the top-1 database pose verbatim.
    """
    method = method.lower()
    if method not in METHODS:
        raise ValueError(f"pose approximation method must be one of {METHODS}, got {method!r}")
    indices = np.asarray(indices)
    db_poses = np.asarray(db_poses, np.float64)
    if query_desc is None or db_desc is None:
        # EWB weighs by rank only: the oracle and random bounds, which have no vectors, use it.
        if method != "ewb":
            raise ValueError(f"{method} needs the query and database descriptors")
        query_desc = np.zeros((len(indices), 0))
        db_desc = np.zeros((len(db_poses), 0))
    query_desc = np.asarray(query_desc, np.float64)
    db_desc = np.asarray(db_desc, np.float64)
    n_db = len(db_desc)
    if indices.ndim != 2 or len(indices) != len(query_desc):
        raise ValueError(f"retrieval indices {indices.shape} do not match {len(query_desc)} queries")
    if db_poses.shape != (n_db, 7):
        raise ValueError(f"database poses have shape {db_poses.shape}, expected ({n_db}, 7)")
    if int(k) < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if k > indices.shape[1] and indices.shape[1] < n_db:
        raise ValueError(f"k = {k} but the retrieval kept only the top {indices.shape[1]} of {n_db} "
                         "database images; rerun retrieval with top_k >= k")
    k_used = min(int(k), indices.shape[1])
    if not np.all(np.isfinite(db_poses)):
        raise ValueError("database poses contain non-finite values")
    rotations = quaternion_to_rotation(db_poses[:, :4]).reshape(-1, 3, 3)
    db_centers = -np.einsum("nji,nj->ni", rotations, db_poses[:, 4:])  # c = -R^T t
    if depths is None:
        depths = np.full(len(indices), k_used)
    depths = np.asarray(depths)
    if depths.shape != (len(indices),) or (depths.size and depths.min() < 1):
        raise ValueError(f"depths must be one k >= 1 per query ({len(indices)}), got "
                         f"{depths.shape}")
    out = []
    for row, q_desc, depth in zip(indices, query_desc, depths):
        k_query = min(k_used, int(depth))
        top = row[:k_query].astype(np.intp)
        if k_query == 1:
            pose = db_poses[top[0]]
            out.append((pose[:4].copy(), pose[4:].copy(), np.ones(1)))
            continue
        if method == "ewb":
            w = ewb_weights(k_query)
        elif method == "bdi":
            w = bdi_weights(q_desc, db_desc[top])
        else:
            w = csi_weights(q_desc, db_desc[top], alpha)
        qvec, tvec = approximate_pose(w, db_poses[top, :4], db_centers[top])
        out.append((qvec, tvec, w))
    return out
