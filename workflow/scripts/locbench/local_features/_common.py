"""Shared pieces of the local feature extractors: parameter checks, image loading, coordinates."""
from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Any, Callable

import numpy as np

# torch and OpenCV are imported where they are used: precomputed features (read from files)
# need neither, and importing torch costs seconds of a small job.

Progress = Callable[[int, int], None]


class ParamSpec:
    """Validates one extractor's parameters: defaults, types and ranges, with named errors."""

    def __init__(self, kind: str, **fields: tuple[Any, Callable[[str, Any], Any]]):
        self.kind = kind
        self.fields = fields

    def __call__(self, params: dict | None) -> dict:
        params = dict(params or {})
        params.pop("kind", None)
        unknown = sorted(set(params) - set(self.fields))
        if unknown:
            raise ValueError(f"local feature kind {self.kind!r}: unknown parameter(s) "
                             f"{', '.join(map(repr, unknown))}; known: {', '.join(self.fields)}")
        out = {}
        for name, (default, check) in self.fields.items():
            value = params.get(name, default)
            out[name] = check(f"{self.kind}: parameter {name!r}", value)
        return out


def int_param(minimum: int | None = None, allow_none: bool = False):
    def check(where, value):
        if value is None and allow_none:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ValueError(f"{where} must be an integer, got {value!r}")
        value = int(value)
        if minimum is not None and value < minimum:
            raise ValueError(f"{where} must be >= {minimum}, got {value}")
        return value
    return check


def float_param(minimum: float | None = None, maximum: float | None = None,
                allow_none: bool = False):
    def check(where, value):
        if value is None and allow_none:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
            raise ValueError(f"{where} must be a number, got {value!r}")
        value = float(value)
        if not np.isfinite(value):
            raise ValueError(f"{where} must be finite, got {value}")
        if minimum is not None and value < minimum:
            raise ValueError(f"{where} must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise ValueError(f"{where} must be <= {maximum}, got {value}")
        return value
    return check


def bool_param():
    def check(where, value):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{where} must be true or false, got {value!r}")
        return bool(value)
    return check


def str_param(choices: tuple[str, ...] | None = None, allow_none: bool = False):
    def check(where, value):
        if value is None and allow_none:
            return None
        if not isinstance(value, (str, os.PathLike)):
            raise ValueError(f"{where} must be a string, got {value!r}")
        value = os.fspath(value)
        if choices is not None and value not in choices:
            raise ValueError(f"{where} must be one of {', '.join(choices)}, got {value!r}")
        if not value:
            raise ValueError(f"{where} must not be empty")
        return value
    return check


def str_list_param():
    def check(where, value):
        if isinstance(value, (str, os.PathLike)):
            value = [value]
        if not isinstance(value, (list, tuple)) or not value:
            raise ValueError(f"{where} must be a non-empty list of paths, got {value!r}")
        for item in value:
            if not isinstance(item, (str, os.PathLike)) or not os.fspath(item):
                raise ValueError(f"{where}: every entry must be a path, got {item!r}")
        return [os.fspath(v) for v in value]
    return check


def read_image(path: str, gray: bool) -> np.ndarray:
    """uint8 image, HxW (gray) or HxWx3 RGB; the error names the file."""
    import cv2

    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: image file not found")
    image = cv2.imread(path, cv2.IMREAD_GRAYSCALE if gray else cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"{path}: not a readable image (OpenCV could not decode it)")
    return image if gray else cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def resize_max_side(image: np.ndarray, max_side: int) -> tuple[np.ndarray, float, float]:
    """Downscale so that the longer side is at most ``max_side`` (0 = keep).

    Returns the image and the factors (sx, sy) = original size / new size, which map COLMAP
    coordinates of the resized image back to the original: cv2.resize aligns pixel corners,
    so a point at u (COLMAP convention, corner origin) in the small image is at u * sx.
    """
    h, w = image.shape[:2]
    if not max_side or max(h, w) <= max_side:
        return image, 1.0, 1.0
    import cv2

    scale = max_side / max(h, w)
    nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
    small = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA)
    return small, w / nw, h / nh


@contextmanager
def torch_threads(threads: int):
    """Run a block with ``threads`` intra-op threads, restoring the previous setting after."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(max(1, int(threads)))
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def l2_normalize_rows(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    norms = np.linalg.norm(x, axis=1, keepdims=True)
    return x / np.maximum(norms, 1e-12)


def weights_missing_message(model: str, path: str, repo: str, repo_path: str) -> str:
    return (f"{model} weights file {path!r} not found (local feature parameter 'weights'). "
            f"Download {repo_path} from https://github.com/{repo} ({repo}, {repo_path}) and give "
            f"its path as 'weights' in the local feature's config entry.")
