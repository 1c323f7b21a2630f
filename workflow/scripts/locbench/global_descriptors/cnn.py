"""GeM and NetVLAD over the ImageNet-pretrained EfficientNet-Lite0 (off the shelf, no training).

* ``gem``: GeM pooling (p = 3) of the final 1280-channel ReLU6 map (the map the ImageNet
  classifier pools; GeM needs non-negative activations, which ReLU6 guarantees), L2.
* ``netvlad``: a NetVLAD layer on the 320-channel output of the last MBConv block (the linear
  bottleneck before the head: signed responses, the analogue of NetVLAD's conv5_3 taken before
  its ReLU, and 4x fewer dimensions than the head: 64 x 320 = 20480-d VLAD). There are no labels
  to train it, so the layer is the NetVLAD paper's *initialisation*: k-means centres c_k of
  L2-normalised local features of the mapping images, soft-assignment weights 2 alpha c_k and
  biases -alpha ||c_k||^2 (softmax of -alpha ||x - c_k||^2 for unit x), with alpha chosen so
  that, on average, a training feature's nearest centre gets 100x the weight of its second
  nearest. Then intra-normalisation, L2, PCA whitening learned on the mapping images, L2.
"""
from __future__ import annotations

import json
import os

import numpy as np
import torch

from ._common import (ArrayCache, apply_pca_whitening, check_pca, check_tag, choice, finish,
                      fit_pca_whitening, integer, kmeans, l2_normalize, number, read_image,
                      report, resize_max_side, resolve_params, tag)
from .nets import NetVLAD, gem, load_efficientnet_lite0

_NETWORK = {}
_FEATURE_CACHE = ArrayCache()


def network():
    if "lite0" not in _NETWORK:
        _NETWORK["lite0"] = load_efficientnet_lite0()
    return _NETWORK["lite0"]


def param_spec(kind: str) -> dict:
    spec = {"max_side": (480, integer(32, 4096))}
    if kind == "gem":
        spec.update({"p": (3.0, number(strictly_positive=True)),
                     "layer": ("head", choice("head", "blocks"))})
    else:
        spec.update({"clusters": (64, integer(2, 1024)),
                     "layer": ("blocks", choice("blocks", "head")),
                     "max_training_descriptors": (50_000, integer(100)),
                     "kmeans_iterations": (30, integer(1, 1000)),
                     "pca_dim": (4096, integer(1)),
                     "whiten_regularization": (0.0, number(0.0))})
    return spec


def feature_map(path: str, max_side: int, layer: str) -> np.ndarray:
    """(C, H, W) float32 EfficientNet-Lite0 map of an image whose longer side is resized to
    ``max_side``."""
    key = ArrayCache.key(path, "lite0", max_side, layer)
    cached = _FEATURE_CACHE.get(key)
    if cached is not None:
        return cached
    image = resize_max_side(read_image(path), max_side, upscale=True)
    x = network().preprocess(torch.from_numpy(np.ascontiguousarray(image))[None])
    with torch.inference_mode():
        fmap = network().features(x)[layer][0].numpy().astype(np.float32)
    _FEATURE_CACHE.put(key, fmap)
    return fmap


def _local(fmap: np.ndarray) -> np.ndarray:
    """(H*W, C) L2-normalised local descriptors of a feature map."""
    return l2_normalize(fmap.reshape(fmap.shape[0], -1).T)


# Backbone maps computed once per dataset (rule describe_images, training.features files), for
# every descriptor that reads their layer: NetVLAD's fit and encoding and the trained heads.
# Without them each of those jobs ran the network over the same images again.
_STORED_LOCALS: dict[tuple, np.ndarray] = {}


def serve_local_descriptors(image_path: str, max_side: int, layer: str,
                            locals_: np.ndarray) -> None:
    """Serve ``local_descriptors(image_path, max_side, layer)`` from ``locals_`` ((C, H*W),
    unit columns) instead of the network. Called by training.features.use_backbone_maps, which
    reads the backbone-maps files: the file format is the training package's, this cache is
    this module's, and the training package already imports this one."""
    _STORED_LOCALS[(os.path.abspath(image_path), int(max_side), layer)] = locals_


def local_descriptors(path: str, max_side: int, layer: str) -> np.ndarray:
    """(C, H*W) float32 contiguous L2-normalised local descriptors of an image's map: from the
    backbone-maps files in use where they hold it, else computed."""
    stored = _STORED_LOCALS.get((os.path.abspath(path), int(max_side), layer))
    if stored is not None:
        return np.ascontiguousarray(stored)
    return np.ascontiguousarray(_local(feature_map(path, max_side, layer)).T)


def _config(kind, p):
    keys = ("max_side", "layer", "clusters") if kind == "netvlad" else ("max_side", "layer")
    return json.dumps({k: p[k] for k in keys}, sort_keys=True)


# -- GeM -----------------------------------------------------------------------------------------

def encode_gem(params, paths, progress=None):
    p = resolve_params("gem", params, param_spec("gem"))
    out = []
    for i, path in enumerate(paths):
        fmap = torch.from_numpy(feature_map(path, p["max_side"], p["layer"]))[None]
        out.append(gem(fmap, p["p"])[0].numpy())
        report(progress, i + 1, len(paths))
    return finish(np.stack(out) if out else np.zeros((0, 1280)), "gem")


# -- NetVLAD (clustering initialisation) ---------------------------------------------------------

def netvlad_init(descriptors: np.ndarray, clusters: int, seed: int, iterations: int
                 ) -> dict[str, np.ndarray]:
    """Centres and soft-assignment parameters of the NetVLAD paper's initialisation."""
    centres = kmeans(descriptors, clusters, seed, iterations, what="netvlad: k-means")
    c = centres.astype(np.float64)
    x = descriptors.astype(np.float64)
    d2 = np.maximum((x * x).sum(1)[:, None] - 2 * x @ c.T + (c * c).sum(1)[None], 0)
    d2.sort(1)
    gap = float(np.mean(d2[:, 1] - d2[:, 0]))
    if not gap > 0:
        raise ValueError("netvlad: the training features do not separate the clusters "
                         "(zero distance gap); cannot set the soft-assignment sharpness")
    alpha = -np.log(0.01) / gap
    return {"centroids": centres.astype(np.float32),
            "assign_weight": (2 * alpha * c).astype(np.float32),
            "assign_bias": (-alpha * (c * c).sum(1)).astype(np.float32),
            "alpha": np.array(alpha, np.float32)}


def _vlad_layer(fitted) -> NetVLAD:
    w = torch.from_numpy(np.asarray(fitted["assign_weight"], np.float32))
    layer = NetVLAD(w.shape[1], w.shape[0], bias=True)
    with torch.no_grad():
        layer.conv.weight.copy_(w[:, :, None, None])
        layer.conv.bias.copy_(torch.from_numpy(np.asarray(fitted["assign_bias"], np.float32)))
        layer.centroids.copy_(torch.from_numpy(np.asarray(fitted["centroids"], np.float32)))
    return layer.eval()


def _vlads(layer, paths, p, progress, offset, total):
    out = []
    for i, path in enumerate(paths):
        x = torch.from_numpy(local_descriptors(path, p["max_side"], p["layer"]))
        with torch.inference_mode():
            out.append(layer(x[None])[0].numpy())
        report(progress, offset + i + 1, total)
    return np.stack(out) if out else np.zeros((0, layer.centroids.numel()), np.float32)


def fit_netvlad_on(locals_of, n: int, p: dict, seed: int, progress=None, offset: int = 0,
                   total: int | None = None) -> dict[str, np.ndarray]:
    """The ``netvlad`` kind's fit on ``n`` training images whose (C, M) unit local
    descriptors ``locals_of(i)`` gives: k-means clusters of a seeded per-image sample,
    the soft-assignment of ``netvlad_init``, PCA whitening of the images' VLADs (``p``: the
    resolved parameters ``clusters``, ``max_training_descriptors``, ``kmeans_iterations``,
    ``pca_dim``, ``whiten_regularization``). The trained heads start from exactly this fit
    (training.head.initial_head), so that their start is the ``netvlad`` descriptor."""
    if n < 1:
        raise ValueError("netvlad: fit: no mapping images")
    total = 2 * n if total is None else total
    rng = np.random.default_rng(seed)
    per_image = max(1, -(-p["max_training_descriptors"] // n))
    samples = []
    for i in range(n):
        d = locals_of(i).T
        if len(d) > per_image:
            d = d[np.sort(rng.choice(len(d), per_image, replace=False))]
        samples.append(d)
        report(progress, offset + i + 1, total)
    train = np.concatenate(samples)[:p["max_training_descriptors"]]
    fitted = netvlad_init(train, p["clusters"], seed, p["kmeans_iterations"])
    layer = _vlad_layer(fitted)
    v = []
    for i in range(n):
        with torch.inference_mode():
            v.append(layer(torch.from_numpy(np.ascontiguousarray(locals_of(i)))[None])[0].numpy())
        report(progress, offset + n + i + 1, total)
    fitted.update(fit_pca_whitening(np.stack(v), p["pca_dim"], p["whiten_regularization"],
                                    "netvlad: fit: PCA"))
    return fitted


def fit_netvlad(params, paths, seed, progress=None):
    p = resolve_params("netvlad", params, param_spec("netvlad"))
    if not paths:
        raise ValueError("netvlad: fit: no mapping images")
    fitted = fit_netvlad_on(lambda i: local_descriptors(paths[i], p["max_side"], p["layer"]),
                            len(paths), p, seed, progress)
    fitted.update(tag("netvlad", _config("netvlad", p)))
    return fitted


def encode_netvlad(params, fitted, paths, progress=None):
    p = resolve_params("netvlad", params, param_spec("netvlad"))
    check_tag(fitted, "netvlad", _config("netvlad", p))
    missing = [k for k in ("centroids", "assign_weight", "assign_bias") if k not in fitted]
    if missing:
        raise ValueError(f"netvlad: fitted data lacks {', '.join(missing)}")
    layer = _vlad_layer(fitted)
    check_pca(fitted, layer.centroids.numel(), "netvlad: fitted data")
    v = _vlads(layer, paths, p, progress, 0, len(paths))
    return finish(l2_normalize(apply_pca_whitening(v, fitted, "netvlad")), "netvlad")
