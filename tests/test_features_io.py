"""Scalable feature and match files: the image-by-image writer, the index of external links
over feature shards, and the on-demand match store (real h5 files in tmp_path)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tracemalloc
from pathlib import Path

import h5py
import numpy as np
import pytest

from locbench.formats.features_io import (FeatureFileError, LocalFeatureReader, LocalFeatures,
                                          LocalFeatureWriter, MatchStore, build_pair_matches,
                                          link_local_features, link_match_parts, merge_matches,
                                          read_matches, write_local_features, write_matches)

SCRIPTS = Path(__file__).resolve().parents[1] / "workflow" / "scripts"


def features(seed: int, n: int, dim: int = 8) -> LocalFeatures:
    rng = np.random.default_rng(seed)
    return LocalFeatures(rng.uniform(0, 100, (n, 2)).astype(np.float32),
                         rng.normal(size=(n, dim)).astype(np.float32),
                         rng.uniform(size=n).astype(np.float32))


def reference_write(path, feats: dict, attrs: dict) -> None:
    """The local-features layout as write_local_features wrote it before LocalFeatureWriter."""
    with h5py.File(path, "w") as h5:
        for key, value in attrs.items():
            h5.attrs[key] = value
        for name, f in feats.items():
            group = h5.create_group(name)
            group.create_dataset("keypoints",
                                 data=np.asarray(f.keypoints, np.float32).reshape(-1, 2))
            dim = f.descriptors.shape[1] if np.ndim(f.descriptors) == 2 else 0
            group.create_dataset("descriptors",
                                 data=np.asarray(f.descriptors, np.float32).reshape(-1, dim))
            group.create_dataset("scores", data=np.asarray(f.scores, np.float32).reshape(-1))


def dump(path) -> tuple[dict, dict]:
    """(file attrs, {object path: (kind, dtype, shape, bytes)}) of an h5 file."""
    objects = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            objects[name] = ("dataset", obj.dtype.str, obj.shape, obj[()].tobytes())
        else:
            objects[name] = ("group", dict(obj.attrs))

    with h5py.File(path, "r") as h5:
        h5.visititems(visit)
        return {k: v.item() if hasattr(v, "item") else v for k, v in h5.attrs.items()}, objects


# -- LocalFeatureWriter --------------------------------------------------------------------------

SAMPLE = {"a.jpg": features(0, 5), "day/cam0/001.jpg": features(1, 3),
          "day/cam0/002.jpg": features(2, 0), "day/cam1/001.jpg": features(3, 7)}
ATTRS = {"feature": "sift", "kind": "sift", "descriptor_dim": 8}


def test_writer_gives_the_layout_of_write_local_features(tmp_path):
    reference_write(tmp_path / "reference.h5", SAMPLE, ATTRS)
    with LocalFeatureWriter(tmp_path / "written.h5", {"feature": "sift", "kind": "sift"}) as w:
        for name, f in SAMPLE.items():
            w.write(name, f)
        w.set_attrs(descriptor_dim=8)  # known only once an image was described
    write_local_features(tmp_path / "whole.h5", SAMPLE, ATTRS)
    expected = dump(tmp_path / "reference.h5")
    assert dump(tmp_path / "written.h5") == expected
    assert dump(tmp_path / "whole.h5") == expected
    _, objects = expected
    # an image without keypoints keeps its descriptor width
    assert objects["day/cam0/002.jpg/descriptors"][1:3] == ("<f4", (0, 8))
    assert objects["day/cam0/002.jpg/keypoints"][1:3] == ("<f4", (0, 2))


def test_writer_converts_dtypes_like_write_local_features(tmp_path):
    f = LocalFeatures(np.arange(6, dtype=np.float64).reshape(3, 2), np.ones((3, 4), np.float16),
                      np.array([1, 2, 3]))
    empty = LocalFeatures(np.zeros((0, 2)), np.zeros((0, 4), np.float64), np.zeros(0))
    reference_write(tmp_path / "reference.h5", {"x": f, "e": empty}, {})
    write_local_features(tmp_path / "whole.h5", {"x": f, "e": empty})
    assert dump(tmp_path / "whole.h5") == dump(tmp_path / "reference.h5")


def test_writer_refuses_an_image_twice(tmp_path):
    path = tmp_path / "f.h5"
    with pytest.raises(FeatureFileError, match=r"f\.h5.*'day/cam0/001\.jpg' was already written"):
        with LocalFeatureWriter(path) as w:
            w.write("day/cam0/001.jpg", features(0, 2))
            w.write("day/cam0/001.jpg", features(1, 2))
    assert not path.exists() and list(tmp_path.iterdir()) == []
    with pytest.raises(FeatureFileError, match="'day' is already a group of nested image names"):
        write_local_features(path, {"day/1.jpg": features(0, 2), "day": features(1, 2)})


def test_writer_leaves_nothing_after_an_exception(tmp_path):
    path = tmp_path / "f.h5"
    with pytest.raises(RuntimeError, match="extractor crashed"):
        with LocalFeatureWriter(path, ATTRS) as w:
            w.write("a.jpg", features(0, 4))
            raise RuntimeError("extractor crashed")
    assert list(tmp_path.iterdir()) == []
    # an existing file stays as it was
    write_local_features(path, {"old.jpg": features(0, 1)})
    before = dump(path)
    with pytest.raises(RuntimeError):
        with LocalFeatureWriter(path) as w:
            w.write("new.jpg", features(1, 1))
            raise RuntimeError
    assert dump(path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["f.h5"]


def test_writer_only_writes_inside_its_with_block(tmp_path):
    w = LocalFeatureWriter(tmp_path / "f.h5")
    with pytest.raises(RuntimeError, match="outside its with block"):
        w.write("a.jpg", features(0, 1))
    with w:
        w.write("a.jpg", features(0, 1))
    with pytest.raises(RuntimeError, match="outside its with block"):
        w.set_attrs(descriptor_dim=8)
    assert (tmp_path / "f.h5").exists()


# -- link_local_features ------------------------------------------------------------------------

SHARDS = [{"a.jpg": features(10, 5), "day/cam0/001.jpg": features(11, 3)},
          {"day/cam0/002.jpg": features(12, 0), "day/cam1/001.jpg": features(13, 4),
           "night/x.jpg": features(14, 6)},
          {}]  # a shard that got no images


def write_shards(results: Path, shards=SHARDS, dims=(8, 8, 0)) -> list[Path]:
    """Parts in a subfolder of the index's folder and in a sibling folder."""
    paths = [results / "features" / "parts" / "sift.0.h5", results / "shards" / "sift.1.h5",
             results / "shards" / "sift.2.h5"]
    for path, shard, dim in zip(paths, shards, dims):
        write_local_features(path, shard,
                             {"feature": "sift", "kind": "sift", "descriptor_dim": dim})
    return paths


def assert_reads_every_image(index: Path, shards=SHARDS):
    with LocalFeatureReader(index) as reader, LocalFeatureReader(index) as uncached:
        for shard in shards:
            for name, f in shard.items():
                assert name in reader
                assert np.array_equal(uncached.keypoints(name), f.keypoints)
                got = reader[name]
                for field in ("keypoints", "descriptors", "scores"):
                    a, b = getattr(got, field), getattr(f, field)
                    assert a.dtype == np.float32 and a.shape == b.shape and np.array_equal(a, b)
        for absent in ("b.jpg", "day/cam0/999.jpg", "day/cam9/001.jpg", "dusk/x.jpg",
                       "day", "day/cam0"):  # the last two: groups of nested names, not images
            assert absent not in reader
        with pytest.raises(FeatureFileError, match="no local features for image 'day/cam0/999"):
            reader["day/cam0/999.jpg"]


def test_index_links_every_image_of_the_parts(tmp_path):
    parts = write_shards(tmp_path / "results")
    index = tmp_path / "results" / "features" / "sift.h5"
    link_local_features(index, parts)
    assert_reads_every_image(index)
    with h5py.File(index, "r") as h5:
        assert dict(h5.attrs) == {"feature": "sift", "kind": "sift", "descriptor_dim": 8}
        links = {name: h5.get(name, getlink=True) for name in
                 ("a.jpg", "day/cam0/001.jpg", "day/cam0/002.jpg", "night/x.jpg")}
    # no copy: the image groups are links, their targets relative to the index's folder
    assert {name: (link.filename, link.path) for name, link in links.items()} == {
        "a.jpg": ("parts/sift.0.h5", "/a.jpg"),
        "day/cam0/001.jpg": ("parts/sift.0.h5", "/day/cam0/001.jpg"),
        "day/cam0/002.jpg": ("../shards/sift.1.h5", "/day/cam0/002.jpg"),
        "night/x.jpg": ("../shards/sift.1.h5", "/night/x.jpg")}
    assert index.stat().st_size < 64 * 1024
    assert sorted(p.name for p in index.parent.iterdir()) == ["parts", "sift.h5"]  # no temporary


def test_index_links_resolve_beside_the_index_not_in_the_working_directory(tmp_path, monkeypatch):
    parts = write_shards(tmp_path / "results")
    link_local_features(tmp_path / "results" / "features" / "sift.h5", parts)
    # Decoys at the links' relative paths from the working directory: HDF5 must not take them.
    elsewhere = tmp_path / "elsewhere" / "features"
    write_local_features(elsewhere / "parts" / "sift.0.h5", {"a.jpg": features(99, 5)})
    write_local_features(elsewhere.parent / "shards" / "sift.1.h5",
                         {"night/x.jpg": features(99, 6)})
    monkeypatch.chdir(elsewhere)
    assert_reads_every_image(tmp_path / "results" / "features" / "sift.h5")
    # The results folder moved as a whole; opened by an absolute and by a relative path.
    shutil.move(tmp_path / "results", tmp_path / "moved")
    assert_reads_every_image(tmp_path / "moved" / "features" / "sift.h5")
    assert_reads_every_image(Path(os.path.relpath(tmp_path / "moved" / "features" / "sift.h5")))
    # A reader opened before a chdir keeps resolving beside the index.
    with LocalFeatureReader(Path("../../moved/features/sift.h5")) as reader:
        monkeypatch.chdir(tmp_path)
        assert np.array_equal(reader["a.jpg"].descriptors, SHARDS[0]["a.jpg"].descriptors)


READ_IN_SUBPROCESS = """
import sys
from locbench.formats.features_io import LocalFeatureReader
with LocalFeatureReader(sys.argv[1]) as reader:
    print(len(reader["night/x.jpg"]))
"""


def test_index_reads_through_links_with_file_locking_disabled(tmp_path):
    parts = write_shards(tmp_path / "results")
    index = tmp_path / "results" / "features" / "sift.h5"
    link_local_features(index, parts)
    env = {k: v for k, v in os.environ.items() if k != "HDF5_USE_FILE_LOCKING"}
    env["PYTHONPATH"] = os.pathsep.join([str(SCRIPTS), env.get("PYTHONPATH", "")])

    def read(**extra):
        return subprocess.run([sys.executable, "-c", READ_IN_SUBPROCESS, str(index)],
                              env={**env, **extra}, capture_output=True, text=True, timeout=60)

    # Another process holds a part open for writing, with HDF5's (exclusive) file lock.
    with h5py.File(parts[1], "r+", locking=True):
        locked = read()
        unlocked = read(HDF5_USE_FILE_LOCKING="FALSE")
    # The part is opened through the link with the index's file access settings, locking
    # included: the environment switch reaches it.
    assert locked.returncode != 0 and "unable to lock file" in locked.stderr
    assert unlocked.returncode == 0, unlocked.stderr
    assert unlocked.stdout.split() == ["6"]


def test_index_refuses_parts_that_disagree(tmp_path):
    index = tmp_path / "features" / "sift.h5"
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    write_local_features(a, {"1.jpg": features(0, 2, 128)},
                         {"feature": "sift", "kind": "sift", "descriptor_dim": 128})
    write_local_features(b, {"2.jpg": features(1, 2, 64)},
                         {"feature": "sift", "kind": "sift", "descriptor_dim": 64})
    with pytest.raises(FeatureFileError, match=r"descriptor_dim: 128 in .*a\.h5, 64 in .*b\.h5"):
        link_local_features(index, [a, b])
    write_local_features(b, {"2.jpg": features(1, 2, 128)},
                         {"feature": "superpoint", "kind": "sift", "descriptor_dim": 128})
    with pytest.raises(FeatureFileError, match=r"feature: 'sift' in .*a\.h5, 'superpoint' in"):
        link_local_features(index, [a, b])
    write_local_features(b, {"2.jpg": features(1, 2, 128)}, {"feature": "sift",
                                                               "descriptor_dim": 128})
    with pytest.raises(FeatureFileError, match=r"kind: 'sift' in .*a\.h5, None in .*b\.h5"):
        link_local_features(index, [a, b])
    assert not index.parent.exists() or list(index.parent.iterdir()) == []
    # An empty part's descriptor_dim (0 or another) is not held against the others; attributes
    # other than the three are kept where the parts agree.
    empty = tmp_path / "empty.h5"
    for dim in (0, 64):
        write_local_features(b, {"2.jpg": features(1, 2, 128)},
                             {"feature": "sift", "kind": "sift", "descriptor_dim": 128, "x": 1})
        write_local_features(empty, {}, {"feature": "sift", "kind": "sift", "descriptor_dim": dim,
                                         "x": 2})
        link_local_features(index, [a, empty, b])
        with h5py.File(index, "r") as h5:
            assert dict(h5.attrs) == {"feature": "sift", "kind": "sift", "descriptor_dim": 128}
    link_local_features(index, [empty])  # every part empty: the dim given
    with h5py.File(index, "r") as h5, LocalFeatureReader(index) as reader:
        assert dict(h5.attrs) == {"feature": "sift", "kind": "sift", "descriptor_dim": 64, "x": 2}
        assert "1.jpg" not in reader


def test_index_refuses_an_image_in_two_parts(tmp_path):
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    write_local_features(a, {"day/1.jpg": features(0, 2), "2.jpg": features(1, 2)})
    write_local_features(b, {"3.jpg": features(2, 2), "day/1.jpg": features(3, 2)})
    with pytest.raises(FeatureFileError, match=r"'day/1\.jpg' is in two .*a\.h5 and .*b\.h5"):
        link_local_features(tmp_path / "index.h5", [a, b])
    assert not (tmp_path / "index.h5").exists()
    write_local_features(b, {"day": features(2, 2)})  # an image named like a group of a's
    with pytest.raises(FeatureFileError, match=r"'day/1\.jpg' \(.*a\.h5\) lies inside image "
                                               r"'day' \(.*b\.h5\)"):
        link_local_features(tmp_path / "index.h5", [a, b])


def test_index_refuses_missing_and_unreadable_parts(tmp_path):
    a = tmp_path / "a.h5"
    write_local_features(a, {"1.jpg": features(0, 2)})
    (tmp_path / "text.h5").write_text("not hdf5")
    for bad in (tmp_path / "missing.h5", tmp_path / "text.h5"):
        with pytest.raises(FeatureFileError, match=f"{bad.name}: cannot open the local features"):
            link_local_features(tmp_path / "index.h5", [a, bad])
        assert not (tmp_path / "index.h5").exists()
    link_local_features(tmp_path / "index.h5", [a])
    with pytest.raises(FeatureFileError, match="holds links"):  # an index is not a part
        link_local_features(tmp_path / "again.h5", [tmp_path / "index.h5"])
    with pytest.raises(ValueError, match="one of its own parts"):
        link_local_features(a, [a])
    with pytest.raises(ValueError, match="at least one part"):
        link_local_features(tmp_path / "none.h5", [])


def test_reader_names_the_part_a_dangling_link_points_to(tmp_path):
    parts = write_shards(tmp_path / "results")
    index = tmp_path / "results" / "features" / "sift.h5"
    link_local_features(index, parts)
    parts[1].unlink()
    with LocalFeatureReader(index) as reader:
        assert "a.jpg" in reader and "b.jpg" not in reader
        for read in (reader.__contains__, reader.__getitem__, reader.keypoints):
            with pytest.raises(FeatureFileError, match=r"'night/x\.jpg' links to '/night/x\.jpg' "
                                                       r"in \.\./shards/sift\.1\.h5"):
                read("night/x.jpg")


# -- MatchStore ---------------------------------------------------------------------------------

IMAGES = [f"db/{i:03d}.jpg" for i in range(12)] + ["q/été/1.jpg", "q/2.jpg"]


def random_matches(pairs, seed: int, verified: bool):
    rng = np.random.default_rng(seed)
    per_pair = [rng.integers(0, 500, (int(rng.integers(0, 6)), 2)) for _ in pairs]
    scores = [rng.uniform(size=len(m)) for m in per_pair]
    inlier = [rng.uniform(size=len(m)) < 0.6 for m in per_pair] if verified else None
    return build_pair_matches(pairs, per_pair, scores, inlier)


def write_parts(folder: Path, verified: bool, n_parts: int = 3) -> tuple[list[Path], list]:
    """Match parts over disjoint pairs of IMAGES; a few pairs stored as (name1, name0)."""
    every = [(a, b) for i, a in enumerate(IMAGES) for b in IMAGES[i + 1:]]
    rng = np.random.default_rng(7)
    chosen = [every[i] for i in rng.permutation(len(every))[:60]]
    chosen = [(b, a) if i % 7 == 3 else (a, b) for i, (a, b) in enumerate(chosen)]
    paths = []
    for p in range(n_parts):
        path = folder / f"matches.{p}.h5"
        write_matches(path, random_matches(chosen[p::n_parts], p, verified), {"feature": "sift"})
        paths.append(path)
    return paths, chosen


def write_empty(path: Path, verified: bool) -> Path:
    write_matches(path, build_pair_matches([], [], [], [] if verified else None))
    return path


def assert_same_as_merged(store: MatchStore, paths, pairs):
    merged = merge_matches([read_matches(p) for p in paths])
    assert len(store) == len(merged) == len(pairs)
    assert store.verified == merged.verified
    for a, b in pairs:
        for x, y in ((a, b), (b, a)):
            assert (x, y) in store and [x, y] in store
            got, expected = store.get(x, y), merged.get(x, y)
            assert got.dtype == expected.dtype and got.shape == expected.shape
            assert np.array_equal(got, expected)
            scores, expected = store.get_scores(x, y), merged.get_scores(x, y)
            assert scores.dtype == expected.dtype and np.array_equal(scores, expected)
            if merged.verified:
                got, expected = store.get(x, y, inliers_only=True), merged.get(x, y, True)
                assert got.shape == expected.shape and np.array_equal(got, expected)
            else:
                with pytest.raises(ValueError, match="not verified"):
                    store.get(x, y, inliers_only=True)


@pytest.mark.parametrize("verified", [True, False])
def test_store_gives_what_the_merged_matches_give(tmp_path, verified):
    paths, pairs = write_parts(tmp_path, verified)
    with MatchStore(paths) as store:
        assert_same_as_merged(store, paths, pairs)
    # Empty parts (0 pairs) anywhere among the others, and a cache of one pair.
    with_empty = [write_empty(tmp_path / "empty.0.h5", verified), *paths[:2],
                  write_empty(tmp_path / "empty.1.h5", verified), paths[2]]
    with MatchStore(with_empty, cache_size=1) as store:
        assert_same_as_merged(store, with_empty, pairs)
        assert_same_as_merged(store, with_empty, pairs)  # again, through the cache
        assert len(store._cache) == 1
    with MatchStore([write_empty(tmp_path / "empty.2.h5", verified)]) as store:
        assert len(store) == 0 and ("db/000.jpg", "db/001.jpg") not in store
        assert store.verified == verified


def test_store_reads_the_parts_of_an_index_as_the_parts_themselves(tmp_path):
    """An index of links to match parts (a rule's one input for hundreds of parts) gives the
    store what its parts give; beside plain files, and from a moved folder."""
    folder = tmp_path / "matches"
    folder.mkdir()
    paths, pairs = write_parts(folder, True, n_parts=4)
    link_match_parts(folder / "index.h5", paths[:3])
    with MatchStore([folder / "index.h5", paths[3]]) as store:
        assert_same_as_merged(store, paths, pairs)
        assert [str(p).rsplit(":", 1)[-1] for p in store.paths[:3]] == \
            [p.name for p in paths[:3]]
    moved = tmp_path / "moved"
    shutil.move(folder, moved)
    with MatchStore([moved / "index.h5", moved / paths[3].name]) as store:
        assert len(store) == len(pairs)
    with pytest.raises(FeatureFileError, match="is an index of match parts"):
        link_match_parts(moved / "index2.h5", [moved / "index.h5"])
    with pytest.raises(FeatureFileError, match="not a readable matches file"):
        link_match_parts(moved / "index3.h5", [moved / "absent.h5"])
    (moved / paths[1].name).unlink()
    with pytest.raises(FeatureFileError, match=paths[1].name):
        MatchStore([moved / "index.h5"])


def test_store_rows_are_read_on_demand_and_cached_within_bounds(tmp_path):
    paths, pairs = write_parts(tmp_path, True)
    with MatchStore(paths, cache_size=4) as store:
        assert len(store._cache) == 0  # opening read no rows
        for a, b in pairs[:10]:
            store.get(a, b)
            store.get_scores(b, a)
        assert len(store._cache) == 4
        m = store.get(*pairs[-1])
        with pytest.raises(ValueError, match="read-only"):
            m[...] = 0  # the cached rows cannot be changed through a returned array
    with pytest.raises(ValueError, match="closed"):
        store.get(*pairs[0])


def test_store_absent_pairs(tmp_path):
    paths, pairs = write_parts(tmp_path, True)
    merged = merge_matches([read_matches(p) for p in paths])
    matched = set(pairs) | {(b, a) for a, b in pairs}
    absent = [(a, b) for a in IMAGES for b in IMAGES if (a, b) not in matched][:40]
    absent += [("db/000.jpg", "unknown.jpg"), ("unknown.jpg", "db/000.jpg"), ("x", "y")]
    with MatchStore(paths) as store:
        for a, b in absent:
            assert (a, b) not in store and ((a, b) in merged) == ((a, b) in store)
            for read in (store.get, store.get_scores):
                with pytest.raises(KeyError, match="was not matched"):
                    read(a, b)
            with pytest.raises(KeyError):
                store.get(a, b, inliers_only=True)


def test_store_refuses_a_pair_in_two_files(tmp_path):
    a = tmp_path / "a.h5"
    write_matches(a, random_matches([("db/1.jpg", "db/2.jpg"), ("db/1.jpg", "db/3.jpg")], 0, True))
    for pair in (("db/1.jpg", "db/3.jpg"), ("db/3.jpg", "db/1.jpg")):  # in either order
        b = tmp_path / "b.h5"
        write_matches(b, random_matches([("db/4.jpg", "db/5.jpg"), pair], 1, True))
        with pytest.raises(ValueError, match=r"pair \('db/1\.jpg', 'db/3\.jpg'\) is in two match "
                                             r"files: .*a\.h5 and .*b\.h5"):
            MatchStore([a, b])
    write_matches(b, random_matches([("db/4.jpg", "db/5.jpg"), ("db/5.jpg", "db/4.jpg")], 1, True))
    with pytest.raises(ValueError, match=r"pair \('db/4\.jpg', 'db/5\.jpg'\) is twice in match "
                                         r"file .*b\.h5"):
        MatchStore([a, b])
    with pytest.raises(ValueError, match="is in two match shards"):  # as merge_matches does
        merge_matches([read_matches(a), read_matches(a)])
    with pytest.raises(ValueError, match="is in two match files"):
        MatchStore([a, a])


def test_store_refuses_unreadable_files_and_mixed_verification(tmp_path):
    good = tmp_path / "good.h5"
    write_matches(good, random_matches([("db/1.jpg", "db/2.jpg")], 0, True))
    (tmp_path / "text.h5").write_text("not hdf5")
    with h5py.File(tmp_path / "nonames.h5", "w") as h5:
        h5.create_dataset("offsets", data=np.zeros(1, np.int64))
    write_matches(tmp_path / "short.h5", random_matches([("a", "b"), ("a", "c")], 0, False))
    with h5py.File(tmp_path / "short.h5", "r+") as h5:  # offsets of another number of pairs
        del h5["offsets"]
        h5.create_dataset("offsets", data=np.zeros(2, np.int64))
    for bad, what in (("missing.h5", "not a readable matches file"),
                      ("text.h5", "not a readable matches file"),
                      ("nonames.h5", "not a readable matches file"),
                      ("short.h5", "names0, names1, offsets and matches do not describe")):
        with pytest.raises(FeatureFileError, match=f"{bad}: {what}"):
            MatchStore([good, tmp_path / bad])
    with h5py.File(good, "r+"):  # the store closed the files it had opened before failing
        pass
    unverified = tmp_path / "unverified.h5"
    write_matches(unverified, random_matches([("db/3.jpg", "db/4.jpg")], 1, False))
    with pytest.raises(FeatureFileError, match=r"good\.h5 has inlier flags, .*unverified\.h5 "
                                               r"has none"):
        MatchStore([good, unverified])
    with pytest.raises(ValueError, match="at least one match file"):
        MatchStore([])


def test_store_index_is_arrays_not_python_objects_per_pair(tmp_path):
    names = [f"seq/{i:04d}.jpg" for i in range(640)]
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]  # 204,480 pairs
    per_pair = [np.full((i % 3, 2), i % 500) for i in range(len(pairs))]
    half = len(pairs) // 2
    paths = [tmp_path / "a.h5", tmp_path / "b.h5"]
    for path, part in zip(paths, (slice(None, half), slice(half, None))):
        write_matches(path, build_pair_matches(pairs[part], per_pair[part],
                                               [np.ones(len(m)) for m in per_pair[part]]))
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        store = MatchStore(paths)
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    with store:
        assert len(store) == len(pairs)
        assert store.index_nbytes <= 24 * len(pairs)  # 23 bytes a pair; dicts take ~200
        assert held < 40 * len(pairs), held  # everything the store keeps, the name dict too
        for value in vars(store).values():  # nothing per pair but numpy arrays of numbers
            if isinstance(value, np.ndarray):
                assert value.dtype != object
            elif hasattr(value, "__len__"):
                assert len(value) <= len(names), type(value)
        for i in (0, 1, half - 1, half, len(pairs) - 1):
            a, b = pairs[i]
            assert np.array_equal(store.get(b, a), per_pair[i][:, ::-1])


def test_pose_estimation_and_triangulation_checks_take_a_store(tmp_path):
    from locbench.localization.pose_estimation import _query_matches
    from locbench.geometry.sfm.posed import checked_inliers, verified_unique_pairs

    paths, pairs = write_parts(tmp_path, True)
    merged = merge_matches([read_matches(p) for p in paths])
    a, b = max(pairs, key=lambda pair: len(merged.get(*pair, inliers_only=True)))
    assert len(merged.get(a, b, inliers_only=True)) >= 2
    query = LocalFeatures(np.zeros((500, 2), np.float32), np.zeros((500, 4), np.float32),
                          np.zeros(500, np.float32))
    with MatchStore(paths) as store:
        assert verified_unique_pairs(store, [(b, a)], "here") == [min((a, b), (b, a))]
        assert np.array_equal(checked_inliers(store, b, a, 500, 500),
                              checked_inliers(merged, b, a, 500, 500))
        # verified: the query's matches are its inliers
        assert np.array_equal(_query_matches(store, b, query, a, None),
                              merged.get(b, a, inliers_only=True))
    unverified, _ = write_parts(tmp_path / "unverified", False)
    with MatchStore(unverified) as store:
        with pytest.raises(ValueError, match="here: the matches are not verified"):
            verified_unique_pairs(store, [(a, b)], "here")
        assert np.array_equal(_query_matches(store, b, query, a, None),
                              merge_matches([read_matches(p) for p in unverified]).get(b, a))
