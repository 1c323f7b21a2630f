"""kapture as the toolkit ships it: rigs naming absent sensors, and keypoints, descriptors,
global features and matches in kapture-localization's layout (``local_features/``,
``global_features/`` beside the kaptures) and kapture 1.1's (``reconstruction/``), as folders
and as ``<kind>.tar``. The ``kapture`` package (1.1.12) is the reference where it can be run:
those tests fail under CI when it is missing, and are skipped elsewhere."""
from __future__ import annotations

import os

import numpy as np
import pytest

from helpers.kapture_layouts import HEADER, build_dataset, matches_items, write_feature_folder
from locbench.formats.dataset import DatasetError
from locbench.formats.features_io import FeatureFileError
from locbench.formats.kapture import read_kapture_dataset
from locbench.formats.kapture_features import find_feature_folder, read_kapture_matches
from locbench.local_features.precomputed import PrecomputedFeatures
from locbench.formats.precomputed import read_precomputed_descriptors

MAPPING = ["fountain-P11/0000.jpg", "fountain-P11/0001.jpg", "Herz-Jesus-P25/0000.jpg"]
QUERY = ["fountain-P11/0002.jpg", "Herz-Jesus-P25/0002.jpg"]


def require_kapture():
    """The reference implementation; fail under CI without it, skip elsewhere."""
    try:
        import kapture  # noqa: F401
        import kapture.io.csv  # noqa: F401
    except ImportError as error:
        message = (f"the kapture package (pip install kapture==1.1.12, see environment.txt) is "
                   f"needed as the reference reader: {error}")
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return kapture


@pytest.fixture(scope="module", params=[False, True], ids=["folders", "tar"])
def downloader_dataset(request, strecha_root, tmp_path_factory):
    root = tmp_path_factory.mktemp("downloader") / "strecha-small"
    written = build_dataset(strecha_root, root, MAPPING, QUERY, layout="local_features",
                            as_tar=request.param)
    return root, written, request.param


def _pairs(written):
    return list(written["matches"])


# -- rigs -------------------------------------------------------------------------------------

def test_rig_naming_absent_sensors_still_poses_its_camera(downloader_dataset):
    root, written, _ = downloader_dataset
    dataset = read_kapture_dataset("small", root)
    assert [im.name for im in dataset.mapping] == MAPPING
    # The rig also names lidar_top and imu, which sensors.txt lacks: ignored, as kapture does.
    np.testing.assert_allclose(dataset.image(MAPPING[0]).pose, written["poses"][MAPPING[0]],
                               atol=1e-9)
    # The other images keep their own trajectories.
    assert all(dataset.image(n).pose is not None for n in MAPPING[1:])


def test_rig_without_any_dataset_camera(downloader_dataset, tmp_path):
    import shutil

    root, _, _ = downloader_dataset
    copy = tmp_path / "copy"
    shutil.copytree(root / "mapping" / "sensors", copy / "mapping" / "sensors", symlinks=True)
    shutil.copytree(root / "query" / "sensors", copy / "query" / "sensors", symlinks=True)
    rigs = copy / "mapping" / "sensors" / "rigs.txt"
    rigs.write_text(HEADER + "platform, lidar_top, 1, 0, 0, 0, 0, 0, 1.5\n"
                    "platform, imu, 1, 0, 0, 0, 0, 0, 0\n")
    trajectories = (copy / "mapping" / "sensors" / "trajectories.txt").read_text().splitlines()
    line = next(n for n, l in enumerate(trajectories, start=1) if ", platform," in l)
    with pytest.raises(DatasetError, match=rf"mapping image 'fountain-P11/0000.jpg' .* has no "
                       rf"pose: .*trajectories.txt, line {line} gives the pose of rig 'platform', "
                       r"but that rig has none of the cameras .*'imu', 'lidar_top'"):
        read_kapture_dataset("small", copy)
    # A rig id that is also a sensor id is an error, as in kapture.
    rigs.write_text(HEADER + "cam_fountain-P11, lidar_top, 1, 0, 0, 0, 0, 0, 0\n")
    with pytest.raises(DatasetError, match=r"rigs.txt, line 2: rig id 'cam_fountain-P11' is also "
                       "a sensor id"):
        read_kapture_dataset("small", copy)


def test_rigs_and_trajectories_as_kapture_reads_them(downloader_dataset):
    kapture = require_kapture()
    from kapture.io.csv import kapture_from_dir

    root, _, _ = downloader_dataset
    reference = kapture_from_dir(str(root / "mapping"))
    assert set(reference.rigs["platform"]) == {"cam_fountain-P11"}  # absent sensors dropped
    dataset = read_kapture_dataset("small", root)
    for timestamp, sensor in reference.records_camera.key_pairs():
        name = reference.records_camera[timestamp, sensor]
        if (timestamp, sensor) in reference.trajectories:
            pose = reference.trajectories[timestamp, sensor]
        else:
            rig_pose = reference.trajectories[timestamp, "platform"]
            pose = kapture.PoseTransform.compose([reference.rigs["platform", sensor], rig_pose])
        ours, theirs = dataset.image(name).qvec, np.array(pose.r_raw)
        np.testing.assert_allclose(ours * np.sign(ours[0]), theirs * np.sign(theirs[0]),
                                   atol=1e-9)
        np.testing.assert_allclose(dataset.image(name).tvec, pose.t_raw, atol=1e-9)


# -- kapture-localization's layout ------------------------------------------------------------

def test_local_features_beside_the_kaptures(downloader_dataset):
    root, written, _ = downloader_dataset
    reader = PrecomputedFeatures({"kapture_roots": [str(root)], "keypoints_type": "sift_300"})
    try:
        assert reader.dim == 128
        for name in MAPPING + QUERY:
            f = reader[name]
            np.testing.assert_array_equal(f.keypoints, written["keypoints"][name][:, :2])
            d = written["descriptors"][name].astype(np.float32)
            np.testing.assert_allclose(f.descriptors, d / np.linalg.norm(d, axis=1, keepdims=True),
                                       atol=1e-6)
        with pytest.raises(FileNotFoundError, match="entry-P10/0000.jpg.*sift_300"):
            reader["entry-P10/0000.jpg"]
    finally:
        reader.close()


def test_global_features_beside_the_kaptures(downloader_dataset):
    root, written, _ = downloader_dataset
    mapping, query = read_precomputed_descriptors(root, MAPPING[::-1], QUERY)
    expected = np.concatenate([written["global"][n] for n in MAPPING[::-1]])
    np.testing.assert_allclose(mapping, expected / np.linalg.norm(expected, axis=1,
                                                                  keepdims=True), atol=1e-6)
    assert query.shape == (2, 48)
    # The type folder, and global_features/<type>, may be given directly.
    for path in (root / "global_features" / "thumb8x6" / "global_features",
                 root / "global_features" / "thumb8x6"):
        again, _ = read_precomputed_descriptors(path, MAPPING[::-1], QUERY)
        np.testing.assert_array_equal(again, mapping)
    with pytest.raises(FeatureFileError, match="no global feature for image 'entry-P10/0000.jpg'"):
        read_precomputed_descriptors(root, ["entry-P10/0000.jpg"], QUERY)


def test_matches_beside_the_kaptures(downloader_dataset):
    root, written, _ = downloader_dataset
    pairs = [(b, a) for a, b in _pairs(written)]  # either order is accepted
    reader = PrecomputedFeatures({"kapture_roots": [str(root)], "keypoints_type": "sift_300"})
    try:
        matches = read_kapture_matches([root], "sift_300", pairs,
                                       num_keypoints=reader.num_keypoints)
    finally:
        reader.close()
    assert len(matches) == len(pairs) and matches.inlier is None
    for (a, b), expected in written["matches"].items():
        assert a < b
        np.testing.assert_array_equal(matches.get(a, b), expected[:, :2].astype(np.int64))
        np.testing.assert_array_equal(matches.get(b, a), expected[:, 1::-1].astype(np.int64))
        np.testing.assert_allclose(matches.get_scores(a, b), expected[:, 2], rtol=1e-6)
    verified = read_kapture_matches(root, "sift_300", pairs[:1], method="NN_no_gv", verified=True)
    assert verified.inlier.all()
    absent = ("entry-P10/0000.jpg", MAPPING[0])
    with pytest.raises(FeatureFileError, match=r"no kapture matches for the pair "
                       r"\('entry-P10/0000.jpg', 'fountain-P11/0000.jpg'\)"):
        read_kapture_matches(root, "sift_300", [absent])
    partial = read_kapture_matches(root, "sift_300", [absent] + pairs[:1], allow_missing=True)
    assert len(partial) == 1 and absent not in partial
    with pytest.raises(FeatureFileError, match="matches of keypoints type 'superpoint'"):
        read_kapture_matches(root, "superpoint", pairs)


def test_matches_methods_must_be_named_when_several(tmp_path):
    a, b = MAPPING[0], MAPPING[1]
    nn = np.array([[0, 1, 0.5], [2, 3, 0.25], [4, 0, 0.125]])
    gv = nn[:2]
    base = tmp_path / "local_features" / "sift_300"
    write_feature_folder(base / "NN_no_gv/matches", "matches", matches_items({(a, b): nn}),
                         "float64", None)
    write_feature_folder(base / "NN_colmap_gv/matches", "matches", matches_items({(a, b): gv}),
                         "float64", None)
    with pytest.raises(FeatureFileError, match=r"several methods \(NN_colmap_gv, NN_no_gv\)"):
        read_kapture_matches(tmp_path, "sift_300", [(a, b)])
    verified = read_kapture_matches(tmp_path, "sift_300", [(a, b)], method="NN_colmap_gv",
                                    verified=True)
    np.testing.assert_array_equal(verified.get(a, b, inliers_only=True), gv[:, :2])
    # local_features/<type> given directly, with its method.
    raw = read_kapture_matches(base, None, [(b, a)], method="NN_no_gv")
    np.testing.assert_array_equal(raw.get(b, a), nn[:, 1::-1])
    with pytest.raises(FeatureFileError, match=r"keypoint index 4 of image "
                       r"'fountain-P11/0000.jpg', which has 3 keypoints"):
        read_kapture_matches(tmp_path, "sift_300", [(a, b)], method="NN_no_gv",
                             num_keypoints={a: 3, b: 9})
    # Bad contents name the file.
    bad = base / "NN_colmap_gv/matches" / f"{a}.overlapping" / f"{b}.matches"
    bad.write_bytes(np.array([[0.5, 1, 0.1]]).tobytes())
    with pytest.raises(FeatureFileError, match=rf"{b}.matches: keypoint indices must be"):
        read_kapture_matches(tmp_path, "sift_300", [(a, b)], method="NN_colmap_gv")
    bad.write_bytes(b"\0" * 20)
    with pytest.raises(FeatureFileError, match=r"20 bytes is not a whole number of rows of 3"):
        read_kapture_matches(tmp_path, "sift_300", [(a, b)], method="NN_colmap_gv")


def test_downloader_layout_as_kapture_reads_it(downloader_dataset):
    require_kapture()
    from kapture.io.binary import array_from_file
    from kapture.io.csv import (descriptors_config_from_file, global_features_config_from_file,
                                keypoints_config_from_file)
    from kapture.io.features import guess_feature_name_from_path
    from kapture.io.tar import TarHandler

    root, written, as_tar = downloader_dataset
    base = root / "local_features" / "sift_300"
    # kapture-localization links these folders into proxy kaptures under the type it guesses.
    assert guess_feature_name_from_path(str(base / "keypoints")) == "sift_300"
    assert guess_feature_name_from_path(str(base / "NN_no_gv" / "matches")) == "sift_300"
    assert guess_feature_name_from_path(str(root / "global_features/thumb8x6/global_features")) \
        == "thumb8x6"
    kconf = keypoints_config_from_file(str(base / "keypoints" / "keypoints.txt"))
    dconf = descriptors_config_from_file(str(base / "descriptors" / "descriptors.txt"))
    gconf = global_features_config_from_file(
        str(root / "global_features/thumb8x6/global_features/global_features.txt"))
    assert (dconf.keypoints_type, dconf.dsize, gconf.dsize) == ("sift_300", 128, 48)

    def reference(folder, kind, name, dtype, dsize):
        if as_tar:
            with TarHandler(str(folder / f"{kind}.tar")) as tar:
                return tar.get_array_from_tar(name, dtype, dsize)
        return array_from_file(str(folder / name), dtype, dsize)

    reader = PrecomputedFeatures({"kapture_roots": [str(root)], "keypoints_type": "sift_300"})
    try:
        for name in MAPPING + QUERY:
            k = reference(base / "keypoints", "keypoints", name + ".kpt", kconf.dtype, kconf.dsize)
            np.testing.assert_array_equal(reader[name].keypoints, k[:, :2])
            d = reference(base / "descriptors", "descriptors", name + ".desc", dconf.dtype,
                          dconf.dsize).astype(np.float32)
            np.testing.assert_allclose(reader[name].descriptors,
                                       d / np.linalg.norm(d, axis=1, keepdims=True), atol=1e-6)
    finally:
        reader.close()
    mapping, _ = read_precomputed_descriptors(root, MAPPING, QUERY)
    for i, name in enumerate(MAPPING):
        g = reference(root / "global_features/thumb8x6/global_features", "global_features",
                      name + ".gfeat", gconf.dtype, gconf.dsize)[0]
        np.testing.assert_allclose(mapping[i], g / np.linalg.norm(g), atol=1e-6)
    matches = read_kapture_matches(root, "sift_300", _pairs(written))
    for a, b in _pairs(written):
        m = reference(base / "NN_no_gv" / "matches", "matches", f"{a}.overlapping/{b}.matches",
                      np.float64, 3)
        np.testing.assert_array_equal(matches.get(a, b), m[:, :2].astype(np.int64))


# -- kapture 1.1's reconstruction/ --------------------------------------------------------------

@pytest.fixture(scope="module", params=[False, True], ids=["folders", "tar"])
def reconstruction_dataset(request, strecha_root, tmp_path_factory):
    root = tmp_path_factory.mktemp("reconstruction") / "strecha-small"
    written = build_dataset(strecha_root, root, MAPPING, QUERY, layout="reconstruction",
                            as_tar=request.param, with_rig=False)
    return root, written, request.param


def test_reconstruction_layout(reconstruction_dataset):
    root, written, _ = reconstruction_dataset
    reader = PrecomputedFeatures({"kapture_roots": [str(root / "mapping"), str(root / "query")],
                                  "keypoints_type": "sift_300"})
    by_dataset = PrecomputedFeatures({"kapture_roots": [str(root)], "keypoints_type": "sift_300"})
    try:
        for name in MAPPING + QUERY:
            np.testing.assert_array_equal(reader[name].keypoints,
                                          written["keypoints"][name][:, :2])
            np.testing.assert_array_equal(by_dataset[name].descriptors, reader[name].descriptors)
    finally:
        reader.close()
        by_dataset.close()
    mapping, query = read_precomputed_descriptors(root, MAPPING, QUERY, feature_type="thumb8x6")
    g = written["global"][QUERY[1]][0]
    np.testing.assert_allclose(query[1], g / np.linalg.norm(g), atol=1e-6)
    matches = read_kapture_matches([root / "mapping", root / "query"], "sift_300",
                                   _pairs(written))
    for (a, b), m in written["matches"].items():
        np.testing.assert_array_equal(matches.get(a, b), m[:, :2].astype(np.int64))


def test_reconstruction_layout_as_kapture_reads_it(reconstruction_dataset):
    require_kapture()
    from kapture.io.csv import get_all_tar_handlers, kapture_from_dir
    from kapture.io.features import (get_global_features_fullpath, get_keypoints_fullpath,
                                     get_matches_fullpath, image_global_features_from_file,
                                     image_keypoints_from_file, image_matches_from_file)

    root, written, as_tar = reconstruction_dataset
    mapping_root = str(root / "mapping")
    with get_all_tar_handlers(mapping_root) as tars:
        data = kapture_from_dir(mapping_root, tar_handlers=tars)
        assert set(data.keypoints) == {"sift_300"} and set(data.matches) == {"sift_300"}
        assert set(data.keypoints["sift_300"]) == set(MAPPING)
        # kapture keeps the matches between images of this kapture (mapping-mapping pairs).
        assert set(data.matches["sift_300"]) == {(a, b) for a, b in written["matches"]
                                                 if a in MAPPING and b in MAPPING}
        features = PrecomputedFeatures({"kapture_roots": [mapping_root],
                                        "keypoints_type": "sift_300"})
        try:
            kconf = data.keypoints["sift_300"]
            for name in MAPPING:
                k = image_keypoints_from_file(
                    get_keypoints_fullpath("sift_300", mapping_root, name, tars), kconf.dtype,
                    kconf.dsize)
                np.testing.assert_array_equal(features[name].keypoints, k[:, :2])
        finally:
            features.close()
        gconf = data.global_features["thumb8x6"]
        ours, _ = read_precomputed_descriptors(root, MAPPING, QUERY, feature_type="thumb8x6")
        for i, name in enumerate(MAPPING):
            g = image_global_features_from_file(
                get_global_features_fullpath("thumb8x6", mapping_root, name, tars), gconf.dtype,
                gconf.dsize)[0]
            np.testing.assert_allclose(ours[i], g / np.linalg.norm(g), atol=1e-6)
        matches = read_kapture_matches(mapping_root, "sift_300", list(data.matches["sift_300"]))
        for pair in data.matches["sift_300"]:
            m = image_matches_from_file(get_matches_fullpath(pair, "sift_300", mapping_root, tars))
            np.testing.assert_array_equal(matches.get(*pair), m[:, :2].astype(np.int64))


def test_files_written_by_kapture_are_read(tmp_path, strecha_root):
    """kapture's own writers (folder and append-mode tar) -> this project's readers."""
    require_kapture()
    import kapture
    from kapture.io.csv import descriptors_to_file, keypoints_to_file
    from kapture.io.features import (get_descriptors_fullpath, get_keypoints_fullpath,
                                     get_matches_fullpath, image_descriptors_to_file,
                                     image_keypoints_to_file, image_matches_to_file)
    from kapture.io.tar import TarCollection, TarHandler

    rng = np.random.default_rng(3)
    root = str(tmp_path / "kap")
    k = {n: rng.uniform(0, 500, (7, 2)).astype(np.float32) for n in MAPPING}
    d = {n: rng.normal(size=(7, 16)).astype(np.float32) for n in MAPPING}
    keypoints_to_file(os.path.join(root, "reconstruction/keypoints/r2d2/keypoints.txt"),
                      kapture.Keypoints("r2d2", np.float32, 2, set(MAPPING)))
    descriptors_to_file(os.path.join(root, "reconstruction/descriptors/r2d2/descriptors.txt"),
                        kapture.Descriptors("r2d2", np.float32, 16, "r2d2", "L2", set(MAPPING)))
    tar_path = os.path.join(root, "reconstruction/descriptors/r2d2/descriptors.tar")
    with TarHandler(tar_path, "a") as tar:
        tars = TarCollection(descriptors={"r2d2": tar})
        for n in MAPPING:
            image_keypoints_to_file(get_keypoints_fullpath("r2d2", root, n), k[n])
            image_descriptors_to_file(get_descriptors_fullpath("r2d2", root, n, tars), d[n])
    pair = (MAPPING[0], MAPPING[1])
    m = np.array([[0, 3, 0.5], [2, 1, 0.25]], np.float64)
    image_matches_to_file(get_matches_fullpath(pair, "r2d2", root), m)
    reader = PrecomputedFeatures({"kapture_roots": [root], "keypoints_type": "r2d2"})
    try:
        for n in MAPPING:
            np.testing.assert_array_equal(reader[n].keypoints, k[n])
            np.testing.assert_allclose(reader[n].descriptors,
                                       d[n] / np.linalg.norm(d[n], axis=1, keepdims=True),
                                       atol=1e-6)
    finally:
        reader.close()
    matches = read_kapture_matches(root, "r2d2", [pair[::-1]])
    np.testing.assert_array_equal(matches.get(*pair), [[0, 3], [2, 1]])


def test_feature_folder_errors(tmp_path):
    write_feature_folder(tmp_path / "local_features/a/keypoints", "keypoints", {}, "float32",
                         "a, float32, 2")
    write_feature_folder(tmp_path / "local_features/b/keypoints", "keypoints", {}, "float32",
                         "b, float32, 2")
    with pytest.raises(FeatureFileError, match="holds keypoints of types a, b; name one"):
        find_feature_folder(tmp_path, "keypoints")
    assert find_feature_folder(tmp_path, "keypoints", "c") is None
    (tmp_path / "local_features/a/keypoints/keypoints.txt").write_text(HEADER + "a, str, 2\n")
    with pytest.raises(FeatureFileError, match=r"keypoints.txt: dtype 'str' is not numeric"):
        find_feature_folder(tmp_path, "keypoints", "a").dtype_and_size()
    (tmp_path / "local_features/a/descriptors").mkdir()
    (tmp_path / "local_features/a/descriptors/descriptors.tar").write_bytes(b"not a tar")
    with pytest.raises(FeatureFileError, match=r"descriptors.tar: not a readable tar archive"):
        find_feature_folder(tmp_path, "descriptors", "a")


def test_several_query_kaptures_become_subsets(strecha_root, tmp_path):
    """Aachen Day-Night v1.1 as kapture's downloader installs it: query_day/ and query_night/."""
    from helpers.kapture_layouts import link_kapture_sensors

    link_kapture_sensors(strecha_root / "mapping", tmp_path / "mapping", MAPPING)
    link_kapture_sensors(strecha_root / "query", tmp_path / "query_day", QUERY[:1])
    link_kapture_sensors(strecha_root / "query", tmp_path / "query_night", QUERY[1:])
    dataset = read_kapture_dataset("aachen-like", tmp_path,
                                   query_dirs=["query_day", "query_night"])
    assert dataset.subsets == ["query_day", "query_night"]
    assert [im.name for im in dataset.queries_in("query_night")] == QUERY[1:]
    with pytest.raises(DatasetError, match=r"query_all: missing; a dataset needs its query "
                       r"kapture \(query_all/\)"):
        read_kapture_dataset("aachen-like", tmp_path, query_dirs=["query_all"])
