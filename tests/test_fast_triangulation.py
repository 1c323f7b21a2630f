"""The in-memory known-pose triangulator of Task 2a's local models (sfm.triangulate_tracks_known_
poses), against exact synthetic data and against the COLMAP path on Strecha."""
import time

import numpy as np
import pytest

from tools.harness import defaults
from helpers import strecha_sfm as data
from locbench.formats.dataset import Camera
from locbench.formats.features_io import LocalFeatures, build_pair_matches
from locbench.geometry.rigid import (camera_center, look_at, quaternion_to_rotation,
                                     rotation_error_deg, rotation_to_quaternion)
from locbench.localization.pose_estimation import localize_with_local_model
from locbench.geometry.sfm import (LOCAL_MODEL_SETTINGS, MapIndex, PosedImage, model_statistics,
                                   posed_images, pycolmap_camera, triangulate_known_poses,
                                   triangulate_tracks_known_poses)

PINHOLE = Camera("PINHOLE", 640, 480, (500.0, 505.0, 320.5, 240.5))
FILTERS = defaults.triangulation  # the default filters, with changes
RADIAL = Camera("SIMPLE_RADIAL", 640, 480, (500.0, 320.5, 240.5, -0.06))


def synthetic_scene(camera=PINHOLE, n_points=300, n_images=5, n_outliers=20, seed=0,
                    depth=(8.0, 14.0), baseline=1.0):
    """Points seen by every camera; keypoints shuffled per image; every pair matched with all
    true matches plus ``n_outliers`` random ones (all flagged as verified inliers)."""
    rng = np.random.default_rng(seed)
    points = rng.uniform([-3, -2, depth[0]], [3, 2, depth[1]], (n_points, 3))
    images, features, point_of = [], {}, {}
    target = [0.0, 0.0, float(np.mean(depth))]
    for i in range(n_images):
        centre = np.array([(i - (n_images - 1) / 2) * baseline, 0.3 * i * baseline, 0.0])
        R = look_at(centre, target)
        t = -R @ centre
        name = f"im{i}"
        images.append(PosedImage(name, camera, rotation_to_quaternion(R), t))
        xy = pycolmap_camera(camera).img_from_cam(points @ R.T + t)
        order = rng.permutation(n_points)  # keypoint j of this image sees point order[j]
        point_of[name] = order
        features[name] = LocalFeatures(xy[order], np.zeros((n_points, 0), np.float32),
                                       np.ones(n_points, np.float32))
    keypoint_of = {name: np.argsort(order) for name, order in point_of.items()}
    pairs, per_pair = [], []
    for i in range(n_images):
        for j in range(i + 1, n_images):
            a, b = f"im{i}", f"im{j}"
            true = np.stack([keypoint_of[a], keypoint_of[b]], axis=1)
            wrong = rng.integers(0, n_points, (n_outliers, 2))
            pairs.append((a, b))
            per_pair.append(np.vstack([true, wrong]))
    matches = build_pair_matches(pairs, per_pair, [np.ones(len(m)) for m in per_pair],
                                 [np.ones(len(m), bool) for m in per_pair])
    return images, features, matches, pairs, points, point_of


def _check_exact(index, images, points, point_of, atol):
    for im in images:
        lookup = index.point_of_keypoint[im.name]
        seen = np.flatnonzero(lookup >= 0)
        # Every observation belongs to the right point: no outlier match got into a track.
        np.testing.assert_allclose(index.coordinates(lookup[seen]), points[point_of[im.name][seen]],
                                   atol=atol)


@pytest.mark.parametrize("camera", [PINHOLE, RADIAL], ids=["pinhole", "simple_radial"])
def test_exact_points_and_outliers_rejected(camera):
    images, features, matches, pairs, points, point_of = synthetic_scene(camera)
    index = triangulate_tracks_known_poses(images, features, matches, pairs, FILTERS())
    assert isinstance(index, MapIndex)
    _check_exact(index, images, points, point_of, 1e-6)
    # 200 wrong matches joined most true tracks; splitting them recovers (nearly) every point.
    assert index.num_points >= 295
    assert len(np.unique(index.point_ids)) == index.num_points
    for im in images:
        assert len(index.observed_points(im.name)) >= 295


def test_without_outliers_every_point_is_recovered():
    images, features, matches, pairs, points, point_of = synthetic_scene(n_outliers=0, seed=3)
    index = triangulate_tracks_known_poses(images, features, matches, pairs, FILTERS())
    assert index.num_points == len(points)
    _check_exact(index, images, points, point_of, 1e-6)


def test_noise_and_filters():
    images, features, matches, pairs, points, point_of = synthetic_scene(n_outliers=0, seed=1)
    rng = np.random.default_rng(5)
    noisy = {name: LocalFeatures(f.keypoints + rng.normal(scale=0.5, size=f.keypoints.shape),
                                 f.descriptors, f.scores) for name, f in features.items()}
    index = triangulate_tracks_known_poses(images, noisy, matches, pairs, FILTERS())
    assert index.num_points >= 0.97 * len(points)
    row = index.point_of_keypoint["im0"]
    seen = np.flatnonzero(row >= 0)
    error = np.linalg.norm(index.coordinates(row[seen]) - points[point_of["im0"][seen]], axis=1)
    assert np.median(error) < 0.05  # 0.5 px at 500 px focal, 8-14 m, 1 m baselines
    # A strict reprojection threshold drops observations (and points) that a loose one keeps.
    strict = triangulate_tracks_known_poses(images, noisy, matches, pairs,
                                            FILTERS(max_reprojection_error_px=0.3))
    assert strict.num_points < index.num_points
    # Two-view tracks only (two images): kept by default, dropped with ignore_two_view_tracks.
    two = [p for p in pairs if p == ("im0", "im1")]
    assert triangulate_tracks_known_poses(images[:2], features, matches, two,
                                          FILTERS()).num_points > 250
    assert triangulate_tracks_known_poses(images[:2], features, matches, two,
                                          FILTERS(ignore_two_view_tracks=True)).num_points == 0


def test_triangulation_angle_filter():
    # 1 cm baselines at 8-14 m: rays within ~0.3 degrees, below the 1.5 degree default.
    images, features, matches, pairs, *_ = synthetic_scene(n_outliers=0, baseline=0.01)
    assert triangulate_tracks_known_poses(images, features, matches, pairs,
                                          FILTERS()).num_points == 0
    loose = triangulate_tracks_known_poses(images, features, matches, pairs,
                                           FILTERS(min_triangulation_angle_deg=0.01))
    assert loose.num_points > 250


def test_input_errors():
    images, features, matches, pairs, *_ = synthetic_scene(n_points=20, n_outliers=0)
    unverified = build_pair_matches(pairs, [matches.get(*p) for p in pairs],
                                    [np.ones(20) for _ in pairs])
    with pytest.raises(ValueError, match="not verified"):
        triangulate_tracks_known_poses(images, features, unverified, pairs, FILTERS())
    with pytest.raises(ValueError, match="not among the images"):
        triangulate_tracks_known_poses(images[:2], features, matches, pairs, FILTERS())
    short = dict(features, im1=LocalFeatures(features["im1"].keypoints[:5],
                                             features["im1"].descriptors[:5],
                                             features["im1"].scores[:5]))
    with pytest.raises(ValueError, match="do not belong together"):
        triangulate_tracks_known_poses(images, short, matches, pairs, FILTERS())
    empty = build_pair_matches(pairs, [np.zeros((0, 2), int) for _ in pairs],
                               [np.zeros(0) for _ in pairs], [np.zeros(0, bool) for _ in pairs])
    index = triangulate_tracks_known_poses(images, features, empty, pairs, FILTERS())
    assert index.num_points == 0 and len(index.observed_points("im0")) == 0


# -- Strecha: against the COLMAP path ----------------------------------------------------------

def _reprojection_errors(index: MapIndex, posed, feats) -> np.ndarray:
    errors = []
    for im in posed:
        lookup = index.point_of_keypoint[im.name]
        seen = np.flatnonzero(lookup >= 0)
        R = quaternion_to_rotation(im.qvec)
        in_camera = index.coordinates(lookup[seen]) @ R.T + im.tvec
        assert np.all(in_camera[:, 2] > 0)
        projected = pycolmap_camera(im.camera).img_from_cam(in_camera)
        errors.append(np.linalg.norm(projected - feats[im.name].keypoints[seen], axis=1))
    return np.concatenate(errors)


@pytest.mark.slow
def test_local_model_matches_colmap_on_strecha(strecha_root):
    root = data.root_of(strecha_root)
    ds, feats = data.dataset(root), data.features(root)
    db = data.global_matches(root)
    for query in (ds.queries[0], ds.queries[-1]):
        names = data.nearest_mapping_images(root, query.name, 5)
        pairs = [(a, b) if a < b else (b, a) for i, a in enumerate(names) for b in names[i + 1:]]
        posed = posed_images(ds, None, names)
        fast = triangulate_tracks_known_poses(posed, feats, db, pairs, FILTERS())
        colmap = triangulate_known_poses(posed, None, feats, db, pairs, FILTERS(),
                                         settings=LOCAL_MODEL_SETTINGS)
        stats = model_statistics(colmap)
        errors = _reprojection_errors(fast, posed, feats)
        print(f"\n{query.name}: fast {fast.num_points} points, median error "
              f"{np.median(errors):.3f} px; COLMAP {stats['num_points']} points, "
              f"{stats['median_reprojection_error_px']:.3f} px")
        assert abs(fast.num_points / stats["num_points"] - 1) <= 0.3
        assert np.median(errors) < 1.0
        assert errors.max() <= 4.0 + 1e-9


def _within(ds, r):
    if not r.localized:
        return False
    query = ds.image(r.name)
    return (np.linalg.norm(camera_center(r.qvec, r.tvec) - query.center) < 0.25
            and rotation_error_deg(quaternion_to_rotation(r.qvec), query.rotation) < 2.0)


@pytest.mark.slow
def test_task2a_fast_localizes_strecha_as_colmap_does(strecha_root):
    root = data.root_of(strecha_root)
    ds, feats = data.dataset(root), data.features(root)
    db = data.global_matches(root)  # the top-5 stay in one scene: all their pairs are there
    top = {q.name: data.nearest_mapping_images(root, q.name, 5) for q in ds.queries}
    pairs = sorted({(q, n) for q, names in top.items() for n in names})
    per_pair = [data.mutual_nn(feats[a], feats[b]) for a, b in pairs]
    query_matches = build_pair_matches(pairs, per_pair, [np.ones(len(m)) for m in per_pair])
    ok, seconds = {}, {}
    for triangulator in ("fast", "colmap"):
        start = time.perf_counter()
        results = [localize_with_local_model(q.name, feats[q.name], ds.camera_of(q), top[q.name],
                                             feats, ds, db, query_matches,
                                             defaults.pose_estimation("task2a"),
                                             defaults.local_model(triangulator=triangulator),
                                             FILTERS())
                   for q in ds.queries]
        seconds[triangulator] = (time.perf_counter() - start) / len(results)
        ok[triangulator] = sum(_within(ds, r) for r in results)
        assert all(r.n_model_points >= 30 for r in results)
    print(f"\nTask 2a k=5: within (0.25 m, 2 deg) fast {ok['fast']}/11 "
          f"({seconds['fast']:.3f} s/query), colmap {ok['colmap']}/11 "
          f"({seconds['colmap']:.3f} s/query)")
    assert ok["fast"] >= 10 and ok["fast"] >= ok["colmap"] - 1
    with pytest.raises(ValueError, match="unknown triangulator"):
        localize_with_local_model(ds.queries[0].name, feats[ds.queries[0].name],
                                  ds.camera_of(ds.queries[0]), top[ds.queries[0].name], feats,
                                  ds, db, query_matches, defaults.pose_estimation("task2a"),
                                  defaults.local_model(triangulator="ceres"), FILTERS())
