"""Pose estimation of a query from its retrieved database images: Tasks 2a and 2b.

Task 2b (global map): the query is matched to its top-k database images; each match whose
database keypoint has a 3D point in the global map becomes a 2D-3D correspondence; the pose
comes from PnP in LO-RANSAC plus non-linear refinement (COLMAP's estimator via pycolmap).

Task 2a (local model, the paper's "local SfM"): the k retrieved images are triangulated into a
local model with their poses fixed, from the verified matches of all k(k-1)/2 pairs (the same
machinery as the global map, ``sfm.triangulate_known_poses``, or by default its fast in-memory
counterpart ``sfm.triangulate_tracks_known_poses``: option "triangulator"), and the query is
registered in it as above.

2D-3D correspondences from several retrieved images: one query keypoint may match keypoints of
different images that belong to different 3D points. Every distinct (query keypoint, 3D point)
pair is kept as a candidate and RANSAC chooses; the same pair reached through two images is
counted once (as in COLMAP's image registration; hloc also keeps every candidate).

The thresholds (RANSAC error, minimum inliers) are options (options.PoseEstimationOptions);
config/schema.yaml gives their defaults and why. Intrinsics stay fixed: the query's
calibration is known.

Every query gets a QueryResult; a failure has ``status == "failed"`` and one reason from
FAILURE_REASONS (see there); a localized query has reason "".
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import pycolmap

from ..formats.dataset import Camera, check_camera
from ..formats.features_io import LocalFeatures, MatchStore, PairMatches, pairs_among
from ..infra.options import LocalModelOptions, PoseEstimationOptions, TriangulationOptions
from ..geometry.sfm import (LOCAL_MODEL_SETTINGS, MapIndex, pose_from_rigid, posed_images,
                            pycolmap_camera, triangulate_known_poses,
                            triangulate_tracks_known_poses)

# The fixed vocabulary of failure reasons (written in the per-query results).
from .failure_reasons import (FAILURE_REASONS, FEW_CORRESPONDENCES, FEW_INLIERS,  # noqa: E402,F401
                              MODEL_TOO_SMALL, NOT_IN_MODEL, PNP_FAILED)

# P3P has up to four solutions: a fourth correspondence is the least that can tell them apart.
MIN_CORRESPONDENCES = 4

# How a local model is triangulated. "fast": sfm.triangulate_tracks_known_poses, in memory
# (tracks by connected components, linear points + Gauss-Newton, COLMAP's filters); "colmap":
# sfm.triangulate_known_poses (a COLMAP database, point_triangulator, BA), the global map's
# path. With poses known both solve the same problem; the COLMAP path's database round trip
# and incremental triangulator make Task 2a several times slower per query than Task 2b,
# most of it outside the registration (tests/test_fast_triangulation.py compares the two).
TRIANGULATORS = ("fast", "colmap")


@dataclass
class QueryResult:
    name: str
    qvec: np.ndarray | None = None  # world-to-camera (w, x, y, z)
    tvec: np.ndarray | None = None
    status: str = "failed"  # "localized" | "failed"
    reason: str = ""  # "" when localized, else one of FAILURE_REASONS
    n_retrieved_used: int = 0  # retrieved images in the map (2b) / in the local model (2a)
    n_matches: int = 0  # query-to-database matches over the used images
    n_correspondences: int = 0  # distinct 2D-3D candidates
    n_inliers: int = 0
    n_model_points: int = 0  # 3D points of the used images (2b) / of the local model (2a)
    used_db_names: list[str] = field(default_factory=list)  # the n_retrieved_used images

    @property
    def localized(self) -> bool:
        return self.status == "localized"

    def to_query_pose(self, subsets=(), retrieved=None):
        """The row of ``query_results.write_query_poses``; ``retrieved``: the images the cell
        gave this query (default: the ones it used)."""
        from .query_results import QueryPose
        return QueryPose(self.name, tuple(subsets),
                         None if self.qvec is None else tuple(float(v) for v in self.qvec),
                         None if self.tvec is None else tuple(float(v) for v in self.tvec),
                         self.reason, self.n_retrieved_used, self.n_matches,
                         self.n_correspondences, self.n_inliers, self.n_model_points,
                         list(self.used_db_names if retrieved is None else retrieved))

    def to_dict(self) -> dict:
        out = asdict(self)
        out["qvec"] = None if self.qvec is None else [float(v) for v in self.qvec]
        out["tvec"] = None if self.tvec is None else [float(v) for v in self.tvec]
        return out


def _check_points(points2D, points3D):
    points2D = np.asarray(points2D, dtype=np.float64).reshape(-1, 2)
    points3D = np.asarray(points3D, dtype=np.float64).reshape(-1, 3)
    if len(points2D) != len(points3D):
        raise ValueError(f"estimate_pose: {len(points2D)} 2D points but {len(points3D)} 3D points")
    if not (np.all(np.isfinite(points2D)) and np.all(np.isfinite(points3D))):
        raise ValueError("estimate_pose: non-finite 2D or 3D coordinates")
    return points2D, points3D


def _estimate_pose(points2D, points3D, camera: Camera, options: PoseEstimationOptions):
    """((qvec, tvec, inliers) | None, reason)."""
    points2D, points3D = _check_points(points2D, points3D)
    check_camera(camera, "estimate_pose: query camera")
    if options.ransac_threshold_px <= 0:
        raise ValueError(f"estimate_pose: ransac_threshold_px must be > 0, got "
                         f"{options.ransac_threshold_px}")
    min_inliers = int(options.min_inliers)
    if len(points2D) < max(min_inliers, MIN_CORRESPONDENCES):
        return None, FEW_CORRESPONDENCES
    estimation = pycolmap.AbsolutePoseEstimationOptions()
    estimation.estimate_focal_length = False
    estimation.ransac.max_error = float(options.ransac_threshold_px)
    estimation.ransac.random_seed = int(options.seed)
    estimation.ransac.confidence = float(options.ransac_confidence)
    estimation.ransac.max_num_trials = int(options.ransac_max_num_trials)
    estimation.ransac.num_threads = 1  # a fixed seed is only reproducible single-threaded
    # A fresh pycolmap camera per call: nothing the estimator does can reach the caller's.
    colmap_camera = pycolmap_camera(camera)
    if options.refine:
        refinement = pycolmap.AbsolutePoseRefinementOptions()
        refinement.refine_focal_length = False
        refinement.refine_extra_params = False
        result = pycolmap.estimate_and_refine_absolute_pose(points2D, points3D, colmap_camera,
                                                            estimation, refinement)
    else:
        result = pycolmap.estimate_absolute_pose(points2D, points3D, colmap_camera, estimation)
    if result is None:
        return None, PNP_FAILED
    inliers = np.asarray(result["inlier_mask"], dtype=bool).reshape(-1)
    # COLMAP's abs_pose_min_inlier_ratio: a pose many candidates disagree with is rejected.
    if int(inliers.sum()) < min_inliers or inliers.mean() < float(options.min_inlier_ratio):
        return None, FEW_INLIERS
    qvec, tvec = pose_from_rigid(result["cam_from_world"])
    if not (np.all(np.isfinite(qvec)) and np.all(np.isfinite(tvec))):
        return None, PNP_FAILED
    return (qvec, tvec, inliers), ""


def estimate_pose(points2D, points3D, camera: Camera, options: PoseEstimationOptions):
    """Absolute pose from 2D-3D correspondences: (qvec (w,x,y,z), tvec, inlier mask) or None.

    points2D (N, 2) in COLMAP pixel convention, points3D (N, 3) world. LO-RANSAC (P3P) with a
    seeded, single-threaded sampler, then non-linear refinement of the pose only (the camera is
    copied; intrinsics stay fixed). None when there are fewer than max(min_inliers, 4)
    correspondences, when RANSAC finds nothing, or when the pose has fewer than min_inliers
    inliers (pycolmap returns a pose even from 3 points or pure outliers).
    """
    result, _ = _estimate_pose(points2D, points3D, camera, options)
    return result


# -- matches between the query and database images --------------------------------------------

MatchSource = PairMatches | MatchStore | Callable


def _query_matches(source: MatchSource, query_name: str, query_features: LocalFeatures,
                   db_name: str, db_features) -> np.ndarray:
    """(M, 2) keypoint indices (query, database image).

    source: PairMatches or MatchStore holding the query-database pairs (only inliers when it is
    verified), or a callable ``f(query_features, db_features) -> (M, 2) | ((M, 2), scores)``.
    """
    if callable(source):
        m = source(query_features, db_features[db_name])
        if isinstance(m, tuple):
            m = m[0]
    else:
        if (query_name, db_name) not in source:
            raise KeyError(f"query {query_name!r} was not matched to database image {db_name!r}")
        m = source.get(query_name, db_name, inliers_only=source.verified)
    m = np.asarray(m).reshape(-1, 2).astype(np.int64)
    if len(m) and (m[:, 0].min() < 0 or m[:, 0].max() >= len(query_features)):
        raise ValueError(f"matches of query {query_name!r} with {db_name!r} index query keypoint "
                         f"{int(m[:, 0].max())}, but the query has {len(query_features)}")
    return m


def _register(result: QueryResult, used: list[str], index: MapIndex, query_name: str,
              query_features: LocalFeatures, query_camera: Camera, db_features,
              query_matches: MatchSource, options: PoseEstimationOptions) -> QueryResult:
    """2D-3D correspondences through ``index`` from the used images, then PnP."""
    pairs = []
    for db_name in used:
        m = _query_matches(query_matches, query_name, query_features, db_name, db_features)
        result.n_matches += len(m)
        point_ids = index.points_of(db_name, m[:, 1])
        keep = point_ids >= 0
        pairs.append(np.stack([m[keep, 0], point_ids[keep]], axis=1))
    pairs = np.unique(np.concatenate(pairs), axis=0) if pairs else np.zeros((0, 2), np.int64)
    result.n_correspondences = len(pairs)
    keypoints = np.asarray(query_features.keypoints, dtype=np.float64).reshape(-1, 2)
    estimate, reason = _estimate_pose(keypoints[pairs[:, 0]], index.coordinates(pairs[:, 1]),
                                      query_camera, options)
    if estimate is None:
        result.reason = reason
        return result
    qvec, tvec, inliers = estimate
    result.qvec, result.tvec = qvec, tvec
    result.n_inliers = int(inliers.sum())
    result.status, result.reason = "localized", ""
    return result


def _unique(names: Sequence[str]) -> list[str]:
    return list(dict.fromkeys(names))


def localize_with_global_map(query_name: str, query_features: LocalFeatures, query_camera: Camera,
                             retrieved_db_names: Sequence[str], model, db_features,
                             match_fn: MatchSource, options: PoseEstimationOptions
                             ) -> QueryResult:
    """Task 2b: register a query in the global map through its retrieved database images.

    model: a sfm.MapIndex (build it once per map with MapIndex.from_reconstruction) or a
    pycolmap.Reconstruction (indexed on every call: slow for large maps). Retrieved images that
    are not in the map are skipped; n_retrieved_used counts the others. db_features is needed
    only when match_fn is a callable.
    """
    index = model if isinstance(model, MapIndex) else MapIndex.from_reconstruction(model)
    result = QueryResult(query_name)
    used = [name for name in _unique(retrieved_db_names) if name in index]
    result.n_retrieved_used, result.used_db_names = len(used), used
    if not used:
        result.reason = NOT_IN_MODEL
        return result
    result.n_model_points = int(len(np.unique(np.concatenate(
        [index.observed_points(name) for name in used]))))
    return _register(result, used, index, query_name, query_features, query_camera, db_features,
                     query_matches=match_fn, options=options)


def localize_with_local_model(query_name: str, query_features: LocalFeatures,
                              query_camera: Camera, retrieved_db_names: Sequence[str],
                              db_features, db_images, db_matches: PairMatches | MatchStore,
                              query_matches: MatchSource, pose: PoseEstimationOptions,
                              model: LocalModelOptions, triangulation: TriangulationOptions,
                              db_cameras: Mapping[str, Camera] | None = None,
                              work_dir=None) -> QueryResult:
    """Task 2a: triangulate a local model from the retrieved images (poses fixed) and register
    the query in it.

    db_images: the database images with poses, in any form ``sfm.posed_images`` accepts (a
    Dataset, dataset.Image list with ``db_cameras``, or name -> (Camera, pose)).
    db_matches: verified matches (PairMatches or MatchStore) covering all k(k-1)/2 pairs of
    the retrieved images; query_matches: PairMatches or MatchStore of the query pairs, or a
    match callable.
    The local model must have points seen by at least ``model.min_images_in_model`` images
    and at least ``model.min_model_points`` points, else the reason is "model too small".
    work_dir: where the "colmap" triangulator's temporary databases go.
    """
    if model.triangulator not in TRIANGULATORS:
        raise ValueError(f"localize_with_local_model: unknown triangulator "
                         f"{model.triangulator!r}; known: {list(TRIANGULATORS)}")
    result = QueryResult(query_name)
    names = _unique(retrieved_db_names)
    if len(names) < max(int(model.min_images_in_model), 2):
        result.reason = MODEL_TOO_SMALL
        return result
    pairs = pairs_among(names)
    missing = [pair for pair in pairs if pair not in db_matches]
    if missing:
        raise KeyError(f"localize_with_local_model: query {query_name!r}: the database matches "
                       f"lack {len(missing)} of the {len(pairs)} pairs of its retrieved images, "
                       f"e.g. {missing[0]}; match all pairs among the top-k first")
    if sum(len(db_matches.get(a, b, inliers_only=True)) for a, b in pairs) == 0:
        result.reason = MODEL_TOO_SMALL
        return result
    posed = posed_images(db_images, db_cameras, names)
    if model.triangulator == "fast":
        index = triangulate_tracks_known_poses(posed, db_features, db_matches, pairs,
                                               triangulation)
    else:
        reconstruction = triangulate_known_poses(posed, None, db_features, db_matches, pairs,
                                                 triangulation, work_dir=work_dir,
                                                 settings=LOCAL_MODEL_SETTINGS, seed=pose.seed)
        index = MapIndex.from_reconstruction(reconstruction)
    used = [name for name in names if len(index.observed_points(name)) > 0]
    result.n_retrieved_used, result.used_db_names = len(used), used
    result.n_model_points = index.num_points
    if len(used) < int(model.min_images_in_model) or index.num_points < int(
            model.min_model_points):
        result.reason = MODEL_TOO_SMALL
        return result
    return _register(result, used, index, query_name, query_features, query_camera, db_features,
                     query_matches=query_matches, options=pose)
