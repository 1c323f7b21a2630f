"""PnP pose estimation and the two map-based localization tasks (2a local model, 2b global map)."""
import json
import time

import numpy as np
import pycolmap
import pytest

from tools.harness import defaults
from helpers import strecha_sfm as data
from locbench.formats.dataset import Camera
from locbench.formats.features_io import build_pair_matches
from locbench.geometry.rigid import (camera_center, look_at, quaternion_to_rotation,
                                     rotation_error_deg, rotation_to_quaternion)
from locbench.localization.pose_estimation import (FAILURE_REASONS, FEW_CORRESPONDENCES,
                                                   FEW_INLIERS, MODEL_TOO_SMALL, NOT_IN_MODEL,
                                                   PNP_FAILED, QueryResult, estimate_pose,
                                                   localize_with_global_map,
                                                   localize_with_local_model)
from locbench.geometry.sfm import pycolmap_camera

PNP = defaults.pose_estimation  # the default PnP options, with changes
# Task 2a's default options: PnP, the local model, its triangulation.
LOCAL = (defaults.pose_estimation("task2a"), defaults.local_model(), defaults.triangulation())
CAMERA = Camera("PINHOLE", 1024, 768, (800.0, 805.0, 512.5, 384.5))


def synthetic_correspondences(n_inliers=200, n_outliers=100, seed=0, camera=CAMERA):
    rng = np.random.default_rng(seed)
    center = np.array([3.0, -2.0, 1.5])
    R = look_at(center, [0.0, 5.0, 1.0])
    t = -R @ center
    cam = rng.uniform([-4, -3, 4], [4, 3, 20], (n_inliers + n_outliers, 3))
    points3D = (cam - t) @ R  # R^T (x_cam - t)
    points2D = pycolmap_camera(camera).img_from_cam(cam)
    outlier = np.zeros(len(cam), bool)
    outlier[n_inliers:] = True
    points2D[outlier] = rng.uniform([0, 0], [camera.width, camera.height], (n_outliers, 2))
    return points2D, points3D, rotation_to_quaternion(R), t, outlier


def test_estimate_pose_recovers_an_exact_pose():
    p2, p3, q, t, outlier = synthetic_correspondences()
    qvec, tvec, inliers = estimate_pose(p2, p3, CAMERA, PNP(seed=3))
    np.testing.assert_allclose(tvec, t, atol=1e-6)
    assert rotation_error_deg(quaternion_to_rotation(qvec), quaternion_to_rotation(q)) < 1e-6
    assert np.all(inliers[~outlier])
    assert inliers[outlier].sum() <= 2  # a random point may land within 12 px by chance


def test_estimate_pose_with_distortion():
    camera = Camera("SIMPLE_RADIAL", 1024, 768, (800.0, 512.5, 384.5, -0.08))
    p2, p3, q, t, _ = synthetic_correspondences(n_outliers=0, camera=camera)
    qvec, tvec, _ = estimate_pose(p2, p3, camera, PNP())
    np.testing.assert_allclose(tvec, t, atol=1e-6)
    # The same points through the undistorted model do not fit as well.
    pinhole = Camera("SIMPLE_PINHOLE", 1024, 768, (800.0, 512.5, 384.5))
    _, _, inliers = estimate_pose(p2, p3, pinhole, PNP(ransac_threshold_px=1.0, min_inliers=4))
    assert inliers.sum() < len(p2)


def test_a_pose_most_candidates_disagree_with_is_rejected_by_the_inlier_ratio():
    """COLMAP's abs_pose_min_inlier_ratio: 200 inliers among 2200 candidates is 9%."""
    p2, p3, *_ = synthetic_correspondences(n_inliers=200, n_outliers=2000, seed=4)
    assert estimate_pose(p2, p3, CAMERA, PNP(min_inlier_ratio=0.05)) is not None
    assert estimate_pose(p2, p3, CAMERA, PNP(min_inlier_ratio=0.2)) is None


def test_estimate_pose_rejects_too_little_evidence():
    p2, p3, *_ = synthetic_correspondences(n_inliers=3, n_outliers=0)
    assert estimate_pose(p2, p3, CAMERA, PNP()) is None  # pycolmap alone returns a pose here
    assert estimate_pose(p2, p3, CAMERA, PNP(min_inliers=3)) is None  # four is the floor
    assert pycolmap.estimate_and_refine_absolute_pose(p2, p3, pycolmap_camera(CAMERA)) is not None
    rng = np.random.default_rng(1)
    noise2 = rng.uniform([0, 0], [1024, 768], (300, 2))
    noise3 = rng.uniform(-10, 10, (300, 3)) + [0, 0, 15]
    assert estimate_pose(noise2, noise3, CAMERA, PNP()) is None
    # 30 true correspondences among 300 outliers: enough at min_inliers = 30, not at 40.
    p2, p3, *_ = synthetic_correspondences(n_inliers=30, n_outliers=0)
    both2, both3 = np.vstack([p2, noise2]), np.vstack([p3, noise3])
    assert estimate_pose(both2, both3, CAMERA, PNP(seed=0)) is not None
    assert estimate_pose(both2, both3, CAMERA, PNP(min_inliers=40)) is None


def test_estimate_pose_is_deterministic_for_a_seed():
    p2, p3, *_ = synthetic_correspondences(n_inliers=60, n_outliers=240, seed=4)
    p2 = p2 + np.random.default_rng(0).normal(scale=1.0, size=p2.shape)  # noisy: RANSAC matters
    a = estimate_pose(p2, p3, CAMERA, PNP(seed=7))
    b = estimate_pose(p2, p3, CAMERA, PNP(seed=7))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_estimate_pose_input_errors():
    with pytest.raises(ValueError, match="2D points but"):
        estimate_pose(np.zeros((5, 2)), np.zeros((4, 3)), CAMERA, PNP())
    with pytest.raises(ValueError, match="ransac_threshold_px"):
        estimate_pose(np.zeros((5, 2)), np.zeros((5, 3)), CAMERA, PNP(ransac_threshold_px=0))


# -- Strecha ---------------------------------------------------------------------------------------

def _errors(ds, result):
    query = ds.image(result.name)
    if not result.localized:
        return np.inf, np.inf
    return (float(np.linalg.norm(camera_center(result.qvec, result.tvec) - query.center)),
            rotation_error_deg(quaternion_to_rotation(result.qvec), query.rotation))


def _query_matches(root, k):
    """PairMatches of every query with its k nearest mapping images (no verification)."""
    ds, feats = data.dataset(root), data.features(root)
    pairs = sorted({(q.name, n) for q in ds.queries
                    for n in data.nearest_mapping_images(root, q.name, k)})
    per_pair = [data.mutual_nn(feats[a], feats[b]) for a, b in pairs]
    return build_pair_matches(pairs, per_pair, [np.ones(len(m)) for m in per_pair])


def _report(task, ds, results, seconds):
    rows = [(r.name, r.status, r.reason, r.n_inliers, *(round(e, 4) for e in _errors(ds, r)))
            for r in results]
    ok = sum(1 for r in results if _errors(ds, r)[0] < 0.25 and _errors(ds, r)[1] < 2.0)
    print(f"\n{task}: {ok}/{len(results)} within (0.25 m, 2 deg), "
          f"{seconds / len(results):.3f} s/query (matches precomputed)")
    for row in rows:
        print("   ", row)
    return ok


@pytest.mark.slow
def test_task2b_global_map_on_strecha(strecha_root):
    root = data.root_of(strecha_root)
    ds, feats = data.dataset(root), data.features(root)
    index = data.global_index(root)
    matches = _query_matches(root, 5)
    start = time.perf_counter()
    results = [localize_with_global_map(q.name, feats[q.name], ds.camera_of(q),
                                        data.nearest_mapping_images(root, q.name, 5), index,
                                        feats, matches, PNP())
               for q in ds.queries]
    ok = _report("Task 2b, k=5", ds, results, time.perf_counter() - start)
    assert ok >= 9
    position = [_errors(ds, r)[0] for r in results]
    assert np.median(position) < 0.05
    for r in results:
        assert r.n_retrieved_used == 5 and r.n_inliers >= 30
        assert r.n_correspondences <= r.n_matches
        json.dumps(r.to_dict())
        assert r.to_query_pose(("all",)).localized
    # A Reconstruction instead of its index, and a match callable instead of stored matches.
    q = ds.queries[0]
    again = localize_with_global_map(
        q.name, feats[q.name], ds.camera_of(q), data.nearest_mapping_images(root, q.name, 5),
        data.global_map(root), feats, data.mutual_nn, PNP())
    np.testing.assert_array_equal(again.qvec, results[0].qvec)
    assert again.n_inliers == results[0].n_inliers


@pytest.mark.slow
def test_task2a_local_model_on_strecha(strecha_root):
    root = data.root_of(strecha_root)
    ds, feats = data.dataset(root), data.features(root)
    db_matches = data.global_matches(root)  # the top-5 stay in one scene: all pairs are there
    matches = _query_matches(root, 5)
    start = time.perf_counter()
    results = [localize_with_local_model(q.name, feats[q.name], ds.camera_of(q),
                                         data.nearest_mapping_images(root, q.name, 5), feats, ds,
                                         db_matches, matches, *LOCAL)
               for q in ds.queries]
    ok = _report("Task 2a, k=5", ds, results, time.perf_counter() - start)
    assert ok >= 9
    for r in results:
        assert r.n_retrieved_used >= 2 and r.n_model_points >= 30


def test_failure_reasons(strecha_root):
    root = data.root_of(strecha_root)
    ds, feats = data.dataset(root), data.features(root)
    index = data.global_index(root)
    q = ds.queries[0]
    args = (q.name, feats[q.name], ds.camera_of(q))
    near = data.nearest_mapping_images(root, q.name, 5)

    r = localize_with_global_map(*args, [im.name for im in ds.queries[1:4]], index, feats,
                                 data.mutual_nn, PNP())
    assert (r.status, r.reason, r.n_retrieved_used) == ("failed", NOT_IN_MODEL, 0)
    assert r.qvec is None

    r = localize_with_global_map(*args, near, index, feats,
                                 lambda f0, f1: np.zeros((0, 2), int), PNP())
    assert (r.reason, r.n_retrieved_used, r.n_correspondences) == (FEW_CORRESPONDENCES, 5, 0)

    def wrong(f0, f1):  # as many matches as usual, but shuffled
        m = data.mutual_nn(f0, f1)
        return np.stack([m[:, 0], np.random.default_rng(0).permutation(m[:, 1])], axis=1)

    r = localize_with_global_map(*args, near, index, feats, wrong, PNP())
    assert r.reason in (FEW_INLIERS, PNP_FAILED) and r.n_correspondences > 300, r

    db = data.global_matches(root)
    r = localize_with_local_model(*args, near[:1], feats, ds, db, data.mutual_nn, *LOCAL)
    assert r.reason == MODEL_TOO_SMALL
    r = localize_with_local_model(*args, [near[0], near[0]], feats, ds, db, data.mutual_nn,
                                  *LOCAL)
    assert r.reason == MODEL_TOO_SMALL  # the same image twice is one image
    # Two images of different scenes: the pair exists but has no verified match.
    other = next(im.name for im in ds.mapping if im.name.split("/")[0] != near[0].split("/")[0])
    pair = tuple(sorted((near[0], other)))
    empty = build_pair_matches([pair], [np.zeros((0, 2), int)], [np.zeros(0)], [np.zeros(0, bool)])
    r = localize_with_local_model(*args, [near[0], other], feats, ds, empty, data.mutual_nn,
                                  *LOCAL)
    assert r.reason == MODEL_TOO_SMALL
    with pytest.raises(KeyError, match="lack 1 of the 1 pairs"):
        localize_with_local_model(*args, [near[0], other], feats, ds, db, data.mutual_nn, *LOCAL)
    r = localize_with_local_model(*args, near, feats, ds, db, data.mutual_nn, PNP(),
                                  defaults.local_model(min_model_points=10 ** 6),
                                  defaults.triangulation())
    assert r.reason == MODEL_TOO_SMALL and r.n_model_points > 1000

    with pytest.raises(TypeError, match="ransac_threshold"):
        PNP(ransac_threshold=4)  # a misspelt option is an error, not silently ignored
    assert {NOT_IN_MODEL, MODEL_TOO_SMALL, FEW_CORRESPONDENCES, FEW_INLIERS,
            PNP_FAILED} == set(FAILURE_REASONS)
    row = QueryResult("x", reason=MODEL_TOO_SMALL).to_query_pose(("night",)).row()
    assert row[2:4] == ["failed", MODEL_TOO_SMALL]
