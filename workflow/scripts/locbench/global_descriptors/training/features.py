"""Frozen-backbone features of the training images, computed once and kept in a file.

The backbone (ImageNet EfficientNet-Lite0, the ``blocks`` layer: 320 channels at stride 32,
as the untrained ``netvlad`` kind uses it) is never trained, so each training image's map is
computed once; every epoch of both objectives then only runs the head. A map is stored as its
L2-normalised local descriptors, (320, M) float32 with M = h * w locations.

Bit-exactness: oneDNN's convolutions round differently with different thread counts (2.8e-5
apart on these maps), which would change the trained weights' bytes. The backbone therefore
always runs on ONE torch thread here; the workflow gets its parallelism from one extraction
job per training dataset.
"""
from __future__ import annotations

import itertools
import os
from dataclasses import dataclass

import numpy as np
import torch

from .. import cnn
from .._common import (
    l2_normalize,
    read_image,
    report,
    resize_max_side,
    thread_limit,
)
from .params import BACKBONE_CHANNELS, BACKBONE_LAYER
from .store import read_npz, write_npz

FEATURES_FORMAT = "locbench-training-features-1"


@dataclass
class Features:
    """Local backbone descriptors of a list of images (in the list's order)."""
    image_names: list[str]
    image_paths: list[str]
    locals: list[np.ndarray]     # (320, M_i) float32, unit columns
    max_side: int
    shapes: list[tuple[int, int]]  # (h_i, w_i) of the map, M_i = h_i * w_i (row-major)

    def __len__(self) -> int:
        return len(self.image_names)

    def subset(self, names: list[str], where: str) -> Features:
        index = {n: i for i, n in enumerate(self.image_names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise ValueError(f"{where}: no backbone features for {len(missing)} image(s) "
                             f"(first: {missing[0]!r}); extract them from the same dataset")
        rows = [index[n] for n in names]
        return Features([self.image_names[i] for i in rows], [self.image_paths[i] for i in rows],
                        [self.locals[i] for i in rows], self.max_side,
                        [self.shapes[i] for i in rows])


def backbone_map(path: str, max_side: int) -> np.ndarray:
    """(320, h, w) map of one image on one torch thread.

    The same computation as ``cnn.feature_map`` but never from its in-process cache, which may
    hold a map computed with another thread count (other bits)."""
    image = resize_max_side(read_image(str(path)), max_side, upscale=True)
    net = cnn.network()
    with torch.inference_mode(), thread_limit(1):
        x = net.preprocess(torch.from_numpy(np.ascontiguousarray(image))[None])
        return net.features(x)[BACKBONE_LAYER][0].numpy().astype(np.float32)


def to_locals(fmap: np.ndarray) -> np.ndarray:
    """(C, h, w) map -> (C, h * w) float32 with unit columns (NetVLAD's input normalisation)."""
    return np.ascontiguousarray(l2_normalize(fmap.reshape(fmap.shape[0], -1).T).T,
                                dtype=np.float32)


def extract_features(image_names: list[str], image_paths: list[str], max_side: int = 480,
                     progress=None) -> Features:
    if len(image_names) != len(image_paths):
        raise ValueError(f"{len(image_names)} image names but {len(image_paths)} paths")
    out, shapes = [], []
    for i, path in enumerate(image_paths):
        fmap = backbone_map(path, max_side)
        out.append(to_locals(fmap))
        shapes.append(tuple(int(v) for v in fmap.shape[1:]))
        report(progress, i + 1, len(image_paths))
    return Features(list(image_names), [str(p) for p in image_paths], out, int(max_side), shapes)


def save_features(path: str | os.PathLike, features: Features) -> None:
    """One .npz with every image's descriptors (concatenated) and their offsets."""
    lengths = np.array([f.shape[1] for f in features.locals], np.int64)
    data = (np.concatenate(features.locals, axis=1) if features.locals
            else np.zeros((BACKBONE_CHANNELS, 0), np.float32))
    write_npz(path, {"format": np.array(FEATURES_FORMAT), "max_side": np.array(features.max_side),
                     "layer": np.array(BACKBONE_LAYER),
                     "image_names": np.array(features.image_names, dtype=np.str_),
                     "image_paths": np.array(features.image_paths, dtype=np.str_),
                     "shapes": np.array(features.shapes, np.int64).reshape(-1, 2),
                     "lengths": lengths, "descriptors": data})


def load_features(path: str | os.PathLike, max_side: int | None = None) -> Features:
    arrays = read_npz(path, "training-features file")
    missing = [k for k in ("format", "max_side", "layer", "image_names", "image_paths",
                           "shapes", "lengths", "descriptors") if k not in arrays]
    if missing or str(arrays["format"]) != FEATURES_FORMAT:
        raise ValueError(f"{path}: not a training-features file of this version "
                         f"(missing {missing or 'nothing'}, format "
                         f"{str(arrays.get('format', '?'))!r}, expected {FEATURES_FORMAT!r})")
    if str(arrays["layer"]) != BACKBONE_LAYER:
        raise ValueError(f"{path}: features of layer {str(arrays['layer'])!r}, expected "
                         f"{BACKBONE_LAYER!r}")
    if max_side is not None and int(arrays["max_side"]) != int(max_side):
        raise ValueError(f"{path}: features computed at max_side {int(arrays['max_side'])}, but "
                         f"the descriptor's parameter 'max_side' is {max_side}; extract again")
    lengths = arrays["lengths"].astype(np.int64)
    shapes = [tuple(int(v) for v in row) for row in arrays["shapes"]]
    if len(shapes) != len(lengths) or any(h * w != m for (h, w), m in zip(shapes, lengths)):
        raise ValueError(f"{path}: map shapes do not match the numbers of locations")
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    data = arrays["descriptors"]
    if data.shape != (BACKBONE_CHANNELS, bounds[-1]):
        raise ValueError(f"{path}: descriptors of shape {data.shape}, expected "
                         f"({BACKBONE_CHANNELS}, {bounds[-1]})")
    locals_ = [data[:, a:b] for a, b in itertools.pairwise(bounds)]
    return Features([str(n) for n in arrays["image_names"]],
                    [str(p) for p in arrays["image_paths"]], locals_, int(arrays["max_side"]),
                    shapes)


def use_backbone_maps(paths) -> int:
    """Serve ``cnn.local_descriptors`` of the images in these backbone-maps files from the
    files; returns the number of images. The maps were computed on one thread, as a one-thread
    job computes them in cnn, so the descriptors come out the same."""
    n = 0
    for path in paths:
        maps = load_features(path)
        for image_path, locals_ in zip(maps.image_paths, maps.locals):
            cnn.serve_local_descriptors(image_path, maps.max_side, BACKBONE_LAYER, locals_)
            n += 1
    return n


def stack(locals_: list[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
    """Pad to (N, 320, M_max) with a (N, M_max) float mask (images of other sizes have other
    numbers of locations; padded ones must not vote in the VLAD)."""
    m = max(x.shape[1] for x in locals_)
    x = np.zeros((len(locals_), BACKBONE_CHANNELS, m), np.float32)
    mask = np.zeros((len(locals_), m), np.float32)
    for i, d in enumerate(locals_):
        x[i, :, :d.shape[1]] = d
        mask[i, :d.shape[1]] = 1.0
    return torch.from_numpy(x), torch.from_numpy(mask)


def crop_masks(shapes: list[tuple[int, int]], m_max: int, keep: float,
               rng: np.random.Generator) -> torch.Tensor:
    """(N, m_max) masks of one random window per map, ``keep`` of each side (at least one
    location): the VLAD of a masked map is the VLAD of that crop of the image. The training's
    augmentation: a crop shifts and narrows the view as a viewpoint change does, and a head
    that has seen each of a few hundred images in one framing only learns to recognise it."""
    mask = np.zeros((len(shapes), m_max), np.float32)
    for i, (h, w) in enumerate(shapes):
        ch, cw = max(1, round(keep * h)), max(1, round(keep * w))
        y0 = int(rng.integers(0, h - ch + 1))
        x0 = int(rng.integers(0, w - cw + 1))
        window = np.zeros((h, w), np.float32)
        window[y0:y0 + ch, x0:x0 + cw] = 1.0
        mask[i, :h * w] = window.ravel()
    return torch.from_numpy(mask)
