"""hloc interchange: its HDF5 layouts (global descriptors, local features, matches) and pairs
lists, written by locbench.formats.hloc and read back with plain h5py following hloc's layout, and
written with plain h5py as hloc does and read by locbench.formats.hloc; converters both ways; and
VPR-methods-evaluation's saved descriptors as precomputed global descriptors."""
from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from locbench.formats.features_io import (FeatureFileError, LocalFeatureReader, LocalFeatures,
                                          build_pair_matches, read_global_descriptors, read_matches,
                                          write_global_descriptors, write_local_features,
                                          write_matches)
from locbench.formats.hloc import (global_descriptors_to_hloc, hloc_to_global_descriptors,
                                   hloc_to_local_features, hloc_to_pair_matches,
                                   local_features_to_hloc, pair_key, pair_matches_to_hloc,
                                   read_hloc_features, read_hloc_global_descriptors,
                                   read_hloc_matches, read_hloc_pairs, retrieval_to_hloc_pairs,
                                   write_hloc_features, write_hloc_global_descriptors,
                                   write_hloc_matches, write_hloc_pairs)
from locbench.formats.precomputed import detect_layout, read_precomputed_descriptors
from locbench.retrieval.ranking import Retrieval

NAMES = ["db/1.jpg", "db/sub/2.jpg", "query/night/3.jpg", "top.jpg"]


def _read_ours(path, names):
    with LocalFeatureReader(path) as reader:
        return {n: reader[n] for n in names}


def _hloc_names_to_pair(name0, name1):
    """hloc.utils.parsers.names_to_pair, written out from its documented behaviour."""
    return name0.replace("/", "-") + "/" + name1.replace("/", "-")


# -- global descriptors -----------------------------------------------------------------------

def test_global_descriptors_written_in_hlocs_layout(tmp_path):
    rng = np.random.default_rng(0)
    desc = rng.normal(size=(4, 16)).astype(np.float32)
    path = tmp_path / "global-feats-megaloc.h5"
    write_hloc_global_descriptors(path, NAMES, desc)
    with h5py.File(path, "r") as h5:  # hloc's pairs_from_retrieval.get_descriptors reads this
        for name, row in zip(NAMES, desc):
            np.testing.assert_array_equal(h5[name]["global_descriptor"][()], row)
            assert h5[name]["global_descriptor"].shape == (16,)
        assert isinstance(h5["db"]["sub"], h5py.Group)  # '/' nests groups
    np.testing.assert_array_equal(read_hloc_global_descriptors(path, NAMES[::-1]), desc[::-1])


def test_hloc_written_global_descriptors_plug_in_as_precomputed(tmp_path):
    rng = np.random.default_rng(1)
    desc = rng.normal(size=(4, 8)).astype(np.float16)  # hloc's default as_half
    path = tmp_path / "feats.h5"
    with h5py.File(path, "w") as h5:
        for name, row in zip(NAMES, desc):
            h5.create_group(name).create_dataset("global_descriptor", data=row)
    assert detect_layout(path) == "hloc"
    mapping, query = read_precomputed_descriptors(path, ["db/sub/2.jpg", "db/1.jpg"],
                                                  ["query/night/3.jpg"])
    expected = desc[1].astype(np.float32)
    np.testing.assert_allclose(mapping[0], expected / np.linalg.norm(expected), rtol=1e-6)
    assert query.shape == (1, 8)
    # Database and queries in two files (hloc's db_descriptors).
    q_path = tmp_path / "queries.h5"
    write_hloc_global_descriptors(q_path, ["q.jpg"], rng.normal(size=(1, 8)))
    _, q = read_precomputed_descriptors(path, ["db/1.jpg"], ["q.jpg"], query_path=q_path)
    assert q.shape == (1, 8)
    with pytest.raises(FeatureFileError, match=r"no global descriptor for image 'db/9.jpg'"):
        read_precomputed_descriptors(path, ["db/9.jpg"], ["top.jpg"])
    with pytest.raises(FeatureFileError, match="unknown layout"):
        read_precomputed_descriptors(path, ["db/1.jpg"], ["top.jpg"], layout="netvlad")


def test_global_descriptor_converters_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    db, q = rng.normal(size=(2, 6)), rng.normal(size=(2, 6))
    db, q = [(x / np.linalg.norm(x, axis=1, keepdims=True)).astype(np.float32) for x in (db, q)]
    ours = tmp_path / "descriptors.h5"
    write_global_descriptors(ours, NAMES[:2], db, NAMES[2:], q)
    hloc = tmp_path / "hloc.h5"
    global_descriptors_to_hloc(ours, hloc)
    with h5py.File(hloc, "r") as h5:
        np.testing.assert_array_equal(h5["query/night/3.jpg/global_descriptor"][()], q[0])
    back = tmp_path / "back.h5"
    hloc_to_global_descriptors(hloc, back, NAMES[:2], NAMES[2:])
    data = read_global_descriptors(back)
    assert data["mapping"][0] == NAMES[:2]
    np.testing.assert_allclose(data["query"][1], q, atol=1e-6)


# -- local features ---------------------------------------------------------------------------

def _features(rng, n, d=8):
    k = rng.uniform(0.5, 300.5, (n, 2)).astype(np.float32)
    desc = rng.normal(size=(n, d)).astype(np.float32)
    return LocalFeatures(k, desc / np.linalg.norm(desc, axis=1, keepdims=True),
                         rng.uniform(0, 1, n).astype(np.float32))


def test_local_features_written_in_hlocs_layout(tmp_path):
    rng = np.random.default_rng(3)
    features = {"db/1.jpg": _features(rng, 5), "query/night/3.jpg": _features(rng, 3)}
    sizes = {"db/1.jpg": (768, 512), "query/night/3.jpg": (640, 480)}
    path = tmp_path / "feats-superpoint.h5"
    write_hloc_features(path, features, sizes)
    with h5py.File(path, "r") as h5:
        for name, f in features.items():
            group = h5[name]
            # hloc: OpenCV pixel centres (COLMAP - 0.5), descriptors (D, N), image_size (W, H)
            np.testing.assert_allclose(group["keypoints"][()], f.keypoints - 0.5, atol=1e-5)
            assert group["descriptors"].shape == (8, len(f))
            np.testing.assert_array_equal(group["descriptors"][()], f.descriptors.T)
            np.testing.assert_array_equal(group["scores"][()], f.scores)
            np.testing.assert_array_equal(group["image_size"][()], sizes[name])
    back = read_hloc_features(path)
    for name, f in features.items():
        np.testing.assert_allclose(back[name].keypoints, f.keypoints, atol=1e-5)
        np.testing.assert_array_equal(back[name].descriptors, f.descriptors)
    with pytest.raises(FeatureFileError, match="no image size for image 'db/1.jpg'"):
        write_hloc_features(tmp_path / "x.h5", features, {})
    assert not (tmp_path / "x.h5").exists()


def test_hloc_written_local_features_are_read(tmp_path):
    rng = np.random.default_rng(4)
    path = tmp_path / "feats.h5"
    kp = rng.uniform(0, 100, (6, 2)).astype(np.float16)
    desc = rng.normal(size=(32, 6)).astype(np.float16)  # (D, N) as hloc stores it
    with h5py.File(path, "w") as h5:  # as hloc's extract_features writes with as_half
        group = h5.create_group("db/1.jpg")
        group.create_dataset("keypoints", data=kp)
        group.create_dataset("descriptors", data=desc)
        group.create_dataset("scores", data=np.ones(6, np.float16))
        group.create_dataset("image_size", data=np.array([768, 512]))
        group["keypoints"].attrs["uncertainty"] = 1.0
        bad = h5.create_group("bad.jpg")
        bad.create_dataset("keypoints", data=kp)
        bad.create_dataset("descriptors", data=desc.T)  # (N, D): not hloc's
    f = read_hloc_features(path, ["db/1.jpg"])["db/1.jpg"]
    np.testing.assert_allclose(f.keypoints, kp.astype(np.float32) + 0.5)
    assert f.descriptors.shape == (6, 32) and f.descriptors.dtype == np.float32
    np.testing.assert_array_equal(f.descriptors, desc.T.astype(np.float32))
    with pytest.raises(FeatureFileError, match=r"bad.jpg.*stored \(N, D\); hloc stores \(D, N\)"):
        read_hloc_features(path, ["bad.jpg"])
    with pytest.raises(FeatureFileError, match="no local features for image 'nope.jpg'"):
        read_hloc_features(path, ["nope.jpg"])
    ours = tmp_path / "ours.h5"
    hloc_to_local_features(path, ours, ["db/1.jpg"])
    again = _read_ours(ours, ["db/1.jpg"])["db/1.jpg"]
    np.testing.assert_array_equal(again.keypoints, f.keypoints)


def test_local_features_converters_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    features = {n: _features(rng, 4 + i) for i, n in enumerate(NAMES)}
    ours = tmp_path / "sift.h5"
    write_local_features(ours, features, attrs={"feature": "sift"})
    hloc = tmp_path / "hloc.h5"
    local_features_to_hloc(ours, hloc, {n: (768, 512) for n in NAMES})
    back = tmp_path / "back.h5"
    hloc_to_local_features(hloc, back)
    again = _read_ours(back, NAMES)
    for n, f in features.items():
        np.testing.assert_allclose(again[n].keypoints, f.keypoints, atol=1e-5)
        np.testing.assert_array_equal(again[n].descriptors, f.descriptors)
        np.testing.assert_array_equal(again[n].scores, f.scores)


# -- matches ----------------------------------------------------------------------------------

def _pair_matches():
    pairs = [("db/1.jpg", "db/sub/2.jpg"), ("db/1.jpg", "query/night/3.jpg")]
    per_pair = [np.array([[0, 2], [3, 0], [4, 1]]), np.array([[1, 1]])]
    scores = [np.array([0.9, 0.5, 0.25]), np.array([0.75])]
    inlier = [np.array([True, False, True]), np.array([True])]
    return build_pair_matches(pairs, per_pair, scores, inlier)


def test_matches_written_in_hlocs_layout(tmp_path):
    matches = _pair_matches()
    counts = {"db/1.jpg": 5, "db/sub/2.jpg": 3, "query/night/3.jpg": 2}
    path = tmp_path / "matches.h5"
    write_hloc_matches(path, matches, counts)
    with h5py.File(path, "r") as h5:
        group = h5[_hloc_names_to_pair("db/1.jpg", "db/sub/2.jpg")]
        assert group.name == "/db-1.jpg/db-sub-2.jpg"
        np.testing.assert_array_equal(group["matches0"][()], [2, -1, -1, 0, 1])
        assert group["matches0"].dtype.kind == "i"
        np.testing.assert_allclose(group["matching_scores0"][()], [0.9, 0, 0, 0.5, 0.25])
        # hloc.utils.io.get_matches: idx = where(matches0 != -1); stack(idx, matches0[idx])
        m0 = h5[_hloc_names_to_pair("db/1.jpg", "query/night/3.jpg")]["matches0"][()]
        idx = np.nonzero(m0 != -1)[0]
        np.testing.assert_array_equal(np.stack([idx, m0[idx]], -1), [[1, 1]])
    back = read_hloc_matches(path, [("db/sub/2.jpg", "db/1.jpg"), ("db/1.jpg",
                                                                    "query/night/3.jpg")])
    np.testing.assert_array_equal(back.get("db/1.jpg", "db/sub/2.jpg"), [[0, 2], [3, 0], [4, 1]])
    np.testing.assert_allclose(back.get_scores("db/1.jpg", "db/sub/2.jpg"), [0.9, 0.5, 0.25])
    write_hloc_matches(tmp_path / "inliers.h5", matches, counts, inliers_only=True)
    inl = read_hloc_matches(tmp_path / "inliers.h5", [("db/1.jpg", "db/sub/2.jpg")])
    np.testing.assert_array_equal(inl.get("db/1.jpg", "db/sub/2.jpg"), [[0, 2], [4, 1]])
    with pytest.raises(FeatureFileError, match="keypoint index out of range"):
        write_hloc_matches(tmp_path / "bad.h5", matches, {**counts, "db/1.jpg": 4})
    assert not (tmp_path / "bad.h5").exists()
    twice = build_pair_matches([("a", "b")], [np.array([[0, 1], [0, 2]])], [np.ones(2)])
    with pytest.raises(FeatureFileError, match="matched twice"):
        write_hloc_matches(tmp_path / "bad.h5", twice, {"a": 3, "b": 3})
    clash = build_pair_matches([("a/b", "c"), ("a-b", "c")], [np.zeros((0, 2))] * 2,
                               [np.zeros(0)] * 2)
    with pytest.raises(FeatureFileError, match="same hloc key 'a-b/c'"):
        write_hloc_matches(tmp_path / "bad.h5", clash, {"a/b": 1, "a-b": 1, "c": 1})


def test_hloc_written_matches_are_read(tmp_path):
    path = tmp_path / "matches.h5"
    with h5py.File(path, "w") as h5:  # as hloc's match_features writes: int16 / float16
        group = h5.create_group(pair_key("q/1.jpg", "db/2.jpg"))
        group.create_dataset("matches0", data=np.array([-1, 4, 0, -1], np.int16))
        group.create_dataset("matching_scores0", data=np.array([0, .5, .25, 0], np.float16))
        old = h5.create_group("q-1.jpg_db-3.jpg")  # the older '_' key of hloc's README
        old.create_dataset("matches0", data=np.array([2, -1], np.int16))
    matches = read_hloc_matches(path, [("q/1.jpg", "db/2.jpg"), ("q/1.jpg", "db/3.jpg")])
    assert matches.names0 == ["db/2.jpg", "db/3.jpg"]  # canonical order name0 < name1
    np.testing.assert_array_equal(matches.get("q/1.jpg", "db/2.jpg"), [[1, 4], [2, 0]])
    np.testing.assert_array_equal(matches.get("db/2.jpg", "q/1.jpg"), [[4, 1], [0, 2]])
    np.testing.assert_allclose(matches.get_scores("q/1.jpg", "db/2.jpg"), [0.5, 0.25])
    np.testing.assert_array_equal(matches.get("q/1.jpg", "db/3.jpg"), [[0, 2]])
    assert np.isnan(matches.get_scores("q/1.jpg", "db/3.jpg")).all()
    with pytest.raises(FeatureFileError,
                       match=r"no matches for the pair \('db/4.jpg', 'q/1.jpg'\)"):
        read_hloc_matches(path, [("q/1.jpg", "db/4.jpg")])
    assert len(read_hloc_matches(path, [("q/1.jpg", "db/4.jpg")], allow_missing=True)) == 0


def test_matches_converters_round_trip(tmp_path):
    rng = np.random.default_rng(6)
    matches = _pair_matches()
    features = {"db/1.jpg": _features(rng, 5), "db/sub/2.jpg": _features(rng, 3),
                "query/night/3.jpg": _features(rng, 2)}
    write_local_features(tmp_path / "f.h5", features)
    write_matches(tmp_path / "m.h5", matches)
    pair_matches_to_hloc(tmp_path / "m.h5", tmp_path / "f.h5", tmp_path / "hloc.h5")
    pairs = list(zip(matches.names0, matches.names1))
    back = hloc_to_pair_matches(tmp_path / "hloc.h5", pairs, tmp_path / "back.h5")
    stored = read_matches(tmp_path / "back.h5")
    for a, b in pairs:
        np.testing.assert_array_equal(stored.get(a, b), matches.get(a, b))
        np.testing.assert_allclose(back.get_scores(a, b), matches.get_scores(a, b))


# -- pairs ------------------------------------------------------------------------------------

def test_retrieval_to_hloc_pairs(tmp_path):
    retrieval = Retrieval(["q/a.jpg", "q/b.jpg"], ["db/0.jpg", "db/1.jpg", "db/2.jpg"],
                          np.array([[2, 0, 1], [1, 2, 0]], np.int32),
                          np.array([[0.9, 0.4, -0.1], [0.8, 0.7, 0.1]], np.float32))
    path = tmp_path / "pairs-query-netvlad2.txt"
    retrieval_to_hloc_pairs(retrieval, path, k=2)
    # hloc's parse_retrieval: one "query db" per line, split on whitespace.
    lines = path.read_text().rstrip("\n").split("\n")
    assert lines == ["q/a.jpg db/2.jpg", "q/a.jpg db/0.jpg", "q/b.jpg db/1.jpg",
                     "q/b.jpg db/2.jpg"]
    assert read_hloc_pairs(path) == [tuple(line.split()) for line in lines]
    retrieval_to_hloc_pairs(retrieval, path, min_score=0)
    assert ("q/a.jpg", "db/1.jpg") not in read_hloc_pairs(path)
    with pytest.raises(FeatureFileError, match="k must be in"):
        retrieval_to_hloc_pairs(retrieval, path, k=4)
    with pytest.raises(FeatureFileError, match="holds whitespace"):
        write_hloc_pairs(tmp_path / "bad.txt", [("a b.jpg", "c.jpg")])
    assert not (tmp_path / "bad.txt").exists()
    (tmp_path / "three.txt").write_text("a b c\n")
    with pytest.raises(FeatureFileError, match=r"three.txt, line 1: expected 'name0 name1'"):
        read_hloc_pairs(tmp_path / "three.txt")


# -- VPR-methods-evaluation -------------------------------------------------------------------

def test_vpr_methods_evaluation_descriptors(tmp_path):
    rng = np.random.default_rng(7)
    database, queries = tmp_path / "database", tmp_path / "queries"
    db_names = ["b/2.jpg", "a/1.JPG", "a/0.png", "c.jpeg"]
    for name in db_names + ["notes.txt"]:
        (database / name).parent.mkdir(parents=True, exist_ok=True)
        (database / name).write_bytes(b"x")
    (queries / "q").mkdir(parents=True)
    (queries / "q" / "0.jpg").write_bytes(b"x")
    # VPR-methods-evaluation's row order: sorted(glob(folder/**/*)), image extensions only.
    order = ["a/0.png", "a/1.JPG", "b/2.jpg", "c.jpeg"]
    logs = tmp_path / "logs" / "megaloc" / "2025-01-01_00-00-00"
    logs.mkdir(parents=True)
    db = rng.normal(size=(4, 5)).astype(np.float32)
    np.save(logs / "database_descriptors.npy", db)
    np.save(logs / "queries_descriptors.npy", rng.normal(size=(1, 5)).astype(np.float32))
    assert detect_layout(logs) == "vpr-methods-evaluation"
    mapping, query = read_precomputed_descriptors(logs, ["c.jpeg", "a/0.png"], ["q/0.jpg"],
                                                  vpr_database_folder=database,
                                                  vpr_queries_folder=queries)
    np.testing.assert_allclose(mapping[0], db[order.index("c.jpeg")]
                               / np.linalg.norm(db[order.index("c.jpeg")]), rtol=1e-6)
    with pytest.raises(FeatureFileError, match="saves no image names; give the folder"):
        read_precomputed_descriptors(logs, ["c.jpeg"], ["q/0.jpg"])
    # <folder>_images_paths.txt, when present, gives the order instead.
    (tmp_path / "database_images_paths.txt").write_text("\n".join(order[::-1]) + "\n")
    mapping, _ = read_precomputed_descriptors(logs, ["c.jpeg"], ["q/0.jpg"],
                                              vpr_database_folder=database,
                                              vpr_queries_folder=queries)
    np.testing.assert_allclose(mapping[0], db[0] / np.linalg.norm(db[0]), rtol=1e-6)
    os.remove(tmp_path / "database_images_paths.txt")
    np.save(logs / "database_descriptors.npy", db[:3])
    with pytest.raises(FeatureFileError, match=r"shape \(3, 5\), but .*database lists 4 images"):
        read_precomputed_descriptors(logs, ["c.jpeg"], ["q/0.jpg"], vpr_database_folder=database,
                                     vpr_queries_folder=queries)
