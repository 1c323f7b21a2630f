"""Retrieval ranking, relevance and P@k / R@k, on hand-made cases and the Strecha poses."""
import os
from pathlib import Path

import numpy as np
import pytest

from locbench.retrieval.relevance import (covisibility_relevance, dataset_pose_relevance,
                                          pose_relevance, read_relevance, write_relevance)
from locbench.retrieval.ranking import (RetrievalError, oracle_scores, random_scores, rank_database,
                                        rank_scores, read_retrieval, task1_oracle_scores,
                                        top_k_rows, write_pairs_txt, write_retrieval)
from locbench.retrieval.precision_recall import per_query_retrieval, precision_recall_at_k

STRECHA = Path("/work/shared/data/strecha")


def need_data(path: Path):
    if not path.exists():
        message = f"test data {path} is missing"
        pytest.fail(message) if os.environ.get("CI") else pytest.skip(message)


@pytest.fixture(scope="module")
def strecha():
    need_data(STRECHA)
    from locbench.formats.kapture import read_kapture_dataset

    return read_kapture_dataset("strecha", STRECHA)


# -- ranking --------------------------------------------------------------------------------

def test_rank_by_hand_with_ties_broken_by_index():
    db = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.6, 0.8], [1.0, 0.0]])
    query = np.array([[1.0, 0.0], [0.0, 1.0]])
    idx, scores = rank_database(query, db, top_k=4)
    # Query 0: three exact ties (rows 0, 2, 4) at 1.0, then 0.6 (row 3).
    assert idx[0].tolist() == [0, 2, 4, 3]
    assert scores[0].tolist() == pytest.approx([1.0, 1.0, 1.0, 0.6])
    # Query 1: row 1 (1.0), row 3 (0.8), then ties at 0.0 among rows 0, 2, 4 -> lowest first.
    assert idx[1].tolist() == [1, 3, 0, 2]
    assert idx.dtype == np.int32 and scores.dtype == np.float32


def test_tie_at_the_kth_place_keeps_lowest_indices():
    scores = np.array([[0.5, 0.9, 0.5, 0.5, 0.1, 0.5]])
    for k, expected in [(1, [1]), (2, [1, 0]), (3, [1, 0, 2]), (5, [1, 0, 2, 3, 5]),
                        (6, [1, 0, 2, 3, 5, 4])]:
        assert top_k_rows(scores, k)[0][0].tolist() == expected


def test_chunked_equals_unchunked_and_full_stable_sort():
    rng = np.random.default_rng(3)
    db = rng.normal(size=(257, 12)).astype(np.float32)
    db[100] = db[7]  # exact duplicates: ties
    db[200] = db[7]
    # Quantised descriptors create many ties among the rest as well.
    db = np.round(db * 2) / 2
    query = np.round(rng.normal(size=(41, 12)) * 2) / 2
    reference = None
    for chunk in (1, 5, 41, 1024):
        idx, sc = rank_database(query, db, top_k=30, chunk_size=chunk)
        if reference is None:
            reference = (idx, sc)
        assert np.array_equal(idx, reference[0]) and np.array_equal(sc, reference[1])
    full = np.argsort(-(query @ db.T.astype(np.float64)), axis=1, kind="stable")[:, :30]
    assert np.array_equal(reference[0], full)
    # The stored scores alone verify the rule: non-increasing, equal scores by increasing index.
    idx, sc = rank_database(rng.normal(size=(20, 12)), db, top_k=257, chunk_size=3)
    assert np.all(np.diff(sc, axis=1) <= 0)
    tied = np.diff(sc, axis=1) == 0
    assert tied.any() and np.all(np.diff(idx, axis=1)[tied] > 0)


def test_top_k_larger_than_database_and_bad_input():
    db = np.eye(3)
    idx, _ = rank_database(np.array([[0.0, 1.0, 0.0]]), db, top_k=10)
    assert idx.shape == (1, 3) and idx[0].tolist() == [1, 0, 2]
    with pytest.raises(RetrievalError, match="dimension"):
        rank_database(np.ones((1, 4)), db, 2)
    with pytest.raises(RetrievalError, match="non-finite"):
        rank_database(np.array([[np.nan, 0, 0]]), db, 2)
    with pytest.raises(RetrievalError, match="top_k"):
        rank_database(np.ones((1, 3)), db, 0)


def test_random_scores_seeded():
    a, b, c = random_scores(4, 9, 1), random_scores(4, 9, 1), random_scores(4, 9, 2)
    assert a.shape == (4, 9) and np.array_equal(a, b) and not np.array_equal(a, c)


def test_retrieval_file_roundtrip_and_pairs(tmp_path):
    idx = np.array([[2, 0], [1, 2]], np.int32)
    sc = np.array([[0.9, 0.5], [0.8, 0.25]], np.float32)
    path = tmp_path / "r" / "netvlad.h5"
    write_retrieval(path, ["q/a.jpg", "q/b.jpg"], ["m0", "m1", "m2"], idx, sc,
                    {"descriptor": "netvlad", "top_k": 2})
    r = read_retrieval(path)
    assert r.query_names == ["q/a.jpg", "q/b.jpg"] and r.db_names == ["m0", "m1", "m2"]
    assert np.array_equal(r.indices, idx) and np.array_equal(r.scores, sc)
    assert r.attrs["descriptor"] == "netvlad" and r.attrs["top_k"] == 2
    assert r.retrieved_names("q/b.jpg") == ["m1", "m2"]
    assert not list(tmp_path.glob("r/.*part"))
    write_pairs_txt(tmp_path / "pairs.txt", r, 1)
    lines = (tmp_path / "pairs.txt").read_text().splitlines()
    assert lines == ["# query_image, map_image, score", "q/a.jpg, m2, 0.900000",
                     "q/b.jpg, m1, 0.800000"]
    with pytest.raises(RetrievalError, match="outside"):
        write_retrieval(tmp_path / "bad.h5", ["q"], ["m"], np.array([[3]]), np.array([[1.0]]), {})


# -- relevance ------------------------------------------------------------------------------

def _dir(deg):
    """Unit optical axis at `deg` degrees from +x in the xy plane."""
    a = np.radians(deg)
    return np.array([np.cos(a), np.sin(a), 0.0])


def test_pose_relevance_edges():
    q_c, q_d = np.zeros((1, 3)), _dir(0)[None]
    db_c = np.array([[24.9, 0, 0], [25.1, 0, 0], [0, 3, 4], [0, 0, 25.0], [1, 0, 0], [1, 0, 0],
                     [1, 0, 0], [1, 0, 0]])
    db_d = np.stack([_dir(0), _dir(0), _dir(0), _dir(0), _dir(44), _dir(46), _dir(44.999),
                     _dir(180)])
    rel = pose_relevance(q_c, q_d, db_c, db_d, 25.0, 45.0)  # the paper's thresholds
    # 24.9 m in, 25.1 m out, 5 m in, exactly 25 m in ("within"); 44 deg in, 46 out,
    # 44.999 in ("less than 45"), opposite direction out.
    assert rel[0].tolist() == [True, False, True, True, True, False, True, False]
    # Angle between optical axes, not full rotation: 44 deg above the horizontal counts the same.
    up = np.array([[np.cos(np.radians(44)), 0.0, np.sin(np.radians(44))]])
    assert pose_relevance(q_c, q_d, np.zeros((1, 3)), up, 25.0, 45.0)[0, 0]
    assert pose_relevance(q_c, q_d, db_c, db_d, max_distance_m=1.0, max_angle_deg=50)[0].tolist() == \
        [False, False, False, False, True, True, True, False]


def test_strecha_pose_relevance_stays_in_scene(strecha):
    relevant, extra = dataset_pose_relevance(strecha, 25.0, 45.0)
    scene = lambda name: name.split("/")[0]  # noqa: E731
    for q, query in enumerate(strecha.queries):
        names = [strecha.mapping[i].name for i in np.nonzero(relevant[q])[0]]
        assert names and all(scene(n) == scene(query.name) for n in names)
    # Numbers from the data: relevant counts per query and the nearest centre of query 0.
    assert relevant.sum(axis=1).tolist() == [5, 6, 3, 12, 14, 16, 12, 16, 13, 5, 6]
    assert extra["distance_m"][0].min() == pytest.approx(1.36815, abs=1e-4)


def test_covisibility_iou_by_hand():
    queries = [{1, 2, 3, 4}, {10}, set()]
    db = [{3, 4, 5}, {1, 2, 3, 4}, {7, 8}, set()]
    relevant, iou = covisibility_relevance(queries, db)
    expected = np.array([[2 / 5, 1.0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]], np.float32)
    assert np.allclose(iou, expected) and iou.dtype == np.float32
    assert relevant.tolist() == [[True, True, False, False], [False] * 4, [False] * 4]
    # Lists may repeat ids (observations of one point by several keypoints): counted once.
    assert covisibility_relevance([[1, 1, 2]], [[1, 3, 3]])[1][0, 0] == pytest.approx(1 / 3)


def test_covisibility_matches_python_sets_at_scale():
    rng = np.random.default_rng(0)
    q = [set(rng.choice(5000, size=rng.integers(0, 300), replace=False).tolist()) for _ in range(40)]
    d = [set(rng.choice(5000, size=rng.integers(0, 300), replace=False).tolist()) for _ in range(60)]
    _, iou = covisibility_relevance(q, d)
    for i in range(0, 40, 7):
        for j in range(0, 60, 11):
            union = len(q[i] | d[j])
            assert iou[i, j] == pytest.approx(len(q[i] & d[j]) / union if union else 0.0, rel=1e-6)


def test_relevance_file_roundtrip(tmp_path):
    rel = np.array([[True, False, True]])
    write_relevance(tmp_path / "rel.h5", ["q"], ["a", "b", "c"], rel,
                    {"iou": np.array([[0.5, 0, 0.1]], np.float32), "max_distance_m": 25.0})
    r = read_relevance(tmp_path / "rel.h5")
    assert r.query_names == ["q"] and r.db_names == ["a", "b", "c"]
    assert r.relevant.tolist() == rel.tolist() and r.extra["max_distance_m"] == 25.0
    assert np.allclose(r.extra["iou"], [[0.5, 0, 0.1]])


# -- oracle ---------------------------------------------------------------------------------

def test_strecha_pose_oracle_ranks_nearest_first(strecha):
    scores = oracle_scores(strecha, "pose")
    idx, _ = rank_scores(scores, 5)
    centers_q = strecha.centers(strecha.queries)
    centers_d = strecha.centers(strecha.mapping)
    nearest = np.linalg.norm(centers_q[:, None] - centers_d[None], axis=2).argmin(axis=1)
    # Strecha cameras are metres apart and look alike, so the cm-per-degree term does not reorder.
    assert np.array_equal(idx[:, 0], nearest)
    relevant, _ = dataset_pose_relevance(strecha, 25.0, 45.0)
    rows = precision_recall_at_k(idx, relevant, [1, 3])
    assert rows[0]["R@k"] == 1.0 and rows[0]["P@k"] == 1.0
    # With the relevance given, every relevant image ranks first: P@k is its upper bound.
    idx_rel, _ = rank_scores(oracle_scores(strecha, "pose", relevance=relevant), 35)
    for q, n in enumerate(relevant.sum(axis=1)):
        assert relevant[q, idx_rel[q, :n]].all()


def test_covisibility_oracle_breaks_ties_by_pose(strecha):
    db_names = [im.name for im in strecha.mapping]
    q_name = strecha.queries[0].name
    # Query shares 2 points with db 5 and 1 with db 9 (IoU 2/3 and 1/3); all others IoU 0.
    observed = {q_name: {1, 2}, db_names[5]: {1, 2, 3}, db_names[9]: {2, 4}}
    scores = oracle_scores(strecha, "covisibility", observed=observed)
    order = np.argsort(-scores[0], kind="stable")
    assert order[:2].tolist() == [5, 9]
    pose_order = np.argsort(-oracle_scores(strecha, "pose")[0], kind="stable")
    assert order[2:].tolist() == [i for i in pose_order if i not in (5, 9)]
    assert scores.max() == 1.0 and scores.min() > 0


def _posed_dataset(query, database):
    """A dataset of one query and database images given as (centre, yaw in degrees), cameras
    looking along +x rotated about the vertical axis."""
    from locbench.formats.dataset import Camera, Dataset, Image
    from locbench.geometry.rigid import rotation_to_quaternion

    def image(name, role, centre, yaw):
        a = np.radians(yaw)
        # camera-to-world: optical axis (z) along (cos a, sin a, 0), y down
        z = np.array([np.cos(a), np.sin(a), 0.0])
        y = np.array([0.0, 0.0, -1.0])
        R_wc = np.stack([np.cross(y, z), y, z], axis=1)
        R = R_wc.T
        t = -R @ np.asarray(centre, float)
        return Image(name, role, f"/{name}.png", "cam", tuple(rotation_to_quaternion(R)) + tuple(t),
                     ("all",) if role == "query" else ())

    cameras = {"cam": Camera("PINHOLE", 64, 48, (50.0, 50.0, 32.0, 24.0))}
    images = [image(f"db{i}", "mapping", c, yaw) for i, (c, yaw) in enumerate(database)]
    return Dataset("posed", cameras, images + [image("q", "query", *query)], ["all"])


def test_task1_oracle_puts_poses_within_the_thresholds_first():
    # db0 is the nearest camera (1 m) but turned 40 deg away: outside (5 m, 10 deg), and the
    # nearest-first pose oracle's first. db2 (0.4 m, 1 deg) is within two of the thresholds,
    # db1 (3 m, 5 deg) and db3 (4 m, 8 deg) within the loosest; db4 is far.
    data = _posed_dataset(((0, 0, 0), 0.0), [((1, 0, 0), 40.0), ((0, 3, 0), 5.0),
                                              ((0.4, 0, 0), 1.0), ((0, -4, 0), 8.0),
                                              ((50, 0, 0), 0.0)])
    thresholds = [(0.25, 2.0), (0.5, 5.0), (5.0, 10.0)]
    order = np.argsort(-task1_oracle_scores(data, thresholds, depth=5)[0], kind="stable")
    assert order[0] == 2
    # db1 and db3 lie on either side of the query: with db2 they keep the mean within (5 m,
    # 10 deg), where db0 (turned away) would not; db4 comes last.
    assert set(order[1:3].tolist()) == {1, 3} and order[-1] == 4
    pose_order = np.argsort(-oracle_scores(data, "pose")[0], kind="stable").tolist()
    assert pose_order.index(0) < pose_order.index(1)
    with pytest.raises(ValueError, match="threshold"):
        task1_oracle_scores(data, [], depth=5)


def test_task1_oracle_surrounds_a_query_no_database_pose_is_near():
    # A street: database cameras every 2 m, the query halfway between two of them. No single
    # image is within 0.5 m, the mean of the two neighbours is the query's pose exactly.
    data = _posed_dataset(((3, 0, 0), 0.0), [((x, 0, 0), 0.0) for x in (0, 2, 4, 6, 8)])
    thresholds = [(0.25, 2.0), (0.5, 5.0), (5.0, 10.0)]
    scores = task1_oracle_scores(data, thresholds, depth=3)
    order = np.argsort(-scores[0], kind="stable")
    assert set(order[:2].tolist()) == {1, 2}
    # The EWB of its top 2 is within the tightest threshold, as no top 1 can be.
    from locbench.localization.pose_approximation import approximate_poses
    poses = np.array([im.pose for im in data.mapping], dtype=np.float64)
    (qvec, tvec, _), = approximate_poses("ewb", order[None, :2], None, None, poses, 2, alpha=8.0)
    from locbench.geometry.rigid import camera_center
    assert np.linalg.norm(camera_center(np.asarray(qvec), np.asarray(tvec)) - [3, 0, 0]) < 1e-9


def test_oracle_needs_query_poses(strecha):
    from dataclasses import replace

    from locbench.formats.dataset import Dataset

    images = [replace(im, pose=None) if im.role == "query" else im for im in strecha.images]
    no_gt = Dataset("nogt", strecha.cameras, images, strecha.subsets)
    with pytest.raises(ValueError, match="'nogt'"):
        oracle_scores(no_gt, "pose")
    with pytest.raises(ValueError, match="'nogt'"):
        task1_oracle_scores(no_gt, [(5.0, 10.0)], depth=5)


# -- P@k / R@k ------------------------------------------------------------------------------

def test_precision_recall_by_hand():
    # 4 queries, 6 database images, top-3 lists.
    relevant = np.zeros((4, 6), bool)
    relevant[0, [0, 2]] = True  # top-3 = 0, 1, 2 -> 2 hits
    relevant[1, [5]] = True  # top-3 = 3, 4, 5 -> 1 hit, at rank 3
    relevant[2, [1]] = True  # top-3 = 0, 2, 3 -> 0 hits
    # query 3: no relevant image at all -> excluded
    indices = np.array([[0, 1, 2], [3, 4, 5], [0, 2, 3], [0, 1, 2]])
    rows = precision_recall_at_k(indices, relevant, [1, 2, 3])
    assert [r["k"] for r in rows] == [1, 2, 3]
    assert rows[0]["P@k"] == pytest.approx((1 + 0 + 0) / 3)
    assert rows[0]["R@k"] == pytest.approx(1 / 3)
    assert rows[1]["P@k"] == pytest.approx((1 / 2 + 0 + 0) / 3)
    assert rows[2]["P@k"] == pytest.approx((2 / 3 + 1 / 3 + 0) / 3)
    assert rows[2]["R@k"] == pytest.approx(2 / 3)
    assert all(r["n_queries"] == 3 and r["n_without_relevant"] == 1 for r in rows)
    # Subset: queries 1 and 3 only.
    sub = precision_recall_at_k(indices, relevant, [3], query_mask=[False, True, False, True])[0]
    assert sub == {"k": 3, "P@k": pytest.approx(1 / 3), "R@k": 1.0, "n_queries": 1,
                   "n_without_relevant": 1}
    empty = precision_recall_at_k(indices, relevant, [1], query_mask=[False, False, False, True])[0]
    assert np.isnan(empty["P@k"]) and empty["n_queries"] == 0 and empty["n_without_relevant"] == 1
    per_query = per_query_retrieval(indices, relevant, 3)
    assert np.allclose(per_query["P@k"][:3], [2 / 3, 1 / 3, 0]) and np.isnan(per_query["P@k"][3])
    assert np.nanmean(per_query["R@k"]) == pytest.approx(rows[2]["R@k"])


def test_k_beyond_the_list():
    relevant = np.array([[True, True, False]])
    whole = np.array([[0, 2, 1]])  # the whole database is ranked
    row = precision_recall_at_k(whole, relevant, [5])[0]
    assert row["P@k"] == pytest.approx(2 / 5) and row["R@k"] == 1.0  # divide by k (paper)
    with pytest.raises(ValueError, match="top_k >= k"):
        precision_recall_at_k(whole[:, :2], relevant, [3])


def test_pose_relevance_angle_of_the_optical_axes_or_of_the_whole_rotation(strecha):
    """A camera rolled 60 degrees about its optical axis looks the same way: relevant by the
    optical axes, not by the full relative rotation (the authors' reading)."""
    from locbench.formats.dataset import Dataset, Image
    from locbench.geometry.rigid import rotation_to_quaternion

    mapping = strecha.mapping[0]
    roll = np.radians(60.0)
    rolled = np.array([[np.cos(roll), -np.sin(roll), 0], [np.sin(roll), np.cos(roll), 0],
                       [0, 0, 1]]) @ mapping.rotation
    center = mapping.center
    pose = tuple(rotation_to_quaternion(rolled)) + tuple(-rolled @ center)
    query = Image("rolled.jpg", "query", mapping.path, mapping.camera, pose, ("all",))
    data = Dataset("rolled", strecha.cameras, [mapping, query])
    axis, extra = dataset_pose_relevance(data, 25.0, 45.0, "optical_axis")
    rotation, extra_rotation = dataset_pose_relevance(data, 25.0, 45.0, "rotation")
    assert axis[0, 0] and not rotation[0, 0]
    assert extra["angle_deg"][0, 0] < 1e-3
    assert abs(extra_rotation["angle_deg"][0, 0] - 60.0) < 1e-3
    assert extra_rotation["angle"] == "rotation"
    with pytest.raises(ValueError, match="angle must be one of"):
        dataset_pose_relevance(data, 25.0, 45.0, "yaw")
