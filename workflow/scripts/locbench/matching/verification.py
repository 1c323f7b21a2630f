"""Two-view geometric verification of matches: with known poses, or by essential-matrix RANSAC.

Keypoints and intrinsics are in the COLMAP pixel convention (top-left pixel centre at 0.5, 0.5)
and poses world-to-camera (x_cam = R x_world + t), as everywhere in the library.
"""
from __future__ import annotations

import cv2
import numpy as np



def skew(v: np.ndarray) -> np.ndarray:
    x, y, z = np.asarray(v, dtype=np.float64).reshape(3)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def fundamental_from_poses(K0, R0, t0, K1, R1, t1) -> np.ndarray:
    """F with x1^T F x0 = 0 for pixel points x0 in camera 0 and x1 in camera 1.

    From world-to-camera poses: the relative pose is R = R1 R0^T, t = t1 - R t0, E = [t]x R,
    F = K1^-T E K0^-1. Zero when the centres coincide (no epipolar geometry).
    """
    K0, R0, K1, R1 = (np.asarray(a, dtype=np.float64).reshape(3, 3) for a in (K0, R0, K1, R1))
    t0 = np.asarray(t0, dtype=np.float64).reshape(3)
    t1 = np.asarray(t1, dtype=np.float64).reshape(3)
    R = R1 @ R0.T
    t = t1 - R @ t0
    E = skew(t) @ R
    return np.linalg.inv(K1).T @ E @ np.linalg.inv(K0)


def sampson_error(kp0: np.ndarray, kp1: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Sampson distance (first-order geometric error, pixels) of each correspondence kp0[i]-kp1[i].

    NaN where it is undefined (F x0 and F^T x1 both zero, e.g. F = 0 for a zero baseline).
    """
    kp0 = np.asarray(kp0, dtype=np.float64).reshape(-1, 2)
    kp1 = np.asarray(kp1, dtype=np.float64).reshape(-1, 2)
    if len(kp0) != len(kp1):
        raise ValueError(f"sampson_error: {len(kp0)} points in image 0 but {len(kp1)} in image 1")
    F = np.asarray(F, dtype=np.float64).reshape(3, 3)
    x0 = np.hstack([kp0, np.ones((len(kp0), 1))])
    x1 = np.hstack([kp1, np.ones((len(kp1), 1))])
    Fx0 = x0 @ F.T  # rows: F x0
    Ftx1 = x1 @ F  # rows: F^T x1
    numerator = np.einsum("ij,ij->i", x1, Fx0)
    denominator = Fx0[:, 0] ** 2 + Fx0[:, 1] ** 2 + Ftx1[:, 0] ** 2 + Ftx1[:, 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(numerator) / np.sqrt(denominator)


def _matched_points(kp0, kp1, matches):
    kp0 = np.asarray(kp0, dtype=np.float64).reshape(-1, 2)
    kp1 = np.asarray(kp1, dtype=np.float64).reshape(-1, 2)
    matches = np.asarray(matches).reshape(-1, 2).astype(np.int64)
    if len(matches) and (matches.min() < 0 or matches[:, 0].max() >= len(kp0)
                         or matches[:, 1].max() >= len(kp1)):
        raise ValueError(f"matches index keypoints out of range (image 0 has {len(kp0)}, "
                         f"image 1 has {len(kp1)} keypoints)")
    return kp0[matches[:, 0]], kp1[matches[:, 1]]


def verify_with_poses(kp0, kp1, matches, K0, R0, t0, K1, R1, t1,
                      max_error_px: float) -> np.ndarray:
    """Inlier mask (M,) of matches whose Sampson error under the known relative pose is
    < max_error_px. All false when the two centres coincide (the epipolar constraint is void)."""
    if not max_error_px > 0:
        raise ValueError(f"verify_with_poses: max_error_px must be > 0, got {max_error_px}")
    p0, p1 = _matched_points(kp0, kp1, matches)
    if len(p0) == 0:
        return np.zeros(0, dtype=bool)
    error = sampson_error(p0, p1, fundamental_from_poses(K0, R0, t0, K1, R1, t1))
    return np.nan_to_num(error, nan=np.inf) < max_error_px


def verify_ransac(kp0, kp1, matches, K0, K1, threshold_px: float, min_inliers: int,
                  confidence: float = 0.9999, max_iterations: int = 10000, seed: int = 0
                  ) -> np.ndarray:
    """Inlier mask of an essential matrix fitted by RANSAC (OpenCV USAC, seeded), for pairs
    whose relative pose is unknown. Points are normalised by their own K so the two cameras may
    differ; the inliers must also lie in front of both cameras (cheirality, via recoverPose).
    All false when fewer than ``min_inliers`` survive."""
    p0, p1 = _matched_points(kp0, kp1, matches)
    K0 = np.asarray(K0, dtype=np.float64).reshape(3, 3)
    K1 = np.asarray(K1, dtype=np.float64).reshape(3, 3)
    n0 = (p0 - K0[:2, 2]) / np.diag(K0)[:2]
    n1 = (p1 - K1[:2, 2]) / np.diag(K1)[:2]
    focal = float(np.mean([K0[0, 0], K0[1, 1], K1[0, 0], K1[1, 1]]))
    return essential_inliers(n0, n1, threshold_px, focal, min_inliers, confidence,
                             max_iterations, seed)


def essential_inliers(n0: np.ndarray, n1: np.ndarray, threshold_px: float, focal: float,
                      min_inliers: int, confidence: float = 0.9999, max_iterations: int = 10000,
                      seed: int = 0) -> np.ndarray:
    """RANSAC essential-matrix inliers of matched normalised image points (M, 2) each; the
    threshold is in pixels of a camera of focal length ``focal``."""
    if not threshold_px > 0:
        raise ValueError(f"verify_ransac: threshold_px must be > 0, got {threshold_px}")
    if min_inliers < 5:
        raise ValueError(f"verify_ransac: min_inliers must be >= 5 (the five-point minimum), "
                         f"got {min_inliers}")
    mask = np.zeros(len(n0), dtype=bool)
    if len(n0) < max(5, min_inliers):
        return mask
    params = cv2.UsacParams()
    params.sampler = cv2.SAMPLING_UNIFORM
    params.score = cv2.SCORE_METHOD_MSAC
    params.loMethod = cv2.LOCAL_OPTIM_INNER_LO
    params.loIterations = 10
    params.loSampleSize = 14
    params.final_polisher = cv2.LSQ_POLISHER
    params.final_polisher_iterations = 3
    params.confidence = confidence
    params.maxIterations = max_iterations
    params.threshold = threshold_px / focal
    params.randomGeneratorState = seed
    params.isParallel = False
    eye = np.eye(3)
    E, inliers = cv2.findEssentialMat(n0, n1, eye, eye, np.zeros(0), np.zeros(0), params)
    if E is None or inliers is None or E.shape != (3, 3):
        return mask
    inliers = inliers.reshape(-1).astype(bool)
    if inliers.sum() < min_inliers:
        return mask
    _, _, _, cheiral = cv2.recoverPose(E, n0, n1, eye, mask=inliers.astype(np.uint8).copy())
    mask = inliers & (cheiral.reshape(-1) > 0)
    if mask.sum() < min_inliers:
        mask[:] = False
    return mask


def verify_query_pairs_by_ransac(dataset, features, matches, inlier: np.ndarray,
                                 threshold_px: float, min_inliers: int, seed: int = 0) -> int:
    """Two-view RANSAC verification of the pairs with a query (their relative pose is not
    known to localization), as COLMAP's matches_importer verifies them before registration:
    ``inlier`` (over all matches, updated in place) keeps the essential-matrix inliers of those
    pairs; a pair with fewer than ``min_inliers`` keeps none. Keypoints are undistorted through
    each image's camera model. Returns the number of pairs verified."""
    from ..geometry.sfm.posed import normalized_points

    verified = 0
    for index, (a, b) in enumerate(zip(matches.names0, matches.names1)):
        image_a, image_b = dataset.image(a), dataset.image(b)
        if "query" not in (image_a.role, image_b.role):
            continue
        rows = slice(matches.offsets[index], matches.offsets[index + 1])
        m = matches.matches[rows]
        if len(m) == 0:
            continue
        cam_a, cam_b = dataset.camera_of(image_a), dataset.camera_of(image_b)
        p0, p1 = _matched_points(features[a].keypoints, features[b].keypoints, m)
        focal = float(np.mean([cam_a.calibration_matrix()[0, 0],
                               cam_b.calibration_matrix()[0, 0]]))
        inlier[rows] &= essential_inliers(normalized_points(cam_a, p0.astype(np.float64)),
                                          normalized_points(cam_b, p1.astype(np.float64)),
                                          threshold_px, focal, min_inliers, seed=seed)
        verified += 1
    return verified


def verify_pairs_with_known_poses(dataset, features, matches, max_error_px: float,
                                  include_queries: bool = False) -> tuple[np.ndarray, int]:
    """Inlier mask over all matches (PairMatches): pairs of posed images keep the matches
    within ``max_error_px`` (Sampson) of their known epipolar geometry.

    Pairs with a query are left as matched unless ``include_queries``: query poses are ground
    truth, which only the ground-truth model may use (PnP RANSAC filters localization matches).
    Returns (mask, number of pairs verified).
    """
    inlier = np.ones(len(matches.matches), dtype=bool)
    verified = 0
    for index, (a, b) in enumerate(zip(matches.names0, matches.names1)):
        image_a, image_b = dataset.image(a), dataset.image(b)
        if not include_queries and "query" in (image_a.role, image_b.role):
            continue
        rows = slice(matches.offsets[index], matches.offsets[index + 1])
        if rows.stop == rows.start:
            continue
        cam_a, cam_b = dataset.camera_of(image_a), dataset.camera_of(image_b)
        inlier[rows] = verify_with_poses(
            features[a].keypoints, features[b].keypoints, matches.matches[rows],
            cam_a.calibration_matrix(), image_a.rotation, image_a.tvec,
            cam_b.calibration_matrix(), image_b.rotation, image_b.tvec,
            max_error_px=max_error_px)
        verified += 1
    return inlier, verified
