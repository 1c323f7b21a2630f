"""Triangulation with known camera poses through COLMAP (pycolmap 4.2.1).

One machinery serves both maps of the benchmark: the global map of Task 2b (database images,
pairs chosen by frustum overlap) and the per-query local models of Task 2a (the k retrieved
images, all k(k-1)/2 pairs). Both go through ``pycolmap.triangulate_points`` (COLMAP's
``point_triangulator``, as the paper used) followed by a bundle adjustment that refines only
the points. Measured on Strecha (SIFT, ~1900 keypoints, one core): a database round trip plus
triangulation costs ~0.05 s for k = 5 and ~0.11 s for k = 10 (10 and 45 pairs); the 35-image
global map takes ~0.9 s. Per query that made Task 2a several times slower than Task 2b, so the
local models default to ``fast_triangulation.triangulate_tracks_known_poses``: the same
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
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pycolmap

from ...formats.dataset import Camera, Dataset
from ...infra.options import TriangulationOptions
from .posed import (PosedImage, TriangulationError, checked_inliers, image_keypoints,
                    verified_unique_pairs, posed_images, pycolmap_camera, rigid_from_pose)


_LOSSES = {"trivial": "TRIVIAL", "soft_l1": "SOFT_L1", "cauchy": "CAUCHY", "huber": "HUBER"}


@dataclass(frozen=True)
class ColmapSettings:
    """Settings of the COLMAP path that no configuration exposes (the filters are in
    options.TriangulationOptions)."""
    bundle_adjustment: bool = True  # points only; poses and intrinsics stay fixed
    ba_max_iterations: int = 50
    ba_loss: str = "soft_l1"  # trivial | soft_l1 | cauchy | huber
    ba_loss_scale_px: float = 1.0
    # An empty model from non-empty matches is a bug for the global map (e.g. two-view
    # geometries without a configuration); a local model may legitimately come out empty.
    require_points: bool = True
    keep_work_dir: bool = False

    def __post_init__(self):
        if self.ba_loss not in _LOSSES:
            raise ValueError(f"ColmapSettings: unknown ba_loss {self.ba_loss!r}; known: "
                             f"{sorted(_LOSSES)}")


GLOBAL_MAP_SETTINGS = ColmapSettings()
# The local models of Task 2a differ from the global map in two ways: an empty model is a
# failure of the query, not an error; and no second points-only bundle adjustment, because
# triangulate_points already ends with COLMAP's global BA (frames fixed). On Strecha the
# second pass changes the global map's median reprojection error by 0.003 px but costs about
# half of a local model's time.
LOCAL_MODEL_SETTINGS = ColmapSettings(bundle_adjustment=False, require_points=False)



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
                    matches, pairs, keypoint_ids=None) -> int:
    """COLMAP database with cameras, rigs, frames, images, keypoints and the verified matches
    as CALIBRATED two-view geometries; returns the number of matches written.

    keypoint_ids: name -> the (sorted) feature indices of the keypoints given for each image,
    when only some are (``matched_keypoints``); the matches are renumbered to them."""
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
            num_keypoints[image.name] = (len(points) if keypoint_ids is None
                                         else keypoint_ids[image.name].num_features)
        for name0, name1 in pairs:
            m = checked_inliers(matches, name0, name1, num_keypoints[name0],
                                 num_keypoints[name1])
            if len(m) == 0:
                continue
            if keypoint_ids is not None:
                m = np.stack([np.searchsorted(keypoint_ids[name0].ids, m[:, 0]),
                              np.searchsorted(keypoint_ids[name1].ids, m[:, 1])], axis=1)
            geometry = pycolmap.TwoViewGeometry(
                inlier_matches=m.astype(np.uint32),
                config=pycolmap.TwoViewGeometryConfiguration.CALIBRATED)
            database.write_two_view_geometry(image_ids[name0], image_ids[name1], geometry)
            written += len(m)
    return written


@dataclass(frozen=True)
class KeptKeypoints:
    """The keypoints of one image that a compact triangulation keeps: point2D j of the image is
    feature keypoint ``ids[j]`` (sorted), of ``num_features``."""
    ids: np.ndarray
    num_features: int


def matched_keypoint_ids(matches, pairs, num_keypoints: dict) -> dict[str, KeptKeypoints]:
    """Per image, the keypoints that at least one verified match of ``pairs`` uses (a first
    pass over the matches: a keypoint no pair matches can never be triangulated)."""
    used = {name: np.zeros(n, dtype=bool) for name, n in num_keypoints.items()}
    for name0, name1 in pairs:
        m = checked_inliers(matches, name0, name1, num_keypoints[name0], num_keypoints[name1])
        used[name0][m[:, 0]] = True
        used[name1][m[:, 1]] = True
    return {name: KeptKeypoints(np.flatnonzero(mask).astype(np.int64), len(mask))
            for name, mask in used.items()}


def _pipeline_options(filters: TriangulationOptions, seed: int, num_threads: int
                      ) -> pycolmap.IncrementalPipelineOptions:
    options = pycolmap.IncrementalPipelineOptions()
    options.extract_colors = False  # would read every image from disk
    options.num_threads = int(num_threads)
    options.random_seed = int(seed)
    options.ba_refine_focal_length = False
    options.ba_refine_principal_point = False
    options.ba_refine_extra_params = False
    options.mapper.num_threads = int(num_threads)
    options.mapper.random_seed = int(seed)
    options.mapper.filter_max_reproj_error = float(filters.max_reprojection_error_px)
    options.mapper.filter_min_tri_angle = float(filters.min_triangulation_angle_deg)
    options.triangulation.random_seed = int(seed)
    options.triangulation.min_angle = float(filters.min_triangulation_angle_deg)
    options.triangulation.complete_max_reproj_error = float(filters.max_reprojection_error_px)
    options.triangulation.merge_max_reproj_error = float(filters.max_reprojection_error_px)
    options.triangulation.ignore_two_view_tracks = bool(filters.ignore_two_view_tracks)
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


def triangulate_known_poses(images, cameras, features, matches, pairs,
                            options: TriangulationOptions, work_dir=None,
                            settings: ColmapSettings = GLOBAL_MAP_SETTINGS, seed: int = 0,
                            num_threads: int = 1) -> pycolmap.Reconstruction:
    """Triangulate a model from verified matches with every camera pose and intrinsic fixed.

    images: a Dataset (the images named in ``pairs``, in dataset order), or a sequence of
        dataset.Image / PosedImage, or a mapping name -> (Camera, pose) (exactly those images);
    cameras: camera id -> Camera for dataset.Image lists (None otherwise);
    features: LocalFeatureReader (or any mapping name -> LocalFeatures);
    matches: PairMatches with verification (``inlier``): only inliers are used;
    pairs: the (name0, name1) pairs to use (either order; duplicates ignored);
    options: the filters (minimum triangulation angle, maximum reprojection error, two-view
        tracks);
    work_dir: where the temporary COLMAP database goes (default: the system's temp folder);
    settings: the COLMAP path's own settings (GLOBAL_MAP_SETTINGS or LOCAL_MODEL_SETTINGS).

    Returns the reconstruction: all images registered at their given poses, points
    triangulated (COLMAP point_triangulator), refined with poses fixed, and filtered by
    reprojection error and triangulation angle. Raises TriangulationError if the matches were
    not empty but no point survived (unless ``require_points`` is False).
    """
    reconstruction, _ = _triangulate(images, cameras, features, matches, pairs, options,
                                     work_dir, settings, seed, num_threads, False)
    return reconstruction


def triangulate_known_poses_compact(images, cameras, features, matches, pairs,
                                    options: TriangulationOptions, work_dir=None,
                                    settings: ColmapSettings = GLOBAL_MAP_SETTINGS,
                                    seed: int = 0, num_threads: int = 1
                                    ) -> tuple[pycolmap.Reconstruction, dict]:
    """``triangulate_known_poses`` given only the keypoints some verified match uses: COLMAP's
    database, its cache and the reconstruction's points2D then hold those alone (a keypoint no
    pair matches is never triangulated). Point2D j of an image is keypoint
    ``kept[name].ids[j]`` of its features; returns (reconstruction, kept: name ->
    KeptKeypoints). The renumbering keeps the keypoints' order, so COLMAP visits the same
    correspondences in the same order: tests/test_map_parts.py checks that the points and
    tracks are those of the full path.
    """
    return _triangulate(images, cameras, features, matches, pairs, options, work_dir,
                        settings, seed, num_threads, True)


def _triangulate(images, cameras, features, matches, pairs, options, work_dir, settings, seed,
                 num_threads, matched_keypoints: bool):
    unique_pairs = verified_unique_pairs(matches, pairs, "triangulate_known_poses")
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
    for im in posed:
        if im.name not in features:
            raise ValueError(f"triangulate_known_poses: no local features for image {im.name!r}")
    kept = None
    if matched_keypoints:
        # Counted first, so that no more than one image's keypoints beyond the kept ones is
        # ever held.
        kept = matched_keypoint_ids(matches, unique_pairs,
                                    {im.name: len(image_keypoints(features, im.name))
                                     for im in posed})
        keypoints = {im.name: image_keypoints(features, im.name)[kept[im.name].ids]
                     for im in posed}
    else:
        keypoints = {im.name: image_keypoints(features, im.name) for im in posed}

    reconstruction, image_ids = reconstruction_with_known_poses(posed, keypoints)
    if work_dir is not None:
        Path(work_dir).mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="triangulation.", dir=work_dir))
    try:
        database_path = tmp / "database.db"
        num_matches = _write_database(database_path, reconstruction, image_ids, keypoints,
                                      matches, unique_pairs, kept)
        if num_matches > 0:
            with quiet_colmap():
                pycolmap.triangulate_points(reconstruction, str(database_path), str(tmp),
                                            str(tmp / "model"), clear_points=True,
                                            options=_pipeline_options(options, seed,
                                                                      num_threads),
                                            refine_intrinsics=False)
                if settings.bundle_adjustment and reconstruction.num_points3D() > 0:
                    refine_points(reconstruction, settings.ba_max_iterations, settings.ba_loss,
                                  settings.ba_loss_scale_px, num_threads)
                    # The BA may move a point where its rays disagree: filter as COLMAP does.
                    pycolmap.ObservationManager(reconstruction).filter_all_points3D(
                        float(options.max_reprojection_error_px),
                        float(options.min_triangulation_angle_deg))
    finally:
        if not settings.keep_work_dir:
            shutil.rmtree(tmp, ignore_errors=True)
    if settings.require_points and num_matches > 0 and reconstruction.num_points3D() == 0:
        raise TriangulationError(
            f"triangulate_known_poses: {num_matches} verified matches over {len(unique_pairs)} "
            f"pairs of {len(posed)} images gave no 3D point (min angle "
            f"{options.min_triangulation_angle_deg} deg, max error "
            f"{options.max_reprojection_error_px} px); "
            "check that poses, intrinsics and keypoints share the COLMAP conventions")
    return reconstruction, kept
