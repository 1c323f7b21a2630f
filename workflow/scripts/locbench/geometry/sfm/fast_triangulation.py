"""Fast in-memory triangulation with known poses, for the local models of Task 2a."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ...formats.dataset import Camera, Dataset
from ..rigid import quaternion_to_rotation
from ...infra.options import TriangulationOptions
from .map_index import MapIndex
from .posed import (checked_inliers, image_keypoints, normalized_points, posed_images,
                    project_points, verified_unique_pairs)


# Gauss-Newton steps on the reprojection error after the linear solution: the linear
# (ray-distance) solution is exact on exact data but not the reprojection optimum with noise.
REFINE_ITERATIONS = 3
# Rounds of "drop the observations beyond the reprojection threshold, re-solve the point": one
# wrong match in a long track drags the point, so its good observations may look bad at first
# and come back within the threshold once the outlier is removed.
FILTER_ROUNDS = 3

def _sum_by(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Sum of rows of ``values`` (M, ...) per ``index`` (M,) into (n, ...)."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.bincount(index, weights=flat[:, j], minlength=n)
                    for j in range(flat.shape[1])], axis=1)
    return out.reshape((n,) + values.shape[1:])


def _solve3(A: np.ndarray, b: np.ndarray, min_det: float) -> np.ndarray:
    """Batched 3x3 solves by the adjugate (numpy's batched solve costs ~10x more per tiny
    system); nan where |det| <= min_det (a singular system: e.g. parallel rays)."""
    c00 = A[:, 1, 1] * A[:, 2, 2] - A[:, 1, 2] * A[:, 2, 1]
    c01 = A[:, 1, 2] * A[:, 2, 0] - A[:, 1, 0] * A[:, 2, 2]
    c02 = A[:, 1, 0] * A[:, 2, 1] - A[:, 1, 1] * A[:, 2, 0]
    c10 = A[:, 0, 2] * A[:, 2, 1] - A[:, 0, 1] * A[:, 2, 2]
    c11 = A[:, 0, 0] * A[:, 2, 2] - A[:, 0, 2] * A[:, 2, 0]
    c12 = A[:, 0, 1] * A[:, 2, 0] - A[:, 0, 0] * A[:, 2, 1]
    c20 = A[:, 0, 1] * A[:, 1, 2] - A[:, 0, 2] * A[:, 1, 1]
    c21 = A[:, 0, 2] * A[:, 1, 0] - A[:, 0, 0] * A[:, 1, 2]
    c22 = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    det = A[:, 0, 0] * c00 + A[:, 0, 1] * c01 + A[:, 0, 2] * c02
    ok = np.abs(det) > min_det
    det = np.where(ok, det, np.nan)
    x = np.stack([c00 * b[:, 0] + c10 * b[:, 1] + c20 * b[:, 2],
                  c01 * b[:, 0] + c11 * b[:, 1] + c21 * b[:, 2],
                  c02 * b[:, 0] + c12 * b[:, 1] + c22 * b[:, 2]], axis=1)
    return x / det[:, None]


def _apply(R: np.ndarray, X: np.ndarray) -> np.ndarray:
    """R[m] @ X[m] for every row m (spelled out: a reduction over an axis of 3 is slow)."""
    x, y, z = X[:, 0], X[:, 1], X[:, 2]
    return np.stack([R[:, i, 0] * x + R[:, i, 1] * y + R[:, i, 2] * z for i in range(3)], axis=1)


def _solve_points(track: np.ndarray, n: int, centres: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """Least-squares point nearest to its rays (sum of squared perpendicular distances), for
    every track at once: sum_i (I - d_i d_i^T) X = sum_i (I - d_i d_i^T) c_i, a 3x3 system per
    track whatever its length. Exact on exact data, and conditioned by the ray geometry only
    (unlike a homogeneous DLT, it does not depend on the scale of the world coordinates)."""
    projector = np.eye(3)[None] - rays[:, :, None] * rays[:, None, :]
    A = _sum_by(track, projector, n)
    b = _sum_by(track, _apply(projector, centres), n)
    # det(A) ~ sin^2 of the ray angles: parallel rays stay nan, the angle filter drops them.
    return _solve3(A, b, 1e-12)


def _refine_points(X, track, n, R, t, uv, weight, iterations):
    """Gauss-Newton on the reprojection error in normalised coordinates, each residual scaled by
    its camera's focal length so that it is close to pixels (exact for pinhole cameras)."""
    for _ in range(int(iterations)):
        Xc = _apply(R, X[track]) + t
        z = Xc[:, 2]
        good = np.isfinite(z) & (z > 1e-12)
        if not good.any():
            break
        z = np.where(good, z, 1.0)
        x, y = Xc[:, 0] / z, Xc[:, 1] / z
        w = np.where(good, weight, 0.0)
        r0, r1 = (x - uv[:, 0]) * w, (y - uv[:, 1]) * w
        # Rows of d(x/z, y/z)/dX (world), scaled like the residuals.
        J0 = (R[:, 0, :] - x[:, None] * R[:, 2, :]) * (w / z)[:, None]
        J1 = (R[:, 1, :] - y[:, None] * R[:, 2, :]) * (w / z)[:, None]
        J0[~good] = 0.0
        J1[~good] = 0.0
        r0, r1 = np.where(good, r0, 0.0), np.where(good, r1, 0.0)
        H = np.empty((n, 3, 3))
        for i in range(3):
            for j in range(i, 3):
                H[:, i, j] = H[:, j, i] = np.bincount(
                    track, weights=J0[:, i] * J0[:, j] + J1[:, i] * J1[:, j], minlength=n)
        g = np.stack([np.bincount(track, weights=J0[:, i] * r0 + J1[:, i] * r1, minlength=n)
                      for i in range(3)], axis=1)
        step = _solve3(H, g, 1e-18)
        X = X - np.where(np.isfinite(step), step, 0.0)
    return X


def _max_ray_angle_deg(track: np.ndarray, n: int, rays: np.ndarray) -> np.ndarray:
    """Largest angle between two rays (observation -> point, world frame) of each track."""
    order = np.argsort(track, kind="stable")
    track, rays = track[order], rays[order]
    counts = np.bincount(track, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    length = counts.max() if n else 0
    padded = np.zeros((n, length, 3))
    slot = np.arange(len(track)) - starts[track]
    padded[track, slot] = rays
    cosines = np.einsum("tai,tbi->tab", padded, padded)
    # Padding rows are zero vectors: a cosine of 0 with them would read as 90 degrees.
    valid = np.arange(length)[None, :] < counts[:, None]
    cosines = np.where(valid[:, :, None] & valid[:, None, :], cosines, 1.0)
    return np.degrees(np.arccos(np.clip(cosines.min(axis=(1, 2)), -1.0, 1.0)))


def _components(edges: np.ndarray, num_nodes: int) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])),
                       shape=(num_nodes, num_nodes))
    return connected_components(graph, directed=False)[1]


def _conflicting(component: np.ndarray, image: np.ndarray, num_images: int) -> np.ndarray:
    """Per component: does it hold two keypoints of one image?"""
    group = np.unique(component * num_images + image)
    return np.bincount(group // num_images, minlength=component.max() + 1) < np.bincount(
        component)


def _consistent_components(edges: np.ndarray, image: np.ndarray, num_images: int,
                           max_support_cut: int = 1) -> np.ndarray:
    """Tracks: connected components of the match graph (nodes: (image, keypoint)), with the
    components that hold two keypoints of one image split where they are weakest.

    A wrong match that survived verification joins two tracks into one that sees some image
    twice. A true match of a point seen in several images closes triangles (its two keypoints
    are both matched to the point's other views); a wrong one rarely does. So inside the
    inconsistent components, the edges with no common neighbour of their two nodes are cut,
    then those with one (``max_support_cut``), recomputing the components after each cut.
    Components seen once per image are never touched (a chain of matches is a valid track).
    """
    num_nodes = len(image)
    component = _components(edges, num_nodes)
    if len(edges) == 0:
        return component
    from scipy.sparse import csr_matrix
    for support_cut in range(int(max_support_cut) + 1):
        bad = _conflicting(component, image, num_images)
        in_bad = bad[component[edges[:, 0]]]
        if not in_bad.any():
            break
        sub = edges[in_bad]
        adjacency = csr_matrix((np.ones(2 * len(sub)), (np.r_[sub[:, 0], sub[:, 1]],
                                                         np.r_[sub[:, 1], sub[:, 0]])),
                               shape=(num_nodes, num_nodes))
        adjacency.sum_duplicates()
        adjacency.data[:] = 1.0  # a match given twice counts once
        common = adjacency @ adjacency
        support = np.asarray(common[sub[:, 0], sub[:, 1]]).reshape(-1)
        cut = np.zeros(len(edges), bool)
        cut[np.flatnonzero(in_bad)[support <= support_cut]] = True
        if not cut.any():
            continue
        edges = edges[~cut]
        component = _components(edges, num_nodes)
    return component


def triangulate_tracks_known_poses(images, features, matches, pairs,
                                   options: TriangulationOptions,
                                   cameras: Mapping[str, Camera] | None = None,
                                   refine_iterations: int = REFINE_ITERATIONS,
                                   filter_rounds: int = FILTER_ROUNDS) -> MapIndex:
    """Triangulate a local model in memory, every camera pose and intrinsic fixed.

    The fast alternative to ``triangulate_known_poses`` for the per-query local models of Task
    2a: no COLMAP database, no incremental triangulator, no Ceres. Arguments as there (images:
    anything ``posed_images`` accepts, the images in ``pairs``; features: name -> LocalFeatures
    or a LocalFeatureReader; matches: verified PairMatches, inliers only are used; pairs: (name0,
    name1), either order, duplicates ignored); options: the same filters as the COLMAP path,
    with the same meaning: every kept observation reprojects within max_reprojection_error_px,
    and every kept point has a pair of rays at least min_triangulation_angle_deg apart.

    1. Tracks: connected components of the graph of (image, keypoint) nodes whose edges are
       the verified matches. A component with two keypoints of one image is inconsistent (a
       wrong match joined two tracks): it is split by cutting its edges that close no triangle
       (``_consistent_components``); where that is not enough, the observations of the image
       seen twice are removed and the rest of the track is kept when it still spans two
       images. COLMAP's triangulator instead builds and merges tracks incrementally with
       geometric checks; measured, the fast models have 94-97% of COLMAP's points on Strecha
       (k = 5) and 76-93% on the synthetic driving scene (k = 5-20), at the same median
       reprojection error and the same localization results.
    2. Each track's point: least squares on its rays (``_solve_points``), then Gauss-Newton
       on the reprojection error.
    3. Filters, as COLMAP's: an observation behind its camera or reprojecting farther than
       max_reprojection_error_px is removed and the point re-solved (up to filter_rounds); a point
       with fewer than two observations left (three with ignore_two_view_tracks), or whose
       largest angle between two rays is below min_triangulation_angle_deg, is dropped.

    Returns a MapIndex: per image, keypoint index -> point id (-1: no point), point ids 0..P-1.
    """
    unique_pairs = verified_unique_pairs(matches, pairs, "triangulate_tracks_known_poses")
    if isinstance(images, Dataset):
        in_pairs = {name for pair in unique_pairs for name in pair}
        posed = posed_images(images, cameras, [im.name for im in images.images
                                               if im.name in in_pairs])
    else:
        posed = posed_images(images, cameras)
    by_name = {im.name: i for i, im in enumerate(posed)}
    if len(by_name) != len(posed):
        raise ValueError("triangulate_tracks_known_poses: an image is given twice")
    for pair in unique_pairs:
        if pair[0] not in by_name or pair[1] not in by_name:
            raise ValueError(f"triangulate_tracks_known_poses: pair {pair} names an image that "
                             "is not among the images given")
    keypoints = []
    for im in posed:
        if im.name not in features:
            raise ValueError(f"triangulate_tracks_known_poses: no local features for image "
                             f"{im.name!r}")
        keypoints.append(image_keypoints(features, im.name))
    sizes = np.array([len(k) for k in keypoints], np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    per_image = {im.name: np.full(sizes[i], -1, np.int64) for i, im in enumerate(posed)}
    empty = MapIndex(per_image, np.zeros(0, np.int64), np.zeros((0, 3)))

    # 1. Tracks.
    edges = []
    for name0, name1 in unique_pairs:
        i0, i1 = by_name[name0], by_name[name1]
        m = checked_inliers(matches, name0, name1, sizes[i0], sizes[i1])
        if len(m) == 0:
            continue
        edges.append(np.stack([m[:, 0] + offsets[i0], m[:, 1] + offsets[i1]], axis=1))
    if not edges:
        return empty
    edges = np.concatenate(edges)
    nodes, inverse = np.unique(edges.ravel(), return_inverse=True)
    image = np.searchsorted(offsets, nodes, side="right") - 1
    component = _consistent_components(inverse.reshape(-1, 2), image, len(posed))
    keypoint = nodes - offsets[image]
    # What is still inconsistent after the split: (component, image) groups of several
    # keypoints; their observations are removed, the rest of the track is kept.
    group = component * len(posed) + image
    _, group_inverse, group_count = np.unique(group, return_inverse=True, return_counts=True)
    keep = group_count[group_inverse] == 1
    component, image, keypoint = component[keep], image[keep], keypoint[keep]
    _, track = np.unique(component, return_inverse=True)
    n = int(track.max()) + 1 if len(track) else 0

    # Per observation: normalised coordinates, pose, camera centre, focal (px per unit).
    uv = np.zeros((len(track), 2))
    weight = np.zeros(len(track))
    Rs = np.stack([quaternion_to_rotation(im.qvec) for im in posed])
    ts = np.stack([np.asarray(im.tvec, np.float64) for im in posed])
    centres_per_image = -np.einsum("nji,nj->ni", Rs, ts)
    for i, im in enumerate(posed):
        mask = image == i
        if mask.any():
            uv[mask] = normalized_points(im.camera, keypoints[i][keypoint[mask]])
            K = im.camera.calibration_matrix()
            weight[mask] = 0.5 * (K[0, 0] + K[1, 1])

    min_views = 3 if options.ignore_two_view_tracks else 2
    max_error = float(options.max_reprojection_error_px)

    def solve(alive):
        """Points of the tracks from their alive observations; which of those fail (behind the
        camera, or reprojecting beyond max_error)."""
        tr, im_of = track[alive], image[alive]
        R, t = Rs[im_of], ts[im_of]
        # Ray directions in the world frame: R^T (u, v, 1).
        rays = _apply(R.transpose(0, 2, 1),
                      np.concatenate([uv[alive], np.ones((len(tr), 1))], axis=1))
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        X = _solve_points(tr, n, centres_per_image[im_of], rays)
        X = _refine_points(X, tr, n, R, t, uv[alive], weight[alive], refine_iterations)
        Xc = _apply(R, X[tr]) + t
        bad = ~np.isfinite(Xc).all(axis=1) | (Xc[:, 2] <= 1e-12)
        errors = np.full(len(tr), np.inf)
        kp = keypoint[alive]
        for i, im in enumerate(posed):
            mask = (im_of == i) & ~bad
            if mask.any():
                projected = project_points(im.camera, Xc[mask])
                errors[mask] = np.linalg.norm(projected - keypoints[i][kp[mask]], axis=1)
        return X, bad | ~(errors <= max_error)

    def enough_views(alive):
        return alive & (np.bincount(track[alive], minlength=n)[track] >= min_views)

    alive = enough_views(np.ones(len(track), bool))
    changed = False
    for _ in range(max(int(filter_rounds), 1)):
        if not alive.any():
            return empty
        X, bad = solve(alive)
        changed = bool(bad.any())
        if not changed:
            break
        alive[np.flatnonzero(alive)[bad]] = False
        alive = enough_views(alive)
    if changed:
        # The last round removed observations: solve once more without them and drop, without
        # another re-solve, whatever still fails.
        if not alive.any():
            return empty
        X, bad = solve(alive)
        alive[np.flatnonzero(alive)[bad]] = False
        alive = enough_views(alive)

    # Point filter: triangulation angle, on the rays from the camera centres to the point.
    tr, im_of = track[alive], image[alive]
    if len(tr) == 0:
        return empty
    to_point = X[tr] - centres_per_image[im_of]
    to_point /= np.linalg.norm(to_point, axis=1, keepdims=True)
    angle = _max_ray_angle_deg(tr, n, to_point)
    good_point = (np.bincount(tr, minlength=n) >= min_views) & np.isfinite(X).all(axis=1)
    good_point &= angle >= float(options.min_triangulation_angle_deg)
    keep = good_point[tr]
    tr, im_of, kp = tr[keep], im_of[keep], keypoint[alive][keep]
    point_tracks = np.flatnonzero(good_point)
    new_id = np.full(n, -1, np.int64)
    new_id[point_tracks] = np.arange(len(point_tracks))
    for i, im in enumerate(posed):
        mask = im_of == i
        per_image[im.name][kp[mask]] = new_id[tr[mask]]
    return MapIndex(per_image, np.arange(len(point_tracks), dtype=np.int64), X[point_tracks])
