"""The canonical dataset representation that every stage after the import reads.

One JSON file per dataset, ``results/{dataset}/dataset.json``::

    {
      "format_version": 1,
      "name": "strecha",
      "source": "/abs/path/of/the/input",          # informative
      "cameras": {"<camera_id>": {"model": "PINHOLE", "width": 768, "height": 512,
                                   "params": [fx, fy, cx, cy]}},
      "subsets": ["all"],                          # query subsets, in config order
      "images": [
        {"name": "fountain-P11/0000.jpg",          # unique in the dataset
         "role": "mapping" | "query",
         "path": "/abs/path/to/image.jpg",
         "camera": "<camera_id>",
         "pose": [qw, qx, qy, qz, tx, ty, tz] | null,   # world-to-camera; null if unknown
         "subsets": ["day"]}                        # query subsets this image belongs to
      ]
    }

Mapping images always have a pose (they are the database with known poses); a query's pose is
its ground truth and may be null (Aachen, RobotCar publish none). Image order is the order of
the input files; mapping images come first. Every later array indexed by "database image" or
"query" follows the order of ``Dataset.mapping`` and ``Dataset.queries``.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry.rigid import UNIT_QUATERNION_TOLERANCE, camera_center, quaternion_to_rotation
from ..infra.io_utils import atomic_write_text

FORMAT_VERSION = 1

# Number of intrinsic parameters per COLMAP camera model (the names kapture also uses).
CAMERA_MODEL_PARAMS = {
    "SIMPLE_PINHOLE": 3,
    "PINHOLE": 4,
    "SIMPLE_RADIAL": 4,
    "RADIAL": 5,
    "OPENCV": 8,
    "OPENCV_FISHEYE": 8,
    "FULL_OPENCV": 12,
    "FOV": 5,
    "SIMPLE_RADIAL_FISHEYE": 4,
    "RADIAL_FISHEYE": 5,
    "THIN_PRISM_FISHEYE": 12,
}


class DatasetError(ValueError):
    """Bad dataset input: the message names the file (and line or image) and what is wrong."""


@dataclass(frozen=True)
class Camera:
    model: str
    width: int
    height: int
    params: tuple[float, ...]

    def calibration_matrix(self) -> np.ndarray:
        """Pinhole part K of the camera (distortion ignored)."""
        p = self.params
        if self.model in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL", "SIMPLE_RADIAL_FISHEYE",
                          "RADIAL_FISHEYE", "FOV"):
            fx = fy = p[0]
            cx, cy = p[1], p[2]
        else:
            fx, fy, cx, cy = p[:4]
        return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])

    def to_json(self) -> dict:
        return {"model": self.model, "width": self.width, "height": self.height,
                "params": list(self.params)}


@dataclass
class Image:
    name: str
    role: str
    path: str
    camera: str
    pose: tuple[float, ...] | None
    subsets: tuple[str, ...] = ()

    @property
    def qvec(self) -> np.ndarray:
        return np.asarray(self.pose[:4], dtype=np.float64)

    @property
    def tvec(self) -> np.ndarray:
        return np.asarray(self.pose[4:], dtype=np.float64)

    @property
    def rotation(self) -> np.ndarray:
        return quaternion_to_rotation(self.qvec)

    @property
    def center(self) -> np.ndarray:
        return camera_center(self.qvec, self.tvec)

    def to_json(self) -> dict:
        return {"name": self.name, "role": self.role, "path": self.path, "camera": self.camera,
                "pose": None if self.pose is None else [float(v) for v in self.pose],
                "subsets": list(self.subsets)}


@dataclass
class Dataset:
    name: str
    cameras: dict[str, Camera]
    images: list[Image]
    subsets: list[str] = field(default_factory=lambda: ["all"])
    source: str = ""

    def __post_init__(self):
        self.validate()

    # -- views ------------------------------------------------------------------------------
    @property
    def mapping(self) -> list[Image]:
        return [im for im in self.images if im.role == "mapping"]

    @property
    def queries(self) -> list[Image]:
        return [im for im in self.images if im.role == "query"]

    def queries_in(self, subset: str) -> list[Image]:
        if subset not in self.subsets:
            raise KeyError(f"dataset {self.name!r} has no query subset {subset!r} "
                           f"(it has {', '.join(self.subsets)})")
        return [im for im in self.queries if subset in im.subsets]

    @property
    def has_query_poses(self) -> bool:
        queries = self.queries
        return bool(queries) and all(q.pose is not None for q in queries)

    def image(self, name: str) -> Image:
        if not hasattr(self, "_by_name"):
            self._by_name = {im.name: im for im in self.images}
        return self._by_name[name]

    def camera_of(self, image: Image) -> Camera:
        return self.cameras[image.camera]

    def centers(self, images: list[Image]) -> np.ndarray:
        return np.array([im.center for im in images]).reshape(-1, 3)

    # -- checks -----------------------------------------------------------------------------
    def validate(self) -> None:
        where = f"dataset {self.name!r}"
        seen: set[str] = set()
        for im in self.images:
            if im.name in seen:
                raise DatasetError(f"{where}: duplicate image name {im.name!r}; image names must "
                                   "be unique across mapping and query")
            seen.add(im.name)
            if im.role not in ("mapping", "query"):
                raise DatasetError(f"{where}: image {im.name!r} has role {im.role!r}, "
                                   "expected 'mapping' or 'query'")
            if im.camera not in self.cameras:
                raise DatasetError(f"{where}: image {im.name!r} names unknown camera {im.camera!r}")
            if im.role == "mapping" and im.pose is None:
                raise DatasetError(f"{where}: mapping image {im.name!r} has no pose; every "
                                   "database image needs one")
            if im.pose is not None:
                check_pose(im.pose, f"{where}, image {im.name!r}")
            unknown = set(im.subsets) - set(self.subsets)
            if unknown:
                raise DatasetError(f"{where}: image {im.name!r} is in undeclared subset(s) "
                                   f"{sorted(unknown)}")
        for cam_id, cam in self.cameras.items():
            check_camera(cam, f"{where}, camera {cam_id!r}")
        if not self.mapping:
            raise DatasetError(f"{where}: the mapping set is empty; a benchmark needs database "
                               "images with known poses")

    # -- I/O --------------------------------------------------------------------------------
    def to_json(self) -> dict:
        return {"format_version": FORMAT_VERSION, "name": self.name, "source": self.source,
                "cameras": {k: c.to_json() for k, c in self.cameras.items()},
                "subsets": list(self.subsets),
                "images": [im.to_json() for im in self.images]}

    def write(self, path: str | os.PathLike) -> None:
        atomic_write_text(path, json.dumps(self.to_json(), indent=1))

    @classmethod
    def read(cls, path: str | os.PathLike) -> "Dataset":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise DatasetError(f"{path}: cannot read the canonical dataset file: {error}") from error
        if data.get("format_version") != FORMAT_VERSION:
            raise DatasetError(f"{path}: format_version {data.get('format_version')!r} is not "
                               f"{FORMAT_VERSION}; re-run the import rule")
        cameras = {k: Camera(c["model"], int(c["width"]), int(c["height"]), tuple(c["params"]))
                   for k, c in data["cameras"].items()}
        images = [Image(im["name"], im["role"], im["path"], im["camera"],
                        None if im["pose"] is None else tuple(im["pose"]), tuple(im["subsets"]))
                  for im in data["images"]]
        return cls(data["name"], cameras, images, list(data["subsets"]), data.get("source", ""))


def check_pose(pose, where: str) -> None:
    values = np.asarray(pose, dtype=np.float64)
    if values.shape != (7,):
        raise DatasetError(f"{where}: a pose needs 7 values (qw qx qy qz tx ty tz), got {len(values)}")
    if not np.all(np.isfinite(values)):
        raise DatasetError(f"{where}: the pose has non-finite values {values.tolist()}")
    norm = np.linalg.norm(values[:4])
    if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
        raise DatasetError(f"{where}: the quaternion {values[:4].tolist()} has norm {norm:.6f}, "
                           "not 1; poses must be unit quaternions (qw qx qy qz)")


def check_camera(cam: Camera, where: str) -> None:
    if cam.model not in CAMERA_MODEL_PARAMS:
        raise DatasetError(f"{where}: unknown camera model {cam.model!r}; supported: "
                           f"{', '.join(CAMERA_MODEL_PARAMS)}")
    expected = CAMERA_MODEL_PARAMS[cam.model]
    if len(cam.params) != expected:
        raise DatasetError(f"{where}: model {cam.model} takes {expected} parameters, got "
                           f"{len(cam.params)}")
    if cam.width <= 0 or cam.height <= 0:
        raise DatasetError(f"{where}: image size {cam.width}x{cam.height} is not positive")
    if not all(np.isfinite(cam.params)):
        raise DatasetError(f"{where}: non-finite intrinsics {list(cam.params)}")
