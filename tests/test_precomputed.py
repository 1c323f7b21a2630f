"""Precomputed global descriptors: kapture global_features and HDF5, and their errors."""
import numpy as np
import pytest

from locbench.formats.features_io import FeatureFileError, write_global_descriptors
from locbench.formats.precomputed import read_precomputed_descriptors


def write_kapture_global(root, role, names, values, dtype="float32"):
    folder = root / role / "reconstruction" / "global_features" / "delg"
    folder.mkdir(parents=True)
    (folder / "global_features.txt").write_text(
        f"# kapture format: 1.1\n# name, dtype, dsize, metric_type\ndelg, {dtype}, {values.shape[1]}, L2\n")
    for name, row in zip(names, values):
        (folder / f"{name}.gfeat").parent.mkdir(parents=True, exist_ok=True)
        row.astype(dtype).tofile(folder / f"{name}.gfeat")


def test_kapture_global_features(tmp_path):
    rng = np.random.default_rng(0)
    db, q = rng.normal(size=(3, 8)), rng.normal(size=(2, 8))
    write_kapture_global(tmp_path, "mapping", ["a/0.jpg", "a/1.jpg", "b/2.jpg"], db)
    write_kapture_global(tmp_path, "query", ["q/0.jpg", "q/1.jpg"], q)
    mapping, query = read_precomputed_descriptors(tmp_path, ["b/2.jpg", "a/0.jpg", "a/1.jpg"],
                                                  ["q/1.jpg", "q/0.jpg"])
    np.testing.assert_allclose(mapping[0], db[2] / np.linalg.norm(db[2]), rtol=1e-6)
    np.testing.assert_allclose(query[1], q[0] / np.linalg.norm(q[0]), rtol=1e-6)
    with pytest.raises(FeatureFileError, match=r"no global feature for image 'c/9.jpg'"):
        read_precomputed_descriptors(tmp_path, ["c/9.jpg"], ["q/0.jpg"])


def test_hdf5_layouts(tmp_path):
    import h5py

    rng = np.random.default_rng(1)
    db, q = rng.normal(size=(2, 4)).astype(np.float32), rng.normal(size=(1, 4)).astype(np.float32)
    ours = tmp_path / "ours.h5"
    write_global_descriptors(ours, ["x", "y"], db, ["z"], q)
    mapping, query = read_precomputed_descriptors(ours, ["y", "x"], ["z"])
    np.testing.assert_allclose(mapping[0], db[1] / np.linalg.norm(db[1]), rtol=1e-6)
    hloc = tmp_path / "hloc.h5"
    with h5py.File(hloc, "w") as h5:
        for name, row in (("x", db[0]), ("y", db[1]), ("z", q[0])):
            h5.create_group(name).create_dataset("global_descriptor", data=row)
    mapping, query = read_precomputed_descriptors(hloc, ["x", "y"], ["z"])
    np.testing.assert_allclose(np.linalg.norm(mapping, axis=1), 1, rtol=1e-6)
    with pytest.raises(FeatureFileError, match=r"no global descriptor for image 'w'"):
        read_precomputed_descriptors(hloc, ["x", "w"], ["z"])
    with pytest.raises(FeatureFileError, match="not found"):
        read_precomputed_descriptors(tmp_path / "absent.h5", ["x"], ["z"])


def test_single_global_features_folder(tmp_path):
    rng = np.random.default_rng(2)
    values = rng.normal(size=(3, 6))
    folder = tmp_path / "global_features" / "DELG" / "global_features"
    folder.mkdir(parents=True)
    (folder / "global_features.txt").write_text("# kapture format: 1.1\ndelg, float32, 6, L2\n")
    for name, row in zip(["db/0.jpg", "db/1.jpg", "q/0.jpg"], values):
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        row.astype(np.float32).tofile(folder / f"{name}.gfeat")
    mapping, query = read_precomputed_descriptors(folder, ["db/1.jpg", "db/0.jpg"], ["q/0.jpg"])
    np.testing.assert_allclose(query[0], values[2] / np.linalg.norm(values[2]), rtol=1e-6)
    assert mapping.shape == (2, 6)


def test_the_stage_passes_the_layout_keys_of_the_config(tmp_path, strecha):
    """A descriptors entry {kind: precomputed, path, layout, query_path}, as hloc users write
    it (database and queries in two files), reaches the reader through the stage."""
    from locbench.formats.hloc import write_hloc_global_descriptors
    from locbench.formats.features_io import read_global_descriptors
    from locbench.infra.options import DescriptorSpec
    from locbench.stages import import_precomputed_descriptors

    dataset = tmp_path / "dataset.json"
    strecha.write(dataset)
    rng = np.random.default_rng(3)
    db_names = [im.name for im in strecha.mapping]
    q_names = [im.name for im in strecha.queries]
    db, q = rng.normal(size=(len(db_names), 16)), rng.normal(size=(len(q_names), 16))
    write_hloc_global_descriptors(tmp_path / "db.h5", db_names, db)
    write_hloc_global_descriptors(tmp_path / "q.h5", q_names, q)
    entry = {"kind": "precomputed", "path": str(tmp_path / "db.h5"), "layout": "hloc",
             "query_path": str(tmp_path / "q.h5")}
    out = tmp_path / "descriptors.h5"
    import_precomputed_descriptors(dataset=str(dataset), descriptors=str(out),
                                   descriptor=DescriptorSpec.from_config("megaloc", entry, 0))
    read = read_global_descriptors(out)
    np.testing.assert_allclose(read["query"][1][0], q[0] / np.linalg.norm(q[0]),
                               rtol=1e-5)
    # A layout that does not fit the file is an error naming it, and leaves no output.
    bad = dict(entry, layout="vpr-methods-evaluation")
    with pytest.raises(FeatureFileError, match="db.h5"):
        import_precomputed_descriptors(dataset=str(dataset), descriptors=str(tmp_path / "x.h5"),
                                       descriptor=DescriptorSpec.from_config("m", bad, 0))
    assert not (tmp_path / "x.h5").exists()
