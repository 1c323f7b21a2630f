"""COLMAP models as benchmark input (read with pycolmap), and the canonical dataset from them."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .dataset import Camera, Dataset, DatasetError, Image
from .kapture import read_image_list


def _pose_of(image) -> tuple[float, ...]:
    rigid = image.cam_from_world()
    x, y, z, w = np.asarray(rigid.rotation.quat, dtype=np.float64)  # pycolmap: xyzw
    return (w, x, y, z, *np.asarray(rigid.translation, dtype=np.float64).tolist())


def read_colmap_dataset(name: str, model_dir: str | os.PathLike, images_dir: str | os.PathLike,
                        queries_file: str | os.PathLike, subsets: dict[str, str] | None = None,
                        check_files: bool = True) -> Dataset:
    """Images of a COLMAP model; those listed in ``queries_file`` are the queries.

    A query's model pose is its ground truth. ``subsets`` maps a subset name to a list file.
    """
    import pycolmap

    model_dir, images_dir = Path(model_dir), Path(images_dir)
    if not model_dir.is_dir():
        raise DatasetError(f"{model_dir}: COLMAP model folder not found")
    try:
        reconstruction = pycolmap.Reconstruction(str(model_dir))
    except Exception as error:  # pycolmap raises plain RuntimeError/ValueError
        raise DatasetError(f"{model_dir}: not a readable COLMAP model: {error}") from error
    query_names = {}
    for image_name, number in read_image_list(Path(queries_file)):
        query_names[image_name] = number
    by_name = {im.name: im for im in reconstruction.images.values()}
    for image_name, number in query_names.items():
        if image_name not in by_name:
            raise DatasetError(f"{queries_file}, line {number}: query {image_name!r} is not an "
                               f"image of the model {model_dir}")
    cameras = {}
    for camera_id, cam in reconstruction.cameras.items():
        cameras[str(camera_id)] = Camera(cam.model.name, int(cam.width), int(cam.height),
                                         tuple(float(v) for v in cam.params))
    membership: dict[str, list[str]] = {n: [] for n in query_names}
    subset_names = list(subsets) if subsets else ["all"]
    for subset, list_file in (subsets or {}).items():
        for image_name, number in read_image_list(Path(list_file)):
            if image_name not in query_names:
                raise DatasetError(f"{list_file}, line {number}: subset {subset!r} names "
                                   f"{image_name!r}, which is not a query listed in {queries_file}")
            membership[image_name].append(subset)
    images = []
    ordered = sorted(by_name.values(), key=lambda im: (im.name in query_names, im.image_id))
    for im in ordered:
        role = "query" if im.name in query_names else "mapping"
        pose = _pose_of(im) if im.has_pose else None
        path = images_dir / im.name
        if check_files and not path.is_file():
            raise DatasetError(f"{path}: image file of {role} image {im.name!r} is missing")
        subsets_of = tuple(membership[im.name]) if subsets else (("all",) if role == "query" else ())
        images.append(Image(im.name, role, str(path.resolve()), str(im.camera_id), pose,
                            subsets_of if role == "query" else ()))
    return Dataset(name, cameras, images, subset_names, str(model_dir.resolve()))
