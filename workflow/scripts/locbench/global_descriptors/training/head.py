"""The trained head over the frozen EfficientNet-Lite0 map, and its initialisation.

    x (320, M) unit local descriptors
      -> NetVLAD, K clusters: a_k(x) = softmax_k(w_k . x + b_k), V_k = sum_x a_k(x) (x - c_k)
      -> intra-normalisation (per cluster), L2              (K * 320)
      -> linear projection W v + b                          (dim)
      -> L2

Both trained descriptors have exactly this architecture and size; only the objective differs.
Initialisation (NetVLAD paper, Sec. 3): k-means centres c_k of training local descriptors,
w_k = 2 alpha c_k, b_k = -alpha ||c_k||^2 (``cnn.netvlad_init``); the projection starts as the
PCA whitening of the training images' VLADs (W = diag(s) U^T, b = -W mean), so that epoch 0
is the off-the-shelf ``netvlad`` kind learned on the training split.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .._common import fit_pca_whitening
from ..cnn import netvlad_init
from .params import BACKBONE_CHANNELS

STATE_KEYS = ("assign_weight", "assign_bias", "centroids", "projection_weight",
              "projection_bias")


class TrainedHead(nn.Module):
    def __init__(self, clusters: int, dim: int, channels: int = BACKBONE_CHANNELS):
        super().__init__()
        self.assign_weight = nn.Parameter(torch.zeros(clusters, channels))
        self.assign_bias = nn.Parameter(torch.zeros(clusters))
        self.centroids = nn.Parameter(torch.zeros(clusters, channels))
        self.projection_weight = nn.Parameter(torch.zeros(dim, clusters * channels))
        self.projection_bias = nn.Parameter(torch.zeros(dim))

    @property
    def clusters(self) -> int:
        return self.centroids.shape[0]

    @property
    def dim(self) -> int:
        return self.projection_weight.shape[0]

    def vlad(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """x (N, C, M) unit local descriptors, mask (N, M) of real locations -> (N, K*C)."""
        logits = torch.einsum("kc,ncm->nkm", self.assign_weight, x) + self.assign_bias[:, None]
        a = torch.softmax(logits, dim=1)
        if mask is not None:
            a = a * mask[:, None, :]
        # sum_m a_km (x_m - c_k) = (a x^T)_k - (sum_m a_km) c_k, without an (N, K, C, M) tensor
        v = torch.bmm(a, x.transpose(1, 2)) - a.sum(2, keepdim=True) * self.centroids[None]
        v = F.normalize(v, dim=2)
        return F.normalize(v.flatten(1), dim=1)

    def project(self, v: torch.Tensor) -> torch.Tensor:
        return F.normalize(F.linear(v, self.projection_weight, self.projection_bias), dim=1)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        return self.project(self.vlad(x, mask))

    # -- plain arrays, for the model file ---------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k).detach().cpu().numpy().astype(np.float32).copy()
                for k in STATE_KEYS}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], where: str) -> TrainedHead:
        missing = [k for k in STATE_KEYS if k not in arrays]
        if missing:
            raise ValueError(f"{where}: lacks the head's arrays {', '.join(missing)}")
        k, c = np.shape(arrays["centroids"])
        d = np.shape(arrays["projection_weight"])[0]
        head = cls(k, d, c)
        expected = {name: tuple(getattr(head, name).shape) for name in STATE_KEYS}
        wrong = [f"{n} {tuple(np.shape(arrays[n]))} (expected {s})"
                 for n, s in expected.items() if tuple(np.shape(arrays[n])) != s]
        if wrong:
            raise ValueError(f"{where}: head arrays of inconsistent shapes: {'; '.join(wrong)}")
        with torch.no_grad():
            for name in STATE_KEYS:
                getattr(head, name).copy_(torch.from_numpy(np.asarray(arrays[name], np.float32)))
        return head


def sample_locals(locals_: list[np.ndarray], budget: int, seed: int) -> np.ndarray:
    """At most ``budget`` local descriptors (rows), the same share from every image, drawn
    with a seeded generator in image order (as ``cnn.fit_netvlad`` samples)."""
    rng = np.random.default_rng([int(seed), 7])
    per_image = max(1, -(-budget // max(1, len(locals_))))
    out = []
    for d in locals_:
        rows = d.T
        if len(rows) > per_image:
            rows = rows[np.sort(rng.choice(len(rows), per_image, replace=False))]
        out.append(rows)
    return np.ascontiguousarray(np.concatenate(out)[:budget], np.float32)


def vlads(head: TrainedHead, locals_: list[np.ndarray], chunk: int = 64) -> np.ndarray:
    """(N, K*C) VLADs of images given as (C, M_i) descriptors, in chunks of ``chunk`` images."""
    from .features import stack

    out = []
    with torch.no_grad():
        for start in range(0, len(locals_), chunk):
            x, mask = stack(locals_[start:start + chunk])
            out.append(head.vlad(x, mask).numpy())
    return np.concatenate(out)


def initial_head(locals_: list[np.ndarray], clusters: int, dim: int, seed: int,
                 max_training_descriptors: int, kmeans_iterations: int,
                 whiten_regularization: float, where: str) -> TrainedHead:
    """k-means NetVLAD + PCA-whitening projection learned on the training images (rows past
    the PCA's rank start at zero)."""
    if len(locals_) < 2:
        raise ValueError(f"{where}: {len(locals_)} training image(s); the initialisation needs "
                         "at least 2")
    train = sample_locals(locals_, max_training_descriptors, seed)
    init = netvlad_init(train, clusters, seed, kmeans_iterations)
    head = TrainedHead(clusters, dim, train.shape[1])
    with torch.no_grad():
        head.assign_weight.copy_(torch.from_numpy(init["assign_weight"]))
        head.assign_bias.copy_(torch.from_numpy(init["assign_bias"]))
        head.centroids.copy_(torch.from_numpy(init["centroids"]))
    v = vlads(head, locals_)
    pca = fit_pca_whitening(v, dim, whiten_regularization, f"{where}: PCA")
    # N training images span at most N - 1 centred directions: the rows beyond them start at
    # zero (silent output dimensions that the training may put to use), so that a split of
    # fewer images than ``dim`` still gives the configured architecture.
    w = np.zeros((dim, v.shape[1]))
    kept = pca["pca_components"].shape[0]
    w[:kept] = pca["pca_components"].astype(np.float64) * pca["pca_scale"][:, None]
    b = -w @ pca["pca_mean"].astype(np.float64)
    with torch.no_grad():
        head.projection_weight.copy_(torch.from_numpy(w.astype(np.float32)))
        head.projection_bias.copy_(torch.from_numpy(b.astype(np.float32)))
    return head
