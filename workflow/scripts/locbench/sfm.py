"""Triangulation with known camera poses (COLMAP via pycolmap 4.2.1), and the map's bookkeeping.

One machinery serves both maps of the benchmark: the global map of Task 2b (database images,
pairs chosen by frustum overlap) and the per-query local models of Task 2a (the k retrieved
images, all k(k-1)/2 pairs). Both go through ``pycolmap.triangulate_points`` (COLMAP's
``point_triangulator``, as the paper used) followed by a bundle adjustment that refines only
the points. Measured on Strecha (SIFT, ~1900 keypoints, one core): a database round trip plus
triangulation costs ~0.05 s for k = 5 and ~0.11 s for k = 10 (10 and 45 pairs); the 35-image
global map takes ~0.9 s. Per query that made Task 2a several times slower than Task 2b, so the
local models default to ``triangulate_tracks_known_poses`` (end of this file): the same
problem solved in memory with numpy, 3-5x faster than this path.

The pycolmap 4.2.1 facts this relies on (DESIGN.md section 6):
- every image needs a rig and a frame: cameras are added with a trivial rig (rig id = camera
  id) and images with a trivial frame (frame id = image id) carrying the known pose;
- two-view geometries must be written with ``config=CALIBRATED``, otherwise
  ``triangulate_points`` ignores them silently; the point count is therefore checked;
- ``triangulate_points`` fixes the existing frames itself (its "fix_existing_frames") and
  modifies the reconstruction passed in.

Keypoint indices are kept: point2D index i of an image is keypoint i of the features file.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pycolmap

from .dataset import Camera, Dataset, Image, check_camera, check_pose
from .features_io import canonical_unique_pairs
from .io_utils import replace_directory
from .geometry import quaternion_to_rotation

# Documented defaults of ``triangulate_known_poses``; the workflow's config repeats them.
DEFAULT_TRIANGULATION_OPTIONS = {
    # COLMAP's defaults (IncrementalTriangulator / IncrementalMapper filters).
    "min_tri_angle_deg": 1.5,
    "max_reproj_error_px": 4.0,
    # COLMAP ignores tracks seen in only two images when it does incremental SfM, because
    # their poses are uncertain there. With known poses and pose-verified matches a two-view
    # point is as trustworthy as any; without them a local model of k = 2 images would be
    # empty by construction.
    "ignore_two_view_tracks": False,
    "bundle_adjustment": True,  # points only; poses and intrinsics stay fixed
    "ba_max_iterations": 50,
    "ba_loss": "soft_l1",  # trivial | soft_l1 | cauchy | huber
    "ba_loss_scale_px": 1.0,
    "seed": 0,
    "num_threads": 1,
    # An empty model from non-empty matches is a bug for the global map (e.g. two-view
    # geometries without a configuration); a local model may legitimately come out empty.
    "require_points": True,
    "keep_work_dir": False,
}

_LOSSES = {"trivial": "TRIVIAL", "soft_l1": "SOFT_L1", "cauchy": "CAUCHY", "huber": "HUBER"}


class TriangulationError(RuntimeError):
    """Triangulation produced no usable model although it should have."""


@dataclass(frozen=True)
class PosedImage:
    """A database image as the triangulation needs it."""
    name: str
    camera: Camera
    qvec: np.ndarray  # (w, x, y, z), world-to-camera
    tvec: np.ndarray


def merged_options(options: Mapping | None, defaults: Mapping, where: str) -> dict:
    """Defaults updated by ``options``; an unknown key is an error (it would be a silent typo)."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise ValueError(f"{where}: unknown option(s) {unknown}; known: {sorted(defaults)}")
    return {**defaults, **options}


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


@contextlib.contextmanager
def quiet_colmap(level: int = 2):
    """Raise glog's threshold while COLMAP runs (2 = errors only): its per-image INFO lines would
    flood the workflow's logs with thousands of local models, and point_triangulator warns once
    per image that it cannot read the image for colours even with extract_colors off."""
    previous = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = max(previous, level)
    try:
        yield
    finally:
        pycolmap.logging.minloglevel = previous


def _keypoints(features, name: str) -> np.ndarray:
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


def reconstruction_with_known_poses(images: Sequence[PosedImage], keypoints
                                    ) -> tuple[pycolmap.Reconstruction, dict[str, int]]:
    """A reconstruction with the images registered at their poses, keypoints as points2D.

    keypoints: name -> (N, 2) array (or anything with ``[name].keypoints``).
    """
    reconstruction = pycolmap.Reconstruction()
    camera_ids: dict[Camera, int] = {}
    image_ids: dict[str, int] = {}
    for image_id, im in enumerate(images, start=1):
        if im.name in image_ids:
            raise ValueError(f"image {im.name!r} is given twice")
        if im.camera not in camera_ids:
            camera_ids[im.camera] = len(camera_ids) + 1
            reconstruction.add_camera_with_trivial_rig(pycolmap_camera(im.camera,
                                                                       camera_ids[im.camera]))
        points = keypoints[im.name]
        points = np.asarray(getattr(points, "keypoints", points), dtype=np.float64).reshape(-1, 2)
        image = pycolmap.Image(name=im.name, keypoints=points,
                               camera_id=camera_ids[im.camera], image_id=image_id)
        reconstruction.add_image_with_trivial_frame(image, rigid_from_pose(im.qvec, im.tvec))
        image_ids[im.name] = image_id
    return reconstruction, image_ids


def _write_database(path: Path, reconstruction: pycolmap.Reconstruction, image_ids, keypoints,
                    matches, pairs) -> int:
    """COLMAP database with cameras, rigs, frames, images, keypoints and the verified matches
    as CALIBRATED two-view geometries; returns the number of matches written."""
    written = 0
    with pycolmap.Database.open(str(path)) as database, pycolmap.DatabaseTransaction(database):
        for camera in reconstruction.cameras.values():
            database.write_camera(camera, use_camera_id=True)
        for rig in reconstruction.rigs.values():
            database.write_rig(rig, use_rig_id=True)
        for frame in reconstruction.frames.values():
            database.write_frame(frame, use_frame_id=True)
        num_keypoints = {}
        for image in reconstruction.images.values():
            database.write_image(image, use_image_id=True)
            points = np.asarray(keypoints[image.name], dtype=np.float32).reshape(-1, 2)
            database.write_keypoints(image.image_id, points)
            num_keypoints[image.name] = len(points)
        for name0, name1 in pairs:
            m = _checked_inliers(matches, name0, name1, num_keypoints[name0],
                                 num_keypoints[name1])
            if len(m) == 0:
                continue
            geometry = pycolmap.TwoViewGeometry(
                inlier_matches=m.astype(np.uint32),
                config=pycolmap.TwoViewGeometryConfiguration.CALIBRATED)
            database.write_two_view_geometry(image_ids[name0], image_ids[name1], geometry)
            written += len(m)
    return written


def _pipeline_options(opts: dict) -> pycolmap.IncrementalPipelineOptions:
    options = pycolmap.IncrementalPipelineOptions()
    options.extract_colors = False  # would read every image from disk
    options.num_threads = int(opts["num_threads"])
    options.random_seed = int(opts["seed"])
    options.ba_refine_focal_length = False
    options.ba_refine_principal_point = False
    options.ba_refine_extra_params = False
    options.mapper.num_threads = int(opts["num_threads"])
    options.mapper.random_seed = int(opts["seed"])
    options.mapper.filter_max_reproj_error = float(opts["max_reproj_error_px"])
    options.mapper.filter_min_tri_angle = float(opts["min_tri_angle_deg"])
    options.triangulation.random_seed = int(opts["seed"])
    options.triangulation.min_angle = float(opts["min_tri_angle_deg"])
    options.triangulation.complete_max_reproj_error = float(opts["max_reproj_error_px"])
    options.triangulation.merge_max_reproj_error = float(opts["max_reproj_error_px"])
    options.triangulation.ignore_two_view_tracks = bool(opts["ignore_two_view_tracks"])
    return options


def refine_points(reconstruction: pycolmap.Reconstruction, max_iterations: int = 50,
                  loss: str = "soft_l1", loss_scale: float = 1.0, num_threads: int = 1) -> dict:
    """Bundle adjustment of the 3D points only: every pose and every intrinsic is constant.

    Returns a short summary (initial and final cost, termination). Uses the adjuster directly
    (not ``pycolmap.bundle_adjustment``, which logs a heading whatever glog's level).
    """
    if loss not in _LOSSES:
        raise ValueError(f"bundle adjustment: unknown loss {loss!r}; known: {sorted(_LOSSES)}")
    options = pycolmap.BundleAdjustmentOptions()
    options.refine_rig_from_world = False
    options.refine_sensor_from_rig = False
    options.refine_focal_length = False
    options.refine_principal_point = False
    options.refine_extra_params = False
    options.refine_points3D = True
    options.print_summary = False
    options.ceres.loss_function_type = getattr(pycolmap.LossFunctionType, _LOSSES[loss])
    options.ceres.loss_function_scale = float(loss_scale)
    solver = options.ceres.solver_options
    solver.max_num_iterations = int(max_iterations)
    solver.num_threads = int(num_threads)
    # COLMAP sets both tolerances to 0 (iterate to the cap); with the poses fixed the problem
    # decouples into tiny per-point problems, and Ceres' usual tolerances stop it in a few steps.
    solver.function_tolerance = 1e-6
    solver.parameter_tolerance = 1e-8
    config = pycolmap.BundleAdjustmentConfig()
    for image_id in reconstruction.reg_image_ids():
        config.add_image(image_id)
    for frame_id in reconstruction.reg_frame_ids():
        config.set_constant_rig_from_world_pose(frame_id)
    for camera_id in reconstruction.cameras:
        config.set_constant_cam_intrinsics(camera_id)
    summary = pycolmap.create_default_bundle_adjuster(options, config, reconstruction).solve()
    ceres_summary = summary.ceres_summary
    return {"initial_cost": float(ceres_summary.initial_cost),
            "final_cost": float(ceres_summary.final_cost),
            "termination": str(summary.termination_type).split(".")[-1],
            "usable": bool(summary.is_solution_usable())}


def _checked_inliers(matches, name0: str, name1: str, n0: int, n1: int) -> np.ndarray:
    """Verified (M, 2) int64 matches of a pair, checked against both images' keypoint counts."""
    m = np.asarray(matches.get(name0, name1, inliers_only=True), np.int64).reshape(-1, 2)
    for column, name, n in ((0, name0, n0), (1, name1, n1)):
        if len(m) and (m[:, column].min() < 0 or m[:, column].max() >= n):
            raise ValueError(f"matches of pair ({name0!r}, {name1!r}) index keypoint "
                             f"{int(m[:, column].max())} of {name!r}, which has {n} keypoints: "
                             "features and matches files do not belong together")
    return m


def _verified_unique_pairs(matches, pairs, where: str) -> list[tuple[str, str]]:
    """The pairs in canonical order, each once, after checking that the matches are verified
    (both triangulators take only pose-verified matches)."""
    if matches.inlier is None:
        raise ValueError(f"{where}: the matches are not verified (no 'inlier' array); verify "
                         "them with the known poses first")
    try:
        return canonical_unique_pairs(pairs)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def triangulate_known_poses(images, cameras, features, matches, pairs, work_dir=None,
                            options: Mapping | None = None) -> pycolmap.Reconstruction:
    """Triangulate a model from verified matches with every camera pose and intrinsic fixed.

    images: a Dataset (the images named in ``pairs``, in dataset order), or a sequence of
        dataset.Image / PosedImage, or a mapping name -> (Camera, pose) (exactly those images);
    cameras: camera id -> Camera for dataset.Image lists (None otherwise);
    features: LocalFeatureReader (or any mapping name -> LocalFeatures);
    matches: PairMatches with verification (``inlier``): only inliers are used;
    pairs: the (name0, name1) pairs to use (either order; duplicates ignored);
    work_dir: where the temporary COLMAP database goes (default: the system's temp folder);
    options: see DEFAULT_TRIANGULATION_OPTIONS.

    Returns the reconstruction: all images registered at their given poses, points
    triangulated (COLMAP point_triangulator), refined with poses fixed, and filtered by
    reprojection error and triangulation angle. Raises TriangulationError if the matches were
    not empty but no point survived (unless ``require_points`` is False).
    """
    opts = merged_options(options, DEFAULT_TRIANGULATION_OPTIONS, "triangulate_known_poses")
    unique_pairs = _verified_unique_pairs(matches, pairs, "triangulate_known_poses")
    if isinstance(images, Dataset):
        in_pairs = {name for pair in unique_pairs for name in pair}
        names = [im.name for im in images.images if im.name in in_pairs]
        unknown = in_pairs - set(names)
        if unknown:
            raise ValueError(f"triangulate_known_poses: pairs name images not in dataset "
                             f"{images.name!r}: {sorted(unknown)[:5]}")
        posed = posed_images(images, cameras, names)
    else:
        posed = posed_images(images, cameras)
        known = {im.name for im in posed}
        for pair in unique_pairs:
            if pair[0] not in known or pair[1] not in known:
                raise ValueError(f"triangulate_known_poses: pair {pair} names an image that is "
                                 "not among the images given")
    if len(posed) < 2:
        raise ValueError(f"triangulate_known_poses: need at least two images, got {len(posed)}")
    keypoints = {}
    for im in posed:
        if im.name not in features:
            raise ValueError(f"triangulate_known_poses: no local features for image {im.name!r}")
        keypoints[im.name] = _keypoints(features, im.name)

    reconstruction, image_ids = reconstruction_with_known_poses(posed, keypoints)
    if work_dir is not None:
        Path(work_dir).mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="triangulation.", dir=work_dir))
    try:
        database_path = tmp / "database.db"
        num_matches = _write_database(database_path, reconstruction, image_ids, keypoints,
                                      matches, unique_pairs)
        if num_matches > 0:
            with quiet_colmap():
                pycolmap.triangulate_points(reconstruction, str(database_path), str(tmp),
                                            str(tmp / "model"), clear_points=True,
                                            options=_pipeline_options(opts),
                                            refine_intrinsics=False)
                if opts["bundle_adjustment"] and reconstruction.num_points3D() > 0:
                    refine_points(reconstruction, opts["ba_max_iterations"], opts["ba_loss"],
                                  opts["ba_loss_scale_px"], opts["num_threads"])
                    # The BA may move a point where its rays disagree: filter as COLMAP does.
                    pycolmap.ObservationManager(reconstruction).filter_all_points3D(
                        float(opts["max_reproj_error_px"]), float(opts["min_tri_angle_deg"]))
    finally:
        if not opts["keep_work_dir"]:
            shutil.rmtree(tmp, ignore_errors=True)
    if opts["require_points"] and num_matches > 0 and reconstruction.num_points3D() == 0:
        raise TriangulationError(
            f"triangulate_known_poses: {num_matches} verified matches over {len(unique_pairs)} "
            f"pairs of {len(posed)} images gave no 3D point (min angle "
            f"{opts['min_tri_angle_deg']} deg, max error {opts['max_reproj_error_px']} px); "
            "check that poses, intrinsics and keypoints share the COLMAP conventions")
    return reconstruction


# -- bookkeeping -----------------------------------------------------------------------------

def _tracks(reconstruction: pycolmap.Reconstruction):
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
    point_ids, image_ids, _ = _tracks(reconstruction)
    track_lengths = (np.bincount(np.unique(point_ids, return_inverse=True)[1])
                     if len(point_ids) else np.zeros(0))
    errors = reprojection_errors(reconstruction)

    def stat(fn, values):
        return float(fn(values)) if len(values) else float("nan")

    return {
        "num_points": int(reconstruction.num_points3D()),
        "num_images": int(reconstruction.num_images()),
        "num_images_registered": int(reconstruction.num_reg_images()),
        "num_images_with_points": int(len(np.unique(image_ids))),
        "num_observations": int(len(point_ids)),
        "mean_track_length": stat(np.mean, track_lengths),
        "median_track_length": stat(np.median, track_lengths),
        "mean_reprojection_error_px": stat(np.mean, errors),
        "median_reprojection_error_px": stat(np.median, errors),
    }


def point_observations(reconstruction: pycolmap.Reconstruction) -> dict[str, set[int]]:
    """Image name -> ids of the 3D points it observes (every image, possibly empty)."""
    point_ids, image_ids, _ = _tracks(reconstruction)
    observed = {image.name: set() for image in reconstruction.images.values()}
    names = {image_id: image.name for image_id, image in reconstruction.images.items()}
    order = np.argsort(image_ids, kind="stable")
    image_ids, point_ids = image_ids[order], point_ids[order]
    bounds = np.flatnonzero(np.diff(image_ids)) + 1
    for ids, points in zip(np.split(image_ids, bounds), np.split(point_ids, bounds)):
        if len(ids):
            observed[names[int(ids[0])]] = set(points.tolist())
    return observed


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
    def from_reconstruction(cls, reconstruction: pycolmap.Reconstruction) -> "MapIndex":
        point_ids, image_ids, point2D_idxs = _tracks(reconstruction)
        order = np.argsort(image_ids, kind="stable")  # one pass, not one scan per image
        image_ids, point_ids, point2D_idxs = image_ids[order], point_ids[order], point2D_idxs[order]
        starts = np.searchsorted(image_ids, list(reconstruction.images.keys()), side="left")
        ends = np.searchsorted(image_ids, list(reconstruction.images.keys()), side="right")
        per_image = {}
        for (image_id, image), start, end in zip(reconstruction.images.items(), starts, ends):
            if not image.has_pose:
                continue
            lookup = np.full(image.num_points2D(), -1, dtype=np.int64)
            lookup[point2D_idxs[start:end]] = point_ids[start:end]
            per_image[image.name] = lookup
        ids = np.fromiter(reconstruction.points3D.keys(), dtype=np.int64,
                          count=reconstruction.num_points3D())
        xyz = (np.array([reconstruction.points3D[int(i)].xyz for i in ids]) if len(ids)
               else np.zeros((0, 3)))
        return cls(per_image, ids, xyz)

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


# -- fast in-memory triangulation for the local models of Task 2a -----------------------------

# Documented defaults of ``triangulate_tracks_known_poses``.
DEFAULT_FAST_TRIANGULATION_OPTIONS = {
    # The same filters as the COLMAP path (DEFAULT_TRIANGULATION_OPTIONS), with the same meaning:
    # every kept observation reprojects within max_reproj_error_px, and every kept point has a
    # pair of rays at least min_tri_angle_deg apart.
    "min_tri_angle_deg": 1.5,
    "max_reproj_error_px": 4.0,
    "ignore_two_view_tracks": False,
    # Gauss-Newton steps on the reprojection error after the linear solution: the linear
    # (ray-distance) solution is exact on exact data but not the reprojection optimum with noise.
    "refine_iterations": 3,
    # Rounds of "drop the observations beyond max_reproj_error_px, re-solve the point": one
    # wrong match in a long track drags the point, so its good observations may look bad at
    # first and come back within the threshold once the outlier is removed.
    "filter_rounds": 3,
}

_PINHOLE_MODELS = ("SIMPLE_PINHOLE", "PINHOLE")


def _normalized(camera: Camera, xy: np.ndarray) -> np.ndarray:
    """Keypoints (pixels, COLMAP convention) -> normalised image coordinates (undistorted)."""
    if camera.model in _PINHOLE_MODELS:
        K = camera.calibration_matrix()
        return np.stack([(xy[:, 0] - K[0, 2]) / K[0, 0], (xy[:, 1] - K[1, 2]) / K[1, 1]], axis=1)
    return np.asarray(pycolmap_camera(camera).cam_from_img(np.ascontiguousarray(xy)),
                      dtype=np.float64).reshape(-1, 2)


def _project(camera: Camera, in_camera: np.ndarray) -> np.ndarray:
    """Camera-frame points (z > 0) -> pixels."""
    if camera.model in _PINHOLE_MODELS:
        K = camera.calibration_matrix()
        z = in_camera[:, 2]
        return np.stack([K[0, 0] * in_camera[:, 0] / z + K[0, 2],
                         K[1, 1] * in_camera[:, 1] / z + K[1, 2]], axis=1)
    return np.asarray(pycolmap_camera(camera).img_from_cam(
        np.ascontiguousarray(in_camera), check_cheirality=False), dtype=np.float64).reshape(-1, 2)


def _sum_by(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Sum of rows of ``values`` (M, ...) per ``index`` (M,) into (n, ...)."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.bincount(index, weights=flat[:, j], minlength=n)
                    for j in range(flat.shape[1])], axis=1)
    return out.reshape((n,) + values.shape[1:])


def _solve3(A: np.ndarray, b: np.ndarray, min_det: float) -> np.ndarray:
    """Batched 3x3 solves by the adjugate (numpy's batched solve costs ~10x more per tiny
    system); nan where |det| <= min_det (a singular system: e.g. parallel rays)."""
    c00 = A[:, 1, 1] * A[:, 2, 2] - A[:, 1, 2] * A[:, 2, 1]
    c01 = A[:, 1, 2] * A[:, 2, 0] - A[:, 1, 0] * A[:, 2, 2]
    c02 = A[:, 1, 0] * A[:, 2, 1] - A[:, 1, 1] * A[:, 2, 0]
    c10 = A[:, 0, 2] * A[:, 2, 1] - A[:, 0, 1] * A[:, 2, 2]
    c11 = A[:, 0, 0] * A[:, 2, 2] - A[:, 0, 2] * A[:, 2, 0]
    c12 = A[:, 0, 1] * A[:, 2, 0] - A[:, 0, 0] * A[:, 2, 1]
    c20 = A[:, 0, 1] * A[:, 1, 2] - A[:, 0, 2] * A[:, 1, 1]
    c21 = A[:, 0, 2] * A[:, 1, 0] - A[:, 0, 0] * A[:, 1, 2]
    c22 = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    det = A[:, 0, 0] * c00 + A[:, 0, 1] * c01 + A[:, 0, 2] * c02
    ok = np.abs(det) > min_det
    det = np.where(ok, det, np.nan)
    x = np.stack([c00 * b[:, 0] + c10 * b[:, 1] + c20 * b[:, 2],
                  c01 * b[:, 0] + c11 * b[:, 1] + c21 * b[:, 2],
                  c02 * b[:, 0] + c12 * b[:, 1] + c22 * b[:, 2]], axis=1)
    return x / det[:, None]


def _apply(R: np.ndarray, X: np.ndarray) -> np.ndarray:
    """R[m] @ X[m] for every row m (spelled out: a reduction over an axis of 3 is slow)."""
    x, y, z = X[:, 0], X[:, 1], X[:, 2]
    return np.stack([R[:, i, 0] * x + R[:, i, 1] * y + R[:, i, 2] * z for i in range(3)], axis=1)


def _solve_points(track: np.ndarray, n: int, centres: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """Least-squares point nearest to its rays (sum of squared perpendicular distances), for
    every track at once: sum_i (I - d_i d_i^T) X = sum_i (I - d_i d_i^T) c_i, a 3x3 system per
    track whatever its length. Exact on exact data, and conditioned by the ray geometry only
    (unlike a homogeneous DLT, it does not depend on the scale of the world coordinates)."""
    projector = np.eye(3)[None] - rays[:, :, None] * rays[:, None, :]
    A = _sum_by(track, projector, n)
    b = _sum_by(track, _apply(projector, centres), n)
    # det(A) ~ sin^2 of the ray angles: parallel rays stay nan, the angle filter drops them.
    return _solve3(A, b, 1e-12)


def _refine_points(X, track, n, R, t, uv, weight, iterations):
    """Gauss-Newton on the reprojection error in normalised coordinates, each residual scaled by
    its camera's focal length so that it is close to pixels (exact for pinhole cameras)."""
    for _ in range(int(iterations)):
        Xc = _apply(R, X[track]) + t
        z = Xc[:, 2]
        good = np.isfinite(z) & (z > 1e-12)
        if not good.any():
            break
        z = np.where(good, z, 1.0)
        x, y = Xc[:, 0] / z, Xc[:, 1] / z
        w = np.where(good, weight, 0.0)
        r0, r1 = (x - uv[:, 0]) * w, (y - uv[:, 1]) * w
        # Rows of d(x/z, y/z)/dX (world), scaled like the residuals.
        J0 = (R[:, 0, :] - x[:, None] * R[:, 2, :]) * (w / z)[:, None]
        J1 = (R[:, 1, :] - y[:, None] * R[:, 2, :]) * (w / z)[:, None]
        J0[~good] = 0.0
        J1[~good] = 0.0
        r0, r1 = np.where(good, r0, 0.0), np.where(good, r1, 0.0)
        H = np.empty((n, 3, 3))
        for i in range(3):
            for j in range(i, 3):
                H[:, i, j] = H[:, j, i] = np.bincount(
                    track, weights=J0[:, i] * J0[:, j] + J1[:, i] * J1[:, j], minlength=n)
        g = np.stack([np.bincount(track, weights=J0[:, i] * r0 + J1[:, i] * r1, minlength=n)
                      for i in range(3)], axis=1)
        step = _solve3(H, g, 1e-18)
        X = X - np.where(np.isfinite(step), step, 0.0)
    return X


def _max_ray_angle_deg(track: np.ndarray, n: int, rays: np.ndarray) -> np.ndarray:
    """Largest angle between two rays (observation -> point, world frame) of each track."""
    order = np.argsort(track, kind="stable")
    track, rays = track[order], rays[order]
    counts = np.bincount(track, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    length = counts.max() if n else 0
    padded = np.zeros((n, length, 3))
    slot = np.arange(len(track)) - starts[track]
    padded[track, slot] = rays
    cosines = np.einsum("tai,tbi->tab", padded, padded)
    # Padding rows are zero vectors: a cosine of 0 with them would read as 90 degrees.
    valid = np.arange(length)[None, :] < counts[:, None]
    cosines = np.where(valid[:, :, None] & valid[:, None, :], cosines, 1.0)
    return np.degrees(np.arccos(np.clip(cosines.min(axis=(1, 2)), -1.0, 1.0)))


def _components(edges: np.ndarray, num_nodes: int) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])),
                       shape=(num_nodes, num_nodes))
    return connected_components(graph, directed=False)[1]


def _conflicting(component: np.ndarray, image: np.ndarray, num_images: int) -> np.ndarray:
    """Per component: does it hold two keypoints of one image?"""
    group = np.unique(component * num_images + image)
    return np.bincount(group // num_images, minlength=component.max() + 1) < np.bincount(
        component)


def _consistent_components(edges: np.ndarray, image: np.ndarray, num_images: int,
                           max_support_cut: int = 1) -> np.ndarray:
    """Tracks: connected components of the match graph (nodes: (image, keypoint)), with the
    components that hold two keypoints of one image split where they are weakest.

    A wrong match that survived verification joins two tracks into one that sees some image
    twice. A true match of a point seen in several images closes triangles (its two keypoints
    are both matched to the point's other views); a wrong one rarely does. So inside the
    inconsistent components, the edges with no common neighbour of their two nodes are cut,
    then those with one (``max_support_cut``), recomputing the components after each cut.
    Components seen once per image are never touched (a chain of matches is a valid track).
    """
    num_nodes = len(image)
    component = _components(edges, num_nodes)
    if len(edges) == 0:
        return component
    from scipy.sparse import csr_matrix
    for support_cut in range(int(max_support_cut) + 1):
        bad = _conflicting(component, image, num_images)
        in_bad = bad[component[edges[:, 0]]]
        if not in_bad.any():
            break
        sub = edges[in_bad]
        adjacency = csr_matrix((np.ones(2 * len(sub)), (np.r_[sub[:, 0], sub[:, 1]],
                                                         np.r_[sub[:, 1], sub[:, 0]])),
                               shape=(num_nodes, num_nodes))
        adjacency.sum_duplicates()
        adjacency.data[:] = 1.0  # a match given twice counts once
        common = adjacency @ adjacency
        support = np.asarray(common[sub[:, 0], sub[:, 1]]).reshape(-1)
        cut = np.zeros(len(edges), bool)
        cut[np.flatnonzero(in_bad)[support <= support_cut]] = True
        if not cut.any():
            continue
        edges = edges[~cut]
        component = _components(edges, num_nodes)
    return component


def triangulate_tracks_known_poses(images, features, matches, pairs,
                                   options: Mapping | None = None,
                                   cameras: Mapping[str, Camera] | None = None) -> MapIndex:
    """Triangulate a local model in memory, every camera pose and intrinsic fixed.

    The fast alternative to ``triangulate_known_poses`` for the per-query local models of Task
    2a: no COLMAP database, no incremental triangulator, no Ceres. Arguments as there (images:
    anything ``posed_images`` accepts, the images in ``pairs``; features: name -> LocalFeatures
    or a LocalFeatureReader; matches: verified PairMatches, inliers only are used; pairs: (name0,
    name1), either order, duplicates ignored); options: see DEFAULT_FAST_TRIANGULATION_OPTIONS.

    1. Tracks: connected components of the graph of (image, keypoint) nodes whose edges are
       the verified matches. A component with two keypoints of one image is inconsistent (a
       wrong match joined two tracks): it is split by cutting its edges that close no triangle
       (``_consistent_components``); where that is not enough, the observations of the image
       seen twice are removed and the rest of the track is kept when it still spans two
       images. COLMAP's triangulator instead builds and merges tracks incrementally with
       geometric checks; measured, the fast models have 94-97% of COLMAP's points on Strecha
       (k = 5) and 76-93% on the synthetic driving scene (k = 5-20), at the same median
       reprojection error and the same localization results.
    2. Each track's point: least squares on its rays (``_solve_points``), then Gauss-Newton
       on the reprojection error.
    3. Filters, as COLMAP's: an observation behind its camera or reprojecting farther than
       max_reproj_error_px is removed and the point re-solved (up to filter_rounds); a point
       with fewer than two observations left (three with ignore_two_view_tracks), or whose
       largest angle between two rays is below min_tri_angle_deg, is dropped.

    Returns a MapIndex: per image, keypoint index -> point id (-1: no point), point ids 0..P-1.
    """
    opts = merged_options(options, DEFAULT_FAST_TRIANGULATION_OPTIONS,
                          "triangulate_tracks_known_poses")
    unique_pairs = _verified_unique_pairs(matches, pairs, "triangulate_tracks_known_poses")
    if isinstance(images, Dataset):
        in_pairs = {name for pair in unique_pairs for name in pair}
        posed = posed_images(images, cameras, [im.name for im in images.images
                                               if im.name in in_pairs])
    else:
        posed = posed_images(images, cameras)
    by_name = {im.name: i for i, im in enumerate(posed)}
    if len(by_name) != len(posed):
        raise ValueError("triangulate_tracks_known_poses: an image is given twice")
    for pair in unique_pairs:
        if pair[0] not in by_name or pair[1] not in by_name:
            raise ValueError(f"triangulate_tracks_known_poses: pair {pair} names an image that "
                             "is not among the images given")
    keypoints = []
    for im in posed:
        if im.name not in features:
            raise ValueError(f"triangulate_tracks_known_poses: no local features for image "
                             f"{im.name!r}")
        keypoints.append(_keypoints(features, im.name))
    sizes = np.array([len(k) for k in keypoints], np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    per_image = {im.name: np.full(sizes[i], -1, np.int64) for i, im in enumerate(posed)}
    empty = MapIndex(per_image, np.zeros(0, np.int64), np.zeros((0, 3)))

    # 1. Tracks.
    edges = []
    for name0, name1 in unique_pairs:
        i0, i1 = by_name[name0], by_name[name1]
        m = _checked_inliers(matches, name0, name1, sizes[i0], sizes[i1])
        if len(m) == 0:
            continue
        edges.append(np.stack([m[:, 0] + offsets[i0], m[:, 1] + offsets[i1]], axis=1))
    if not edges:
        return empty
    edges = np.concatenate(edges)
    nodes, inverse = np.unique(edges.ravel(), return_inverse=True)
    image = np.searchsorted(offsets, nodes, side="right") - 1
    component = _consistent_components(inverse.reshape(-1, 2), image, len(posed))
    keypoint = nodes - offsets[image]
    # What is still inconsistent after the split: (component, image) groups of several
    # keypoints; their observations are removed, the rest of the track is kept.
    group = component * len(posed) + image
    _, group_inverse, group_count = np.unique(group, return_inverse=True, return_counts=True)
    keep = group_count[group_inverse] == 1
    component, image, keypoint = component[keep], image[keep], keypoint[keep]
    _, track = np.unique(component, return_inverse=True)
    n = int(track.max()) + 1 if len(track) else 0

    # Per observation: normalised coordinates, pose, camera centre, focal (px per unit).
    uv = np.zeros((len(track), 2))
    weight = np.zeros(len(track))
    Rs = np.stack([quaternion_to_rotation(im.qvec) for im in posed])
    ts = np.stack([np.asarray(im.tvec, np.float64) for im in posed])
    centres_per_image = -np.einsum("nji,nj->ni", Rs, ts)
    for i, im in enumerate(posed):
        mask = image == i
        if mask.any():
            uv[mask] = _normalized(im.camera, keypoints[i][keypoint[mask]])
            K = im.camera.calibration_matrix()
            weight[mask] = 0.5 * (K[0, 0] + K[1, 1])

    min_views = 3 if opts["ignore_two_view_tracks"] else 2
    max_error = float(opts["max_reproj_error_px"])

    def solve(alive):
        """Points of the tracks from their alive observations; which of those fail (behind the
        camera, or reprojecting beyond max_error)."""
        tr, im_of = track[alive], image[alive]
        R, t = Rs[im_of], ts[im_of]
        # Ray directions in the world frame: R^T (u, v, 1).
        rays = _apply(R.transpose(0, 2, 1),
                      np.concatenate([uv[alive], np.ones((len(tr), 1))], axis=1))
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        X = _solve_points(tr, n, centres_per_image[im_of], rays)
        X = _refine_points(X, tr, n, R, t, uv[alive], weight[alive], opts["refine_iterations"])
        Xc = _apply(R, X[tr]) + t
        bad = ~np.isfinite(Xc).all(axis=1) | (Xc[:, 2] <= 1e-12)
        errors = np.full(len(tr), np.inf)
        kp = keypoint[alive]
        for i, im in enumerate(posed):
            mask = (im_of == i) & ~bad
            if mask.any():
                projected = _project(im.camera, Xc[mask])
                errors[mask] = np.linalg.norm(projected - keypoints[i][kp[mask]], axis=1)
        return X, bad | ~(errors <= max_error)

    def enough_views(alive):
        return alive & (np.bincount(track[alive], minlength=n)[track] >= min_views)

    alive = enough_views(np.ones(len(track), bool))
    changed = False
    for _ in range(max(int(opts["filter_rounds"]), 1)):
        if not alive.any():
            return empty
        X, bad = solve(alive)
        changed = bool(bad.any())
        if not changed:
            break
        alive[np.flatnonzero(alive)[bad]] = False
        alive = enough_views(alive)
    if changed:
        # The last round removed observations: solve once more without them and drop, without
        # another re-solve, whatever still fails.
        if not alive.any():
            return empty
        X, bad = solve(alive)
        alive[np.flatnonzero(alive)[bad]] = False
        alive = enough_views(alive)

    # Point filter: triangulation angle, on the rays from the camera centres to the point.
    tr, im_of = track[alive], image[alive]
    if len(tr) == 0:
        return empty
    to_point = X[tr] - centres_per_image[im_of]
    to_point /= np.linalg.norm(to_point, axis=1, keepdims=True)
    angle = _max_ray_angle_deg(tr, n, to_point)
    good_point = (np.bincount(tr, minlength=n) >= min_views) & np.isfinite(X).all(axis=1)
    good_point &= angle >= float(opts["min_tri_angle_deg"])
    keep = good_point[tr]
    tr, im_of, kp = tr[keep], im_of[keep], keypoint[alive][keep]
    point_tracks = np.flatnonzero(good_point)
    new_id = np.full(n, -1, np.int64)
    new_id[point_tracks] = np.arange(len(point_tracks))
    for i, im in enumerate(posed):
        mask = im_of == i
        per_image[im.name][kp[mask]] = new_id[tr[mask]]
    return MapIndex(per_image, np.arange(len(point_tracks), dtype=np.int64), X[point_tracks])
