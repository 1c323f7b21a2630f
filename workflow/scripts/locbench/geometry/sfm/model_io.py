"""COLMAP models: reading and writing them whole, their statistics, and which points each image
observes."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pycolmap

from ...infra.aggregate import exact_mean
from ...infra.io_utils import replace_directory


def observation_arrays(reconstruction: pycolmap.Reconstruction):
    """Flat arrays (point3D id, image id, point2D idx) of every observation."""
    point_ids, image_ids, point2D_idxs = [], [], []
    for point_id, point in reconstruction.points3D.items():
        for element in point.track.elements:
            point_ids.append(point_id)
            image_ids.append(element.image_id)
            point2D_idxs.append(element.point2D_idx)
    return (np.asarray(point_ids, np.int64), np.asarray(image_ids, np.int64),
            np.asarray(point2D_idxs, np.int64))


def reprojection_errors(reconstruction: pycolmap.Reconstruction) -> np.ndarray:
    """Reprojection error (px) of every observation, image by image."""
    errors = []
    points3D = reconstruction.points3D
    for image in reconstruction.images.values():
        if not image.has_pose:
            continue
        observations = image.get_observation_points2D()
        if len(observations) == 0:
            continue
        xy = np.array([p.xy for p in observations])
        xyz = np.array([points3D[p.point3D_id].xyz for p in observations])
        P = image.cam_from_world().matrix()
        in_camera = xyz @ P[:, :3].T + P[:, 3]
        projected = image.camera.img_from_cam(in_camera, check_cheirality=False)
        errors.append(np.linalg.norm(projected - xy, axis=1))
    return np.concatenate(errors) if errors else np.zeros(0)


def model_statistics(reconstruction: pycolmap.Reconstruction) -> dict:
    """Size and quality of a model (JSON-serialisable)."""
    point_ids, image_ids, _ = observation_arrays(reconstruction)
    track_lengths = (np.bincount(np.unique(point_ids, return_inverse=True)[1])
                     if len(point_ids) else np.zeros(0))
    errors = reprojection_errors(reconstruction)

    def stat(fn, values):
        return float(fn(values)) if len(values) else float("nan")

    # The observations come in the order pycolmap stores images and points, which a write and
    # read can change: means are taken in a way that order cannot change (aggregate).

    return {
        "num_points": int(reconstruction.num_points3D()),
        "num_images": int(reconstruction.num_images()),
        "num_images_registered": int(reconstruction.num_reg_images()),
        "num_images_with_points": int(len(np.unique(image_ids))),
        "num_observations": int(len(point_ids)),
        "mean_track_length": exact_mean(track_lengths),
        "median_track_length": stat(np.median, track_lengths),
        "mean_reprojection_error_px": exact_mean(errors),
        "median_reprojection_error_px": stat(np.median, errors),
    }


def point_observations(reconstruction: pycolmap.Reconstruction) -> dict[str, set[int]]:
    """Image name -> ids of the 3D points it observes (every image, possibly empty)."""
    point_ids, image_ids, _ = observation_arrays(reconstruction)
    observed = {image.name: set() for image in reconstruction.images.values()}
    names = {image_id: image.name for image_id, image in reconstruction.images.items()}
    order = np.argsort(image_ids, kind="stable")
    image_ids, point_ids = image_ids[order], point_ids[order]
    bounds = np.flatnonzero(np.diff(image_ids)) + 1
    for ids, points in zip(np.split(image_ids, bounds), np.split(point_ids, bounds)):
        if len(ids):
            observed[names[int(ids[0])]] = set(points.tolist())
    return observed


def write_model(reconstruction: pycolmap.Reconstruction, folder: str | os.PathLike,
                text: bool = False) -> None:
    """Write a COLMAP model (binary, or text) so that ``folder`` appears complete or not at all."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".part", dir=folder.parent))
    try:
        if text:
            reconstruction.write_text(str(tmp))
        else:
            reconstruction.write(str(tmp))
        replace_directory(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def read_model(folder: str | os.PathLike) -> pycolmap.Reconstruction:
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: COLMAP model folder not found")
    for ext in ("bin", "txt"):
        if all((folder / f"{part}.{ext}").is_file() for part in ("cameras", "images", "points3D")):
            break
    else:
        raise ValueError(f"{folder}: not a COLMAP model (needs cameras, images and points3D as "
                         ".bin or .txt)")
    try:
        return pycolmap.Reconstruction(str(folder))
    except Exception as error:  # pycolmap raises plain RuntimeError / ValueError
        raise ValueError(f"{folder}: cannot read the COLMAP model: {error}") from error
