"""Local features: SIFT, R2D2 and ALIKED on real Strecha pairs, the pixel convention, the
deformable convolution, weights and parameter errors, and precomputed kapture features."""
from __future__ import annotations

import tarfile

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from conftest import WEIGHTS, require
from locbench.local_features import KINDS, check_params, check_weights, extract_features
from locbench.local_features import aliked as aliked_module
from locbench.local_features import r2d2 as r2d2_module
from locbench.matching.mutual_nn import match_descriptors
from locbench.matching.verification import fundamental_from_poses, sampson_error, verify_ransac

R2D2_WEIGHTS = WEIGHTS / "r2d2_WASF_N16.pt"
ALIKED_WEIGHTS = WEIGHTS / "aliked-n16.pth"
# Neighbouring mapping images of two scenes (the third scene is left out for time).
PAIRS = [("fountain-P11/0000.jpg", "fountain-P11/0001.jpg"),
         ("Herz-Jesus-P25/0000.jpg", "Herz-Jesus-P25/0001.jpg")]


@pytest.fixture(autouse=True)
def one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)  # the machine is shared; the extractors set their own too
    yield
    torch.set_num_threads(previous)


def pair_geometry(strecha, a, b):
    ia, ib = strecha.image(a), strecha.image(b)
    return fundamental_from_poses(strecha.camera_of(ia).calibration_matrix(), ia.rotation,
                                  ia.tvec, strecha.camera_of(ib).calibration_matrix(),
                                  ib.rotation, ib.tvec)


def epipolar_check(strecha, kind, params, ratio, min_matches, max_median_px,
                   min_inlier_ratio=0.9):
    """Extract, match and compare with the ground-truth epipolar geometry; returns stats."""
    names = sorted({n for pair in PAIRS for n in pair})
    features = extract_features(kind, params, [strecha.image(n).path for n in names], names)
    stats = []
    for a, b in PAIRS:
        fa, fb = features[a], features[b]
        assert fa.keypoints.dtype == np.float32 and fa.descriptors.dtype == np.float32
        assert np.allclose(np.linalg.norm(fa.descriptors, axis=1), 1, atol=1e-4)
        matches, _ = match_descriptors(fa.descriptors, fb.descriptors, ratio=ratio)
        error = sampson_error(fa.keypoints[matches[:, 0]], fb.keypoints[matches[:, 1]],
                              pair_geometry(strecha, a, b))
        inlier_ratio = float(np.mean(error < 2.0))
        stats.append((a, len(matches), inlier_ratio, float(np.median(error))))
        assert len(matches) >= min_matches, (kind, a, b, len(matches))
        assert inlier_ratio >= min_inlier_ratio, (kind, a, b, inlier_ratio)
        # Sub-pixel agreement (a half-pixel convention error would show in the median).
        assert np.median(error) < max_median_px, (kind, a, b, np.median(error))
    return features, stats


# -- real pairs --------------------------------------------------------------------------------

def test_sift_matches_agree_with_ground_truth_epipolar_geometry(strecha):
    features, stats = epipolar_check(strecha, "sift", {}, ratio=0.8, min_matches=300,
                                     max_median_px=0.2)
    for name, f in features.items():
        assert 1000 < len(f) <= 2048
        assert np.all(np.diff(f.scores) <= 0), "keypoints are not sorted by response"
        h, w = 512, 768
        assert f.keypoints[:, 0].min() >= 0 and f.keypoints[:, 0].max() <= w
        assert f.keypoints[:, 1].min() >= 0 and f.keypoints[:, 1].max() <= h
    # Essential-matrix RANSAC without poses finds (almost) the same inliers as the known pose.
    a, b = PAIRS[0]
    fa, fb = features[a], features[b]
    matches, _ = match_descriptors(fa.descriptors, fb.descriptors, ratio=0.8)
    K = strecha.camera_of(strecha.image(a)).calibration_matrix()
    mask = verify_ransac(fa.keypoints, fb.keypoints, matches, K, K, threshold_px=2.0,
                         min_inliers=15)
    error = sampson_error(fa.keypoints[matches[:, 0]], fb.keypoints[matches[:, 1]],
                          pair_geometry(strecha, a, b))
    assert mask.sum() >= 0.9 * len(matches)
    assert np.mean(error[mask] < 2.0) > 0.98
    again = verify_ransac(fa.keypoints, fb.keypoints, matches, K, K, threshold_px=2.0,
                          min_inliers=15)
    assert np.array_equal(mask, again), "RANSAC is not deterministic"


@pytest.mark.slow
def test_r2d2_matches_agree_with_ground_truth_epipolar_geometry(strecha):
    require(R2D2_WEIGHTS)
    # A smaller pyramid (256..512 px) than the default keeps the test fast on a shared CPU;
    # its coarser keypoints have a larger (still sub-pixel) median error.
    params = {"weights": str(R2D2_WEIGHTS), "min_size": 256, "max_size": 512,
              "max_keypoints": 2000}
    features, stats = epipolar_check(strecha, "r2d2", params, ratio=None, min_matches=300,
                                     max_median_px=0.6)
    for f in features.values():
        assert len(f) == 2000
        assert np.all(np.diff(f.scores) <= 0)
        assert np.all(f.scores >= 0.7 * 0.7 - 1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("max_side, ratio", [(1024, None), (700, 0.9)])
def test_aliked_matches_agree_with_ground_truth_epipolar_geometry(strecha, max_side, ratio):
    """At full size (768 x 512), mutual matches only, and downscaled to 700 x 467 (padded to
    704 x 480 inside the network), where Herz-Jesus' repeated structures need the ratio test
    to stay above 90 %."""
    require(ALIKED_WEIGHTS)
    params = {"weights": str(ALIKED_WEIGHTS), "max_side": max_side}
    features, stats = epipolar_check(strecha, "aliked", params, ratio=ratio, min_matches=300,
                                     max_median_px=0.3)
    for f in features.values():
        assert 1000 < len(f) <= 2048
        # The threshold applies to the score-map peak; the score is read at the refined
        # sub-pixel position, a little lower at times.
        assert np.mean(f.scores > 0.2) > 0.95 and f.scores.min() > 0
        assert np.all(np.diff(f.scores) <= 0)


# -- pixel convention ----------------------------------------------------------------------------

def blob_image(path, shape, centre_xy, sigma):
    """A bright Gaussian dot centred at ``centre_xy`` in array coordinates."""
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    image = 30 + 200 * np.exp(-((xx - centre_xy[0]) ** 2 + (yy - centre_xy[1]) ** 2)
                              / (2 * sigma ** 2))
    cv2.imwrite(str(path), np.round(image).astype(np.uint8))
    return str(path)


def test_sift_keypoint_of_a_dot_is_at_its_pixel_centre_plus_half(tmp_path):
    row, col = 70, 93
    path = blob_image(tmp_path / "dot.png", (160, 200), (col, row), sigma=2.5)
    f = extract_features("sift", {}, [path], ["dot"])["dot"]
    assert np.abs(f.keypoints[0] - [col + 0.5, row + 0.5]).max() < 0.02
    # Downscaled by max_side: the dot at array (2c + 0.5, 2r + 0.5) of a 2x image is COLMAP
    # (2c + 1, 2r + 1); the keypoint must come back to that in the original coordinates.
    path2 = blob_image(tmp_path / "dot2.png", (320, 400), (2 * col + 0.5, 2 * row + 0.5),
                       sigma=5.0)
    f2 = extract_features("sift", {"max_side": 200}, [path2], ["dot"])["dot"]
    assert np.abs(f2.keypoints[0] - [2 * col + 1, 2 * row + 1]).max() < 0.05


def test_r2d2_keypoints_are_pixel_centres_and_translate_exactly(tmp_path, strecha):
    require(R2D2_WEIGHTS)
    image = cv2.imread(strecha.image(PAIRS[0][0]).path)
    crop = image[150:278, 300:460]  # 128 x 160 of the fountain
    canvas_a = np.full((200, 240, 3), 127, np.uint8)
    canvas_b = canvas_a.copy()
    canvas_a[30:158, 30:190] = crop
    canvas_b[37:165, 43:203] = crop  # moved by (dx, dy) = (13, 7)
    cv2.imwrite(str(tmp_path / "a.png"), canvas_a)
    cv2.imwrite(str(tmp_path / "b.png"), canvas_b)
    # One pyramid level at full resolution.
    params = {"weights": str(R2D2_WEIGHTS), "min_size": 240, "max_size": 240,
              "reliability_threshold": 0.5, "repeatability_threshold": 0.3}
    f = extract_features("r2d2", params, [str(tmp_path / "a.png"), str(tmp_path / "b.png")],
                         ["a", "b"])
    ka, kb = f["a"].keypoints, f["b"].keypoints
    assert len(ka) > 20
    # A detection at array index (c, r) is the pixel centre (c + 0.5, r + 0.5) in COLMAP terms.
    assert np.all(np.abs(ka - np.floor(ka) - 0.5) < 1e-5)
    # Far from the canvas border the network is translation-equivariant: same keypoints moved.
    inside = ((ka[:, 0] > 70) & (ka[:, 0] < 150) & (ka[:, 1] > 70) & (ka[:, 1] < 118))
    moved = {tuple(k) for k in np.round(ka[inside] + [13, 7], 2)}
    found = {tuple(k) for k in np.round(kb, 2)}
    assert len(moved) >= 5 and moved <= found


def test_r2d2_pyramid_scales():
    scales = r2d2_module.pyramid_scales(512, 768, 256, 1024)
    assert scales[0] == 1.0 and np.allclose(np.diff(np.log2(scales)), -0.25)
    assert 768 * scales[-1] >= 256 > 768 * scales[-1] / 2 ** 0.25
    assert r2d2_module.pyramid_scales(512, 768, 256, 384)[0] == pytest.approx(0.5)
    assert r2d2_module.pyramid_scales(100, 120, 256, 1024) == [1.0]


def test_aliked_keypoints_follow_the_pixel_convention(monkeypatch):
    """DKD on a score map with one symmetric peak at array (c, r): the keypoint must be
    (c + 0.5, r + 0.5) in COLMAP terms, and (2c + 1, 2r + 1) for an image downscaled 2x."""
    require(ALIKED_WEIGHTS)
    net = aliked_module.load_aliked(str(ALIKED_WEIGHTS))
    row, col = 41, 57

    def dense(image):
        h, w = image.shape[2:]
        yy, xx = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
        r, c = row * h / 120, col * w / 160  # the peak at (row, col) of a 120 x 160 input
        score = 0.9 * torch.exp(-((yy - r) ** 2 + (xx - c) ** 2) / 4.0)[None, None]
        feature = F.normalize(torch.rand(1, 128, h, w), dim=1)
        return feature, score

    monkeypatch.setattr(net, "dense", dense)
    params = aliked_module.PARAMS({"weights": str(ALIKED_WEIGHTS), "max_side": 0})
    f = aliked_module.aliked_features(net, np.zeros((120, 160, 3), np.uint8), params)
    assert len(f) == 1
    assert np.abs(f.keypoints[0] - [col + 0.5, row + 0.5]).max() < 1e-4
    assert f.scores[0] == pytest.approx(0.9, abs=1e-4)
    params = aliked_module.PARAMS({"weights": str(ALIKED_WEIGHTS), "max_side": 160})
    f = aliked_module.aliked_features(net, np.zeros((240, 320, 3), np.uint8), params)
    assert np.abs(f.keypoints[0] - [2 * col + 1, 2 * row + 1]).max() < 1e-3


# -- ALIKED building blocks ----------------------------------------------------------------------

def reference_deformable_conv(x, offset, weight):
    """Direct loops of torchvision's deform_conv2d definition (stride 1, padding 1)."""
    _, c, h, w = x.shape
    out = torch.zeros(1, weight.shape[0], h, w, dtype=torch.float64)
    xd = x.double()

    def sample(ch, y, xx):
        if y <= -1 or y >= h or xx <= -1 or xx >= w:
            return 0.0
        y0, x0 = int(np.floor(y)), int(np.floor(xx))
        value = 0.0
        for yy, wy in ((y0, 1 - (y - y0)), (y0 + 1, y - y0)):
            for xc, wx in ((x0, 1 - (xx - x0)), (x0 + 1, xx - x0)):
                if 0 <= yy < h and 0 <= xc < w:
                    value += wy * wx * float(xd[0, ch, yy, xc])
        return value

    for oy in range(h):
        for ox in range(w):
            for i in range(3):
                for j in range(3):
                    k = i * 3 + j
                    y = oy - 1 + i + float(offset[0, 2 * k, oy, ox])
                    xx = ox - 1 + j + float(offset[0, 2 * k + 1, oy, ox])
                    for ch in range(c):
                        v = sample(ch, y, xx)
                        if v:
                            out[0, :, oy, ox] += weight[:, ch, i, j].double() * v
    return out


def test_deformable_convolution_matches_its_definition():
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(1, 2, 5, 6, generator=gen)
    weight = torch.randn(3, 2, 3, 3, generator=gen)
    bias = torch.randn(3, generator=gen)
    zero = torch.zeros(1, 18, 5, 6)
    assert torch.allclose(aliked_module.deformable_conv3x3(x, zero, weight, bias),
                          F.conv2d(x, weight, bias, padding=1), atol=1e-5)
    offset = 1.5 * torch.randn(1, 18, 5, 6, generator=gen)
    ours = aliked_module.deformable_conv3x3(x, offset, weight, None)
    assert torch.allclose(ours.double(), reference_deformable_conv(x, offset, weight), atol=1e-4)


def test_pixel_gather_of_a_cropped_view():
    padded = torch.randn(5, 20, 30)
    crop = padded[:, 3:17, 2:27]
    rows = torch.randint(0, 14, (7, 3, 1))
    cols = torch.randint(0, 25, (7, 1, 3))
    expected = crop[:, rows, cols].reshape(5, -1)
    assert torch.equal(aliked_module._pixels(crop, rows, cols), expected)
    assert torch.equal(aliked_module._pixels(crop.contiguous(), rows, cols), expected)


def test_unit_channels_equals_normalize():
    x = torch.randn(1, 7, 9, 11)
    assert torch.allclose(aliked_module.unit_channels_(x.clone()), F.normalize(x, dim=1),
                          atol=1e-6)


# -- weights and parameters ----------------------------------------------------------------------

@pytest.mark.parametrize("kind, file, repo", [("r2d2", "r2d2_WASF_N16.pt", "naver/r2d2"),
                                              ("aliked", "aliked-n16.pth", "Shiaoming/ALIKED")])
def test_missing_weights_error_names_the_file_and_its_source(tmp_path, kind, file, repo):
    missing = tmp_path / "nowhere" / file
    with pytest.raises(FileNotFoundError) as error:
        check_weights(kind, {"weights": str(missing)})
    message = str(error.value)
    assert str(missing) in message and repo in message and f"models/{file}" in message
    with pytest.raises(FileNotFoundError, match=file):
        extract_features(kind, {"weights": str(missing)}, [], [])


def test_present_weights_pass_the_check():
    require(R2D2_WEIGHTS)
    check_weights("r2d2", {"weights": str(R2D2_WEIGHTS)})
    check_weights("aliked", {"weights": str(ALIKED_WEIGHTS)})
    check_weights("sift", {})


@pytest.mark.parametrize("kind, params, name", [
    ("sift", {"max_keypoints": 0}, "max_keypoints"),
    ("sift", {"root": "yes"}, "root"),
    ("sift", {"max_side": -1}, "max_side"),
    ("sift", {"octaves": 3}, "octaves"),
    ("r2d2", {"min_size": 800, "max_size": 400}, "min_size"),
    ("r2d2", {"reliability_threshold": 1.5}, "reliability_threshold"),
    ("r2d2", {"precision": "half"}, "precision"),
    ("aliked", {"nms_radius": 0}, "nms_radius"),
    ("aliked", {"max_keypoints": 2.5}, "max_keypoints"),
    ("precomputed", {"keypoints_type": "r2d2"}, "kapture_roots"),
    ("precomputed", {"kapture_roots": ["x"]}, "keypoints_type"),
])
def test_bad_parameters_name_the_parameter(kind, params, name):
    with pytest.raises(ValueError, match=name):
        check_params(kind, params)


def test_defaults_and_kinds():
    assert KINDS == ("sift", "r2d2", "aliked", "disk", "precomputed")
    assert check_params("sift", {}) == {"max_keypoints": 2048, "root": True, "max_side": 0}
    r2d2 = check_params("r2d2", {"kind": "r2d2"})
    assert (r2d2["min_size"], r2d2["max_size"], r2d2["max_keypoints"]) == (256, 1024, 5000)
    aliked = check_params("aliked", {})
    assert (aliked["max_keypoints"], aliked["nms_radius"], aliked["detection_threshold"]) == \
        (2048, 2, 0.2)
    with pytest.raises(ValueError, match="unknown local feature kind"):
        extract_features("orb", {}, [], [])


def test_sift_plain_and_root_descriptors(tmp_path, strecha):
    path = strecha.image(PAIRS[0][0]).path
    root = extract_features("sift", {"max_keypoints": 300}, [path], ["a"])["a"]
    plain = extract_features("sift", {"max_keypoints": 300, "root": False}, [path], ["a"])["a"]
    assert len(root) == len(plain) == 300
    assert np.array_equal(root.keypoints, plain.keypoints)
    for f in (root, plain):
        assert np.allclose(np.linalg.norm(f.descriptors, axis=1), 1, atol=1e-5)
    # RootSIFT = sqrt of the L1-normalised SIFT: squaring it gives back L1 rows of plain SIFT.
    assert np.allclose(root.descriptors ** 2,
                       plain.descriptors / plain.descriptors.sum(1, keepdims=True), atol=1e-5)
    with pytest.raises(FileNotFoundError, match="missing.jpg"):
        extract_features("sift", {}, [str(tmp_path / "missing.jpg")], ["m"])


# -- precomputed kapture features ----------------------------------------------------------------

def write_kapture_features(root, type_name, items, k_dtype="float32", d_dtype="uint8",
                           as_tar=False):
    """A kapture reconstruction/ with keypoints and descriptors of ``items`` {path: (k, d)}."""
    header = "# kapture format: 1.1\n"
    kp_dir = root / "reconstruction" / "keypoints" / type_name
    de_dir = root / "reconstruction" / "descriptors" / type_name
    kp_dir.mkdir(parents=True)
    de_dir.mkdir(parents=True)
    k_size = next(iter(items.values()))[0].shape[1]
    d_size = next(iter(items.values()))[1].shape[1]
    (kp_dir / "keypoints.txt").write_text(f"{header}{type_name}, {k_dtype}, {k_size}\n")
    (de_dir / "descriptors.txt").write_text(
        f"{header}{type_name}, {d_dtype}, {d_size}, {type_name}, L2\n")
    for name, (k, d) in items.items():
        for folder, array, suffix, dtype in ((kp_dir, k, ".kpt", k_dtype),
                                             (de_dir, d, ".desc", d_dtype)):
            target = folder / (name + suffix)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(np.asarray(array, dtype=np.dtype(dtype).newbyteorder("<"))
                               .tobytes())
    if as_tar:
        for folder in (kp_dir, de_dir):
            with tarfile.open(str(folder) + ".tar", "w") as tar:
                for file in sorted(folder.rglob("*")):
                    if file.is_file():
                        tar.add(file, arcname=str(file.relative_to(folder)))
            for file in sorted(folder.rglob("*"), reverse=True):
                file.unlink() if file.is_file() else file.rmdir()
            folder.rmdir()


@pytest.mark.parametrize("as_tar", [False, True])
def test_precomputed_round_trip(tmp_path, as_tar):
    rng = np.random.default_rng(0)
    mapping = {"seq/a.jpg": (rng.uniform(0, 100, (5, 4)), rng.integers(0, 255, (5, 8))),
               "seq/b.jpg": (rng.uniform(0, 100, (3, 4)), rng.integers(0, 255, (3, 8)))}
    query = {"q/c.jpg": (rng.uniform(0, 100, (4, 4)), rng.integers(0, 255, (4, 8)))}
    write_kapture_features(tmp_path / "mapping", "d2net", mapping, as_tar=as_tar)
    write_kapture_features(tmp_path / "query", "d2net", query, as_tar=as_tar)
    params = {"kapture_roots": [str(tmp_path / "mapping"), str(tmp_path / "query")],
              "keypoints_type": "d2net"}
    check_weights("precomputed", params)
    names = ["seq/a.jpg", "q/c.jpg", "seq/b.jpg"]
    features = extract_features("precomputed", params, ["unused"] * 3, names)
    for name, (k, d) in {**mapping, **query}.items():
        f = features[name]
        assert f.keypoints.dtype == np.float32 and f.keypoints.shape == (len(k), 2)
        # kapture keypoints are already in the COLMAP convention: no shift.
        assert np.allclose(f.keypoints, k[:, :2].astype(np.float32))
        expected = d / np.linalg.norm(d, axis=1, keepdims=True)
        assert np.allclose(f.descriptors, expected, atol=1e-6)
    with pytest.raises(FileNotFoundError) as error:
        extract_features("precomputed", params, ["unused"], ["seq/missing.jpg"])
    assert "seq/missing.jpg" in str(error.value)
    assert str(tmp_path / "mapping") in str(error.value)


def test_precomputed_errors(tmp_path):
    rng = np.random.default_rng(1)
    write_kapture_features(tmp_path / "mapping", "r2d2",
                           {"a.jpg": (rng.uniform(0, 9, (5, 3)), rng.uniform(0, 1, (4, 8)))},
                           d_dtype="float32")
    params = {"kapture_roots": [str(tmp_path / "mapping")], "keypoints_type": "r2d2"}
    with pytest.raises(ValueError, match="4 descriptors.*5 keypoints"):
        extract_features("precomputed", params, ["x"], ["a.jpg"])
    with pytest.raises(FileNotFoundError, match="no precomputed keypoints of type 'sift'"):
        check_weights("precomputed", {**params, "keypoints_type": "sift"})
    with pytest.raises(FileNotFoundError, match="kapture folder not found"):
        check_weights("precomputed", {**params, "kapture_roots": [str(tmp_path / "nope")]})
    (tmp_path / "mapping" / "reconstruction" / "keypoints" / "r2d2" / "a.jpg.kpt").write_bytes(
        b"\0" * 10)
    with pytest.raises(ValueError, match="a.jpg.kpt: 10 bytes"):
        extract_features("precomputed", params, ["x"], ["a.jpg"])
