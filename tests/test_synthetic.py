"""Synthetic scenes: determinism, kapture round trip, exact depth and visibility, night, SIFT."""
import functools
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from locbench import synthetic
from locbench.synthetic import generate, renderer, views
from locbench.formats.kapture import read_kapture_dataset, read_observed_points
from locbench.synthetic import (SCENE_KINDS, SUBSETS, build_scene, generate_scene, intrinsics,
                                render, scene_extent, view_rng, visible_points)

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

SEED = 5
SMALL = dict(seed=SEED, n_mapping=100, n_query=6, width=160, height=120)


@functools.lru_cache(maxsize=None)
def scene_of(kind):
    return build_scene(kind, SEED)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """Every kind with the default database (neighbour spacing as by default), small images."""
    root = tmp_path_factory.mktemp("synthetic")
    out = {}
    for kind in SCENE_KINDS:
        summary = generate_scene(kind, root / kind, **SMALL)
        dataset = read_kapture_dataset(kind, root / kind,
                                       {s: f"subsets/{s}.txt" for s in SUBSETS[kind]})
        out[kind] = (root / kind, summary, dataset)
    return out


def read_groundtruth(kapture_root):
    """Image name -> {point id: (x, y)} from observations.txt and the groundtruth keypoints."""
    observed = {}
    lines = (Path(kapture_root) / "reconstruction" / "observations.txt").read_text().splitlines()
    keypoints = {}
    for line in lines:
        if line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(",")]
        point, kind = int(fields[0]), fields[1]
        assert kind == "groundtruth"
        for name, feature in zip(fields[2::2], fields[3::2]):
            if name not in keypoints:
                raw = (Path(kapture_root) / "reconstruction" / "keypoints" / "groundtruth"
                       / f"{name}.kpt").read_bytes()
                keypoints[name] = np.frombuffer(raw, "<f4").reshape(-1, 2)
            observed.setdefault(name, {})[point] = keypoints[name][int(feature)]
    return observed


def sift_inliers(image_a, image_b):
    sift = cv2.SIFT_create()
    ka, da = sift.detectAndCompute(cv2.cvtColor(image_a, cv2.COLOR_BGR2GRAY), None)
    kb, db = sift.detectAndCompute(cv2.cvtColor(image_b, cv2.COLOR_BGR2GRAY), None)
    pairs = cv2.BFMatcher().knnMatch(da, db, k=2)
    good = [m for m, n in pairs if m.distance < 0.8 * n.distance]
    pa = np.float32([ka[m.queryIdx].pt for m in good])
    pb = np.float32([kb[m.trainIdx].pt for m in good])
    cv2.setRNGSeed(0)
    _, mask = cv2.findFundamentalMat(pa, pb, cv2.FM_RANSAC, 1.0, 0.999)
    return int(mask.sum()), len(good)


def test_bad_parameters_name_the_parameter(tmp_path):
    with pytest.raises(ValueError, match="kind"):
        generate_scene("forest", tmp_path / "x")
    for name in ("n_mapping", "n_query", "width", "height"):
        with pytest.raises(ValueError, match=name):
            generate_scene("indoor", tmp_path / "x", **{name: 0})
    with pytest.raises(ValueError, match="n_query"):
        generate_scene("handheld", tmp_path / "x", n_query=1)   # two subsets need two queries
    with pytest.raises(ValueError, match="kind"):
        build_scene("forest", 0)
    with pytest.raises(ValueError, match="condition"):
        render(scene_of("indoor"), intrinsics(64, 48), np.eye(3), np.zeros(3), 64, 48, "night")
    assert not (tmp_path / "x").exists()


def tree_bytes(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(Path(root).rglob("*"))
            if p.is_file()}


def test_same_seed_gives_identical_files(tmp_path, fresh_scenes):
    """Three builds of their own (no session cache): the same seed gives the same bytes."""
    args = dict(n_mapping=4, n_query=3, width=96, height=72)
    generate_scene("indoor", tmp_path / "a", seed=11, **args)
    generate_scene("indoor", tmp_path / "b", seed=11, **args)
    generate_scene("indoor", tmp_path / "c", seed=12, **args)
    a, b, c = (tree_bytes(tmp_path / x) for x in "abc")
    assert a.keys() == b.keys()
    assert sum(name.endswith(".jpg") for name in a) == 7
    for name in a:
        assert a[name] == b[name], name
    for name in ("mapping/sensors/trajectories.txt", "query/sensors/trajectories.txt",
                 "query/sensors/records_data/query/all/0000.jpg"):
        assert a[name] != c[name], name
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name or ".old-" in p.name]


def test_failed_run_leaves_no_complete_looking_folder(tmp_path, monkeypatch):
    stale = tmp_path / "scene.tmp-999999999"        # a killed run's leftovers (no such pid)
    (stale / "mapping").mkdir(parents=True)
    calls = []
    real = synthetic.visible_points

    def fail_third(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("killed")
        return real(*args, **kwargs)

    monkeypatch.setattr(generate, "visible_points", fail_third)
    with pytest.raises(RuntimeError, match="killed"):
        generate_scene("indoor", tmp_path / "scene", n_mapping=4, n_query=2, width=64, height=48)
    assert not (tmp_path / "scene").exists()
    assert list(tmp_path.iterdir()) == []             # stale and own temporary folders removed


def test_reader_reads_counts_subsets_and_exact_poses(small):
    for kind, (root, summary, dataset) in small.items():
        assert len(dataset.mapping) == 100 and len(dataset.queries) == 6
        assert dataset.subsets == SUBSETS[kind]
        per_subset = 6 // len(SUBSETS[kind])
        for subset in SUBSETS[kind]:
            names = [q.name for q in dataset.queries_in(subset)]
            assert len(names) == per_subset
            assert all(n.startswith(f"query/{subset}/") for n in names)
            listed = (root / "subsets" / f"{subset}.txt").read_text().split()
            assert listed == names
        assert summary["queries_per_subset"] == {s: per_subset for s in SUBSETS[kind]}
        assert dataset.has_query_poses
        (camera,) = set(dataset.cameras.values())
        assert camera.model == "PINHOLE" and (camera.width, camera.height) == (160, 120)
        K = intrinsics(160, 120)
        np.testing.assert_array_equal(camera.calibration_matrix(), K)
        # The pose read back is the one rendered with: re-rendering gives the same JPEG bytes.
        scene = scene_of(kind)
        views = [(0, dataset.mapping[0]), (57, dataset.mapping[57])]
        if kind != "indoor":   # indoor queries get occluders and degradations after rendering
            views.append((100 + per_subset, dataset.queries_in(SUBSETS[kind][1])[0]))
        for index, image in views:
            condition = image.subsets[0] if image.subsets else "day"
            rendered, _ = render(scene, K, image.rotation, image.tvec, 160, 120, condition,
                                 view_rng(kind, SEED, index))
            ok, jpeg = cv2.imencode(".jpg", rendered, [cv2.IMWRITE_JPEG_QUALITY, 95])
            assert jpeg.tobytes() == Path(image.path).read_bytes(), (kind, image.name)
        extent = scene_extent(scene)
        assert summary["extent_m"] == pytest.approx(extent, abs=1e-3)
        # Three squares side by side (132 m); a winding 300 m street; a 60 m corridor.
        low, high = {"handheld": (125, 150), "driving": (300, 340), "indoor": (58, 70)}[kind]
        assert low < extent < high, (kind, extent)


def test_visible_points_agree_with_rendered_depth(small):
    for kind, (root, summary, dataset) in small.items():
        scene = scene_of(kind)
        K = intrinsics(160, 120)
        observed = {**read_groundtruth(root / "mapping"), **read_groundtruth(root / "query")}
        assert set(observed) == {im.name for im in dataset.images}
        ids_by_reader = read_observed_points(root / "mapping")
        assert {k: set(v) for k, v in observed.items() if k.startswith("db/")} == ids_by_reader
        checked = hidden = n_images = 0
        for image in dataset.images[::5]:
            n_images += 1
            points = observed[image.name]
            ids = np.array(sorted(points))
            _, depth = render(scene, K, image.rotation, image.tvec, 160, 120, "day")
            cam = scene.points[ids] @ image.rotation.T + image.tvec
            z = cam[:, 2]
            uv = cam[:, :2] / z[:, None] * K[0, 0] + K[:2, 2]
            np.testing.assert_allclose(uv, np.array([points[i] for i in ids]), atol=1e-3)
            rendered = depth[np.floor(uv[:, 1]).astype(int), np.floor(uv[:, 0]).astype(int)]
            assert np.all(z > 0)
            assert np.all(np.abs(rendered - z) <= 0.03 * z), (kind, image.name)
            checked += len(ids)
            # Points inside the view that are not observed: hidden by nearer surfaces.
            all_cam = scene.points @ image.rotation.T + image.tvec
            with np.errstate(divide="ignore", invalid="ignore"):
                all_uv = all_cam[:, :2] / all_cam[:, 2:] * K[0, 0] + K[:2, 2]
            inside = (all_cam[:, 2] > 0.1) & (all_uv >= 0).all(1) & (all_uv[:, 0] < 160)
            inside &= all_uv[:, 1] < 120
            hidden += int(inside.sum()) - len(ids)
        assert checked > 100 * n_images
        assert hidden > 0, kind
        assert summary["mean_visible_points_mapping"] > 150, (kind, summary)
        # Corridor queries look anywhere, often along the walls (beyond 55 degrees).
        assert summary["mean_visible_points_query"] > 100, (kind, summary)


def test_query_occluders_hide_points():
    scene = scene_of("indoor")
    K = intrinsics(320, 240)
    R = views._rotation(np.pi / 2, 0.0)
    t = -R @ np.array([20.0, 0.0, 1.6])
    image, trace = renderer._render(scene, K, R, t, 320, 240, "day", None)
    clear, _ = visible_points(scene, K, R, t, 320, 240, trace.depth, trace.drawn)
    occluded_depth = trace.depth.copy()
    renderer._add_occluders(image.copy(), occluded_depth, K, R, np.random.default_rng(1), 4)
    covered = occluded_depth < trace.depth
    assert 0.02 < covered.mean() < 0.9
    kept, uv = visible_points(scene, K, R, t, 320, 240, occluded_depth, trace.drawn)
    assert set(kept) < set(clear)
    removed = np.setdiff1d(clear, kept)
    cam = scene.points[removed] @ R.T + t
    px = (cam[:, :2] / cam[:, 2:] * K[0, 0] + K[:2, 2]).astype(int)
    assert covered[px[:, 1], px[:, 0]].all()   # every lost point is under an occluder
    assert len(removed) > 10


def test_night_is_a_different_illumination_not_a_darker_copy():
    scene = scene_of("handheld")
    K = intrinsics(320, 240)
    R = views._rotation(0.3, np.radians(8))
    t = -R @ np.array([8.0, 3.0, 1.6])
    day, depth_day = render(scene, K, R, t, 320, 240, "day", np.random.default_rng(0))
    night, depth_night = render(scene, K, R, t, 320, 240, "night", np.random.default_rng(0))
    np.testing.assert_array_equal(depth_day, depth_night)
    surface = np.isfinite(depth_day)
    d = cv2.GaussianBlur(day.astype(np.float32), (0, 0), 2)[surface]
    n = cv2.GaussianBlur(night.astype(np.float32), (0, 0), 2)[surface]
    assert n.mean() < 0.8 * d.mean()
    ratio = n.mean(0) / d.mean(0)                        # per channel (B, G, R)
    assert ratio[2] > 1.15 * ratio[0]                    # sodium light: a shift to orange
    lum_ratio = (n.mean(1) + 1) / (d.mean(1) + 1)
    assert lum_ratio.std() / lum_ratio.mean() > 0.3      # lamps and windows: not a global scale
    brighter = (night.astype(int).sum(2) > day.astype(int).sum(2) + 60)[surface]
    assert brighter.mean() > 0.005                       # lit windows and shop fronts


def test_sift_matches_between_neighbouring_database_views(small):
    for kind, (root, summary, dataset) in small.items():
        scene = scene_of(kind)
        K = intrinsics(640, 480)
        a, b = dataset.mapping[10], dataset.mapping[11]
        image_a, _ = render(scene, K, a.rotation, a.tvec, 640, 480, "day", view_rng(kind, SEED, 10))
        image_b, _ = render(scene, K, b.rotation, b.tvec, 640, 480, "day", view_rng(kind, SEED, 11))
        inliers, matches = sift_inliers(image_a, image_b)
        print(f"{kind}: SIFT {matches} ratio-test matches, {inliers} F-RANSAC inliers "
              f"between {a.name} and {b.name}")
        assert inliers >= 100, (kind, inliers, matches)


def test_default_size_generation(tmp_path):
    start = time.perf_counter()
    summary = generate_scene("handheld", tmp_path / "handheld", seed=SEED)
    seconds = time.perf_counter() - start
    print(f"default-size handheld scene (100 + 40 images, 640x480) in {seconds:.1f} s "
          f"(build {summary['seconds_build']} s): {summary}")
    assert summary["n_mapping"] == 100 and summary["n_query"] == 40
    assert summary["queries_per_subset"] == {"day": 20, "night": 20}
    records = tmp_path / "handheld" / "mapping" / "sensors" / "records_data"
    image_a = cv2.imread(str(records / "db" / "0020.jpg"))
    image_b = cv2.imread(str(records / "db" / "0021.jpg"))
    assert image_a.shape == (480, 640, 3)
    inliers, matches = sift_inliers(image_a, image_b)
    print(f"handheld db/0020-db/0021 on the written JPEGs: {matches} matches, {inliers} inliers")
    assert inliers >= 100


def test_depth_is_exact_on_the_ground_and_infinite_in_the_sky():
    scene = scene_of("handheld")
    K = intrinsics(200, 150)
    center = np.array([-6.0, 4.0, 1.7])
    for pitch in (-35.0, 35.0):
        R = views._rotation(2.0, np.radians(pitch), np.radians(5.0))
        t = -R @ center
        _, depth = render(scene, K, R, t, 200, 150)
        x, y = np.meshgrid((np.arange(200) + 0.5 - K[0, 2]) / K[0, 0],
                           (np.arange(150) + 0.5 - K[1, 2]) / K[1, 1])
        ray_world = np.stack([x, y, np.ones_like(x)], -1) @ R      # R^T d for each pixel
        with np.errstate(divide="ignore"):
            ground = -center[2] / ray_world[..., 2]                 # camera z of the hit (d_z = 1)
        on_ground = (ground > 0) & np.isclose(depth, ground, rtol=1e-5)
        if pitch < 0:
            assert on_ground.mean() > 0.4                           # most of a downward view
            # where a downward ray does not end on the ground, something nearer is in front
            other = (ground > 0) & ~on_ground
            assert np.all(depth[other] < ground[other])
        else:
            sky = np.isinf(depth)
            assert sky.mean() > 0.2
            assert np.all(ray_world[..., 2][sky] > 0)              # only rays going upwards


def test_every_scene_of_the_default_config_builds():
    """The default config's scenes, training split included, with their seeds and layouts (the
    corridor of train-indoor once looped for ever on its wall's last sliver). A scene that
    another test of the session built already (the acceptance tests build all six) is read
    back from the session's cache (tests/helpers/scene_cache.py)."""
    import signal

    import yaml

    from conftest import REPO

    config = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    scenes = [e for e in config["datasets"].values() if e["format"] == "synthetic"]
    assert any(e.get("role") == "training" for e in scenes)

    def too_long(signum, frame):
        raise TimeoutError("build_scene ran for over 120 s")

    previous = signal.signal(signal.SIGALRM, too_long)
    try:
        for entry in scenes:
            signal.alarm(120)
            scene = build_scene(entry["scene"], entry["seed"], entry.get("layout"))
            signal.alarm(0)
            assert scene.n_quads > 0
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def test_layouts_change_the_place():
    """A training split takes other places than the evaluated scenes: more squares, another
    street length, another corridor with other shop templates."""
    three = build_scene("handheld", 1)
    four = build_scene("handheld", 1, {"squares": 4})
    assert len(three.layout["centres"]) == 3 and len(four.layout["centres"]) == 4
    street = build_scene("driving", 2, {"street_length": 150})
    assert street.layout["length"] == 150.0
    mall = build_scene("indoor", 3, {"corridor_length": 80, "storefronts": 4})
    assert mall.layout["length"] == 80.0 and mall.n_quads > build_scene("indoor", 3).n_quads
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['towers'\]"):
        build_scene("handheld", 1, {"towers": 2})
    with pytest.raises(ValueError, match=r"layout.squares: must be a number in \[1, 12\]"):
        build_scene("handheld", 1, {"squares": 0})


def test_the_session_cache_gives_fresh_copies_of_the_library_build(monkeypatch):
    """What conftest installs for build_scene (tests/helpers/scene_cache.py): the library's
    scene, byte for byte, a new copy on each call."""
    import pickle

    from helpers import scene_cache

    monkeypatch.setattr(scene_cache, "_stored", {})
    monkeypatch.setattr(scene_cache, "_bytes", 0)
    assert synthetic.build_scene is scene_cache.cached_build_scene
    assert generate.build_scene is scene_cache.cached_build_scene
    expected = pickle.dumps(scene_cache.ORIGINAL("indoor", 3, {"storefronts": 2}))
    first = scene_cache.cached_build_scene("indoor", 3, {"storefronts": 2})   # built, stored
    assert pickle.dumps(first) == expected
    first.points[:] = 0.0                                                    # its caller's
    second = scene_cache.cached_build_scene("indoor", 3, {"storefronts": 2})  # read back
    assert second is not first and len(scene_cache._stored) == 1
    assert pickle.dumps(second) == expected
    with pytest.raises(ValueError, match="kind"):
        scene_cache.cached_build_scene("forest", 0)
    assert len(scene_cache._stored) == 1
