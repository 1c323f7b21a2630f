"""Scalable feature and match files: the image-by-image writer, the index of external links
over feature shards, and the on-demand match store (real h5 files in tmp_path)."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from locbench.features_io import (FeatureFileError, LocalFeatures, LocalFeatureWriter,
                                  write_local_features)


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
            group.create_dataset("keypoints", data=np.asarray(f.keypoints, np.float32).reshape(-1, 2))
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
