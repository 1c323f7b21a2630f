"""Global descriptors: numbers on hand-made cases, real Strecha images and seeded checkpoints."""
from __future__ import annotations

import os
import sys
import types
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from locbench.global_descriptors import (KINDS, WeightsError, effective_dim, encode_images,
                                         fit_descriptor)
from locbench.global_descriptors import _common, densevlad, nets, paper
from locbench.formats.kapture import read_kapture_dataset

STRECHA = Path("/work/shared/data/strecha")
SCENES = ("fountain-P11", "Herz-Jesus-P25", "entry-P10")


def need_data():
    if not (STRECHA / "mapping").is_dir():
        message = f"{STRECHA}: Strecha test data missing"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def strecha_small(tmp_path_factory):
    """Two mapping images and one query per scene, downscaled to 384 x 256 copies."""
    need_data()
    ds = read_kapture_dataset("strecha", STRECHA)
    out = tmp_path_factory.mktemp("strecha_small")
    mapping, queries = [], []
    for scene in SCENES:
        maps = [im for im in ds.mapping if im.name.startswith(scene + "/")]
        query = [im for im in ds.queries if im.name.startswith(scene + "/")][0]
        for role, ims in (("m", maps[1:3]), ("q", [query])):
            for im in ims:
                path = out / f"{role}_{scene}_{Path(im.name).stem}.jpg"
                image = cv2.imread(im.path)
                cv2.imwrite(str(path), cv2.resize(image, (384, 256), interpolation=cv2.INTER_AREA))
                (mapping if role == "m" else queries).append((scene, str(path)))
    return mapping, queries


FAST_DENSEVLAD = {"vocabulary_size": 32, "max_training_descriptors": 20000}


def test_kinds():
    assert KINDS == ("densevlad", "densevlad-mono", "gem", "netvlad", "apgem", "netvlad-vgg16")


# -- building blocks on hand-made data ----------------------------------------------------------

def test_vlad_intra_normalisation_hand_made():
    vocabulary = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 50.0]], np.float32)
    x = np.array([[1, 0], [0, 1], [9, 0], [12, 0]], np.float32)
    v = densevlad.vlad(x, vocabulary)
    # cluster 0: residuals (1,0)+(0,1) -> (1,1)/sqrt2; cluster 1: (-1,0)+(2,0) -> (1,0);
    # cluster 2 is empty and stays zero; then the whole vector is L2-normalised.
    expected = np.array([1 / np.sqrt(2), 1 / np.sqrt(2), 1, 0, 0, 0]) / np.sqrt(2)
    np.testing.assert_allclose(v, expected, atol=1e-6)
    # Intra-normalisation: a cluster with many large residuals weighs the same as one small one.
    x2 = np.array([[1, 0], [0, 1], [9, 0], [12, 0], [13, 0], [14, 0]], np.float32)
    np.testing.assert_allclose(densevlad.vlad(x2, vocabulary), expected, atol=1e-6)
    assert not np.any(densevlad.vlad(np.zeros((0, 2), np.float32), vocabulary))


def test_dense_rootsift_on_a_step_edge():
    image = np.full((96, 96), 40, np.uint8)
    image[:, 48:] = 200  # vertical edge: gradients point along +x (orientation bin 0)
    d = densevlad.dense_rootsift(image, (16,), 4, 0.005)
    assert d.dtype == np.float32 and d.shape[1] == 128
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1, atol=1e-5)  # RootSIFT: unit L2
    per_orientation = d.reshape(-1, 16, 8).sum((0, 1))
    assert per_orientation.argmax() == 0 and per_orientation[0] > 5 * np.delete(
        per_orientation, 0).max()
    # Positions far from the edge see a flat image: left out by the contrast threshold.
    assert 0 < len(d) < len(densevlad.dense_rootsift(image, (16,), 4, 0.0))
    assert len(densevlad.dense_rootsift(np.full((96, 96), 7, np.uint8), (16,), 4, 0.005)) == 0


def test_dense_sift_agrees_with_opencv_sift():
    """The vectorised dense SIFT is OpenCV's SIFT descriptor at keypoint size W / 6 (OpenCV's
    4 x 4 bins are 1.5 * size wide), up to the pre-smoothing and OpenCV's y-up orientations."""
    need_data()
    image = cv2.imread(str(STRECHA / "mapping/sensors/records_data/fountain-P11/0000.jpg"),
                       cv2.IMREAD_GRAYSCALE)
    image = cv2.resize(image, (384, 256), interpolation=cv2.INTER_AREA)
    sift = cv2.SIFT_create()
    rng = np.random.default_rng(0)
    for width, expected in ((16, 0.9), (24, 0.96), (40, 0.99)):
        half, step = width // 2, 4
        ours = densevlad.dense_rootsift(image, (width,), step, 0.0)
        xs = np.arange(half, image.shape[1] - half, step)
        ys = np.arange(half, image.shape[0] - half, step)
        assert len(ours) == len(xs) * len(ys)
        pick = rng.choice(len(ours), 200, replace=False)
        keypoints = [cv2.KeyPoint(float(xs[i % len(xs)]), float(ys[i // len(xs)]), width / 6, 0)
                     for i in pick]
        _, theirs = sift.compute(image, keypoints)
        theirs = theirs.reshape(-1, 4, 4, 8)[..., (8 - np.arange(8)) % 8].reshape(-1, 128)
        theirs = np.sqrt(theirs / theirs.sum(1, keepdims=True))
        assert np.median((theirs * ours[pick]).sum(1)) > expected


def test_pca_whitening_dimension_cap_and_whiteness():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(10, 50)) * np.linspace(5, 1, 50)
    pca = _common.fit_pca_whitening(x, 4096, 0.0, "test")
    assert pca["pca_components"].shape == (9, 50)  # capped at N - 1
    y = _common.apply_pca_whitening(x, pca, "test")
    np.testing.assert_allclose(np.cov(y.T), np.eye(9), atol=1e-5)
    assert _common.fit_pca_whitening(x, 4, 0.0, "test")["pca_components"].shape == (4, 50)
    tall = rng.normal(size=(100, 8))
    assert _common.fit_pca_whitening(tall, 4096, 0.0, "test")["pca_components"].shape == (8, 8)
    with pytest.raises(ValueError, match="at least 2"):
        _common.fit_pca_whitening(x[:1], 10, 0.0, "test")


def test_kmeans_deterministic_and_recovers_clusters():
    rng = np.random.default_rng(1)
    centres = rng.normal(size=(4, 8)) * 10
    x = (centres[rng.integers(4, size=2000)] + rng.normal(size=(2000, 8))).astype(np.float32)
    a = _common.kmeans(x, 4, seed=3)
    np.testing.assert_array_equal(a, _common.kmeans(x, 4, seed=3))
    nearest = np.linalg.norm(a[:, None] - centres[None], axis=2).min(0)
    assert nearest.max() < 0.3


def test_gem_pooling_formula():
    x = torch.tensor([[[[1.0, 2.0], [3.0, 4.0]]]])
    assert nets.gem(x, 1.0).item() == pytest.approx(2.5)
    assert nets.gem(x, 3.0).item() == pytest.approx(((1 + 8 + 27 + 64) / 4) ** (1 / 3))


def test_netvlad_layer_matches_direct_sum():
    torch.manual_seed(0)
    layer = nets.NetVLAD(6, 3, bias=True).eval()
    with torch.no_grad():
        layer.centroids.normal_()
    x = torch.nn.functional.normalize(torch.randn(2, 6, 5), dim=1)
    a = torch.softmax(layer.conv(x.unsqueeze(-1)).squeeze(-1), dim=1)
    v = torch.stack([(a[:, k:k + 1] * (x - layer.centroids[k][None, :, None])).sum(2)
                     for k in range(3)], 1)
    v = torch.nn.functional.normalize(torch.nn.functional.normalize(v, dim=2).flatten(1), dim=1)
    torch.testing.assert_close(layer(x), v)


# -- EfficientNet-Lite0 ---------------------------------------------------------------------------

def test_efficientnet_lite0_weights_and_classifier():
    need_data()
    net = nets.load_efficientnet_lite0()  # strict: every key used, every shape equal
    assert set(net.state_dict()) == set(torch.load(nets.efficientnet_lite0_weights_path(),
                                                   weights_only=True))
    image = _common.resize_max_side(_common.read_image(
        str(STRECHA / "mapping/sensors/records_data/entry-P10/0000.jpg")), 336)
    x = net.preprocess(torch.from_numpy(np.ascontiguousarray(image))[None])
    with torch.inference_mode():
        logits = net(x)[0]
        again = net(x)[0]
        maps = net.features(x)
    torch.testing.assert_close(logits, again, rtol=0, atol=0)
    probs = logits.softmax(0)
    # The entry-P10 facade is recognised as ImageNet class 698, "palace".
    assert int(probs.argmax()) == 698 and float(probs[698]) > 0.3
    assert maps["blocks"].shape[1] == 320 and maps["head"].shape[1] == 1280
    assert float(maps["head"].std()) > 0.1 and float(maps["blocks"].std()) > 0.1


# -- the interface on Strecha ---------------------------------------------------------------------

def _top1_scenes(kind, params, strecha_small):
    mapping, queries = strecha_small
    fitted = fit_descriptor(kind, params, [p for _, p in mapping], seed=0)
    dm = encode_images(kind, params, fitted, [p for _, p in mapping])
    dq = encode_images(kind, params, fitted, [p for _, p in queries])
    for d in (dm, dq):
        assert d.dtype == np.float32
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1, atol=1e-5)
    best = (dq @ dm.T).argmax(1)
    return fitted, dm, [mapping[j][0] for j in best], [s for s, _ in queries]


@pytest.mark.parametrize("kind,params", [("densevlad", FAST_DENSEVLAD),
                                         ("densevlad-mono", FAST_DENSEVLAD),
                                         ("gem", {}),
                                         ("netvlad", {"clusters": 16})])
def test_retrieval_finds_the_scene(kind, params, strecha_small):
    fitted, dm, found, truth = _top1_scenes(kind, params, strecha_small)
    assert found == truth
    if kind == "gem":
        assert fitted == {} and dm.shape[1] == 1280
    else:
        # 6 mapping images: PCA capped at 5 dimensions.
        assert effective_dim(kind, fitted) == 5 and dm.shape[1] == 5


def test_densevlad_fit_is_deterministic_and_reusable(strecha_small, tmp_path):
    mapping, queries = strecha_small
    paths = [p for _, p in mapping]
    a = fit_descriptor("densevlad-mono", FAST_DENSEVLAD, paths, seed=5)
    densevlad._VLAD_CACHE.clear()
    b = fit_descriptor("densevlad-mono", FAST_DENSEVLAD, paths, seed=5)
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert a["vocabulary"].shape == (32, 128)
    # The saved fit serves as a vocabulary file: loaded, validated, identical encodings.
    np.savez(tmp_path / "voc.npz", **a)
    params = {**FAST_DENSEVLAD, "vocabulary_file": str(tmp_path / "voc.npz")}
    c = fit_descriptor("densevlad-mono", params, paths, seed=99)
    for key in ("vocabulary", "pca_mean", "pca_components", "pca_scale"):
        np.testing.assert_array_equal(a[key], c[key])
    q = [p for _, p in queries]
    np.testing.assert_array_equal(encode_images("densevlad-mono", FAST_DENSEVLAD, a, q),
                                  encode_images("densevlad-mono", params, c, q, threads=2))
    np.savez(tmp_path / "bad.npz", vocabulary=np.zeros((4, 64), np.float32))
    with pytest.raises(ValueError, match="bad.npz.*shape"):
        fit_descriptor("densevlad-mono", {"vocabulary_file": str(tmp_path / "bad.npz")}, paths, 0)
    # Fitted data of other parameters is refused.
    with pytest.raises(ValueError, match="other parameters"):
        encode_images("densevlad-mono", {**FAST_DENSEVLAD, "step": 8}, a, q)
    with pytest.raises(ValueError, match="made for kind"):
        encode_images("densevlad", FAST_DENSEVLAD, a, q)


# -- errors ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("kind,params,name", [
    ("densevlad", {"vocabulary_size": 0}, "vocabulary_size"),
    ("densevlad", {"step": "4"}, "step"),
    ("densevlad", {"widths": [20]}, "widths"),
    ("densevlad", {"pca_dim": -1}, "pca_dim"),
    ("densevlad", {"vocabulay_size": 64}, "vocabulay_size"),
    ("densevlad-mono", {"max_side": 0}, "max_side"),
    ("netvlad", {"clusters": 1}, "clusters"),
    ("gem", {"p": -1.0}, "'p'"),
    ("gem", {"layer": "fc"}, "layer"),
    ("apgem", {"max_side": True}, "max_side"),
    ("netvlad-vgg16", {"dim": 0}, "dim"),
])
def test_bad_parameters_name_the_parameter(kind, params, name):
    with pytest.raises(ValueError, match=name):
        fit_descriptor(kind, params, ["unused.jpg"], seed=0)


def test_unknown_kind():
    with pytest.raises(ValueError, match="unknown global descriptor kind 'vlad'"):
        encode_images("vlad", {}, {}, [])


def test_missing_and_unreadable_images(tmp_path):
    missing = str(tmp_path / "nope.jpg")
    with pytest.raises(FileNotFoundError, match="nope.jpg"):
        encode_images("gem", {}, {}, [missing])
    with pytest.raises(FileNotFoundError, match="nope.jpg"):
        fit_descriptor("densevlad", {}, [missing], seed=0)
    broken = tmp_path / "broken.jpg"
    broken.write_text("not an image")
    with pytest.raises(ValueError, match="broken.jpg.*cannot read"):
        encode_images("gem", {}, {}, [str(broken)])


# -- the paper's models: seeded checkpoints of the real layouts -----------------------------------

def _tiny_images(tmp_path, n=2):
    rng = np.random.default_rng(0)
    paths = []
    for i in range(n):
        path = tmp_path / f"tiny{i}.png"
        cv2.imwrite(str(path), rng.integers(0, 256, size=(64, 64, 3), dtype=np.uint8))
        paths.append(str(path))
    return paths


def _seeded_state(module, seed=0):
    g = torch.Generator().manual_seed(seed)
    state = {}
    for k, v in module.state_dict().items():
        if k.endswith("running_var"):
            state[k] = torch.rand(v.shape, generator=g) + 0.5
        elif k.endswith("num_batches_tracked"):
            state[k] = torch.zeros_like(v)
        elif k == "adpool.p":
            state[k] = torch.tensor([3.0])
        elif v.ndim == 4:  # conv: He initialisation keeps activations alive through the net
            fan_in = v.shape[1] * v.shape[2] * v.shape[3]
            state[k] = torch.randn(v.shape, generator=g) * (2.0 / fan_in) ** 0.5
        elif v.ndim == 1 and k.endswith("weight"):  # BatchNorm scale
            state[k] = 0.5 + 0.1 * torch.randn(v.shape, generator=g)
        else:
            state[k] = torch.randn(v.shape, generator=g) * 0.01
    return state


@pytest.mark.slow
def test_apgem_checkpoint_layout(tmp_path):
    images = _tiny_images(tmp_path)
    state = _seeded_state(nets.ResNetGeM())
    assert state["fc.weight"].shape == (2048, 2048) and "layer3.22.conv3.weight" in state
    good = tmp_path / "Resnet101-AP-GeM.pt"
    torch.save({"state_dict": {"module." + k: v for k, v in state.items()},
                "model_options": {"arch": "resnet101_rmac", "out_dim": 2048, "pooling": "gem",
                                  "gemp": 3},
                "preprocess": {"mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225]}},
               good)
    params = {"weights": str(good), "max_side": 64}
    assert fit_descriptor("apgem", params, images, seed=0) == {}
    a = encode_images("apgem", params, {}, images)
    paper._MODELS.clear()
    b = encode_images("apgem", params, {}, images)
    assert a.shape == (2, 2048) and a.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1, atol=1e-5)
    np.testing.assert_array_equal(a, b)
    assert abs(float(a[0] @ a[1])) < 0.999  # different images, different descriptors

    del state["layer4.2.bn3.bias"]
    state["fc.weight"] = state["fc.weight"][:, :1024]
    bad = tmp_path / "wrong.pt"
    torch.save({"state_dict": state}, bad)
    with pytest.raises(WeightsError, match=r"wrong.pt.*missing keys: layer4.2.bn3.bias.*"
                                           r"shape mismatches: fc.weight"):
        fit_descriptor("apgem", {"weights": str(bad)}, images, seed=0)


def test_checkpoint_with_pickled_sklearn_pca_loads_safely(tmp_path, monkeypatch):
    # dirtorch checkpoints store scikit-learn PCA objects; build one from a stand-in class
    # with scikit-learn's module path (scikit-learn itself is not installed here).
    module = types.ModuleType("sklearn.decomposition._pca")

    class PCA:
        pass

    PCA.__module__, PCA.__qualname__ = module.__name__, "PCA"
    module.PCA = PCA
    for name in ("sklearn", "sklearn.decomposition", "sklearn.decomposition._pca"):
        monkeypatch.setitem(sys.modules, name, sys.modules.get(name, module))
    pca = PCA()
    rng = np.random.default_rng(0)
    pca.mean_ = rng.normal(size=4)
    pca.components_ = np.linalg.qr(rng.normal(size=(4, 4)))[0]
    pca.explained_variance_ = np.array([4.0, 3.0, 2.0, 1.0])
    pca.whiten = True
    path = tmp_path / "with_pca.pt"
    torch.save({"state_dict": {"x": torch.zeros(1)}, "pca": {"Landmarks_clean": pca}}, path)
    monkeypatch.delitem(sys.modules, "sklearn.decomposition._pca")
    loaded = paper.load_checkpoint(str(path), "apgem", "")
    record = loaded["pca"]["Landmarks_clean"]
    np.testing.assert_array_equal(record.components_, pca.components_)
    x = rng.normal(size=(3, 4))
    expected = (x - pca.mean_) @ pca.components_.T / pca.explained_variance_ ** 0.25
    np.testing.assert_allclose(paper._pca_whiten(x, record, 0.25, "t"),
                               expected / np.linalg.norm(expected, axis=1, keepdims=True))


@pytest.mark.slow
def test_netvlad_vgg16_checkpoint_layout(tmp_path):
    with torch.device("meta"):
        full = nets.VGG16NetVLAD().state_dict()
    # The Pitts30k layout: conv5_3 is encoder.28 (its ReLU dropped), 64 x 512 NetVLAD,
    # 32768 -> 4096 whitening.
    assert full["WPCA.0.weight"].shape == (4096, 32768, 1, 1)
    assert full["pool.conv.weight"].shape == (64, 512, 1, 1) and "pool.conv.bias" not in full
    assert full["pool.centroids"].shape == (64, 512) and "encoder.28.weight" in full
    assert max(int(k.split(".")[1]) for k in full if k.startswith("encoder.")) == 28

    images = _tiny_images(tmp_path)
    # A 4-cluster model keeps the file small; the output is the 4096-d whitened vector.
    state = _seeded_state(nets.VGG16NetVLAD(clusters=4, dim=4096))
    good = tmp_path / "pittsburgh_WPCA4096.pth.tar"
    torch.save({"state_dict": state}, good)
    params = {"weights": str(good), "clusters": 4, "max_side": 64}
    assert fit_descriptor("netvlad-vgg16", params, images, seed=0) == {}
    a = encode_images("netvlad-vgg16", params, {}, images)
    paper._MODELS.clear()
    b = encode_images("netvlad-vgg16", params, {}, images)
    assert a.shape == (2, 4096) and a.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1, atol=1e-5)
    np.testing.assert_array_equal(a, b)
    # The default 64-cluster model does not fit a 4-cluster file.
    with pytest.raises(WeightsError, match=r"shape mismatches: .*pool.conv.weight: file "
                                           r"\(4, 512, 1, 1\) vs model \(64, 512, 1, 1\)"):
        fit_descriptor("netvlad-vgg16", {"weights": str(good)}, images, seed=0)
    del state["encoder.28.bias"]
    bad = tmp_path / "no_bias.pth"
    torch.save(state, bad)
    with pytest.raises(WeightsError, match="no_bias.pth.*missing keys: encoder.28.bias"):
        fit_descriptor("netvlad-vgg16", {"weights": str(bad), "clusters": 4}, images, seed=0)


@pytest.mark.parametrize("kind,hint", [("apgem", "deep-image-retrieval"),
                                       ("netvlad-vgg16", "Patch-NetVLAD")])
def test_missing_weights_file_says_where_to_get_it(kind, hint, tmp_path):
    with pytest.raises(FileNotFoundError, match=f"absent.pt not found.*{hint}"):
        fit_descriptor(kind, {"weights": str(tmp_path / "absent.pt")}, [], seed=0)
    with pytest.raises(FileNotFoundError, match="no weights file given"):
        encode_images(kind, {}, {}, [])


def test_backbone_maps_files_serve_netvlad_without_the_network(strecha_small, tmp_path,
                                                               monkeypatch):
    """NetVLAD (and the trained heads) read the backbone maps rule describe_images computed
    once per dataset: the same local descriptors, bit for bit, as a one-thread job computes,
    so the same fit and the same vectors; a map at another size is computed."""
    from locbench.global_descriptors import cnn
    from locbench.global_descriptors.training import extract_features, save_features
    from locbench.global_descriptors.training.features import use_backbone_maps

    mapping, queries = strecha_small
    pairs = mapping + queries
    names, paths = [n for n, _ in pairs], [str(p) for _, p in pairs]
    save_features(tmp_path / "maps.npz", extract_features(names, paths, max_side=480))
    params = {"clusters": 8}
    cnn._FEATURE_CACHE.items.clear()
    cnn._FEATURE_CACHE.bytes = 0
    with _common.thread_limit(1):
        computed = [cnn.local_descriptors(p, 480, "blocks") for p in paths]
        fitted = fit_descriptor("netvlad", params, paths[:6], seed=3, threads=1)
        encoded = encode_images("netvlad", params, fitted, paths, threads=1)
    try:
        assert use_backbone_maps([tmp_path / "maps.npz"]) == len(paths)

        def no_network(path, max_side, layer):
            if max_side == 480:
                raise AssertionError(f"{path}: the network ran though its map is in the file")
            return original(path, max_side, layer)

        original = cnn.feature_map
        monkeypatch.setattr(cnn, "feature_map", no_network)
        for path, expected in zip(paths, computed):
            served = cnn.local_descriptors(path, 480, "blocks")
            assert served.flags["C_CONTIGUOUS"] and served.dtype == np.float32
            np.testing.assert_array_equal(served, expected)
        again = fit_descriptor("netvlad", params, paths[:6], seed=3, threads=1)
        for key in fitted:
            np.testing.assert_array_equal(again[key], fitted[key])
        np.testing.assert_array_equal(encode_images("netvlad", params, again, paths, threads=1),
                                      encoded)
        assert cnn.local_descriptors(paths[0], 320, "blocks").shape[0] == 320  # computed
    finally:
        cnn._STORED_LOCALS.clear()


def test_densevlad_whitening_is_fitted_on_at_most_max_pca_images(strecha_small):
    """The PCA reads the raw VLADs of max_pca_images evenly spread mapping images (first and
    last included), so it has at most that many minus one directions, and its mean is theirs."""
    mapping, _ = strecha_small
    paths = [p for _, p in mapping]
    fitted = fit_descriptor("densevlad-mono", {**FAST_DENSEVLAD, "max_pca_images": 3}, paths,
                            seed=5)
    assert fitted["pca_components"].shape[0] == 2
    chosen = [paths[i] for i in np.unique(np.linspace(0, len(paths) - 1, 3).round()
                                           .astype(int))]
    raw = densevlad.raw_vlads(chosen, densevlad.resolve_params(
        "densevlad-mono", FAST_DENSEVLAD, densevlad.param_spec("densevlad-mono")),
        fitted["vocabulary"])
    np.testing.assert_allclose(fitted["pca_mean"], raw.mean(0), atol=1e-6)
