"""Shared pieces of the global descriptors: parameters, images, k-means, PCA whitening, caches."""
from __future__ import annotations

import contextlib
import hashlib
import os
from collections import OrderedDict
from pathlib import Path

import cv2
import numpy as np
import torch
from scipy import sparse


class WeightsError(ValueError):
    """A weights file exists but does not have the expected layout (keys, shapes)."""


# -- parameters ----------------------------------------------------------------------------------

def _check_number(kind, name, value, kind_of, minimum=None, maximum=None):
    if isinstance(value, bool) or not isinstance(value, kind_of):
        raise ValueError(f"{kind}: parameter {name!r} must be "
                         f"{'an integer' if kind_of is int else 'a number'}, got {value!r}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{kind}: parameter {name!r} must be >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{kind}: parameter {name!r} must be <= {maximum}, got {value!r}")
    return value


def integer(minimum=None, maximum=None):
    return lambda kind, name, v: _check_number(kind, name, v, int, minimum, maximum)


def number(minimum=None, maximum=None, strictly_positive=False):
    def check(kind, name, v):
        _check_number(kind, name, v, (int, float), minimum, maximum)
        if strictly_positive and not v > 0:
            raise ValueError(f"{kind}: parameter {name!r} must be > 0, got {v!r}")
        if not np.isfinite(v):
            raise ValueError(f"{kind}: parameter {name!r} must be finite, got {v!r}")
        return float(v)
    return check


def choice(*options):
    def check(kind, name, v):
        if v not in options:
            raise ValueError(f"{kind}: parameter {name!r} must be one of "
                             f"{', '.join(map(repr, options))}, got {v!r}")
        return v
    return check


def optional_path(kind, name, v):
    if v is None:
        return None
    if not isinstance(v, (str, os.PathLike)) or not str(v):
        raise ValueError(f"{kind}: parameter {name!r} must be a file path, got {v!r}")
    return str(v)


def resolve_params(kind: str, params: dict | None, spec: dict) -> dict:
    """Defaults filled in and every value checked; unknown names are errors (typos in configs)."""
    params = dict(params or {})
    params.pop("kind", None)
    unknown = sorted(set(params) - set(spec))
    if unknown:
        raise ValueError(f"{kind}: unknown parameter(s) {', '.join(map(repr, unknown))}; "
                         f"supported: {', '.join(sorted(spec))}")
    out = {}
    for name, (default, check) in spec.items():
        value = params.get(name, default)
        out[name] = check(kind, name, value) if check is not None else value
    return out


# -- images --------------------------------------------------------------------------------------

def read_image(path: str, grayscale: bool = False) -> np.ndarray:
    """uint8 image (H, W) grey or (H, W, 3) RGB; a clear error naming the file otherwise."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: image file not found")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE if grayscale else cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"{path}: cannot read the image (OpenCV could not decode it)")
    if not grayscale:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return image


def resize_max_side(image: np.ndarray, max_side: int, upscale: bool = False) -> np.ndarray:
    """Scale so that the longer side is ``max_side`` (only down unless ``upscale``)."""
    h, w = image.shape[:2]
    scale = max_side / max(h, w)
    if scale >= 1 and not upscale or scale == 1:
        return image
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    # INTER_AREA avoids aliasing when shrinking; it is not meant for enlarging.
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)


def l2_normalize(x: np.ndarray, axis: int = -1) -> np.ndarray:
    norm = np.linalg.norm(x, axis=axis, keepdims=True)
    return x / np.maximum(norm, 1e-12)


def finish(descriptors: np.ndarray, what: str) -> np.ndarray:
    """(N, D) float32 with unit rows; an all-zero descriptor is an error, not a silent NaN."""
    descriptors = np.asarray(descriptors, dtype=np.float64)
    norms = np.linalg.norm(descriptors, axis=1)
    if descriptors.size and not np.all(norms > 0):
        bad = int(np.argmin(norms))
        raise ValueError(f"{what}: image #{bad} gives an all-zero descriptor")
    return (descriptors / norms[:, None]).astype(np.float32)


# -- threads and progress ------------------------------------------------------------------------

@contextlib.contextmanager
def thread_limit(threads: int):
    """Run a block with ``threads`` OpenCV and torch threads, then restore the previous values."""
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"parameter 'threads' must be a positive integer, got {threads!r}")
    cv_before, torch_before = cv2.getNumThreads(), torch.get_num_threads()
    cv2.setNumThreads(threads)
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        cv2.setNumThreads(cv_before)
        torch.set_num_threads(torch_before)


def report(progress, done: int, total: int) -> None:
    if progress is not None:
        progress(done, total)


# -- k-means -------------------------------------------------------------------------------------

def _squared_distances(x: np.ndarray, centres: np.ndarray) -> np.ndarray:
    d = (x * x).sum(1)[:, None] - 2.0 * (x @ centres.T) + (centres * centres).sum(1)[None, :]
    return np.maximum(d, 0.0)


def kmeans(x: np.ndarray, k: int, seed: int, iterations: int = 30, what: str = "k-means"
           ) -> np.ndarray:
    """Lloyd's k-means with k-means++ seeding, deterministic for a given seed.

    Empty clusters are re-seeded on the points farthest from their centre, so that every
    centre is used (an unused visual word would waste VLAD dimensions).
    """
    x = np.ascontiguousarray(x, dtype=np.float32)
    n = len(x)
    if n < k:
        raise ValueError(f"{what}: {n} training descriptors for {k} clusters; need at least {k}")
    rng = np.random.default_rng(seed)
    centres = np.empty((k, x.shape[1]), np.float32)
    # k-means++ on a subsample keeps the seeding cost bounded for large training sets.
    pool = x[rng.choice(n, size=min(n, 20 * k + 1000), replace=False)]
    centres[0] = pool[rng.integers(len(pool))]
    closest = _squared_distances(pool, centres[:1])[:, 0]
    for i in range(1, k):
        total = closest.sum()
        j = rng.choice(len(pool), p=closest / total) if total > 0 else rng.integers(len(pool))
        centres[i] = pool[j]
        closest = np.minimum(closest, _squared_distances(pool, centres[i:i + 1])[:, 0])
    assign = None
    for _ in range(iterations):
        d = _squared_distances(x, centres)
        new_assign = d.argmin(1)
        if assign is not None and np.array_equal(new_assign, assign):
            break
        assign = new_assign
        counts = np.bincount(assign, minlength=k)
        onehot = sparse.csr_matrix((np.ones(n, np.float64), (assign, np.arange(n))),
                                   shape=(k, n))
        sums = np.asarray(onehot @ x.astype(np.float64))
        nonempty = counts > 0
        centres[nonempty] = (sums[nonempty] / counts[nonempty, None]).astype(np.float32)
        empty = np.flatnonzero(~nonempty)
        if len(empty):
            far = np.argsort(-d[np.arange(n), assign], kind="stable")[:len(empty)]
            centres[empty] = x[far]
    return centres


# -- PCA whitening -------------------------------------------------------------------------------

def fit_pca_whitening(x: np.ndarray, dim: int, regularization: float, what: str
                      ) -> dict[str, np.ndarray]:
    """PCA whitening learned on the rows of ``x`` (N, D).

    Keeps ``min(dim, N - 1, D)`` components (N - 1: centred data has no more non-zero
    variance directions). Each component is divided by sqrt(eigenvalue + r * largest
    eigenvalue); r = 0 is plain whitening, r > 0 damps the noisy low-variance directions that
    few training images estimate badly.
    """
    x = np.asarray(x, dtype=np.float64)
    n, d = x.shape
    if n < 2:
        raise ValueError(f"{what}: PCA whitening needs at least 2 mapping images, got {n}")
    mean = x.mean(0)
    xc = x - mean
    if n <= d:
        # Gram-matrix route: the N x N eigenproblem instead of the D x D one.
        gram = xc @ xc.T / (n - 1)
        values, vectors = np.linalg.eigh(gram)
        order = np.argsort(values)[::-1]
        values, vectors = values[order], vectors[:, order]
        keep = values > values[0] * 1e-10 if values[0] > 0 else np.zeros_like(values, bool)
        values, vectors = values[keep], vectors[:, keep]
        components = (xc.T @ vectors) / np.sqrt(values * (n - 1))[None, :]
        components = components.T
    else:
        cov = xc.T @ xc / (n - 1)
        values, vectors = np.linalg.eigh(cov)
        order = np.argsort(values)[::-1]
        values, components = values[order], vectors[:, order].T
        keep = values > values[0] * 1e-10 if values[0] > 0 else np.zeros_like(values, bool)
        values, components = values[keep], components[keep]
    effective = min(dim, len(values))
    if effective < 1:
        raise ValueError(f"{what}: the mapping descriptors have no variance; cannot learn PCA")
    values, components = values[:effective], components[:effective]
    scale = 1.0 / np.sqrt(values + regularization * values[0])
    return {"pca_mean": mean.astype(np.float32),
            "pca_components": components.astype(np.float32),
            "pca_scale": scale.astype(np.float32)}


def apply_pca_whitening(x: np.ndarray, fitted: dict, what: str) -> np.ndarray:
    mean, comps, scale = (fitted["pca_mean"], fitted["pca_components"], fitted["pca_scale"])
    if x.shape[1] != mean.shape[0]:
        raise ValueError(f"{what}: descriptors have {x.shape[1]} dimensions but the fitted PCA "
                         f"expects {mean.shape[0]}; the fitted file belongs to other parameters")
    y = (np.asarray(x, np.float64) - mean) @ comps.T.astype(np.float64)
    return y * scale


def check_pca(fitted: dict, input_dim: int, what: str) -> None:
    keys = ("pca_mean", "pca_components", "pca_scale")
    missing = [k for k in keys if k not in fitted]
    if missing:
        raise ValueError(f"{what}: fitted data lacks {', '.join(missing)}")
    mean, comps, scale = (np.asarray(fitted[k]) for k in keys)
    if mean.shape != (input_dim,) or comps.ndim != 2 or comps.shape[1] != input_dim \
            or scale.shape != (comps.shape[0],):
        raise ValueError(f"{what}: PCA arrays have shapes mean {mean.shape}, components "
                         f"{comps.shape}, scale {scale.shape}; expected ({input_dim},), "
                         f"(d, {input_dim}), (d,)")


# -- kind tag in fitted data ---------------------------------------------------------------------

def tag(kind: str, config: str) -> dict[str, np.ndarray]:
    """Arrays that say which kind and which parameters produced a fitted dict."""
    return {"kind": np.array(kind), "config": np.array(config)}


def check_tag(fitted: dict, kind: str, config: str) -> None:
    got_kind = str(np.asarray(fitted.get("kind", ""))) if "kind" in fitted else None
    if got_kind != kind:
        raise ValueError(f"{kind}: the fitted data was made for kind {got_kind!r}")
    got = str(np.asarray(fitted.get("config", "")))
    if got != config:
        raise ValueError(f"{kind}: the fitted data was made with other parameters "
                         f"({got}) than these ({config}); fit again")


# -- a small in-process cache --------------------------------------------------------------------

class ArrayCache:
    """LRU cache of per-image arrays, bounded in bytes.

    Within one process, encoding images that were already described (by a fit, or another
    descriptor of the same network) spares the second pass over the expensive local features.
    Keys include the file's size and modification time, so an edited image is recomputed.
    """

    def __init__(self, max_bytes: int = 512 * 2 ** 20):
        self.max_bytes = max_bytes
        self.items: OrderedDict = OrderedDict()
        self.bytes = 0

    @staticmethod
    def key(path: str, *parts) -> tuple:
        try:
            st = os.stat(path)
            stamp = (st.st_size, st.st_mtime_ns)
        except OSError:
            stamp = None
        return (os.path.abspath(path), stamp) + parts

    def get(self, key):
        value = self.items.get(key)
        if value is not None:
            self.items.move_to_end(key)
        return value

    def put(self, key, value: np.ndarray) -> None:
        if value.nbytes > self.max_bytes:
            return
        old = self.items.pop(key, None)
        if old is not None:
            self.bytes -= old.nbytes
        self.items[key] = value
        self.bytes += value.nbytes
        while self.bytes > self.max_bytes:
            _, dropped = self.items.popitem(last=False)
            self.bytes -= dropped.nbytes

    def clear(self) -> None:
        self.items.clear()
        self.bytes = 0


def array_digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha1()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def require_file(path: str | None, what: str, where: str) -> Path:
    if not path:
        raise FileNotFoundError(f"{what}: no weights file given (parameter 'weights'); {where}")
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{what}: weights file {p} not found; {where}")
    return p
