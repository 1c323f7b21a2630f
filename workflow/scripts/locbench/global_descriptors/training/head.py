"""The trained head over the frozen EfficientNet-Lite0 map, and its initialisation.

    x (320, M) unit local descriptors
      -> NetVLAD, K clusters: a_k(x) = softmax_k(w_k . x + b_k), V_k = sum_x a_k(x) (x - c_k)
      -> intra-normalisation (per cluster), L2              (K * 320)
      -> linear projection W v + b                          (dim)
      -> L2

Both trained descriptors have exactly this architecture and size; only the objective differs.
Initialisation (NetVLAD paper, Sec. 3): the ``netvlad`` kind's own fit on the training split
(``cnn.fit_netvlad_on``): k-means centres c_k of training local descriptors, w_k = 2 alpha c_k,
b_k = -alpha ||c_k||^2; the projection starts as the plain PCA whitening of the training images'
VLADs (W = diag(s) U^T, b = -W mean). Epoch 0 is therefore the grid's ``netvlad`` descriptor,
vector for vector, and "what training did" is the paired difference of a trained head and
``netvlad``.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .. import cnn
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


def initial_head(locals_: list[np.ndarray], clusters: int, dim: int, seed: int,
                 max_training_descriptors: int, kmeans_iterations: int,
                 whiten_regularization: float, where: str) -> TrainedHead:
    """The ``netvlad`` kind's fit on the training images (``cnn.fit_netvlad_on``, the same
    sample, k-means, soft-assignment and PCA whitening) as a head: with the ``netvlad``
    kind's parameters (64 clusters, 50 000 descriptors, 30 k-means iterations, plain
    whitening, ``dim`` = its ``pca_dim``) and the same seed and images in the same order,
    the untrained head's vectors ARE the ``netvlad`` descriptor's (tests/test_training.py).
    The head has ``min(dim, N - 1)`` output dimensions: N training images span at most N - 1
    centred directions, and a row past them would be a zero output that changes nothing."""
    if len(locals_) < 2:
        raise ValueError(f"{where}: {len(locals_)} training image(s); the initialisation needs "
                         "at least 2")
    fitted = cnn.fit_netvlad_on(lambda i: locals_[i], len(locals_),
                                {"clusters": clusters,
                                 "max_training_descriptors": max_training_descriptors,
                                 "kmeans_iterations": kmeans_iterations, "pca_dim": dim,
                                 "whiten_regularization": whiten_regularization}, seed)
    kept = fitted["pca_components"].shape[0]
    head = TrainedHead(clusters, kept, locals_[0].shape[0])
    w = fitted["pca_components"].astype(np.float64) * fitted["pca_scale"].astype(np.float64)[:, None]
    b = -w @ fitted["pca_mean"].astype(np.float64)
    with torch.no_grad():
        head.assign_weight.copy_(torch.from_numpy(fitted["assign_weight"]))
        head.assign_bias.copy_(torch.from_numpy(fitted["assign_bias"]))
        head.centroids.copy_(torch.from_numpy(fitted["centroids"]))
        head.projection_weight.copy_(torch.from_numpy(w.astype(np.float32)))
        head.projection_bias.copy_(torch.from_numpy(b.astype(np.float32)))
    return head
