"""Images with known poses as both triangulators take them, pose conversions to and from
pycolmap, and the checks of verified matches that both triangulators make."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pycolmap

from ...formats.dataset import Camera, Dataset, Image, check_camera, check_pose
from ...formats.features_io import canonical_unique_pairs


class TriangulationError(RuntimeError):
    """Triangulation produced no usable model although it should have."""


@dataclass(frozen=True)
class PosedImage:
    """A database image as the triangulation needs it."""
    name: str
    camera: Camera
    qvec: np.ndarray  # (w, x, y, z), world-to-camera
    tvec: np.ndarray


def posed_images(images, cameras: Mapping[str, Camera] | None = None,
                 names: Sequence[str] | None = None) -> list[PosedImage]:
    """Normalise the accepted ways of giving images with known poses.

    images: a Dataset (its cameras are used when ``cameras`` is None), a sequence of
    ``dataset.Image`` (``cameras`` maps their camera ids), a sequence of PosedImage, or a
    mapping name -> (Camera, pose (qw qx qy qz tx ty tz)). ``names`` selects and orders the
    images (default: all, in the given order).
    """
    table: dict[str, PosedImage] = {}
    if isinstance(images, Dataset):
        cameras = images.cameras if cameras is None else cameras
        images = images.images
    if isinstance(images, Mapping):
        for name, (camera, pose) in images.items():
            table[name] = _posed(name, camera, pose)
    else:
        for im in images:
            if isinstance(im, PosedImage):
                table[im.name] = im
                continue
            if not isinstance(im, Image):
                raise TypeError(f"posed_images: expected dataset.Image or PosedImage, got "
                                f"{type(im).__name__}")
            if cameras is None or im.camera not in cameras:
                raise ValueError(f"image {im.name!r}: its camera {im.camera!r} is not among the "
                                 "cameras given")
            if im.pose is None:
                if names is not None and im.name in names:
                    raise ValueError(f"image {im.name!r} has no pose; triangulation with known "
                                     "poses needs one for every image")
                continue
            table[im.name] = _posed(im.name, cameras[im.camera], im.pose)
    if names is None:
        return list(table.values())
    missing = [n for n in names if n not in table]
    if missing:
        raise ValueError(f"no image with a known pose named {missing[:5]}"
                         f"{' ...' if len(missing) > 5 else ''}")
    return [table[n] for n in names]


def _posed(name: str, camera: Camera, pose) -> PosedImage:
    check_pose(pose, f"image {name!r}")
    check_camera(camera, f"camera of image {name!r}")
    pose = np.asarray(pose, dtype=np.float64)
    return PosedImage(name, camera, pose[:4] / np.linalg.norm(pose[:4]), pose[4:])


def pycolmap_camera(camera: Camera, camera_id: int = 1) -> pycolmap.Camera:
    """A new pycolmap camera (never shared, so nothing pycolmap refines leaks out)."""
    return pycolmap.Camera(model=camera.model, width=int(camera.width), height=int(camera.height),
                           params=[float(p) for p in camera.params], camera_id=int(camera_id))


def rigid_from_pose(qvec, tvec) -> pycolmap.Rigid3d:
    w, x, y, z = (float(v) for v in qvec)
    return pycolmap.Rigid3d(pycolmap.Rotation3d(np.array([x, y, z, w])),
                            np.asarray(tvec, dtype=np.float64))


def pose_from_rigid(rigid: pycolmap.Rigid3d) -> tuple[np.ndarray, np.ndarray]:
    """(qvec (w, x, y, z) with w >= 0, tvec) of a pycolmap pose (its API is xyzw)."""
    x, y, z, w = np.asarray(rigid.rotation.quat, dtype=np.float64)
    q = np.array([w, x, y, z])
    q /= np.linalg.norm(q)
    return (q if q[0] >= 0 else -q), np.asarray(rigid.translation, dtype=np.float64).copy()


def image_keypoints(features, name: str) -> np.ndarray:
    """Keypoints of one image, (N, 2) float64.

    From a LocalFeatureReader, read straight from its HDF5 file: its item cache keeps the
    descriptors too, which for a global map of thousands of images would not fit in memory.
    """
    h5 = getattr(features, "h5", None)
    if h5 is not None and name in h5 and "keypoints" in h5[name]:
        keypoints = h5[name]["keypoints"][()]
    else:
        keypoints = features[name].keypoints
    keypoints = np.asarray(keypoints, dtype=np.float64)
    if keypoints.ndim != 2 or keypoints.shape[1] < 2:
        raise ValueError(f"keypoints of image {name!r} have shape {keypoints.shape}, expected "
                         "(N, 2)")
    return keypoints[:, :2]


def checked_inliers(matches, name0: str, name1: str, n0: int, n1: int) -> np.ndarray:
    """Verified (M, 2) int64 matches of a pair, checked against both images' keypoint counts."""
    m = np.asarray(matches.get(name0, name1, inliers_only=True), np.int64).reshape(-1, 2)
    for column, name, n in ((0, name0, n0), (1, name1, n1)):
        if len(m) and (m[:, column].min() < 0 or m[:, column].max() >= n):
            raise ValueError(f"matches of pair ({name0!r}, {name1!r}) index keypoint "
                             f"{int(m[:, column].max())} of {name!r}, which has {n} keypoints: "
                             "features and matches files do not belong together")
    return m


def verified_unique_pairs(matches, pairs, where: str) -> list[tuple[str, str]]:
    """The pairs in canonical order, each once, after checking that the matches are verified
    (both triangulators take only pose-verified matches)."""
    if not matches.verified:
        raise ValueError(f"{where}: the matches are not verified (no 'inlier' array); verify "
                         "them with the known poses first")
    try:
        return canonical_unique_pairs(pairs)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


_PINHOLE_MODELS = ("SIMPLE_PINHOLE", "PINHOLE")


def normalized_points(camera: Camera, xy: np.ndarray) -> np.ndarray:
    """Keypoints (pixels, COLMAP convention) -> normalised image coordinates (undistorted)."""
    if camera.model in _PINHOLE_MODELS:
        K = camera.calibration_matrix()
        return np.stack([(xy[:, 0] - K[0, 2]) / K[0, 0], (xy[:, 1] - K[1, 2]) / K[1, 1]], axis=1)
    return np.asarray(pycolmap_camera(camera).cam_from_img(np.ascontiguousarray(xy)),
                      dtype=np.float64).reshape(-1, 2)


def project_points(camera: Camera, in_camera: np.ndarray) -> np.ndarray:
    """Camera-frame points (z > 0) -> pixels."""
    if camera.model in _PINHOLE_MODELS:
        K = camera.calibration_matrix()
        z = in_camera[:, 2]
        return np.stack([K[0, 0] * in_camera[:, 0] / z + K[0, 2],
                         K[1, 1] * in_camera[:, 1] / z + K[1, 2]], axis=1)
    return np.asarray(pycolmap_camera(camera).img_from_cam(
        np.ascontiguousarray(in_camera), check_cheirality=False), dtype=np.float64).reshape(-1, 2)
