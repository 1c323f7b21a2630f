"""DenseVLAD (Torii et al., "24/7 place recognition by view synthesis", CVPR 2015).

Dense RootSIFT at several region widths on a regular grid, VLAD over a k-means vocabulary
learned on the mapping images, intra-normalisation, L2, PCA whitening, L2.

The dense SIFT is computed the way VLFeat's ``vl_dsift``/``vl_phow`` (DenseVLAD's original
tool) does it, vectorised over the whole image instead of one keypoint at a time: gradient
orientations soft-binned into 8 channels, each channel filtered with the bilinear (triangular)
spatial-bin kernel, and the 4 x 4 bins of every grid position read off the filtered maps.
It is OpenCV's SIFT descriptor at keypoint size W / 6 (OpenCV's bins are 1.5 * size wide):
on Strecha the two agree with median cosine 0.92 / 0.98 / 0.996 / 0.999 at widths 16 / 24 /
32 / 40 (they differ only in the pre-smoothing; see the tests). ``SIFT.compute`` on the
keypoint grid costs about 18 us per keypoint, 1.1 s for the ~60k keypoints of a 640 px image
at step 4 on one core; this takes about 0.12 s.
"""
from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
from scipy import sparse

from ._common import (ArrayCache, apply_pca_whitening, array_digest, check_pca, check_tag,
                      finish, fit_pca_whitening, integer, kmeans, l2_normalize, number,
                      optional_path, read_image, report, resize_max_side, resolve_params, tag)

ORIENTATIONS = 8
SPATIAL_BINS = 4
SIFT_DIM = ORIENTATIONS * SPATIAL_BINS * SPATIAL_BINS
# vl_phow smooths the image at each scale with sigma = bin size / magnif (magnif = 6).
MAGNIF = 6.0


def _widths(kind, name, value):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{kind}: parameter {name!r} must be a non-empty list of region "
                         f"widths in pixels, got {value!r}")
    out = []
    for w in value:
        if isinstance(w, bool) or not isinstance(w, int) or w < 8 or w % 8:
            raise ValueError(f"{kind}: parameter {name!r}: region widths must be integers, "
                             f"multiples of 8 and >= 8 (4 x 4 bins of an even size), got {w!r}")
        out.append(w)
    return tuple(sorted(set(out)))


def param_spec(kind: str) -> dict:
    return {
        "widths": ((24,) if kind == "densevlad-mono" else (16, 24, 32, 40), _widths),
        "step": (4, integer(1, 64)),
        "max_side": (640, integer(32, 8192)),
        "vocabulary_size": (128, integer(2, 4096)),
        "max_training_descriptors": (100_000, integer(100)),
        # The vocabulary is learned on at most this many mapping images, evenly spread over
        # the mapping list: the dense SIFT of every image is computed again for the PCA, and
        # 100k descriptors from 32 images describe a place as well as from all of them.
        "max_training_images": (32, integer(1)),
        # The PCA-whitening is fitted on the raw VLADs of at most this many mapping images,
        # evenly spread over the mapping list: each costs a full dense-SIFT pass (0.23 s at
        # 640 px), and with seven training scenes (600 images) the fit took 186 CPU-s for a
        # whitening of at most as many directions as images. 300 keeps the dimension (299) of
        # the three-scene split it was chosen on.
        "max_pca_images": (300, integer(2)),
        "kmeans_iterations": (25, integer(1, 1000)),
        "pca_dim": (4096, integer(1)),
        "whiten_regularization": (0.0, number(0.0)),
        # Mean gradient magnitude (intensity in [0, 1]) below which a patch is textureless:
        # its normalised SIFT would be amplified noise, so it is left out of the VLAD.
        "contrast_threshold": (0.005, number(0.0)),
        "vocabulary_file": (None, optional_path),
    }


def _evenly_spread(n: int, most: int) -> list[int]:
    """Indices of at most ``most`` of ``n`` items, evenly spread from the first to the last."""
    return np.unique(np.linspace(0, n - 1, min(n, most)).round().astype(int)).tolist()


def config_string(kind: str, p: dict) -> str:
    """The parameters the local descriptors and the VLAD depend on (not PCA, not files)."""
    keys = ("widths", "step", "max_side", "contrast_threshold")
    return json.dumps({k: list(p[k]) if isinstance(p[k], tuple) else p[k] for k in keys},
                      sort_keys=True)


# -- dense RootSIFT ------------------------------------------------------------------------------

def _triangle(bin_size: int) -> np.ndarray:
    d = np.arange(-bin_size + 1, bin_size, dtype=np.float32)
    return (1.0 - np.abs(d) / bin_size).astype(np.float32)


def dense_rootsift(gray: np.ndarray, widths, step: int, contrast_threshold: float
                   ) -> np.ndarray:
    """(M, 128) float32 RootSIFT descriptors of a uint8 grey image at every grid position and
    region width (a region of width W has 4 x 4 spatial bins of W / 4 pixels)."""
    image = gray.astype(np.float32) / 255.0
    h, w = image.shape
    out = []
    for width in widths:
        b = width // SPATIAL_BINS
        sigma = np.sqrt(max((b / MAGNIF) ** 2 - 0.25, 0.0))
        smooth = cv2.GaussianBlur(image, (0, 0), sigma) if sigma > 0.01 else image
        gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=1) * 0.5  # central differences
        gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=1) * 0.5
        mag, ang = cv2.cartToPolar(gx, gy)
        # Soft orientation binning: each pixel splits its magnitude between its two nearest
        # of 8 orientations (distinct bins, so plain fancy-index assignment is exact).
        t = (ang * (ORIENTATIONS / (2 * np.pi))).ravel()
        floor = np.floor(t)
        frac = t - floor
        o0 = floor.astype(np.int64) % ORIENTATIONS
        o1 = (o0 + 1) % ORIENTATIONS
        m = mag.ravel()
        pixels = np.arange(m.size)
        channels = np.zeros((ORIENTATIONS, m.size), np.float32)
        channels[o0, pixels] = m * (1.0 - frac)
        channels[o1, pixels] += m * frac
        channels = channels.reshape(ORIENTATIONS, h, w)
        kernel = _triangle(b)
        # Frame centres where the whole 4b x 4b region lies inside the image.
        half = 2 * b
        nx = len(range(half, w - half, step))
        ny = len(range(half, h - half, step))
        if nx == 0 or ny == 0:
            continue
        # Bin centres relative to the frame centre: integers because b is even.
        offsets = ((np.arange(SPATIAL_BINS) - (SPATIAL_BINS - 1) / 2) * b).astype(np.int64)
        window = np.exp(-(offsets[:, None] ** 2 + offsets[None, :] ** 2) / (2 * (2.0 * b) ** 2))
        # Gathered bin-major (each copy contiguous), then laid out position-major in one
        # transposing copy: a third of the time of scattering into the last axis, same values.
        gathered = np.empty((ORIENTATIONS, SPATIAL_BINS, SPATIAL_BINS, ny, nx), np.float32)
        for o in range(ORIENTATIONS):
            filtered = cv2.sepFilter2D(channels[o], -1, kernel, kernel,
                                       borderType=cv2.BORDER_CONSTANT)
            for i, dy in enumerate(offsets):
                y0 = half + dy
                for j, dx in enumerate(offsets):
                    x0 = half + dx
                    gathered[o, i, j] = filtered[y0:y0 + (ny - 1) * step + 1:step,
                                                 x0:x0 + (nx - 1) * step + 1:step]
        desc = np.ascontiguousarray(gathered.transpose(3, 4, 1, 2, 0))
        desc *= window[None, None, :, :, None].astype(np.float32)
        desc = desc.reshape(-1, SIFT_DIM)
        # Mean gradient magnitude under the region: the bins sum to ~ b^2 * 16 * mean |grad|.
        contrast = desc.sum(1) / (b * b * SPATIAL_BINS * SPATIAL_BINS)
        desc = desc[contrast >= contrast_threshold]
        # SIFT normalisation (L2, clip at 0.2, L2), then RootSIFT (L1, sqrt).
        desc = l2_normalize(desc)
        np.minimum(desc, 0.2, out=desc)
        desc = l2_normalize(desc)
        desc = np.sqrt(desc / np.maximum(desc.sum(1, keepdims=True), 1e-12))
        out.append(desc.astype(np.float32))
    if not out:
        return np.zeros((0, SIFT_DIM), np.float32)
    return np.concatenate(out)


def image_descriptors(path: str, p: dict) -> np.ndarray:
    gray = resize_max_side(read_image(path, grayscale=True), p["max_side"])
    return dense_rootsift(gray, p["widths"], p["step"], p["contrast_threshold"])


# -- VLAD ----------------------------------------------------------------------------------------

def vlad(descriptors: np.ndarray, vocabulary: np.ndarray) -> np.ndarray:
    """Intra-normalised, L2-normalised VLAD (K * D,) of local descriptors (M, D); residuals of
    each descriptor to its nearest centre, summed per centre. Empty clusters stay zero, and
    no descriptor at all gives the zero vector."""
    k, d = vocabulary.shape
    if len(descriptors) == 0:
        return np.zeros(k * d, np.float32)
    x = np.asarray(descriptors, np.float32)
    c = np.asarray(vocabulary, np.float32)
    assign = ((c * c).sum(1)[None, :] - 2.0 * (x @ c.T)).argmin(1)
    onehot = sparse.csr_matrix((np.ones(len(x), np.float32), (assign, np.arange(len(x)))),
                               shape=(k, len(x)))
    counts = np.bincount(assign, minlength=k).astype(np.float32)
    v = np.asarray(onehot @ x) - counts[:, None] * c
    v = l2_normalize(v, axis=1)  # intra-normalisation: each visual word weighs the same
    v = v.reshape(-1)
    n = np.linalg.norm(v)
    return (v / n if n > 0 else v).astype(np.float32)


_VLAD_CACHE = ArrayCache()


def raw_vlads(paths, p, vocabulary, progress=None, offset=0, total=None, threads=1
              ) -> np.ndarray:
    """Raw (pre-PCA) VLADs of images; with threads > 1, several images at once (OpenCV and
    the large numpy operations release the GIL)."""
    digest = array_digest(vocabulary)
    config = config_string("", p)
    out = np.empty((len(paths), vocabulary.size), np.float32)
    total = len(paths) if total is None else total

    def one(path):
        key = ArrayCache.key(path, "densevlad", config, digest)
        value = _VLAD_CACHE.get(key)
        if value is None:
            value = vlad(image_descriptors(path, p), vocabulary)
            _VLAD_CACHE.put(key, value)
        return value

    if threads > 1 and len(paths) > 1:
        cv2.setNumThreads(1)  # parallel over images instead (the caller restores the setting)
        with ThreadPoolExecutor(threads) as pool:
            for i, value in enumerate(pool.map(one, paths)):
                out[i] = value
                report(progress, offset + i + 1, total)
    else:
        for i, path in enumerate(paths):
            out[i] = one(path)
            report(progress, offset + i + 1, total)
    return out


# -- interface -----------------------------------------------------------------------------------

def _load_vocabulary_file(kind: str, path: str, p: dict) -> dict:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError as error:
        raise FileNotFoundError(f"{kind}: vocabulary file {path} not found") from error
    except Exception as error:
        raise ValueError(f"{kind}: vocabulary file {path} is not a readable .npz: {error}") \
            from error
    if "vocabulary" not in arrays:
        raise ValueError(f"{kind}: vocabulary file {path} has no array 'vocabulary' "
                         f"(it has {', '.join(sorted(arrays)) or 'nothing'})")
    voc = np.asarray(arrays["vocabulary"], np.float32)
    if voc.ndim != 2 or voc.shape[1] != SIFT_DIM or len(voc) < 2:
        raise ValueError(f"{kind}: vocabulary file {path}: 'vocabulary' has shape {voc.shape}; "
                         f"expected (K, {SIFT_DIM}) with K >= 2")
    if not np.all(np.isfinite(voc)):
        raise ValueError(f"{kind}: vocabulary file {path}: 'vocabulary' has non-finite values")
    out = {"vocabulary": voc}
    if any(k.startswith("pca_") for k in arrays):
        pca = {k: np.asarray(arrays[k], np.float32)
               for k in ("pca_mean", "pca_components", "pca_scale") if k in arrays}
        try:
            check_pca(pca, voc.size, f"{kind}: vocabulary file {path}")
        except ValueError as error:
            raise ValueError(str(error)) from None
        out.update(pca)
    return out


def fit(kind: str, params: dict, mapping_paths: list[str], seed: int, progress=None,
        threads: int = 1) -> dict:
    p = resolve_params(kind, params, param_spec(kind))
    what = f"{kind}: fit"
    if not mapping_paths:
        raise ValueError(f"{what}: no mapping images")
    if p["vocabulary_file"]:
        loaded = _load_vocabulary_file(kind, p["vocabulary_file"], p)
        vocabulary = loaded["vocabulary"]
    else:
        loaded, vocabulary = {}, None
    n = len(mapping_paths)
    training = _evenly_spread(n, p["max_training_images"])
    pca_paths = [mapping_paths[i] for i in _evenly_spread(n, p["max_pca_images"])]
    n_train = len(training) if vocabulary is None else 0
    steps = n_train + (len(pca_paths) if "pca_mean" not in loaded else 0)
    if vocabulary is None:
        per_image = max(1, -(-p["max_training_descriptors"] // n_train))

        def sample(i):
            # One generator per image: the sample does not depend on the thread schedule.
            rng = np.random.default_rng([seed, i])
            d = image_descriptors(mapping_paths[i], p)
            return d[np.sort(rng.choice(len(d), per_image, replace=False))] \
                if len(d) > per_image else d

        samples = []
        with ThreadPoolExecutor(threads) as pool:
            for done, d in enumerate(pool.map(sample, training), start=1):
                samples.append(d)
                report(progress, done, steps)
        train = np.concatenate(samples)[:p["max_training_descriptors"]]
        vocabulary = kmeans(train, p["vocabulary_size"], seed, p["kmeans_iterations"],
                            what=f"{what}: vocabulary")
    elif len(vocabulary) != p["vocabulary_size"] and "vocabulary_size" in (params or {}):
        raise ValueError(f"{kind}: vocabulary file {p['vocabulary_file']} has "
                         f"{len(vocabulary)} words but parameter 'vocabulary_size' is "
                         f"{p['vocabulary_size']}")
    fitted = {"vocabulary": vocabulary.astype(np.float32)}
    if "pca_mean" in loaded:
        fitted.update({k: loaded[k] for k in ("pca_mean", "pca_components", "pca_scale")})
    else:
        done = n_train
        v = raw_vlads(pca_paths, p, vocabulary, progress, offset=done, total=steps,
                      threads=threads)
        fitted.update(fit_pca_whitening(v, p["pca_dim"], p["whiten_regularization"],
                                        f"{what}: PCA"))
    fitted.update(tag(kind, config_string(kind, p)))
    return fitted


def encode(kind: str, params: dict, fitted: dict, paths: list[str], progress=None,
           threads: int = 1) -> np.ndarray:
    p = resolve_params(kind, params, param_spec(kind))
    check_tag(fitted, kind, config_string(kind, p))
    if "vocabulary" not in fitted:
        raise ValueError(f"{kind}: fitted data has no 'vocabulary'")
    vocabulary = np.asarray(fitted["vocabulary"], np.float32)
    check_pca(fitted, vocabulary.size, f"{kind}: fitted data")
    v = raw_vlads(paths, p, vocabulary, progress, threads=threads)
    return finish(l2_normalize(apply_pca_whitening(v, fitted, kind)), kind)
