"""The two training objectives, on a batch of training queries of ONE training dataset.

Both take the similarities ``S`` (B, N) of the batch's queries to every image of their dataset
under the current model (unit descriptors, so ``d^2 = 2 - 2 s``), the batch's row indices and
the dataset's ``Supervision``; each returns (loss, {component: value}, number of queries that
contributed). A query's own column never counts.

**place-recognition** (NetVLAD, Arandjelovic et al., CVPR 2016, Eq. 7): for query q, the best
potential positive p* = argmin_p d(q, p) under the current model, the ``negatives`` hardest
negatives n_j (smallest d(q, n), mined over the whole dataset under the current model, a
superset of NetVLAD's 1000 sampled negatives and cached hard ones), and
``L_q = sum_j max(0, m + d^2(q, p*) - d^2(q, n_j))``, averaged over the queries that have
both a positive and a negative.

**localization**: see ``localization_loss``.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from .supervision import Supervision

OBJECTIVE_TEXT = {
    "place-recognition": (
        "NetVLAD weakly supervised triplet ranking: sum_j max(0, m + d^2(q,p*) - d^2(q,n_j)), "
        "p* = closest potential positive (within positive_distance_m and positive_angle_deg, "
        "or sharing positive_min_overlap of the query's surface), n_j = the `negatives` "
        "hardest negatives (farther than negative_distance_m and no shared surface point), "
        "mined under the current model; m = margin"),
    "localization": (
        "KL(t_q || softmax(alpha log s_q)) over the other images j of the query's dataset "
        "(CSI's weighting over the whole list; log continued linearly below s = 0.05), "
        "t_qj proportional to overlap_qj * exp(-distance_qj / target_distance_m - "
        "angle_qj / target_angle_deg) (overlap = share of the query's observed surface points "
        "that j observes; 1 when observations are unknown), plus task1_weight * "
        "[rho(|c_hat - c_q| / spacing) + rho(chord(g_hat, g_q) / target_angle)], c_hat, g_hat = "
        "CSI-weighted (softmax(alpha log s)) mean centre and optical axis of the task1_k most "
        "similar images, rho(x) = sqrt(1 + x^2) - 1 (Charbonnier), spacing = the dataset's "
        "median distance to the 3rd nearest camera"),
}


def _self_mask(rows: np.ndarray, n: int) -> torch.Tensor:
    mask = torch.zeros(len(rows), n, dtype=torch.bool)
    mask[torch.arange(len(rows)), torch.from_numpy(np.asarray(rows, np.int64))] = True
    return mask


def triplet_loss(S: torch.Tensor, rows: np.ndarray, sup: Supervision, margin: float,
                 negatives: int) -> tuple[torch.Tensor, dict, int]:
    pos = torch.from_numpy(sup.positives[rows])
    neg = torch.from_numpy(sup.negatives[rows])
    valid = pos.any(1) & neg.any(1)
    if not bool(valid.any()):
        return S.sum() * 0.0, {"triplet": 0.0, "violating": 0.0}, 0
    S, pos, neg = S[valid], pos[valid], neg[valid]
    minus_inf = torch.tensor(-math.inf)
    # Best positive = highest similarity = smallest distance (d^2 = 2 - 2 s).
    best_pos = torch.where(pos, S, minus_inf).max(1).values
    n_neg = min(int(negatives), S.shape[1])
    hard = torch.where(neg, S, minus_inf).topk(n_neg, dim=1).values
    real = torch.isfinite(hard)
    # m + d^2(q, p*) - d^2(q, n) = m - 2 s(q, p*) + 2 s(q, n)
    hinge = torch.clamp(margin - 2.0 * best_pos[:, None] + 2.0 * torch.where(real, hard, 0.0),
                        min=0.0) * real
    loss = hinge.sum(1).mean()
    violating = float(((hinge > 0).sum() / real.sum().clamp(min=1)).item())
    return loss, {"triplet": float(loss.item()), "violating": violating}, int(valid.sum())


def target_distribution(sup: Supervision, rows: np.ndarray, target_distance_m: float,
                        target_angle_deg: float) -> np.ndarray:
    """(B, N) float64 rows summing to 1 (or all 0 when nothing shares the query's surface):
    shared surface x pose proximity, the query itself excluded."""
    kernel = np.exp(-sup.distance_m[rows] / target_distance_m
                    - sup.angle_deg[rows] / target_angle_deg)
    gain = kernel if sup.overlap is None else sup.overlap[rows].astype(np.float64) * kernel
    gain[np.arange(len(rows)), rows] = 0.0
    total = gain.sum(1, keepdims=True)
    return np.where(total > 0, gain / np.where(total > 0, total, 1.0), 0.0)


def _charbonnier(x: torch.Tensor) -> torch.Tensor:
    return torch.sqrt(1.0 + x * x) - 1.0


# Below this similarity the CSI log-weight alpha log s continues as its tangent line: CSI gives
# such images a weight of (0.05 / s_top)^8 < 4e-11 of the top one already, and the tangent keeps
# a gradient where the benchmark's CSI clips (s <= 0), so that an image the target wants can
# still be pulled up.
LOG_FLOOR = 0.05


def csi_log_weights(S: torch.Tensor, alpha: float) -> torch.Tensor:
    """alpha log s (CSI's log-weights, up to the normaliser) for s >= LOG_FLOOR, continued
    linearly (C1) below it."""
    above = torch.log(S.clamp(min=LOG_FLOOR))
    below = math.log(LOG_FLOOR) + (S - LOG_FLOOR) / LOG_FLOOR
    return alpha * torch.where(S >= LOG_FLOOR, above, below)


def localization_loss(S: torch.Tensor, rows: np.ndarray, sup: Supervision, p: dict
                      ) -> tuple[torch.Tensor, dict, int]:
    """Listwise shared-surface x pose term + differentiable Task 1 (CSI) term.

    Listwise (ListNet's top-one cross-entropy, Cao et al., ICML 2007): the model's
    distribution over the dataset's other images is CSI's own weighting, ``softmax_j(alpha log
    s_qj)`` = s_qj^alpha / sum s^alpha with the benchmark's alpha = 8, taken over the whole list
    rather than the top k; it should equal the target t_q (``target_distribution``). As a KL
    divergence the term is 0 when matched exactly. It orders the list the way both tasks want
    (images that see most of the query's surface from the closest viewpoints first: EWB's and
    the local SfM's top k; images that see none of it last) and sets the similarity RATIOS
    that CSI turns into weights. (A plain softmax(s / T) would fix similarity differences
    instead, which CSI's power law does not read the same way at every similarity level.)

    Task 1: the CSI estimate of the query's centre from its current top ``task1_k``,
    ``c_hat = sum_i w_i c_i`` with ``w = softmax(alpha log s_i)``, must land on the query's
    centre, and the weighted mean optical axis on its axis: the listwise target says which
    images matter, this term says how their poses must combine (an image on either side of
    the query helps more than two on the same side). Errors are normalised by the dataset's
    camera spacing and by ``target_angle_deg`` and pass a Charbonnier penalty (quadratic when
    small, linear when large, so a few hopeless queries do not dominate). The top-k set is
    chosen without gradient (as retrieval does); the weights get one.
    """
    n = S.shape[1]
    own = _self_mask(rows, n)
    target = torch.from_numpy(target_distribution(sup, rows, p["target_distance_m"],
                                                  p["target_angle_deg"]))
    valid = target.sum(1) > 0
    log_w = csi_log_weights(S, p["alpha"])
    logits = torch.where(own, torch.tensor(-math.inf), log_w)
    log_p = torch.log_softmax(logits, dim=1)
    t = target.to(S.dtype)
    # KL(t || p) = sum t log t - sum t log p; 0 * log 0 = 0 and columns with t = 0 drop out.
    kl_rows = (torch.where(t > 0, t * (torch.log(t.clamp(min=1e-30)) - log_p), 0.0)).sum(1)
    n_valid = int(valid.sum())
    listwise = kl_rows[valid].mean() if n_valid else S.sum() * 0.0
    loss = listwise
    parts = {"listwise": float(listwise.item())}
    if p["task1_weight"] > 0:
        k = min(int(p["task1_k"]), n - 1)
        ranked = torch.where(own, torch.tensor(-math.inf), S)
        top = ranked.detach().topk(k, dim=1).indices                     # (B, k)
        w = torch.softmax(torch.gather(log_w, 1, top), dim=1)
        centers = torch.from_numpy(sup.centers).to(S.dtype)
        dirs = torch.from_numpy(sup.directions).to(S.dtype)
        rows_t = torch.from_numpy(np.asarray(rows, np.int64))
        c_hat = (w[:, :, None] * centers[top]).sum(1)
        g_hat = (w[:, :, None] * dirs[top]).sum(1)
        g_hat = g_hat / torch.sqrt((g_hat * g_hat).sum(1, keepdim=True) + 1e-12)
        # sqrt(x + eps): the norm's gradient stays finite at a perfect estimate.
        e_pos = torch.sqrt(((c_hat - centers[rows_t]) ** 2).sum(1) + 1e-12) / sup.scale_m
        chord = torch.sqrt(((g_hat - dirs[rows_t]) ** 2).sum(1) + 1e-12)  # ~ angle (rad)
        e_rot = chord / math.radians(p["target_angle_deg"])
        task1 = (_charbonnier(e_pos) + _charbonnier(e_rot)).mean()
        loss = loss + p["task1_weight"] * task1
        parts.update({"task1": float(task1.item()),
                      "task1_position_m": float((e_pos * sup.scale_m).median().item())})
        n_valid = len(rows)
    return loss, parts, n_valid
