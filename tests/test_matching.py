"""Descriptor matching (mutual NN, ratio test, batched pairs) and two-view verification."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from locbench.formats.features_io import LocalFeatures
from locbench.geometry.rigid import look_at
from locbench.matching import mutual_nn as matching
from locbench.matching.mutual_nn import (assign_pairs, canonical_unique_pairs, match_descriptors,
                                         match_pairs, row_chunks, stack_partners)
from locbench.matching.mutual_nn import MIN_CHUNK_ROWS
from locbench.matching.verification import (fundamental_from_poses, sampson_error, verify_ransac,
                                            verify_with_poses)


def unit(*rows):
    a = np.array(rows, dtype=np.float32)
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def brute_force(d0, d1, ratio=None, mutual=True):
    """Float64 reference: argmax in both directions, Lowe's test on sorted L2 distances."""
    d0 = d0 / np.linalg.norm(d0, axis=1, keepdims=True)
    d1 = d1 / np.linalg.norm(d1, axis=1, keepdims=True)
    sim = d0.astype(np.float64) @ d1.T.astype(np.float64)
    dist = np.sqrt(np.maximum(2 - 2 * sim, 0))
    best1, best0 = sim.argmax(1), sim.argmax(0)
    out = []
    for i, j in enumerate(best1):
        if mutual and best0[j] != i:
            continue
        if ratio is not None:
            row = np.sort(dist[i])
            if len(row) > 1 and not row[0] < ratio * row[1]:
                continue
            col = np.sort(dist[:, j])
            if mutual and len(col) > 1 and not col[0] < ratio * col[1]:
                continue
        out.append((i, j))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


# -- match_descriptors -----------------------------------------------------------------------

def test_mutual_nearest_neighbours_on_hand_made_descriptors():
    d0 = unit([1, 0, 0], [0, 1, 0], [0, 0, 1], [0.9, 0.1, 0])
    d1 = unit([1, 0.05, 0], [0, 0.2, 1], [0.7, 0.7, 0])
    # 0 <-> 0 (mutual); 2 <-> 1 (mutual); 1 -> 2 but 2's nearest in d0 is 3, whose nearest
    # is 0 (taken by row 0, which is closer): rows 1 and 3 have no mutual match.
    matches, scores = match_descriptors(d0, d1)
    assert matches.tolist() == [[0, 0], [2, 1]]
    assert matches.dtype == np.int64 and scores.dtype == np.float32
    assert np.allclose(scores, [(d0[0] * d1[0]).sum(), (d0[2] * d1[1]).sum()], atol=1e-6)
    one_way, _ = match_descriptors(d0, d1, mutual=False)
    assert one_way.tolist() == [[0, 0], [1, 2], [2, 1], [3, 0]]
    # Raw (unnormalised) descriptors and torch tensors give the same result.
    same, _ = match_descriptors(torch.from_numpy(d0 * 7), d1 * 0.1)
    assert np.array_equal(same, matches)


def test_ratio_test_is_on_l2_distances():
    # Row 0 has its best at distance 0.5 and its second best at 0.7 (ratio 0.714) from
    # d1[0] and d1[1]: unit vectors at angles with 2 - 2 cos(angle) = d^2.
    angle = lambda d: np.arccos(1 - d * d / 2)  # noqa: E731
    a1, a2 = angle(0.5), angle(0.7)
    d0 = unit([1, 0, 0])
    d1 = unit([np.cos(a1), np.sin(a1), 0], [np.cos(a2), 0, np.sin(a2)])
    assert match_descriptors(d0, d1, ratio=0.75)[0].tolist() == [[0, 0]]
    assert match_descriptors(d0, d1, ratio=0.70)[0].tolist() == []
    assert match_descriptors(d0, d1, ratio=0.75, min_similarity=0.9)[0].tolist() == []
    # The other direction has a single candidate per column: no second neighbour, it passes.
    assert match_descriptors(d1, d0, ratio=0.75)[0].tolist() == [[0, 0]]
    with pytest.raises(ValueError, match="ratio"):
        match_descriptors(d0, d1, ratio=1.5)


def test_ties_fail_the_ratio_test_and_give_one_match_per_keypoint():
    d0 = unit([1, 0], [0, 1])
    d1 = unit([1, 0], [1, 0], [0, 1])  # columns 0 and 1 are duplicates
    plain, _ = match_descriptors(d0, d1)
    assert plain.tolist() == [[0, 0], [1, 2]]
    assert match_descriptors(d0, d1, ratio=0.9)[0].tolist() == [[1, 2]]
    # A column whose best row is duplicated: the tie must fail the ratio test from d1's side.
    d0 = unit([1, 0], [1, 0], [0, 1])
    d1 = unit([1, 0.01], [0, 1])
    assert match_descriptors(d0, d1)[0].tolist() == [[0, 0], [2, 1]]
    assert match_descriptors(d0, d1, ratio=0.9)[0].tolist() == [[2, 1]]


@pytest.mark.parametrize("ratio", [None, 0.8, 0.95])
def test_match_descriptors_equals_brute_force(ratio):
    rng = np.random.default_rng(3)
    base = rng.standard_normal((400, 32))
    d0 = (base[:300] + 0.7 * rng.standard_normal((300, 32))).astype(np.float32)
    d1 = (base[100:] + 0.7 * rng.standard_normal((300, 32))).astype(np.float32)
    matches, _ = match_descriptors(d0, d1, ratio=ratio)
    assert len(matches) > 50
    assert np.array_equal(matches, brute_force(d0, d1, ratio))
    one_way, _ = match_descriptors(d0, d1, ratio=ratio, mutual=False)
    assert np.array_equal(one_way, brute_force(d0, d1, ratio, mutual=False))


@pytest.mark.parametrize("ratio", [None, 0.9])
def test_row_chunks_give_the_same_matches(monkeypatch, ratio):
    """Blocks larger than the memory cap are computed in row chunks whose column statistics
    are merged."""
    rng = np.random.default_rng(4)
    base = rng.standard_normal((300, 24))
    d0 = (base[:250] + 0.7 * rng.standard_normal((250, 24))).astype(np.float32)
    d1 = (base[50:] + 0.7 * rng.standard_normal((250, 24))).astype(np.float32)
    # Binary rows with four ones: unit rows of 0 and 0.5, exact products, many exact ties.
    b0 = np.zeros((120, 16), np.float32)
    b1 = np.zeros((90, 16), np.float32)
    for row in list(b0) + list(b1):
        row[rng.choice(16, 4, replace=False)] = 1
    whole = [match_descriptors(d0, d1, ratio=ratio), match_descriptors(b0, b1, ratio=ratio)]
    monkeypatch.setattr(matching, "BLOCK_ENTRIES", 7 * 250)  # 7 rows per chunk
    monkeypatch.setattr(matching, "MIN_CHUNK_ROWS", 1)
    chunked = [match_descriptors(d0, d1, ratio=ratio), match_descriptors(b0, b1, ratio=ratio)]
    for (m, s), (mc, sc) in zip(whole, chunked):
        assert np.array_equal(m, mc) and np.allclose(s, sc, atol=1e-6)
    assert np.array_equal(chunked[0][0], brute_force(d0, d1, ratio))
    if ratio is not None:  # every tie fails the ratio test, so the result is tie-free
        assert np.array_equal(chunked[1][0], brute_force(b0, b1, ratio))
    features = {"a": LocalFeatures(np.zeros((250, 2), np.float32), d0, np.ones(250, np.float32)),
                "b": LocalFeatures(np.zeros((250, 2), np.float32), d1, np.ones(250, np.float32))}
    assert np.array_equal(match_pairs(features, [("b", "a")], ratio=ratio).get("a", "b"),
                          whole[0][0])


def test_row_chunks_cover_the_rows_in_equal_parts_within_the_budget(monkeypatch):
    monkeypatch.setattr(matching, "BLOCK_ENTRIES", 1000)
    monkeypatch.setattr(matching, "MIN_CHUNK_ROWS", 8)
    assert row_chunks(5, 100) == [(0, 5)]  # within the budget: one block
    assert row_chunks(0, 100) == [(0, 0)]
    chunks = row_chunks(95, 100)  # 10 rows per chunk at most: 10 chunks of 9 or 10 rows
    assert chunks[0][0] == 0 and chunks[-1][1] == 95 and len(chunks) == 10
    assert all(a[1] == b[0] for a, b in zip(chunks, chunks[1:]))
    assert {stop - start for start, stop in chunks} == {9, 10}
    # A block too wide for the budget takes chunks of up to MIN_CHUNK_ROWS rows, none
    # shorter than half that: 20 rows in chunks of 6, 7 and 7.
    wide = row_chunks(20, 500)
    assert [stop - start for start, stop in wide] == [6, 7, 7]


def test_partners_are_stacked_within_the_batch_size_and_the_budget(monkeypatch):
    monkeypatch.setattr(matching, "BLOCK_ENTRIES", 1000)
    assert list(stack_partners(10, [30, 30, 30, 30], batch_size=64)) == [3, 1]
    assert list(stack_partners(10, [30, 30, 30, 30], batch_size=2)) == [2, 2]
    assert list(stack_partners(10, [200, 30, 150], batch_size=64)) == [1, 1, 1]  # each alone
    assert list(stack_partners(0, [500, 400], batch_size=64)) == [2]  # no rows: one block
    assert list(stack_partners(10, [], batch_size=4)) == []
    # The sizes are read one past the batch they close, no further, whether the budget or
    # the batch size closes it: partners are loaded as they are needed.
    for values, batch_size, batches in (([40, 40, 30, 40, 40, 40], 64, [2, 2, 2]),  # budget
                                        ([20, 20, 20, 20, 20], 3, [3, 2])):  # batch size
        read = []

        def sizes():
            for n in values:
                read.append(n)
                yield n
        counts = stack_partners(10, sizes(), batch_size=batch_size)
        assert next(counts) == batches[0] and len(read) == batches[0] + 1
        assert [batches[0], *counts] == batches and len(read) == len(values)


def test_row_chunks_of_a_large_pair_give_the_whole_blocks_matches_bit_for_bit(monkeypatch):
    """With the default chunk sizes, a pair over the block budget is matched in two row
    chunks of 750 rows whose products round as the whole block's: the same matches and the
    same scores, bit for bit (on MKL's AVX-512 and AVX2 paths both)."""
    rng = np.random.default_rng(6)
    base = rng.standard_normal((2000, 128))
    d0 = (base[:1500] + 0.6 * rng.standard_normal((1500, 128))).astype(np.float32)
    d1 = (base[700:1900] + 0.6 * rng.standard_normal((1200, 128))).astype(np.float32)
    assert len(row_chunks(len(d0), len(d1))) == 2
    chunked = match_descriptors(d0, d1, ratio=0.9)
    monkeypatch.setattr(matching, "BLOCK_ENTRIES", 1 << 26)
    assert row_chunks(len(d0), len(d1)) == [(0, 1500)]
    whole = match_descriptors(d0, d1, ratio=0.9)
    assert len(whole[0]) > 100
    assert np.array_equal(chunked[0], whole[0]) and np.array_equal(chunked[1], whole[1])


def test_a_pair_wider_than_the_budget_is_matched_in_short_row_chunks(monkeypatch):
    """A partner of 20,000 keypoints leaves room for fewer than MIN_CHUNK_ROWS rows per
    block: the rows go in chunks of MIN_CHUNK_ROWS / 2 to MIN_CHUNK_ROWS rows, and give the
    same matches as one block (scores within float32 rounding: on MKL's AVX2 path, chunks
    this short may round differently)."""
    rng = np.random.default_rng(7)
    base = rng.standard_normal((20000, 64))
    d0 = (base[:300] + 0.5 * rng.standard_normal((300, 64))).astype(np.float32)
    d1 = (base + 0.5 * rng.standard_normal((20000, 64))).astype(np.float32)
    chunks = row_chunks(len(d0), len(d1))
    assert len(chunks) == 5
    assert all(MIN_CHUNK_ROWS // 2 <= stop - start <= MIN_CHUNK_ROWS for start, stop in chunks)
    for ratio in (None, 0.9):
        chunked = match_descriptors(d0, d1, ratio=ratio)
        with monkeypatch.context() as patch:
            patch.setattr(matching, "BLOCK_ENTRIES", 1 << 26)
            whole = match_descriptors(d0, d1, ratio=ratio)
        assert len(whole[0]) > 50
        assert np.array_equal(chunked[0], whole[0])
        assert np.allclose(chunked[1], whole[1], rtol=0, atol=1e-6)
    assert np.array_equal(chunked[0], brute_force(d0, d1, 0.9))


def test_empty_descriptor_sets():
    d = unit([1, 0, 0])
    for a, b in ((np.zeros((0, 3), np.float32), d), (d, np.zeros((0, 3), np.float32))):
        matches, scores = match_descriptors(a, b, ratio=0.8)
        assert matches.shape == (0, 2) and scores.shape == (0,)


# -- match_pairs -----------------------------------------------------------------------------

def random_features(rng, sizes, dim=16):
    base = rng.standard_normal((max(sizes), dim))
    return {f"img{k:02d}": LocalFeatures(
        rng.uniform(0, 100, (n, 2)).astype(np.float32),
        (base[:n] + 0.8 * rng.standard_normal((n, dim))).astype(np.float32),
        np.ones(n, np.float32)) for k, n in enumerate(sizes)}


class CountingFeatures(dict):
    """A features mapping that counts how often each image's features are read."""

    def __init__(self, *args):
        super().__init__(*args)
        self.reads = {}

    def __getitem__(self, name):
        self.reads[name] = self.reads.get(name, 0) + 1
        return super().__getitem__(name)


@pytest.mark.parametrize("ratio", [None, 0.9])
@pytest.mark.parametrize("batch_size", [1, 3, 64])
def test_match_pairs_equals_match_descriptors_per_pair(ratio, batch_size):
    rng = np.random.default_rng(5)
    features = CountingFeatures(random_features(rng, [120, 80, 0, 150, 60, 90, 1, 200]))
    names = sorted(features)
    pairs = [(names[i], names[j]) for i, j in
             [(0, 1), (1, 0), (3, 1), (2, 4), (0, 4), (4, 3), (1, 4), (5, 0), (5, 3), (7, 0),
              (6, 7), (7, 5), (3, 0), (0, 1)]]
    result = match_pairs(features, pairs, ratio=ratio, batch_size=batch_size)
    reads = dict(features.reads)
    expected_pairs = canonical_unique_pairs(pairs)
    # Each canonical pair once, in first-seen order, name0 < name1.
    assert list(zip(result.names0, result.names1)) == expected_pairs
    assert len(set(expected_pairs)) == len(expected_pairs) == 12
    assert all(a < b for a, b in expected_pairs)
    for a, b in expected_pairs:
        m = result.get(a, b)
        ref, ref_scores = match_descriptors(features[a].descriptors, features[b].descriptors,
                                            ratio=ratio)
        assert np.array_equal(m, ref), (a, b)
        assert np.allclose(result.get_scores(a, b), ref_scores, atol=1e-6)
        if len(m):
            assert np.all(np.diff(m[:, 0]) > 0)  # ordered by name0's keypoint
    # Grouping by image (and the cache): every image's descriptors are read once.
    assert reads == {n: 1 for p in expected_pairs for n in p}


def test_pair_assignment_covers_every_pair_once():
    pairs = canonical_unique_pairs([("a", "b"), ("a", "c"), ("a", "d"), ("e", "a"), ("b", "c"),
                                    ("c", "d"), ("f", "g")])
    owned = assign_pairs(pairs)
    assigned = sorted(p for partners in owned.values() for p, _ in partners)
    assert assigned == list(range(len(pairs)))
    assert len(owned["a"]) == 4  # the image with most pairs owns all of them
    for owner, partners in owned.items():
        for p, partner in partners:
            assert set(pairs[p]) == {owner, partner}
    with pytest.raises(ValueError, match="itself"):
        canonical_unique_pairs([("a", "a")])


def test_match_pairs_rejects_bad_input():
    features = random_features(np.random.default_rng(0), [10, 10])
    with pytest.raises(ValueError, match="batch_size"):
        match_pairs(features, [("img00", "img01")], batch_size=0)
    with pytest.raises(KeyError):
        match_pairs(features, [("img00", "img99")])
    progress = []
    match_pairs(features, [("img01", "img00")], progress=lambda d, t: progress.append((d, t)))
    assert progress == [(1, 1)]


def test_match_pairs_restores_torch_threads():
    before = torch.get_num_threads()
    match_pairs(random_features(np.random.default_rng(0), [5, 6]), [("img00", "img01")],
                threads=2)
    assert torch.get_num_threads() == before


# -- verification ----------------------------------------------------------------------------

def two_cameras(rng, n=200):
    """Two cameras looking at random points; world-to-camera poses and projections."""
    K0 = np.array([[600.0, 0, 320.5], [0, 610.0, 240.5], [0, 0, 1]])
    K1 = np.array([[500.0, 0, 300.0], [0, 500.0, 250.0], [0, 0, 1]])
    centres = [np.array([0.0, 0, 0]), np.array([1.0, 0.2, 0.1])]
    target = np.array([0.3, 0.0, 8.0])
    poses = []
    for c in centres:
        R = look_at(c, target, up=(0, -1, 0))
        poses.append((R, -R @ c))
    points = target + rng.uniform(-2, 2, (n, 3))
    kps = []
    for K, (R, t) in zip((K0, K1), poses):
        x = (points @ R.T + t) @ K.T
        kps.append(x[:, :2] / x[:, 2:])
    return K0, K1, poses, kps


def test_fundamental_and_sampson_error():
    rng = np.random.default_rng(0)
    K0, K1, ((R0, t0), (R1, t1)), (kp0, kp1) = two_cameras(rng)
    F = fundamental_from_poses(K0, R0, t0, K1, R1, t1)
    assert np.abs(sampson_error(kp0, kp1, F)).max() < 1e-6
    # Move one point along the normal of its epipolar line in image 1 by 3 px: the Sampson
    # error is the first-order distance to the variety, at most 3 px and well above 0.
    line = F @ np.append(kp0[0], 1)
    normal = line[:2] / np.linalg.norm(line[:2])
    moved = kp1.copy()
    moved[0] += 3 * normal
    error = sampson_error(kp0, moved, F)
    assert 1.0 < error[0] <= 3.0 + 1e-6 and error[1:].max() < 1e-6
    # Image 1's epipolar distance of the moved point is exactly 3 px.
    assert abs(np.append(moved[0], 1) @ line) / np.linalg.norm(line[:2]) == pytest.approx(3.0)
    # F of the swapped pair is F transposed.
    assert np.allclose(fundamental_from_poses(K1, R1, t1, K0, R0, t0), F.T, atol=1e-9)


def test_verify_with_poses_on_synthetic_matches():
    rng = np.random.default_rng(1)
    K0, K1, ((R0, t0), (R1, t1)), (kp0, kp1) = two_cameras(rng)
    noisy = kp1 + rng.normal(0, 0.3, kp1.shape)
    matches = np.stack([np.arange(200), np.arange(200)], axis=1)
    wrong = rng.permutation(200)[:40]
    matches[wrong, 1] = (matches[wrong, 1] + 17) % 200  # 40 outliers
    mask = verify_with_poses(kp0, noisy, matches, K0, R0, t0, K1, R1, t1, max_error_px=2.0)
    truth = matches[:, 0] == matches[:, 1]
    assert mask.dtype == bool and mask.shape == (200,)
    assert mask[truth].mean() > 0.99
    # A wrong match may fall near its epipolar line by chance, rarely.
    assert mask[~truth].mean() < 0.15
    assert verify_with_poses(kp0, kp1, np.zeros((0, 2), int), K0, R0, t0, K1, R1, t1,
                             max_error_px=2.0).shape == (0,)
    with pytest.raises(ValueError, match="out of range"):
        verify_with_poses(kp0, kp1, [[0, 500]], K0, R0, t0, K1, R1, t1, max_error_px=2.0)
    # The same centre (pure rotation): no epipolar geometry, nothing verified.
    same_centre_t1 = -R1 @ (-R0.T @ t0)
    assert not verify_with_poses(kp0, kp1, matches, K0, R0, t0, K1, R1, same_centre_t1,
                                 max_error_px=2.0).any()


def test_verify_ransac_is_deterministic_and_finds_the_inliers():
    rng = np.random.default_rng(2)
    K0, K1, _, (kp0, kp1) = two_cameras(rng, n=300)
    kp1 = kp1 + rng.normal(0, 0.3, kp1.shape)
    matches = np.stack([np.arange(300), np.arange(300)], axis=1)
    wrong = rng.permutation(300)[:90]
    matches[wrong, 1] = (matches[wrong, 1] + 31) % 300  # 30 % outliers
    truth = matches[:, 0] == matches[:, 1]
    mask = verify_ransac(kp0, kp1, matches, K0, K1, threshold_px=2.0, min_inliers=15)
    assert mask[truth].mean() > 0.97 and mask[~truth].mean() < 0.1
    assert np.array_equal(mask, verify_ransac(kp0, kp1, matches, K0, K1, threshold_px=2.0,
                                              min_inliers=15))
    # Too few matches (or inliers): nothing is verified.
    assert not verify_ransac(kp0, kp1, matches[:10], K0, K1, 2.0, min_inliers=15).any()
    with pytest.raises(ValueError, match="min_inliers"):
        verify_ransac(kp0, kp1, matches, K0, K1, 2.0, min_inliers=3)


def test_query_pairs_verified_by_ransac_keep_true_matches_and_drop_shuffled_ones(strecha):
    """Two-view RANSAC of the pairs with a query (their relative pose unknown to localization):
    SIFT matches of a Strecha query with its neighbour keep most of their inliers under the
    true epipolar geometry; the same pair with shuffled matches keeps none; database pairs are
    left alone."""
    from locbench.formats.features_io import build_pair_matches
    from locbench.local_features import extract_features
    from locbench.matching.verification import verify_query_pairs_by_ransac

    query = strecha.queries[0]
    scene = query.name.split("/")[0]
    db = [im for im in strecha.mapping if im.name.startswith(scene)][:2]
    images = [query] + db
    features = extract_features("sift", {"max_keypoints": 2048}, [im.path for im in images],
                                [im.name for im in images])
    pairs, per_pair = [], []
    for a, b in [(query.name, db[0].name), (db[0].name, db[1].name)]:
        m, _ = match_descriptors(features[a].descriptors, features[b].descriptors, ratio=0.9)
        pairs.append((a, b) if a < b else (b, a))
        per_pair.append(m if a < b else m[:, ::-1])
    shuffled = per_pair[0].copy()
    shuffled[:, 1] = np.random.default_rng(0).permutation(shuffled[:, 1])
    for matches_of_query, expect_kept in ((per_pair[0], True), (shuffled, False)):
        matches = build_pair_matches(pairs, [matches_of_query, per_pair[1]],
                                     [np.ones(len(m)) for m in (matches_of_query, per_pair[1])])
        inlier = np.ones(len(matches.matches), bool)
        assert verify_query_pairs_by_ransac(strecha, features, matches, inlier, 4.0, 15) == 1
        rows = slice(matches.offsets[0], matches.offsets[1])
        database = slice(matches.offsets[1], matches.offsets[2])
        assert inlier[database].all()  # a database pair is verified by its known poses instead
        if expect_kept:
            q, d = (0, 1) if pairs[0][0] == query.name else (1, 0)
            kept = matches.matches[rows][inlier[rows]]
            cam_q, cam_d = strecha.camera_of(query), strecha.camera_of(db[0])
            error = sampson_error(features[query.name].keypoints[kept[:, q]],
                                  features[db[0].name].keypoints[kept[:, d]],
                                  fundamental_from_poses(cam_q.calibration_matrix(),
                                                         query.rotation, query.tvec,
                                                         cam_d.calibration_matrix(),
                                                         db[0].rotation, db[0].tvec))
            assert inlier[rows].mean() > 0.7 and np.median(error) < 1.0
        else:
            assert not inlier[rows].any()
