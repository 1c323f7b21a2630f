"""Triangulation with known poses (pycolmap 4.2.1), points-only bundle adjustment, model I/O."""
import json
import time

import numpy as np
import pycolmap
import pytest

from tools.harness import defaults
from helpers import strecha_sfm as data
from locbench.formats.dataset import Camera
from locbench.formats.features_io import (LocalFeatureReader, LocalFeatures, build_pair_matches,
                                          write_local_features)
from locbench.geometry.rigid import look_at, rotation_to_quaternion
from locbench.geometry.sfm import (ColmapSettings, MapIndex, PosedImage, TriangulationError,
                                   model_statistics, point_observations, pose_from_rigid,
                                   read_model, refine_points, reprojection_errors,
                                   triangulate_known_poses, write_model)

FILTERS = defaults.triangulation  # the default filters, with changes


# -- synthetic scenes: exact projections of known points -----------------------------------------

CAMERA = Camera("PINHOLE", 640, 480, (500.0, 510.0, 320.5, 240.5))


def synthetic_scene(n_cameras=4, n_points=300, seed=0):
    """Cameras on an arc looking at a cloud of points; keypoint i of every image is point i."""
    rng = np.random.default_rng(seed)
    points = rng.uniform([-2, -2, 8], [2, 2, 12], (n_points, 3))
    images, features = [], {}
    for c in range(n_cameras):
        angle = np.radians(-20 + 40 * c / max(n_cameras - 1, 1))
        center = np.array([10 * np.sin(angle), 0.3 * c, 10 - 10 * np.cos(angle)])
        R = look_at(center, [0, 0, 10], up=(0, -1, 0))
        t = -R @ center
        cam = points @ R.T + t
        K = CAMERA.calibration_matrix()
        xy = (cam @ K.T)[:, :2] / cam[:, 2:]
        assert np.all((xy > 0) & (xy < [CAMERA.width, CAMERA.height]))
        name = f"cam{c}.jpg"
        images.append(PosedImage(name, CAMERA, rotation_to_quaternion(R), t))
        features[name] = LocalFeatures(xy.astype(np.float32),
                                       np.zeros((n_points, 8), np.float32),
                                       np.ones(n_points, np.float32))
    return points, images, features


def identity_matches(names, n_points, inlier=True):
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    m = np.stack([np.arange(n_points)] * 2, axis=1)
    return pairs, build_pair_matches(pairs, [m] * len(pairs),
                                     [np.ones(n_points)] * len(pairs),
                                     [np.full(n_points, inlier)] * len(pairs))


def test_synthetic_points_are_recovered_exactly():
    points, images, features = synthetic_scene()
    pairs, matches = identity_matches([im.name for im in images], len(points))
    reconstruction = triangulate_known_poses(images, None, features, matches, pairs, FILTERS())
    stats = model_statistics(reconstruction)
    assert stats["num_points"] == len(points)
    assert stats["median_track_length"] == len(images)
    assert stats["mean_reprojection_error_px"] < 1e-4  # float32 keypoints: ~1e-5 px
    names = {image_id: image.name for image_id, image in reconstruction.images.items()}
    for point in reconstruction.points3D.values():
        # Keypoint index = index of the true point, whichever image the track is read from.
        truth = {el.point2D_idx for el in point.track.elements}
        assert len(truth) == 1
        np.testing.assert_allclose(point.xyz, points[truth.pop()], atol=1e-5)
    for image in reconstruction.images.values():
        q, t = pose_from_rigid(image.cam_from_world())
        given = next(im for im in images if im.name == names[image.image_id])
        np.testing.assert_allclose(t, given.tvec, atol=1e-12)
        np.testing.assert_allclose(q, given.qvec, atol=1e-12)


def test_features_from_an_hdf5_file(tmp_path):
    points, images, features = synthetic_scene(n_cameras=3)
    images = [PosedImage(f"scene/{im.name}", im.camera, im.qvec, im.tvec) for im in images]
    features = {f"scene/{name}": f for name, f in features.items()}
    write_local_features(tmp_path / "sift.h5", features)
    pairs, matches = identity_matches([im.name for im in images], len(points))
    with LocalFeatureReader(tmp_path / "sift.h5") as reader:
        reconstruction = triangulate_known_poses(images, None, reader, matches, pairs,
                                                 FILTERS())
    assert reconstruction.num_points3D() == len(points)


def test_two_image_model_keeps_two_view_tracks():
    points, images, features = synthetic_scene(n_cameras=2)
    pairs, matches = identity_matches([im.name for im in images], len(points))
    reconstruction = triangulate_known_poses(images, None, features, matches, pairs, FILTERS())
    assert reconstruction.num_points3D() == len(points)
    # COLMAP's incremental default drops every two-view track: with two images that is all of
    # them, which the point-count check reports instead of returning an empty model.
    with pytest.raises(TriangulationError, match="gave no 3D point"):
        triangulate_known_poses(images, None, features, matches, pairs,
                                FILTERS(ignore_two_view_tracks=True))


def test_empty_model_from_good_matches_is_an_error():
    """Three images taken from one centre: every match is right, but no ray pair has a
    triangulation angle, so no point can exist; that must not pass silently."""
    points, images, features = synthetic_scene(n_cameras=1)
    same = [PosedImage(f"view{i}.jpg", CAMERA, images[0].qvec, images[0].tvec) for i in range(3)]
    features = {im.name: features[images[0].name] for im in same}
    pairs, matches = identity_matches([im.name for im in same], len(points))
    with pytest.raises(TriangulationError, match="900 verified matches over 3 pairs"):
        triangulate_known_poses(same, None, features, matches, pairs, FILTERS())
    empty = triangulate_known_poses(same, None, features, matches, pairs, FILTERS(),
                                    settings=ColmapSettings(require_points=False))
    assert empty.num_points3D() == 0 and empty.num_reg_images() == 3


def test_bad_input_is_reported():
    points, images, features = synthetic_scene(n_cameras=2)
    pairs, matches = identity_matches([im.name for im in images], len(points))
    unverified = build_pair_matches(pairs, [matches.get(*pairs[0])], [matches.scores])
    with pytest.raises(ValueError, match="not verified"):
        triangulate_known_poses(images, None, features, unverified, pairs, FILTERS())
    with pytest.raises(ValueError, match="not among the images"):
        triangulate_known_poses(images, None, features, matches, [("cam0.jpg", "other.jpg")],
                                FILTERS())
    short = dict(features)
    short["cam1.jpg"] = LocalFeatures(features["cam1.jpg"].keypoints[:10],
                                      features["cam1.jpg"].descriptors[:10],
                                      features["cam1.jpg"].scores[:10])
    with pytest.raises(ValueError, match="has 10 keypoints"):
        triangulate_known_poses(images, None, short, matches, pairs, FILTERS())
    with pytest.raises(ValueError, match="unknown ba_loss"):
        ColmapSettings(ba_loss="l2")


# -- Strecha: the global map of Task 2b -----------------------------------------------------------

def test_strecha_global_map(strecha_root):
    root = data.root_of(strecha_root)
    ds = data.dataset(root)
    data.features(root)
    start = time.perf_counter()
    matches = data.global_matches(root)
    match_time = time.perf_counter() - start
    start = time.perf_counter()
    reconstruction = data.global_map(root)
    map_time = time.perf_counter() - start
    stats = model_statistics(reconstruction)
    print(f"\nStrecha global map: {len(data.global_pairs(root))} frustum pairs, "
          f"{int(matches.inlier.sum())} verified matches (SIFT+matching+verification "
          f"{match_time:.1f} s), triangulation+BA {map_time:.2f} s\n{json.dumps(stats, indent=1)}")
    assert stats["num_images_registered"] == len(ds.mapping) == 35
    assert stats["num_images_with_points"] == 35
    assert stats["num_points"] > 5000
    assert stats["mean_track_length"] > 2.5
    assert stats["median_reprojection_error_px"] < 1.5
    assert stats["mean_reprojection_error_px"] < 1.5
    errors = reprojection_errors(reconstruction)
    assert errors.max() <= 4.0 + 1e-6  # the filter's threshold
    # Registered at the dataset's poses, and every point in front of the cameras observing it.
    for image in reconstruction.images.values():
        truth = ds.image(image.name)
        P = image.cam_from_world().matrix()
        np.testing.assert_allclose(P[:, :3], truth.rotation, atol=1e-9)
        np.testing.assert_allclose(P[:, 3], truth.tvec, atol=1e-9)
        xyz = np.array([reconstruction.points3D[p.point3D_id].xyz
                        for p in image.get_observation_points2D()])
        assert np.all((xyz @ P[:, :3].T + P[:, 3])[:, 2] > 0)


@pytest.mark.slow
def test_bundle_adjustment_moves_points_only(strecha_root):
    root = data.root_of(strecha_root)
    reconstruction = triangulate_known_poses(data.dataset(root), None, data.features(root),
                                             data.global_matches(root), data.global_pairs(root),
                                             FILTERS(),
                                             settings=ColmapSettings(bundle_adjustment=False))
    before = pycolmap.Reconstruction(reconstruction)
    summary = refine_points(reconstruction)
    assert summary["usable"] and summary["final_cost"] <= summary["initial_cost"]
    for image_id, image in reconstruction.images.items():
        np.testing.assert_allclose(image.cam_from_world().matrix(),
                                   before.images[image_id].cam_from_world().matrix(),
                                   atol=1e-9, rtol=0)
    for camera_id, camera in reconstruction.cameras.items():
        np.testing.assert_array_equal(camera.params, before.cameras[camera_id].params)
    moved = np.array([np.linalg.norm(p.xyz - before.points3D[i].xyz)
                      for i, p in reconstruction.points3D.items()])
    assert moved.max() > 0  # it did something
    assert np.median(moved) < 0.01  # ... and only refined (metres; the scenes are ~10 m)
    assert (np.median(reprojection_errors(reconstruction))
            <= np.median(reprojection_errors(before)) + 1e-9)


def test_point_observations_and_index_agree(strecha_root):
    root = data.root_of(strecha_root)
    reconstruction = data.global_map(root)
    observed = point_observations(reconstruction)
    index = MapIndex.from_reconstruction(reconstruction)
    assert set(observed) == {im.name for im in data.dataset(root).mapping}
    for name, points in observed.items():
        assert points == set(index.observed_points(name).tolist())
        assert len(index.point_of_keypoint[name]) == len(data.features(root)[name])
    some = next(iter(reconstruction.points3D.values()))
    el = some.track.elements[0]
    name = reconstruction.images[el.image_id].name
    point_id = index.points_of(name, np.array([el.point2D_idx]))[0]
    np.testing.assert_array_equal(index.coordinates([point_id])[0], some.xyz)


def test_map_index_file_reads_back_as_built_from_the_model(strecha_root, tmp_path):
    """index.npz (written beside the global map) is the index Task 2b would build from the
    model, read without the model; a wrong file is an error that names it."""
    root = data.root_of(strecha_root)
    built = MapIndex.from_reconstruction(data.global_map(root))
    built.write(tmp_path / "maps" / "index.npz")
    back = MapIndex.read(tmp_path / "maps" / "index.npz")
    assert sorted(back.point_of_keypoint) == sorted(built.point_of_keypoint)
    for name, lookup in built.point_of_keypoint.items():
        np.testing.assert_array_equal(back.point_of_keypoint[name], lookup)
    np.testing.assert_array_equal(back.point_ids, built.point_ids)
    np.testing.assert_array_equal(back.xyz, built.xyz)
    some = built.observed_points(next(iter(built.point_of_keypoint)))[:5]
    np.testing.assert_array_equal(back.coordinates(some), built.coordinates(some))
    (tmp_path / "text.npz").write_text("not an archive")
    with pytest.raises(ValueError, match=r"text\.npz: not a map index"):
        MapIndex.read(tmp_path / "text.npz")
    np.savez(tmp_path / "partial.npz", names=np.array(["a"]), offsets=np.array([0, 1]))
    with pytest.raises(ValueError, match=r"partial\.npz: .*missing array\(s\) \['point_of_keypoint'"):
        MapIndex.read(tmp_path / "partial.npz")
    np.savez(tmp_path / "bad.npz", names=np.array(["a", "b"]), offsets=np.array([0, 1]),
             point_of_keypoint=np.array([-1]), point_ids=np.array([0]), xyz=np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"bad\.npz: inconsistent map index \(2 images, 2 offsets"):
        MapIndex.read(tmp_path / "bad.npz")


def test_write_and_read_model(strecha_root, tmp_path):
    root = data.root_of(strecha_root)
    reconstruction = data.global_map(root)
    folder = tmp_path / "maps" / "sift"
    write_model(reconstruction, folder)
    write_model(reconstruction, folder)  # replacing an existing model
    assert sorted(p.name for p in (tmp_path / "maps").iterdir()) == ["sift"]
    back = read_model(folder)
    assert model_statistics(back) == model_statistics(reconstruction)
    write_model(reconstruction, tmp_path / "text", text=True)
    assert (tmp_path / "text" / "points3D.txt").is_file()
    assert read_model(tmp_path / "text").num_points3D() == reconstruction.num_points3D()
    with pytest.raises(FileNotFoundError, match="not found"):
        read_model(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="not a COLMAP model"):
        read_model(tmp_path / "empty")


def test_local_model_cost(strecha_root):
    """Task 2a's per-query model: the database round trip of triangulate_points is cheap."""
    root = data.root_of(strecha_root)
    ds = data.dataset(root)
    timings = {}
    for k in (5, 10):
        names = [im.name for im in ds.mapping if im.name.startswith("Herz-Jesus")][:k]
        pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
        start = time.perf_counter()
        for _ in range(3):
            reconstruction = triangulate_known_poses(ds.mapping, ds.cameras, data.features(root),
                                                     data.global_matches(root), pairs,
                                                     FILTERS())
        timings[k] = (time.perf_counter() - start) / 3
        assert model_statistics(reconstruction)["num_images_with_points"] == k
    print(f"\nlocal model (triangulation + BA): k=5 {timings[5]:.3f} s, k=10 {timings[10]:.3f} s")
    assert timings[10] < 5.0
