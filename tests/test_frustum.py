"""Frustum overlap (largest sphere in the intersection of two frusta) and pair selection."""
import itertools

import numpy as np
import pytest

from locbench.geometry.frustum import (chebyshev_radii, frustum_corners, frustum_halfspaces,
                                       frustum_overlap_radius, select_pairs_by_frustum)
from locbench.geometry.rigid import look_at

FAR = 50.0  # metres: the paper's far plane

W, H = 800, 600
K = np.array([[500.0, 0, W / 2], [0, 500.0, H / 2], [0, 0, 1]])


def camera(center, target, K=K):
    R = look_at(np.asarray(center, float), np.asarray(target, float))
    return K, R, -R @ np.asarray(center, float), (W, H)


def yawed(angle_deg, center=(0.0, 0.0, 0.0)):
    """Camera at ``center`` looking horizontally, rotated by ``angle_deg`` about world z."""
    a = np.radians(angle_deg)
    return camera(center, np.asarray(center) + [np.cos(a), np.sin(a), 0.0])


def test_identical_frusta_give_the_inscribed_sphere_of_one():
    # Symmetric frustum: a sphere on the axis at depth c touches the two planes of the narrower
    # half-angle b when r = c sin b, and the far plane when r = far - c, hence
    # r = far sin b / (1 + sin b) (the near plane and the wider planes do not bind).
    far = 50.0
    b = np.arctan((H / 2) / K[1, 1])
    expected = far * np.sin(b) / (1 + np.sin(b))
    cam = yawed(0.0)
    assert frustum_overlap_radius(*cam, *cam, far=far) == pytest.approx(expected, rel=1e-7)
    # Pose and position do not matter, only the frustum's shape.
    cam = camera([10.0, -3.0, 2.0], [0.0, 40.0, 7.0])
    assert frustum_overlap_radius(*cam, *cam, far=far) == pytest.approx(expected, rel=1e-7)
    # Ten times the far plane: ten times the radius.
    assert frustum_overlap_radius(*cam, *cam, far=10 * far) == pytest.approx(10 * expected,
                                                                              rel=1e-7)


def test_halfspaces_agree_with_projection():
    rng = np.random.default_rng(0)
    K_, R, t, size = camera([1.0, 2.0, 3.0], [20.0, -5.0, 4.0])
    A, b = frustum_halfspaces(K_, R, t, size, near=0.5, far=30.0)
    X = rng.uniform(-40, 40, (20000, 3)) + [1.0, 2.0, 3.0]
    inside = np.all(X @ A.T <= b, axis=1)
    cam = X @ R.T + t
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K_[0, 0] * cam[:, 0] / cam[:, 2] + K_[0, 2]
        v = K_[1, 1] * cam[:, 1] / cam[:, 2] + K_[1, 2]
    expected = ((cam[:, 2] >= 0.5) & (cam[:, 2] <= 30.0) & (u >= 0) & (u <= W) & (v >= 0)
                & (v <= H))
    assert inside.sum() > 100
    np.testing.assert_array_equal(inside, expected)
    # Corners are on the boundary.
    corners = frustum_corners(K_, R, t, size, near=0.5, far=30.0)
    assert np.all(corners @ A.T - b <= 1e-9)


def test_radius_matches_a_sampled_lower_bound():
    """The LP optimum dominates the depth of any point inside the intersection, and random
    search gets close to it: the LP solves the right problem."""
    rng = np.random.default_rng(1)
    cam0, cam1 = yawed(0.0), yawed(25.0, center=(2.0, -4.0, 0.5))
    (A0, b0), (A1, b1) = frustum_halfspaces(*cam0, far=FAR), frustum_halfspaces(*cam1, far=FAR)
    A, b = np.vstack([A0, A1]), np.concatenate([b0, b1])
    depth = lambda X: np.min((b - X @ A.T) / np.linalg.norm(A, axis=1), axis=1)
    r = frustum_overlap_radius(*cam0, *cam1, far=FAR)
    X = rng.uniform([0, -30, -30], [50, 30, 30], (200000, 3))
    best = X[np.argmax(depth(X))]
    for scale in (3.0, 1.0, 0.3, 0.1):  # local refinement of the best sample
        Y = best + rng.normal(scale=scale, size=(20000, 3))
        best = Y[np.argmax(depth(Y))] if depth(Y).max() > depth(best[None])[0] else best
    assert 0 < depth(best[None])[0] <= r + 1e-9
    assert depth(best[None])[0] > 0.99 * r


def test_frusta_looking_away_do_not_overlap():
    behind = yawed(180.0, center=(-1.0, 0.0, 0.0))
    assert frustum_overlap_radius(*yawed(0.0), *behind, far=FAR) == 0.0
    # Back to back, same centre.
    assert frustum_overlap_radius(*yawed(0.0), *yawed(180.0), far=FAR) == 0.0
    # Parallel, but 200 m apart sideways: beyond the far plane's reach.
    aside = yawed(0.0, center=(0.0, 200.0, 0.0))
    assert frustum_overlap_radius(*yawed(0.0), *aside, far=FAR) == 0.0


def test_radius_decreases_monotonically_as_a_camera_turns_away():
    angles = np.arange(0, 181, 5)
    radii = np.array([frustum_overlap_radius(*yawed(0.0), *yawed(a, center=(0.0, 1.0, 0.0)),
                                             far=FAR)
                      for a in angles])
    assert radii[0] > 10
    assert np.all(np.diff(radii) <= 1e-9), radii
    assert radii[-1] == 0.0
    # Beyond the sum of the horizontal half-angles (2 x 38.7 deg) the frusta no longer meet in
    # front; the radius must have collapsed well before the cameras face opposite ways.
    assert np.all(radii[angles >= 90] < 0.5)


def test_batched_radii_equal_one_by_one():
    rng = np.random.default_rng(2)
    blocks, singles = [], []
    for _ in range(40):
        cam0 = yawed(rng.uniform(0, 360), center=rng.uniform(-30, 30, 3) * [1, 1, 0.1])
        cam1 = yawed(rng.uniform(0, 360), center=rng.uniform(-30, 30, 3) * [1, 1, 0.1])
        A0, b0 = frustum_halfspaces(*cam0, far=FAR)
        A1, b1 = frustum_halfspaces(*cam1, far=FAR)
        blocks.append((np.vstack([A0, A1]), np.concatenate([b0, b1])))
        singles.append(frustum_overlap_radius(*cam0, *cam1, far=FAR))
    batched = chebyshev_radii(blocks)
    assert (batched == 0).sum() > 5 and (batched > 0).sum() > 5  # both kinds are exercised
    np.testing.assert_allclose(batched, singles, atol=1e-7)


def _scene(n, seed=0, spread=300.0):
    rng = np.random.default_rng(seed)
    images = []
    for i in range(n):
        c = np.r_[rng.uniform(0, spread, 2), 1.5]
        images.append((f"img{i:04d}", *yawed(rng.uniform(0, 360), center=c)))
    return images


def test_select_pairs_equals_brute_force():
    images = _scene(40, spread=120.0)
    selected = select_pairs_by_frustum(images, far=FAR)
    brute = []
    for (n0, *c0), (n1, *c1) in itertools.combinations(images, 2):
        r = frustum_overlap_radius(*c0, *c1, far=FAR)
        if r > 0:
            brute.append((min(n0, n1), max(n0, n1), r))
    brute.sort()
    assert 30 < len(brute) < 780 / 2  # a mix of overlapping and separate pairs
    assert [p[:2] for p in selected] == [p[:2] for p in brute]
    np.testing.assert_allclose([p[2] for p in selected], [p[2] for p in brute], atol=1e-7)
    assert all(a < b for a, b, _ in selected)
    assert selected == select_pairs_by_frustum(images, far=FAR)  # deterministic
    reordered = select_pairs_by_frustum(list(reversed(images)), far=FAR)
    assert [p[:2] for p in reordered] == [p[:2] for p in selected]
    np.testing.assert_allclose([p[2] for p in reordered], [p[2] for p in selected], atol=1e-9)

    kept = select_pairs_by_frustum(images, min_radius=10.0, far=FAR)
    assert kept == [p for p in selected if p[2] >= 10.0]

    top = select_pairs_by_frustum(images, top_n_per_image=3, far=FAR)
    for name, *_ in images:
        mine = sorted((p for p in selected if name in p[:2]), key=lambda p: -p[2])[:3]
        assert all(p in top for p in mine)
    assert all(p in selected for p in top)


@pytest.mark.slow
def test_select_pairs_scales_to_thousands():
    import time
    images = _scene(2000, seed=3, spread=1500.0)
    start = time.perf_counter()
    pairs = select_pairs_by_frustum(images, min_radius=10.0, far=FAR)
    elapsed = time.perf_counter() - start
    print(f"select_pairs_by_frustum: 2000 images -> {len(pairs)} pairs >= 10 m in {elapsed:.2f} s")
    assert len(pairs) > 500
    assert elapsed < 30.0  # ~3 s here; linprog one pair at a time took ~10x longer


def test_strecha_pairs_stay_within_scenes(strecha):
    images = [(im.name, strecha.camera_of(im).calibration_matrix(), im.rotation, im.tvec,
               (strecha.camera_of(im).width, strecha.camera_of(im).height))
              for im in strecha.mapping]
    pairs = select_pairs_by_frustum(images, far=FAR)
    scene = lambda name: name.split("/")[0]
    assert all(scene(a) == scene(b) for a, b, _ in pairs)  # scenes are 1000 m apart
    sizes = {}
    for im in strecha.mapping:
        sizes[scene(im.name)] = sizes.get(scene(im.name), 0) + 1
    # The three scenes are small against a 50 m far plane: every pair inside a scene overlaps.
    assert len(pairs) == sum(n * (n - 1) // 2 for n in sizes.values())


def test_bad_input_is_reported():
    cam = yawed(0.0)
    with pytest.raises(ValueError, match="not unique"):
        select_pairs_by_frustum([("a", *cam), ("a", *cam)], far=FAR)
    with pytest.raises(ValueError, match="image 'b'.*rotation"):
        select_pairs_by_frustum([("a", *cam), ("b", K, 2 * np.eye(3), np.zeros(3), (W, H))],
                                far=FAR)
    with pytest.raises(ValueError, match="near < far"):
        frustum_halfspaces(*cam, near=10.0, far=5.0)
    with pytest.raises(ValueError, match="top_n_per_image"):
        select_pairs_by_frustum([("a", *cam)], top_n_per_image=0, far=FAR)
