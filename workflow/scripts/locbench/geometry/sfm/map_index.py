"""What localization needs from a model: per image, keypoint -> 3D point, and the points."""
from __future__ import annotations

import os

import numpy as np
import pycolmap

from .model_io import observation_arrays


class MapIndex:
    """What localization needs from a model: per image, keypoint index -> 3D point id (-1 when
    the keypoint has no point), and the points' coordinates. Built once per model (a Python
    pass over the observations, about 1 us each)."""

    def __init__(self, point_of_keypoint: dict[str, np.ndarray], point_ids: np.ndarray,
                 xyz: np.ndarray):
        self.point_of_keypoint = point_of_keypoint
        self.point_ids = np.asarray(point_ids, np.int64)
        self.xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
        self._row = {int(p): i for i, p in enumerate(self.point_ids)}

    @classmethod
    def from_reconstruction(cls, reconstruction: pycolmap.Reconstruction,
                            kept: dict | None = None) -> "MapIndex":
        """``kept``: name -> KeptKeypoints of a compact triangulation (point2D j of an image is
        its keypoint ``ids[j]``), so that the index is keyed by feature keypoints either way."""
        point_ids, image_ids, point2D_idxs = observation_arrays(reconstruction)
        order = np.argsort(image_ids, kind="stable")  # one pass, not one scan per image
        image_ids, point_ids, point2D_idxs = image_ids[order], point_ids[order], point2D_idxs[order]
        starts = np.searchsorted(image_ids, list(reconstruction.images.keys()), side="left")
        ends = np.searchsorted(image_ids, list(reconstruction.images.keys()), side="right")
        per_image = {}
        for (image_id, image), start, end in zip(reconstruction.images.items(), starts, ends):
            if not image.has_pose:
                continue
            if kept is None:
                lookup = np.full(image.num_points2D(), -1, dtype=np.int64)
                lookup[point2D_idxs[start:end]] = point_ids[start:end]
            else:
                lookup = np.full(kept[image.name].num_features, -1, dtype=np.int64)
                lookup[kept[image.name].ids[point2D_idxs[start:end]]] = point_ids[start:end]
            per_image[image.name] = lookup
        ids = np.fromiter(reconstruction.points3D.keys(), dtype=np.int64,
                          count=reconstruction.num_points3D())
        xyz = (np.array([reconstruction.points3D[int(i)].xyz for i in ids]) if len(ids)
               else np.zeros((0, 3)))
        return cls(per_image, ids, xyz)

    # The index beside the map's model (index.npz, written with it): a Task 2b job reads it in
    # milliseconds, where rebuilding it from the model is a Python pass over every observation
    # (0.1 s on the default's maps, seconds on Aachen's) paid by each of the map's jobs.
    _ARRAYS = ("names", "offsets", "point_of_keypoint", "point_ids", "xyz")

    def write(self, path: str | os.PathLike) -> None:
        from ...infra.io_utils import atomic_path

        names = sorted(self.point_of_keypoint)
        lookups = [np.asarray(self.point_of_keypoint[n], np.int64) for n in names]
        offsets = np.cumsum([0] + [len(lookup) for lookup in lookups], dtype=np.int64)
        with atomic_path(path) as tmp, open(tmp, "wb") as out:
            np.savez(out, names=np.array(names, dtype=str), offsets=offsets,
                     point_of_keypoint=(np.concatenate(lookups) if lookups
                                        else np.zeros(0, np.int64)),
                     point_ids=self.point_ids, xyz=self.xyz)

    @classmethod
    def read(cls, path: str | os.PathLike) -> "MapIndex":
        try:
            with np.load(path, allow_pickle=False) as archive:
                missing = [a for a in cls._ARRAYS if a not in archive.files]
                if missing:
                    raise ValueError(f"missing array(s) {missing}")
                names, offsets, lookup, point_ids, xyz = (archive[a] for a in cls._ARRAYS)
        except (OSError, ValueError) as error:
            raise ValueError(f"{path}: not a map index (index.npz of build_global_map): "
                             f"{error}") from error
        if len(offsets) != len(names) + 1 or offsets[-1] != len(lookup) \
                or len(point_ids) != len(xyz):
            raise ValueError(f"{path}: inconsistent map index ({len(names)} images, "
                             f"{len(offsets)} offsets, {len(point_ids)} ids, {len(xyz)} points)")
        per_image = {str(n): lookup[offsets[i]:offsets[i + 1]] for i, n in enumerate(names)}
        return cls(per_image, point_ids, xyz)

    def __contains__(self, name: str) -> bool:
        return name in self.point_of_keypoint

    @property
    def num_points(self) -> int:
        return len(self.point_ids)

    def points_of(self, name: str, keypoint_indices: np.ndarray) -> np.ndarray:
        """3D point ids (-1: none) of keypoints of a model image."""
        lookup = self.point_of_keypoint[name]
        keypoint_indices = np.asarray(keypoint_indices, dtype=np.int64)
        if len(keypoint_indices) and (keypoint_indices.min() < 0
                                      or keypoint_indices.max() >= len(lookup)):
            raise ValueError(f"keypoint index {int(keypoint_indices.max())} of image {name!r} is "
                             f"out of range: the model has {len(lookup)} keypoints for it "
                             "(features and model do not belong together)")
        return lookup[keypoint_indices]

    def observed_points(self, name: str) -> np.ndarray:
        lookup = self.point_of_keypoint[name]
        return lookup[lookup >= 0]

    def coordinates(self, point_ids: np.ndarray) -> np.ndarray:
        return self.xyz[[self._row[int(p)] for p in point_ids]].reshape(-1, 3)
