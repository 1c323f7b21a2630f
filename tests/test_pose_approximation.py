"""Task 1 weights (EWB, BDI, CSI) and the weighted pose average."""
import os
from pathlib import Path

import numpy as np
import pytest

from locbench.localization.evaluation import pose_errors
from locbench.geometry.rigid import (camera_center, look_at, quaternion_to_rotation,
                                     rotation_to_quaternion)
from locbench.localization.pose_approximation import (approximate_pose, approximate_poses,
                                                      bdi_weights, csi_weights, ewb_weights)

STRECHA = Path("/work/shared/data/strecha")


def need_data(path: Path):
    if not path.exists():
        message = f"test data {path} is missing"
        pytest.fail(message) if os.environ.get("CI") else pytest.skip(message)


def z_rotation(deg):
    a = np.radians(deg) / 2
    return np.array([np.cos(a), 0.0, 0.0, np.sin(a)])


def z_angle_deg(q):
    R = quaternion_to_rotation(q)
    return np.degrees(np.arctan2(R[1, 0], R[0, 0]))


# -- weights --------------------------------------------------------------------------------

def test_ewb():
    assert ewb_weights(4).tolist() == [0.25] * 4
    with pytest.raises(ValueError, match="k must be"):
        ewb_weights(0)


def test_csi_by_hand():
    q = np.array([1.0, 0.0])
    db = np.array([[1.0, 0.0], [0.5, np.sqrt(0.75)]])  # similarities 1 and 0.5
    assert csi_weights(q, db, alpha=1) == pytest.approx([2 / 3, 1 / 3])
    assert csi_weights(q, db, alpha=8) == pytest.approx([256 / 257, 1 / 257])
    # alpha = 0 is EWB, whatever the similarities (also negative ones).
    db3 = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    assert csi_weights(q, db3, alpha=0).tolist() == ewb_weights(3).tolist()
    # Negative similarity clipped at 0: the anti-parallel image gets no weight (a raw even power
    # would give it as much weight as the identical one).
    assert csi_weights(q, np.array([[1.0, 0.0], [-1.0, 0.0]]), 8) == pytest.approx([1.0, 0.0])
    # No positive similarity at all: EWB fallback.
    assert csi_weights(q, np.array([[0.0, 1.0], [-1.0, 0.0]]), 8) == pytest.approx([0.5, 0.5])
    # Large alpha: the top-similarity image, no underflow to 0/0.
    w = csi_weights(q, np.array([[0.01, 1.0], [0.001, 1.0]]), alpha=1000)
    assert np.all(np.isfinite(w)) and w == pytest.approx([1.0, 0.0])
    with pytest.raises(ValueError, match="alpha"):
        csi_weights(q, db, alpha=-1)


def test_bdi_reproduces_an_affine_combination():
    rng = np.random.default_rng(5)
    db = rng.normal(size=(4, 16))
    true = np.array([0.7, -0.2, 0.4, 0.1])  # sums to 1, one negative weight
    w = bdi_weights(true @ db, db)
    assert w == pytest.approx(true, abs=1e-12)
    # Off the affine hull: the residual is orthogonal to the hull's directions (optimality).
    query = rng.normal(size=16)
    w = bdi_weights(query, db)
    assert w.sum() == pytest.approx(1.0)
    residual = query - w @ db
    assert np.allclose((db[1:] - db[0]) @ residual, 0, atol=1e-12)


def test_bdi_identical_descriptors_give_equal_weights():
    d = np.array([0.6, 0.8, 0.0])
    w = bdi_weights(np.array([1.0, 0.0, 0.0]), np.stack([d] * 5))
    assert np.all(np.isfinite(w)) and w == pytest.approx([0.2] * 5, abs=1e-12)
    # Duplicates among distinct ones: the duplicated pair shares its weight equally.
    a, b = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    w = bdi_weights(0.5 * a + 0.5 * b, np.stack([a, a, b]))
    assert w == pytest.approx([0.25, 0.25, 0.5], abs=1e-12)


def test_bdi_rank_deficient_minimum_norm():
    rng = np.random.default_rng(1)
    db = rng.normal(size=(7, 3))  # k = 7 > D = 3: a 3-dimensional family of exact solutions
    query = rng.normal(size=3)
    w = bdi_weights(query, db)
    assert np.all(np.isfinite(w)) and w.sum() == pytest.approx(1.0)
    assert np.allclose(w @ db, query, atol=1e-12)  # 7 points in general position span R^3
    # Minimum norm: w lies in the row space of the constraints [D^T; 1^T], orthogonal to the
    # directions along which the objective is flat.
    constraints = np.vstack([db.T, np.ones(7)])
    coef = np.linalg.lstsq(constraints.T, w, rcond=None)[0]
    assert np.allclose(constraints.T @ coef, w, atol=1e-12)
    assert np.linalg.norm(w) == pytest.approx(np.linalg.norm(np.linalg.pinv(constraints)
                                                             @ np.append(query, 1.0)), rel=1e-9)
    # Exactly-zero descriptors: defined, equal weights, no NaN.
    assert bdi_weights(np.ones(3), np.zeros((3, 3))) == pytest.approx([1 / 3] * 3)


def test_bdi_float32_duplicates_do_not_explode():
    rng = np.random.default_rng(2)
    d = rng.normal(size=256).astype(np.float32)
    d /= np.linalg.norm(d)
    q = rng.normal(size=256).astype(np.float32)
    w = bdi_weights(q, np.stack([d, d, d]))
    assert w == pytest.approx([1 / 3] * 3, abs=1e-9)


# -- pose averaging -------------------------------------------------------------------------

def test_k1_returns_top1_pose_exactly():
    q = rotation_to_quaternion(look_at([1, 2, 3], [0, 5, 0]))
    c = np.array([1.0, 2.0, 3.0])
    qvec, tvec = approximate_pose([1.0], [q], [c])
    assert np.allclose(qvec, q) and np.allclose(camera_center(qvec, tvec), c, atol=1e-12)
    db_poses = np.array([[*q, *(-quaternion_to_rotation(q) @ c)], [1, 0, 0, 0, 5, 5, 5]])
    for method in ("ewb", "bdi", "csi"):
        (qv, tv, w), = approximate_poses(method, np.array([[0, 1]]), np.ones((1, 2)),
                                         np.array([[1.0, 0.0], [0.0, 1.0]]), db_poses, k=1,
                                         alpha=8.0)
        assert np.array_equal(qv, db_poses[0, :4]) and np.array_equal(tv, db_poses[0, 4:])
        assert w.tolist() == [1.0]


def test_opposite_sign_quaternions_average_correctly():
    q0, q90 = z_rotation(0), z_rotation(90)
    for signs in [(1, 1), (1, -1), (-1, 1), (-1, -1)]:
        qvec, _ = approximate_pose([0.5, 0.5], [signs[0] * q0, signs[1] * q90], np.zeros((2, 3)))
        assert z_angle_deg(qvec) == pytest.approx(45.0, abs=1e-9)
        assert np.linalg.norm(qvec) == pytest.approx(1.0)
    # q and -q are the same rotation: their average is that rotation, not a zero quaternion.
    q = rotation_to_quaternion(look_at([0, 0, 0], [1, 2, 0.5]))
    qvec, _ = approximate_pose([0.5, 0.5], [q, -q], np.zeros((2, 3)))
    assert abs(qvec @ q) == pytest.approx(1.0, abs=1e-12)


def test_weighted_position_and_signed_weights():
    centers = np.array([[0.0, 0, 0], [2.0, 0, 0], [0, 4.0, 0]])
    qs = [z_rotation(10)] * 3
    qvec, tvec = approximate_pose([0.5, 0.25, 0.25], qs, centers)
    assert np.allclose(camera_center(qvec, tvec), [0.5, 1.0, 0.0], atol=1e-12)
    assert z_angle_deg(qvec) == pytest.approx(10.0, abs=1e-9)
    # BDI-like signed weights extrapolate the position; with one rotation it is kept exactly.
    qvec, tvec = approximate_pose([1.5, -0.5, 0.0], qs, centers)
    assert np.allclose(camera_center(qvec, tvec), [-1.0, 0.0, 0.0], atol=1e-12)
    assert z_angle_deg(qvec) == pytest.approx(10.0, abs=1e-9)
    # With two rotations the indefinite M's top eigenvector extrapolates away from the
    # negatively weighted one.
    qvec, _ = approximate_pose([1.5, -0.5], [z_rotation(0), z_rotation(20)], np.zeros((2, 3)))
    assert -20.0 < z_angle_deg(qvec) < 0.0


def test_bdi_pose_from_affine_descriptors_is_exact():
    """Descriptors affine in the camera centre: BDI interpolates the query centre exactly."""
    rng = np.random.default_rng(7)
    A, b = rng.normal(size=(32, 3)), rng.normal(size=32)
    centers = rng.uniform(-10, 10, size=(4, 3))
    q_center = np.array([0.3, 0.2, 0.1, 0.4]) @ centers  # inside the tetrahedron
    quats = np.array([rotation_to_quaternion(look_at(c, [0, 0, 50])) for c in centers])
    db_poses = np.array([[*q, *(-quaternion_to_rotation(q) @ c)] for q, c in zip(quats, centers)])
    db_desc = centers @ A.T + b
    q_desc = (A @ q_center + b)[None]
    (qvec, tvec, w), = approximate_poses("bdi", np.array([[2, 0, 3, 1]]), q_desc, db_desc,
                                         db_poses, 4, alpha=8.0)
    assert np.allclose(camera_center(qvec, tvec), q_center, atol=1e-9)
    assert w == pytest.approx([0.1, 0.3, 0.4, 0.2], abs=1e-9)  # in retrieval order 2, 0, 3, 1
    (_, _, w_ewb), = approximate_poses("ewb", np.array([[2, 0, 3, 1]]), q_desc, db_desc,
                                       db_poses, 4, alpha=8.0)
    assert w_ewb.tolist() == [0.25] * 4
    with pytest.raises(ValueError, match="top_k >= k"):
        approximate_poses("ewb", np.array([[2, 0]]), q_desc, np.vstack([db_desc] * 2),
                          np.vstack([db_poses] * 2), 3, alpha=8.0)
    with pytest.raises(ValueError, match="method"):
        approximate_poses("mean", np.array([[2, 0]]), q_desc, db_desc, db_poses, 2, alpha=8.0)


def test_csi_alpha0_equals_ewb_poses():
    rng = np.random.default_rng(3)
    centers = rng.normal(size=(6, 3))
    quats = np.array([rotation_to_quaternion(look_at(c, [0, 0, 20])) for c in centers])
    db_poses = np.array([[*q, *(-quaternion_to_rotation(q) @ c)] for q, c in zip(quats, centers)])
    db_desc = np.abs(rng.normal(size=(6, 8)))
    db_desc /= np.linalg.norm(db_desc, axis=1, keepdims=True)
    q_desc = db_desc[:2].mean(axis=0, keepdims=True)
    idx = np.array([[0, 1, 2, 3, 4]])
    ewb = approximate_poses("ewb", idx, q_desc, db_desc, db_poses, 5, alpha=8.0)[0]
    csi = approximate_poses("csi", idx, q_desc, db_desc, db_poses, 5, alpha=0.0)[0]
    assert np.allclose(ewb[0], csi[0]) and np.allclose(ewb[1], csi[1])


def test_strecha_ewb_between_sequence_neighbours():
    """Each Strecha query sits between mapping images n-1 and n+1 of its scene; their EWB pose
    is closer to the ground truth than either neighbour (real poses)."""
    need_data(STRECHA)
    from locbench.formats.kapture import read_kapture_dataset

    dataset = read_kapture_dataset("strecha", STRECHA)
    row = {im.name: i for i, im in enumerate(dataset.mapping)}
    checked = 0
    for query in dataset.queries:
        scene, file = query.name.split("/")
        n = int(file[:4])
        pair = [f"{scene}/{n + o:04d}.jpg" for o in (-1, 1)]
        if not all(p in row for p in pair):
            continue
        images = [dataset.mapping[row[p]] for p in pair]
        single = [pose_errors(im.qvec, im.tvec, query.qvec, query.tvec)[0] for im in images]
        if max(single) > 8.0:  # Herz-Jesus-P25 jumps between 0013 and 0015
            continue
        qvec, tvec = approximate_pose(ewb_weights(2), [im.qvec for im in images],
                                      [im.center for im in images])
        position, rotation = pose_errors(qvec, tvec, query.qvec, query.tvec)
        assert position < min(single) and position < 1.7
        checked += 1
    assert checked == 9
    # Measured: fountain-P11/0002 from 0001 and 0003.
    images = [dataset.mapping[row[f"fountain-P11/000{i}.jpg"]] for i in (1, 3)]
    query = dataset.image("fountain-P11/0002.jpg")
    qvec, tvec = approximate_pose([0.5, 0.5], [im.qvec for im in images], [im.center for im in images])
    assert pose_errors(qvec, tvec, query.qvec, query.tvec) == pytest.approx((0.182, 2.747), abs=2e-3)


def test_ewb_needs_no_descriptors():
    poses = np.array([[1.0, 0, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, -2.0, 0, 0]])
    (qvec, tvec, w), = approximate_poses("ewb", np.array([[0, 1]]), None, None, poses, 2,
                                         alpha=8.0)
    np.testing.assert_allclose(w, [0.5, 0.5])
    np.testing.assert_allclose(tvec, [-1.0, 0, 0])
    with pytest.raises(ValueError, match="bdi needs the query and database descriptors"):
        approximate_poses("bdi", np.array([[0, 1]]), None, None, poses, 2, alpha=8.0)
