"""A sweep level's dataset, made from its base's canonical dataset.

What changes and what does not (locbench.sweeps.levels explains the kinds):

- ``viewpoint_gap`` and ``density`` keep the base's queries and images and drop database
  images: ``gap_withheld`` (within ``d`` metres of any query, optionally also within
  ``angle_deg`` of its viewing direction) and ``density_kept`` (every n-th in capture order).
- ``quality`` keeps the database and writes each query degraded (``degrade``): blurred, with
  noise, JPEG-compressed or at a lower resolution (with its camera's intrinsics scaled, so the
  ground-truth pose stays exact). Blurred, noisy and resized queries are written as PNG, so
  that the degradation is the level's and no other; the JPEG level is written at its quality.
  A level that changes nothing (blur 0, noise 0, resolution 1) keeps the base's files.
- ``illumination`` keeps the database and renders every query again at the level's darkness
  (locbench.synthetic.illumination).

Each level is a dataset of its own: features, descriptors, matches and maps of its images are
computed again under its name (the datasets' layout keys every file by dataset), also for the
database images it shares with its base; what is learned comes from the training split as for
any dataset. The ground truth (relevance) is the base's, restricted to the level's database.
"""
from __future__ import annotations

import math
import zlib
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from ..formats.dataset import Camera, Dataset

# Parameters that are focal lengths or principal points, per camera model (scaled with the
# image); the others (distortion) are unitless.
_PIXEL_PARAMS = {"SIMPLE_PINHOLE": 3, "PINHOLE": 4, "SIMPLE_RADIAL": 3, "RADIAL": 3,
                 "OPENCV": 4, "OPENCV_FISHEYE": 4, "FULL_OPENCV": 4, "FOV": 4,
                 "SIMPLE_RADIAL_FISHEYE": 3, "RADIAL_FISHEYE": 3, "THIN_PRISM_FISHEYE": 4}


class SweepError(ValueError):
    """A level cannot be derived from its base (the message names the level and why)."""


def viewing_directions(images) -> np.ndarray:
    """(n, 3) unit optical axes in the world of posed images (world-to-camera poses)."""
    return np.array([im.rotation.T @ np.array([0.0, 0.0, 1.0]) for im in images]).reshape(-1, 3)


def gap_withheld(dataset: Dataset, distance: float, angle_deg: float | None = None
                 ) -> np.ndarray:
    """Boolean mask over ``dataset.mapping``: the database images within ``distance`` metres
    of any query (and, with ``angle_deg``, looking within that angle of the query's viewing
    direction). ``distance`` 0 withholds none."""
    queries = dataset.queries
    n_db = len(dataset.mapping)
    if distance <= 0 or not queries:
        return np.zeros(n_db, bool)
    db_centers, q_centers = dataset.centers(dataset.mapping), dataset.centers(queries)
    near = np.linalg.norm(q_centers[:, None] - db_centers[None], axis=2) < distance
    if angle_deg is not None:
        cosine = viewing_directions(queries) @ viewing_directions(dataset.mapping).T
        near &= cosine > math.cos(math.radians(angle_deg))
    return near.any(axis=0)


def density_kept(n_db: int, every: int) -> np.ndarray:
    """Boolean mask over ``n_db`` database images in capture order: every ``every``-th, the
    first kept."""
    if every < 1:
        raise SweepError(f"density: keep every n-th image, n >= 1, not {every}")
    return np.arange(n_db) % int(every) == 0


def with_database(dataset: Dataset, keep: np.ndarray, name: str) -> Dataset:
    """The dataset with only the database images ``keep`` marks (queries unchanged)."""
    mapping = dataset.mapping
    if len(keep) != len(mapping):
        raise SweepError(f"{name}: a mask of {len(keep)} for {len(mapping)} database images")
    if not keep.any():
        raise SweepError(f"{name}: the level withholds every one of the {len(mapping)} database "
                         "images of its base; choose a smaller level")
    kept = {im.name for im, k in zip(mapping, keep) if k}
    images = [im for im in dataset.images if im.role == "query" or im.name in kept]
    return Dataset(name, dict(dataset.cameras), images, list(dataset.subsets), dataset.source)


def nearest_database_distances(dataset: Dataset) -> np.ndarray:
    """Per query, the distance in metres to the nearest database camera centre."""
    if not dataset.queries:
        return np.zeros(0)
    return np.linalg.norm(dataset.centers(dataset.queries)[:, None]
                          - dataset.centers(dataset.mapping)[None], axis=2).min(axis=1)


def noise_rng(seed: int, image_name: str) -> np.random.Generator:
    """The generator of an image's noise: the same pattern at every level (scaled by it)."""
    return np.random.default_rng([int(seed), zlib.crc32(image_name.encode())])


def degrade(image: np.ndarray, degradation: str, level, rng: np.random.Generator | None = None
            ) -> np.ndarray:
    """``image`` (uint8 BGR) degraded: ``blur`` a Gaussian of sigma ``level`` pixels, ``noise``
    Gaussian of standard deviation ``level`` grey levels (from ``rng``), ``jpeg`` compressed at
    quality ``level``, ``resolution`` resized by the factor ``level`` (area averaging)."""
    if degradation == "blur":
        return image.copy() if level <= 0 else cv2.GaussianBlur(image, (0, 0), float(level))
    if degradation == "noise":
        if level <= 0:
            return image.copy()
        if rng is None:
            raise SweepError("noise: a degradation with noise needs its generator")
        noisy = image.astype(np.float32) + rng.normal(0, float(level), image.shape)
        return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    if degradation == "jpeg":
        ok, buffer = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(level)])
        if not ok:
            raise SweepError(f"jpeg: encoding at quality {level} failed")
        return cv2.imdecode(buffer, cv2.IMREAD_COLOR)
    if degradation == "resolution":
        height, width = image.shape[:2]
        size = scaled_size(width, height, level)
        if size == (width, height):
            return image.copy()
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    raise SweepError(f"unknown degradation {degradation!r}")


def scaled_size(width: int, height: int, scale: float) -> tuple[int, int]:
    return max(16, int(round(width * scale))), max(16, int(round(height * scale)))


def scaled_camera(camera: Camera, width: int, height: int) -> Camera:
    """``camera`` for its images resized to ``width`` x ``height``: focal lengths and principal
    point scale with each axis (COLMAP's convention, pixel centres at +0.5, scales exactly)."""
    sx, sy = width / camera.width, height / camera.height
    n = _PIXEL_PARAMS.get(camera.model)
    if n is None:
        raise SweepError(f"camera model {camera.model}: no rule to scale its parameters")
    params = list(camera.params)
    if n == 3:      # f, cx, cy
        if not math.isclose(sx, sy, rel_tol=1e-3):
            raise SweepError(f"camera model {camera.model} has one focal length; the resize "
                             f"{camera.width}x{camera.height} -> {width}x{height} is not uniform")
        params[:3] = [params[0] * sx, params[1] * sx, params[2] * sy]
    else:           # fx, fy, cx, cy
        params[:4] = [params[0] * sx, params[1] * sy, params[2] * sx, params[3] * sy]
    return Camera(camera.model, width, height, tuple(params))


def _changes_nothing(degradation: str, level) -> bool:
    return ((degradation in ("blur", "noise") and level <= 0)
            or (degradation == "resolution" and level >= 1))


def degrade_queries(dataset: Dataset, name: str, degradation: str, level, images_dir,
                    seed: int) -> Dataset:
    """The dataset with every query degraded (files under ``images_dir``, named as the
    queries); a level that changes nothing keeps the base's files."""
    if _changes_nothing(degradation, level):
        return Dataset(name, dict(dataset.cameras), list(dataset.images), list(dataset.subsets),
                       dataset.source)
    cameras = dict(dataset.cameras)
    images = []
    suffix = ".jpg" if degradation == "jpeg" else ".png"
    for im in dataset.images:
        if im.role != "query":
            images.append(im)
            continue
        pixels = cv2.imread(im.path, cv2.IMREAD_COLOR)
        if pixels is None:
            raise SweepError(f"{name}: cannot read query image {im.path}")
        camera_id = im.camera
        if degradation == "jpeg":
            # The file is the encoding at the level's quality itself (what degrade() decodes).
            ok, buffer = cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, int(level)])
        else:
            rng = noise_rng(seed, im.name) if degradation == "noise" else None
            out = degrade(pixels, degradation, level, rng)
            if degradation == "resolution":
                camera_id = f"{im.camera}@{out.shape[1]}x{out.shape[0]}"
                if camera_id not in cameras:
                    cameras[camera_id] = scaled_camera(dataset.cameras[im.camera],
                                                       out.shape[1], out.shape[0])
            ok, buffer = cv2.imencode(".png", out)
        path = Path(images_dir) / (im.name + suffix)
        if not ok:
            raise SweepError(f"{name}: encoding {path} failed")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(buffer.tobytes())
        images.append(replace(im, path=str(path), camera=camera_id))
    return Dataset(name, cameras, images, list(dataset.subsets), dataset.source)


def relight_queries(dataset: Dataset, name: str, entry: Mapping, darkness: float,
                    images_dir) -> Dataset:
    """The dataset with every query rendered again at ``darkness`` (a synthetic base; its
    scene parameters are the level entry's, copied from the base's)."""
    from ..synthetic.illumination import render_queries_at

    written = render_queries_at(entry["scene"], images_dir, darkness, seed=entry["seed"],
                                n_mapping=entry["n_mapping"], n_query=entry["n_query"],
                                width=entry["width"], height=entry["height"],
                                layout=entry.get("layout"))
    missing = [q.name for q in dataset.queries if q.name not in written]
    if missing:
        raise SweepError(f"{name}: the scene rendered again has no query {missing[0]!r}; the "
                         "base's scene parameters and its generated files disagree")
    images = [replace(im, path=written[im.name]) if im.role == "query" else im
              for im in dataset.images]
    return Dataset(name, dict(dataset.cameras), images, list(dataset.subsets), dataset.source)


def derive_level(base: Dataset, name: str, entry: Mapping, images_dir, seed: int
                 ) -> tuple[Dataset, dict]:
    """(the level's dataset, a summary for its log and stats file) from its base's dataset
    and its expanded entry (locbench.sweeps.levels.level_entries)."""
    sweep, level = entry["sweep"], entry["level"]
    summary = {"dataset": name, "base": base.name, "sweep": sweep, "level": level,
               "n_database_base": len(base.mapping), "n_query": len(base.queries)}
    if sweep == "viewpoint_gap":
        withheld = gap_withheld(base, float(level), entry.get("angle_deg"))
        derived = with_database(base, ~withheld, name)
    elif sweep == "density":
        derived = with_database(base, density_kept(len(base.mapping), int(level)), name)
    elif sweep == "quality":
        derived = degrade_queries(base, name, entry["degradation"], level, images_dir, seed)
        summary["degradation"] = entry["degradation"]
    elif sweep == "illumination":
        if entry.get("base_format") != "synthetic":
            raise SweepError(f"{name}: an illumination level needs a synthetic base")
        derived = relight_queries(base, name, entry, float(level), images_dir)
    else:
        raise SweepError(f"{name}: unknown sweep kind {sweep!r}")
    nearest = nearest_database_distances(derived)
    summary.update({"n_database": len(derived.mapping),
                    "n_withheld": len(base.mapping) - len(derived.mapping),
                    "nearest_database_m_median": float(np.median(nearest)) if len(nearest)
                    else math.nan,
                    "nearest_database_m_min": float(nearest.min()) if len(nearest) else math.nan})
    return derived, summary


def restricted_relevance(query_names, db_names, relevant, level: Dataset):
    """The base's relevance (queries x database, by name) restricted to ``level``'s database
    and ordered as its images: (query names, database names, relevance)."""
    query_index = {n: i for i, n in enumerate(query_names)}
    db_index = {n: i for i, n in enumerate(db_names)}
    queries = [q.name for q in level.queries]
    db = [d.name for d in level.mapping]
    missing = [n for n in queries if n not in query_index] + [n for n in db if n not in db_index]
    if missing:
        raise SweepError(f"{level.name}: image {missing[0]!r} is not in its base's relevance")
    rows = np.array([query_index[n] for n in queries], dtype=np.int64)
    cols = np.array([db_index[n] for n in db], dtype=np.int64)
    return queries, db, np.asarray(relevant)[np.ix_(rows, cols)]


__all__ = ["SweepError", "degrade", "degrade_queries", "density_kept", "derive_level",
           "gap_withheld", "nearest_database_distances", "noise_rng", "relight_queries",
           "restricted_relevance", "scaled_camera", "scaled_size", "viewing_directions",
           "with_database"]
