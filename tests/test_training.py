"""Training of the two descriptors: supervision, determinism, model files, the kind, plots."""
from __future__ import annotations

import logging
import zipfile

import numpy as np
import pytest
import torch
from locbench.formats.dataset import Camera, Dataset, Image
from locbench.geometry.rigid import look_at, rotation_to_quaternion
from locbench.global_descriptors import TRAINED_KINDS, fit_descriptor
from locbench.global_descriptors import encode_images as gd_encode
from locbench.formats.kapture import read_kapture_dataset, read_observed_points
from locbench.synthetic import generate_scene
from locbench.global_descriptors.training import (
    ModelFileError,
    build_supervision,
    encode_images,
    extract_features,
    fine_tune,
    load_features,
    load_model,
    overlap_matrix,
    plot_loss_curves,
    read_observations,
    resolve,
    save_features,
    train_descriptor,
    training_set,
)
from locbench.global_descriptors.training.store import read_npz, write_npz
from locbench.global_descriptors.training.features import stack, use_backbone_maps
from locbench.global_descriptors.training.head import initial_head
from locbench.global_descriptors.training.train import _batches, _evaluate, step_similarities

# Small enough for a test: 8 x 10 backbone maps, 16 clusters, 16 dimensions.
TINY = {"max_side": 320, "clusters": 16, "dim": 16, "epochs": 3, "batch": 16,
        "max_training_descriptors": 4000, "kmeans_iterations": 10}


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


# -- supervision ------------------------------------------------------------------------------

def _image(name, center, target, role="mapping"):
    R = look_at(np.asarray(center, float), np.asarray(target, float))
    q = rotation_to_quaternion(R)
    t = -R @ np.asarray(center, float)
    return Image(name, role, f"/nonexistent/{name}", "cam", tuple(q.tolist() + t.tolist()),
                 ("all",) if role == "query" else ())


def _hand_made():
    """Cameras 1.6 m up, looking horizontally. a: origin, +x. b: 5 m on, +x (nearby).
    c: 5 m on, looking back (-x: 180 deg). d: 30 m on, +x (far). e: 8 m to the side, looking
    60 deg off +x. f (query): 12 m on, +x."""
    z = 1.6
    ims = [_image("a", (0, 0, z), (1, 0, z)),
           _image("b", (5, 0, z), (6, 0, z)),
           _image("c", (5, 0, z), (4, 0, z)),
           _image("d", (30, 0, z), (31, 0, z)),
           _image("e", (0, 8, z), (0.5, 8 + np.sqrt(3) / 2, z)),
           _image("f", (12, 0, z), (13, 0, z), role="query")]
    cams = {"cam": Camera("PINHOLE", 640, 480, (500.0, 500.0, 320.0, 240.0))}
    return Dataset("hand", cams, ims)


def test_supervision_by_pose_only_on_hand_checked_poses():
    sup = build_supervision(_hand_made())
    assert sup.image_names == ["a", "b", "c", "d", "e", "f"]   # queries train too
    i = {n: k for k, n in enumerate(sup.image_names)}
    np.testing.assert_allclose(sup.distance_m[i["a"], i["b"]], 5.0, atol=1e-9)
    np.testing.assert_allclose(sup.distance_m[i["a"], i["d"]], 30.0, atol=1e-9)
    np.testing.assert_allclose(sup.angle_deg[i["a"], i["c"]], 180.0, atol=1e-5)
    np.testing.assert_allclose(sup.angle_deg[i["a"], i["e"]], 60.0, atol=1e-5)
    assert sup.overlap is None
    P, N = sup.positives, sup.negatives
    # a: b nearby (5 m, 0 deg); f 12 m > 10 m; c looks back; e 60 deg off.
    assert [n for n in sup.image_names if P[i["a"], i[n]]] == ["b"]
    # b: a (5 m) and f (7 m).
    assert [n for n in sup.image_names if P[i["b"], i[n]]] == ["a", "f"]
    # Negatives: farther than 25 m. a-d 30 m, e-d 31.0 m; b-d and c-d, 25 m, are not.
    assert [n for n in sup.image_names if N[i["a"], i[n]]] == ["d"]
    assert [n for n in sup.image_names if N[i["d"], i[n]]] == ["a", "e"]
    assert not P.diagonal().any() and not N.diagonal().any()
    assert np.array_equal(P, P.T) and np.array_equal(N, N.T)  # pose criteria are symmetric
    assert not (P & N).any()


def test_supervision_with_observations_covisibility_positive_and_no_negative():
    observed = {"a": set(range(10)), "c": set(range(5)), "d": {9}, "e": set(), "b": {100}}
    sup = build_supervision(_hand_made(), observed)
    i = {n: k for k, n in enumerate(sup.image_names)}
    o = sup.overlap
    assert o[i["c"], i["a"]] == pytest.approx(1.0)    # all of c's points are a's
    assert o[i["a"], i["c"]] == pytest.approx(0.5)    # half of a's points are c's
    assert o[i["a"], i["d"]] == pytest.approx(0.1)
    assert o[i["e"], i["a"]] == 0.0                   # e observes nothing
    # c looks back at a from 5 m: not nearby by pose, a positive by shared surface
    # (0.5 and 1.0 >= 0.3, both ways); d shares one of a's points: no longer a's negative
    # (0.1 < 0.3: not a positive either).
    assert sup.positives[i["a"], i["c"]] and sup.positives[i["c"], i["a"]]
    assert not sup.negatives[i["a"], i["d"]] and not sup.positives[i["a"], i["d"]]
    assert sup.negatives[i["e"], i["d"]]              # 30 m apart, nothing shared


def test_supervision_mapping_only_and_parameters():
    ds = _hand_made()
    sup = build_supervision(ds, roles=("mapping",))
    assert "f" not in sup.image_names
    wide = build_supervision(ds, params={"positive_distance_m": 13.0, "negative_distance_m": 30.5})
    i = {n: k for k, n in enumerate(wide.image_names)}
    assert wide.positives[i["a"], i["f"]]
    assert not wide.negatives[i["a"], i["d"]] and wide.negatives[i["e"], i["d"]]
    with pytest.raises(ValueError, match="positive_angle_deg"):
        build_supervision(ds, params={"positive_angle_deg": 270})
    with pytest.raises(ValueError, match="observations name none"):
        build_supervision(ds, {"zzz": {1}})


def test_overlap_matrix_is_the_share_of_the_row_image():
    o = overlap_matrix([{1, 2, 3, 4}, {3, 4}, set(), {4, 5}])
    np.testing.assert_allclose(o, [[1, 0.5, 0, 0.25], [1, 1, 0, 0.5], [0, 0, 0, 0],
                                   [0.5, 0.5, 0, 1]])


@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory):
    """A small handheld scene (24 + 4 images of 160 x 120): generation takes a few seconds."""
    root = tmp_path_factory.mktemp("tiny") / "scene"
    generate_scene("handheld", root, seed=5, n_mapping=24, n_query=4, width=160, height=120)
    return root, read_kapture_dataset("tiny", root)


def test_supervision_of_a_synthetic_scene_matches_its_poses_and_visibility(tiny_scene):
    root, ds = tiny_scene
    observed = read_observations(root)
    truth = read_observed_points(root / "mapping")
    truth.update(read_observed_points(root / "query"))
    assert observed == truth
    sup = build_supervision(ds, observed)
    ims = ds.mapping + ds.queries
    assert sup.image_names == [im.name for im in ims]
    for a, ia in enumerate(ims):
        for b, ib in enumerate(ims):
            d = np.linalg.norm(ia.center - ib.center)
            cos = np.clip(ia.rotation[2] @ ib.rotation[2], -1, 1)
            angle = np.degrees(np.arccos(cos))
            pa, pb = truth.get(ia.name, set()), truth.get(ib.name, set())
            share = len(pa & pb) / len(pa) if pa else 0.0
            assert sup.distance_m[a, b] == pytest.approx(d, abs=1e-9)
            assert sup.angle_deg[a, b] == pytest.approx(angle, abs=1e-3)  # arccos near 1
            assert sup.overlap[a, b] == pytest.approx(share, abs=1e-6)
            positive = a != b and ((d <= 10 and angle < 45) or share >= 0.3)
            negative = a != b and d > 25 and not (pa & pb)
            assert sup.positives[a, b] == positive, (ia.name, ib.name)
            assert sup.negatives[a, b] == negative, (ia.name, ib.name)
    # The scene has three squares 44 m apart: some pairs are negatives, some positives.
    assert sup.negatives.any() and sup.positives.any()


# -- files ---------------------------------------------------------------------------------------

def test_npz_store_is_byte_reproducible(tmp_path):
    arrays = {"b": np.arange(5, dtype=np.float32), "a": np.array("text"), "c": np.eye(2)}
    write_npz(tmp_path / "1.npz", arrays)
    write_npz(tmp_path / "2.npz", dict(reversed(list(arrays.items()))))
    assert (tmp_path / "1.npz").read_bytes() == (tmp_path / "2.npz").read_bytes()
    back = read_npz(tmp_path / "1.npz", "test file")
    assert str(back["a"]) == "text" and back["a"].shape == ()
    np.testing.assert_array_equal(back["c"], np.eye(2))
    with zipfile.ZipFile(tmp_path / "1.npz") as z:
        assert {i.date_time for i in z.infolist()} == {(1980, 1, 1, 0, 0, 0)}


def test_parameters_are_checked_with_their_names():
    with pytest.raises(ValueError, match="'objective' is required"):
        resolve({})
    with pytest.raises(ValueError, match="'objective' must be one of"):
        resolve({"objective": "retrieval"})
    with pytest.raises(ValueError, match="unknown parameter.*'epoch'"):
        resolve({"objective": "localization", "epoch": 3})
    with pytest.raises(ValueError, match="'crop' must be"):
        resolve({"objective": "localization", "crop": 0})
    with pytest.raises(ValueError, match="'fine_tune' must be true or false"):
        resolve({"objective": "localization", "fine_tune": "yes"})
    with pytest.raises(ValueError, match="'trainable' must be one of"):
        resolve({"objective": "localization", "trainable": "backbone"})
    p = resolve({"objective": "place-recognition"})
    assert (p["margin"], p["negatives"], p["select_epoch"]) == (0.1, 10, "heldout")
    assert TRAINED_KINDS == ("trained",)


def test_the_start_has_the_default_configs_netvlad_parameters():
    """The trained heads' start is the default config's ``netvlad`` entry, name for name, and
    they share its seed."""
    from pathlib import Path

    import yaml
    from locbench.global_descriptors._common import resolve_params
    from locbench.global_descriptors.cnn import param_spec

    config = yaml.safe_load((Path(__file__).parents[1] / "config" / "config.yaml").read_text())
    entries = config["descriptors"]
    netvlad = resolve_params("netvlad", {k: v for k, v in entries["netvlad"].items()
                                         if k != "kind"}, param_spec("netvlad"))
    assert netvlad["clusters"] == 64 and netvlad["pca_dim"] == 256
    for name in ("netvlad-pr", "netvlad-loc"):
        p = resolve({k: v for k, v in entries[name].items() if k != "kind"})
        assert (p["clusters"], p["dim"]) == (netvlad["clusters"], netvlad["pca_dim"])
        for key in ("max_side", "max_training_descriptors", "kmeans_iterations",
                    "whiten_regularization"):
            assert p[key] == netvlad[key], (name, key)
        assert entries[name].get("seed") == entries["netvlad"].get("seed")
    assert netvlad["layer"] == "blocks"       # the trained heads' backbone layer


# -- training on real images ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_features(tiny_scene, tmp_path_factory):
    _root, ds = tiny_scene
    ims = ds.mapping + ds.queries
    features = extract_features([im.name for im in ims], [im.path for im in ims], 320)
    path = tmp_path_factory.mktemp("features") / "features.npz"
    save_features(path, features)
    return path


def _tiny_set(tiny_scene, tiny_features, params, **kwargs):
    root, ds = tiny_scene
    return training_set(ds, read_observations(root), params,
                        features=load_features(tiny_features, params["max_side"]), **kwargs)


def test_features_file_round_trip_and_errors(tiny_scene, tiny_features, tmp_path):
    f = load_features(tiny_features)
    assert f.max_side == 320 and all(m.shape == (320, h * w) for m, (h, w) in
                                     zip(f.locals, f.shapes))
    np.testing.assert_allclose(np.linalg.norm(f.locals[0], axis=0), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="max_side 320.*'max_side' is 480"):
        load_features(tiny_features, 480)
    with pytest.raises(FileNotFoundError, match="missing.npz"):
        load_features(tmp_path / "missing.npz")


def test_batches_cover_each_image_once_within_one_dataset(tiny_scene, tiny_features):
    params = dict(TINY, objective="localization")
    sets = [_tiny_set(tiny_scene, tiny_features, params),
            _tiny_set(tiny_scene, tiny_features, params, roles=("mapping",))]
    batches = _batches(sets, 3, np.random.default_rng(0))
    for s, ts in enumerate(sets):
        rows = np.concatenate([r for d, r in batches if d == s])
        assert sorted(rows.tolist()) == list(range(len(ts.supervision)))
    assert all(len(r) <= 3 for _, r in batches)


def test_training_is_deterministic_and_the_seed_matters(tiny_scene, tiny_features, tmp_path,
                                                        caplog):
    params = dict(TINY, objective="localization")
    sets = [_tiny_set(tiny_scene, tiny_features, params)]
    with caplog.at_level(logging.INFO, logger="locbench.global_descriptors.training"):
        a = train_descriptor(sets, params, seed=1, out_path=tmp_path / "a.npz")
    assert "epoch 3/3: loss" in caplog.text                 # the loss per epoch is logged
    b = train_descriptor(sets, params, seed=1, out_path=tmp_path / "b.npz")
    c = train_descriptor(sets, params, seed=2, out_path=tmp_path / "c.npz")
    for key, value in a.arrays.items():
        assert value.tobytes() == b.arrays[key].tobytes(), key
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert not np.array_equal(a.arrays["projection_weight"], c.arrays["projection_weight"])
    assert (tmp_path / "a.npz").read_bytes() != (tmp_path / "c.npz").read_bytes()
    assert [h["epoch"] for h in a.history] == [0, 1, 2, 3]


def test_model_file_records_the_objective_and_errors_name_the_file(tiny_scene, tiny_features,
                                                                   tmp_path):
    params = dict(TINY, objective="place-recognition", epochs=1)
    model = train_descriptor([_tiny_set(tiny_scene, tiny_features, params)], params, seed=0,
                             out_path=tmp_path / "pr.npz")
    back = load_model(tmp_path / "pr.npz", objective="place-recognition")
    assert back.meta == model.meta and back.digest() == model.digest()
    assert back.meta["params"]["margin"] == 0.1 and "triplet" in back.meta["objective_text"]
    assert back.meta["training"][0]["name"] == "tiny"
    with pytest.raises(FileNotFoundError, match="nothere.npz"):
        load_model(tmp_path / "nothere.npz")
    with pytest.raises(ModelFileError, match=r"pr\.npz.*'place-recognition', not 'localization'"):
        load_model(tmp_path / "pr.npz", objective="localization")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="junk.npz"):
        load_model(tmp_path / "junk.npz")
    write_npz(tmp_path / "other.npz", {"x": np.zeros(3)})
    with pytest.raises(ModelFileError, match="other.npz.*no 'meta'"):
        load_model(tmp_path / "other.npz")
    # The descriptor kind: a stale model (other parameters, other objective) is an error.
    entry = dict(params, model=str(tmp_path / "pr.npz"))
    with pytest.raises(ModelFileError, match=r"pr\.npz.*objective 'place-recognition'.*"
                                             "'localization'"):
        fit_descriptor("trained", dict(entry, objective="localization"), [], seed=0)
    with pytest.raises(ModelFileError, match=r"pr\.npz.*other parameters.*margin"):
        fit_descriptor("trained", dict(entry, margin=0.2), [], seed=0)
    with pytest.raises(ModelFileError, match=r"pr\.npz.*fine_tune: true"):
        fit_descriptor("trained", dict(entry, fine_tune=True), [], seed=0)
    with pytest.raises(ValueError, match="parameter 'model'"):
        fit_descriptor("trained", params, [], seed=0)


def test_trained_kind_encodes_like_the_library(tiny_scene, tiny_features, tmp_path):
    _root, ds = tiny_scene
    params = dict(TINY, objective="localization", epochs=1)
    model = train_descriptor([_tiny_set(tiny_scene, tiny_features, params)], params, seed=0,
                             out_path=tmp_path / "loc.npz")
    paths = [im.path for im in ds.queries]
    entry = dict(params, model=str(tmp_path / "loc.npz"))
    fitted = fit_descriptor("trained", entry, [im.path for im in ds.mapping], seed=0)
    np.savez(tmp_path / "fitted.npz", **fitted)            # what the workflow's fit job writes
    with np.load(tmp_path / "fitted.npz") as data:
        fitted = dict(data)
    desc = gd_encode("trained", entry, fitted, paths)
    assert desc.shape == (len(paths), 16) and desc.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(desc, axis=1), 1.0, atol=1e-6)
    np.testing.assert_array_equal(desc, encode_images(model, paths))
    np.testing.assert_array_equal(desc, encode_images(tmp_path / "loc.npz", paths))
    with pytest.raises(ValueError, match="other parameters"):
        gd_encode("trained", dict(entry, target_distance_m=3.0), fitted, paths)


def test_fine_tuning_continues_on_mapping_images_only(tiny_scene, tiny_features, tmp_path):
    params = dict(TINY, objective="localization", epochs=1)
    base = train_descriptor([_tiny_set(tiny_scene, tiny_features, params)], params, seed=0)
    mapping_only = _tiny_set(tiny_scene, tiny_features, params, roles=("mapping",))
    assert len(mapping_only.supervision) == 24
    tuned = fine_tune(base, [mapping_only], epochs=2, seed=0, out_path=tmp_path / "ft.npz")
    fine = load_model(tmp_path / "ft.npz").meta["fine_tuned"]
    assert fine["from"]["digest"] == base.digest() and fine["params"]["fine_tune_epochs"] == 2
    assert fine["training"][0]["n_images"] == 24 and len(fine["history"]) == 3
    assert tuned.digest() != base.digest() and tuned.meta["params"] == base.meta["params"]
    entry = dict(params, model=str(tmp_path / "ft.npz"), fine_tune=True, fine_tune_epochs=2)
    assert "meta" in fit_descriptor("trained", entry, [], seed=0)
    with pytest.raises(ModelFileError, match="fine_tune_epochs"):
        fit_descriptor("trained", dict(entry, fine_tune_epochs=3), [], seed=0)
    with pytest.raises(ModelFileError, match="already fine-tuned"):
        fine_tune(tuned, [mapping_only])


def test_loss_curves_figure_is_reproducible(tiny_scene, tiny_features, tmp_path):
    params = dict(TINY, objective="localization", epochs=2)
    model = train_descriptor([_tiny_set(tiny_scene, tiny_features, params)], params, seed=0)
    fig = plot_loss_curves({"localization": model}, tmp_path / "a.pdf", tmp_path / "a.png")
    plot_loss_curves({"localization": model.history}, tmp_path / "b.pdf", tmp_path / "b.png")
    assert fig.axes and (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    assert (tmp_path / "a.pdf").read_bytes() == (tmp_path / "b.pdf").read_bytes()
    with pytest.raises(ValueError, match="no training history"):
        plot_loss_curves({})


def test_training_refuses_supervision_built_with_other_thresholds(tiny_scene, tiny_features):
    params = dict(TINY, objective="place-recognition", epochs=1)
    ts = _tiny_set(tiny_scene, tiny_features, dict(params, negative_distance_m=30.0))
    with pytest.raises(ValueError, match=r"negative_distance_m 30\.0 vs 25\.0"):
        train_descriptor([ts], params, seed=0)


# -- the start, the held-out scene, the regularisation ------------------------------------------

def test_the_untrained_head_is_the_netvlad_descriptor(tiny_scene, tiny_features):
    """Epoch 0 of a trained head, fitted on the same images with the same seed and the
    ``netvlad`` kind's parameters, gives the ``netvlad`` descriptor's vectors: "what training
    did" is the paired comparison of a trained head and ``netvlad`` in the grid."""
    _root, ds = tiny_scene
    ims = ds.mapping + ds.queries
    paths = [im.path for im in ims]
    netvlad = {"max_side": 320, "clusters": 16, "pca_dim": 16, "max_training_descriptors": 4000,
               "kmeans_iterations": 10}
    use_backbone_maps([tiny_features])        # as the workflow's fit and encoding jobs read them
    fitted = fit_descriptor("netvlad", netvlad, paths, seed=3)
    expected = gd_encode("netvlad", netvlad, fitted, paths)
    features = load_features(tiny_features)
    head = initial_head(features.locals, 16, 16, 3, 4000, 10, 0.0, "start")
    with torch.no_grad():
        got = head(*stack(features.locals)).numpy()
    assert got.shape == expected.shape == (len(paths), 16)
    np.testing.assert_allclose(got, expected, atol=2e-5)
    np.testing.assert_array_equal(np.argsort(-(got[24:] @ got[:24].T), 1)[:, :5],
                                  np.argsort(-(expected[24:] @ expected[:24].T), 1)[:, :5])
    # With fewer images than dimensions the head has N - 1 outputs, as netvlad's PCA keeps.
    small = initial_head(features.locals[:10], 16, 16, 3, 4000, 10, 0.0, "start")
    assert small.dim == 9 == fit_descriptor("netvlad", netvlad, paths[:10], seed=3)[
        "pca_components"].shape[0]


def _two_scenes(tiny_scene, tiny_features, params):
    """The tiny scene twice under two names: a training set and a held-out set."""
    root, ds = tiny_scene
    held = read_kapture_dataset("tiny-held", root)
    maps = load_features(tiny_features, params["max_side"])
    return [_tiny_set(tiny_scene, tiny_features, params),
            training_set(held, read_observations(root), params, features=maps)]


def test_the_held_out_scene_takes_no_step_and_chooses_the_epoch(tiny_scene, tiny_features):
    params = dict(TINY, objective="localization", epochs=4, weight_decay=0.0, trainable="all")
    sets = _two_scenes(tiny_scene, tiny_features, params)
    model = train_descriptor(sets, params, seed=0, heldout=["tiny-held"])
    assert [d["name"] for d in model.meta["training"]] == ["tiny"]
    assert [d["name"] for d in model.meta["heldout"]] == ["tiny-held"]
    held = [h["heldout_loss"] for h in model.history]
    assert len(held) == 5 and all(np.isfinite(held))
    kept = model.meta["selected_epoch"]
    assert held[kept] == min(held)
    # The model's weights are the kept epoch's: its held-out objective is the logged one.
    p = resolve(params)
    again = _evaluate(model.head(), [stack(sets[1].features.locals)], [sets[1]],
                      "localization", p)["loss"]
    assert again == pytest.approx(held[kept], rel=1e-5)
    # The start learns from the whole split (the netvlad fit), held-out scene included.
    start = initial_head([f for ts in sets for f in ts.features.locals], 16, 16, 0, 4000, 10,
                         0.0, "start")
    if kept == 0:
        np.testing.assert_array_equal(model.arrays["centroids"], start.centroids.detach().numpy())
    with pytest.raises(ValueError, match="held-out dataset.*'nowhere'"):
        train_descriptor(sets, params, seed=0, heldout=["nowhere"])
    with pytest.raises(ValueError, match="every training set is held out"):
        train_descriptor(sets, params, seed=0, heldout=["tiny", "tiny-held"])
    last = train_descriptor(sets, dict(params, select_epoch="last"), seed=0,
                            heldout=["tiny-held"])
    assert last.meta["selected_epoch"] == 4


def test_crops_are_on_the_query_side_only(tiny_scene, tiny_features):
    features = load_features(tiny_features)
    head = initial_head(features.locals, 16, 16, 0, 4000, 10, 0.0, "start")
    tensors = stack(features.locals)
    rows = np.array([0, 5, 9])
    with torch.no_grad():
        whole = head(*tensors)
        cropped = step_similarities(head, tensors, rows, features.shapes, 0.5,
                                    np.random.default_rng(0))
        plain = step_similarities(head, tensors, rows, features.shapes, 1.0,
                                  np.random.default_rng(0))
    torch.testing.assert_close(plain, whole[rows] @ whole.T)
    # Every database column is a whole image: the cropped queries' similarities factor as
    # (cropped query descriptors) x (whole-image descriptors).
    q = torch.linalg.lstsq(whole, cropped.T).solution.T
    torch.testing.assert_close(q @ whole.T, cropped, atol=1e-4, rtol=1e-4)
    assert not torch.allclose(cropped, plain, atol=1e-3)


def test_the_decay_towards_the_start_changes_the_result(tiny_scene, tiny_features):
    params = dict(TINY, objective="localization", epochs=2, trainable="all",
                  select_epoch="last")
    sets = [_tiny_set(tiny_scene, tiny_features, params)]
    start = initial_head(sets[0].features.locals, 16, 16, 0, 4000, 10, 0.0, "start")
    moved = {}
    for decay in (0.0, 1e-3, 200.0):
        model = train_descriptor(sets, dict(params, weight_decay=decay), seed=0)
        moved[decay] = float(np.linalg.norm(model.arrays["projection_weight"]
                                            - start.projection_weight.detach().numpy()))
    # The former default 1e-3 (1e-6 of the way back per step) did nothing; 200 acts
    # (measured: 0.52, 0.52 and 0.36 from the start).
    assert moved[1e-3] == pytest.approx(moved[0.0], rel=0.01), moved
    assert moved[200.0] < 0.8 * moved[0.0], moved


def test_only_the_trainable_part_learns(tiny_scene, tiny_features):
    params = dict(TINY, objective="place-recognition", epochs=1, select_epoch="last")
    sets = [_tiny_set(tiny_scene, tiny_features, params)]
    start = initial_head(sets[0].features.locals, 16, 16, 0, 4000, 10, 0.0, "start").arrays()
    vlad = train_descriptor(sets, dict(params, trainable="vlad"), seed=0).arrays
    proj = train_descriptor(sets, dict(params, trainable="projection"), seed=0).arrays
    for key in ("projection_weight", "projection_bias"):
        np.testing.assert_array_equal(vlad[key], start[key])
    for key in ("assign_weight", "assign_bias", "centroids"):
        np.testing.assert_array_equal(proj[key], start[key])
    assert not np.array_equal(vlad["centroids"], start["centroids"])
    assert not np.array_equal(proj["projection_weight"], start["projection_weight"])
