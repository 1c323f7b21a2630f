"""Encoding any images with a trained model: (N, D) float32 descriptors with unit rows."""
from __future__ import annotations

import os

import numpy as np
import torch

from .. import cnn
from .._common import finish, report, thread_limit
from .features import stack
from .model import TrainedModel, load_model
from .params import BACKBONE_LAYER


def encode_images(model: TrainedModel | str | os.PathLike, image_paths, threads: int = 1,
                  progress=None, chunk: int = 32) -> np.ndarray:
    """Descriptors of ``image_paths`` (in order) with a trained model or a model file.

    The backbone's local descriptors come through ``cnn.local_descriptors`` (from the
    backbone-maps files in use, else computed and cached in-process, shared with the ``gem`` /
    ``netvlad`` kinds); the head runs on ``chunk`` images at a time."""
    if isinstance(model, (str, os.PathLike)):
        model = load_model(model)
    if isinstance(image_paths, (str, bytes)):
        raise ValueError("encode_images: image paths must be a list of paths")
    paths = [str(p) for p in image_paths]
    head = model.head()
    max_side = int(model.params["max_side"])
    out = []
    with thread_limit(threads), torch.inference_mode():
        for start in range(0, len(paths), chunk):
            part = paths[start:start + chunk]
            locals_ = []
            for i, path in enumerate(part):
                locals_.append(cnn.local_descriptors(path, max_side, BACKBONE_LAYER))
                report(progress, start + i + 1, len(paths))
            x, mask = stack(locals_)
            out.append(head(x, mask).numpy())
    return finish(np.concatenate(out) if out else np.zeros((0, model.dim), np.float32),
                  f"trained ({model.objective})")
