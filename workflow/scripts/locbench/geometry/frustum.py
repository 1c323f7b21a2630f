"""Image pairs for the global map, chosen by the overlap of viewing frusta.

The paper's supplementary material: "we fitted a sphere into the overlapping space of two
frusta (50 m max distance = far plane) and used the radius of this sphere as our measure for
image overlap", keeping pairs with a radius of at least 10 m (Aachen, Baidu) or the 50 most
overlapping pairs (RobotCar).

A frustum is the convex polytope of six half-spaces: four side planes through the camera
centre and the image borders, a near plane and a far plane (planes z = near, z = far in camera
coordinates). The intersection of two frusta is a convex polytope of twelve half-spaces; the
largest sphere inside it (its Chebyshev centre) solves the linear program

    maximise r  subject to  n_i . x + r ||n_i|| <= d_i,

whose optimum is negative exactly when the frusta do not intersect (the radius is then 0). Lens distortion is ignored (the
pinhole part K is used): the measure only ranks pairs.
"""
from __future__ import annotations

import logging

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix
from scipy.spatial import cKDTree

log = logging.getLogger("locbench")

DEFAULT_NEAR = 0.1
RADIUS_TOLERANCE = 1e-6  # world units; smaller radii count as no overlap


def _check_camera(K, R, t, size, which: str):
    K = np.asarray(K, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    if K.shape != (3, 3) or R.shape != (3, 3) or t.shape != (3,):
        raise ValueError(f"frustum of {which}: K and R must be 3x3 and t of length 3, got "
                         f"{K.shape}, {R.shape}, {t.shape}")
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise ValueError(f"frustum of {which}: non-finite intrinsics or pose")
    if abs(np.linalg.det(R) - 1.0) > 1e-6:
        raise ValueError(f"frustum of {which}: R is not a rotation (det {np.linalg.det(R):.6g})")
    w, h = (float(v) for v in size)
    if w <= 0 or h <= 0:
        raise ValueError(f"frustum of {which}: image size {w}x{h} is not positive")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"frustum of {which}: focal lengths must be positive, got {K[0, 0]}, "
                         f"{K[1, 1]}")
    return K, R, t, w, h


def frustum_halfspaces(K, R, t, size, near: float = DEFAULT_NEAR, *, far: float):
    """(A, b) with the frustum = {X : A X <= b} in world coordinates; A is 6x3.

    The image covers [0, w] x [0, h] in COLMAP pixel coordinates.
    """
    K, R, t, w, h = _check_camera(K, R, t, size, "camera")
    if not 0 <= near < far:
        raise ValueError(f"frustum: need 0 <= near < far, got near={near}, far={far}")
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    # In camera coordinates: u = fx x/z + cx >= 0  <=>  -fx x - cx z <= 0 (z > 0), etc.
    normals = np.array([
        [-fx, 0.0, -cx],          # u >= 0
        [fx, 0.0, cx - w],        # u <= w
        [0.0, -fy, -cy],          # v >= 0
        [0.0, fy, cy - h],        # v <= h
        [0.0, 0.0, -1.0],         # z >= near
        [0.0, 0.0, 1.0],          # z <= far
    ])
    offsets = np.array([0.0, 0.0, 0.0, 0.0, -near, far])
    # n_c . (R X + t) <= d  <=>  (R^T n_c) . X <= d - n_c . t
    A = normals @ R
    b = offsets - normals @ t
    return A, b


def frustum_corners(K, R, t, size, near: float = DEFAULT_NEAR, *, far: float):
    """The 8 corners (near then far) of the frustum in world coordinates, (8, 3)."""
    K, R, t, w, h = _check_camera(K, R, t, size, "camera")
    pixels = np.array([[0, 0, 1], [w, 0, 1], [w, h, 1], [0, h, 1]], dtype=np.float64)
    rays = pixels @ np.linalg.inv(K).T  # z = 1
    corners_cam = np.concatenate([rays * near, rays * far])
    return (corners_cam - t) @ R  # R^T (x_c - t)


def chebyshev_radii(blocks: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Radius of the largest ball inside each polytope {x : A x <= b} (0 if it is empty).

    All polytopes go into one block-diagonal linear program (HiGHS): maximising the sum of the
    radii maximises each one, as the blocks share no variable, and one solver call per batch
    avoids the ~1 ms of per-call overhead of ``linprog`` that would dominate with thousands of
    pairs. The radius is left free (not >= 0) so that every block is feasible: an empty
    intersection then comes out with a negative optimum, clipped to 0.
    """
    if not blocks:
        return np.zeros(0)
    rows, cols, vals, rhs = [], [], [], []
    offset_row = 0
    for p, (A, b) in enumerate(blocks):
        A = np.asarray(A, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        norms = np.linalg.norm(A, axis=1)
        if np.any(norms == 0):
            raise ValueError("chebyshev_radii: a half-space has a zero normal")
        # Normalised rows keep the LP well conditioned whatever the focal length.
        G = np.hstack([A / norms[:, None], np.ones((len(A), 1))])
        r, c = np.nonzero(G)
        rows.append(r + offset_row)
        cols.append(c + 4 * p)
        vals.append(G[r, c])
        rhs.append(b / norms)
        offset_row += len(A)
    n = len(blocks)
    G = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(offset_row, 4 * n)).tocsr()
    c = np.zeros(4 * n)
    c[3::4] = -1.0
    result = linprog(c=c, A_ub=G, b_ub=np.concatenate(rhs), bounds=(None, None), method="highs")
    if result.status != 0:
        raise RuntimeError(f"frustum overlap: the linear program failed ({result.message})")
    radii = result.x[3::4]
    # HiGHS' feasibility tolerance (~1e-7 on unit normals) can leave touching or barely
    # disjoint frusta with a microscopic positive radius: that is no overlap.
    return np.where(radii > RADIUS_TOLERANCE, radii, 0.0)


def frustum_overlap_radius(K0, R0, t0, size0, K1, R1, t1, size1, near: float = DEFAULT_NEAR,
                           *, far: float) -> float:
    """Radius (world units) of the largest sphere inside the intersection of two frusta; 0 if
    they do not intersect. Poses are world-to-camera (x_cam = R x + t); sizes are (w, h)."""
    A0, b0 = frustum_halfspaces(K0, R0, t0, size0, near, far=far)
    A1, b1 = frustum_halfspaces(K1, R1, t1, size1, near, far=far)
    return float(chebyshev_radii([(np.vstack([A0, A1]), np.concatenate([b0, b1]))])[0])


def _separated_by_a_face(A, b, corners, tolerance=1e-9) -> bool:
    """True when all corners of one frustum lie outside one face plane of the other."""
    return bool(np.any(np.all(corners @ A.T - b > tolerance, axis=0)))


def select_pairs_by_frustum(images, far: float, min_radius: float | None = None,
                            top_n_per_image: int | None = None, near: float = DEFAULT_NEAR,
                            batch_size: int = 256) -> list[tuple[str, str, float]]:
    """Image pairs whose frusta overlap, as (name0, name1, radius) with name0 < name1, sorted.

    images: list of (name, K, R, t, (w, h)). A pair is kept when its radius is >= min_radius
    (if given) and, if top_n_per_image is given, it is among the top_n most overlapping pairs
    of at least one of its two images (the union over images, as in "the 50 most overlapping
    pairs"). Pairs with radius 0 (no common space) are never kept. With neither criterion,
    every overlapping pair is returned.

    Scaling: candidates come from a k-d tree over the frusta's bounding spheres (two frusta
    whose bounding spheres are disjoint cannot intersect), then a cheap separating-plane test
    on the corners, and only the rest go to the linear program, in batches of ``batch_size``
    pairs per solver call.
    """
    if min_radius is not None and min_radius < 0:
        raise ValueError(f"select_pairs_by_frustum: min_radius must be >= 0, got {min_radius}")
    if top_n_per_image is not None and top_n_per_image < 1:
        raise ValueError(f"select_pairs_by_frustum: top_n_per_image must be >= 1, got "
                         f"{top_n_per_image}")
    names = [entry[0] for entry in images]
    if len(set(names)) != len(names):
        raise ValueError("select_pairs_by_frustum: image names are not unique")
    if len(images) < 2:
        return []
    halfspaces, corners = [], []
    for name, K, R, t, size in images:
        try:
            halfspaces.append(frustum_halfspaces(K, R, t, size, near, far=far))
            corners.append(frustum_corners(K, R, t, size, near, far=far))
        except ValueError as error:
            raise ValueError(f"select_pairs_by_frustum: image {name!r}: {error}") from error
    corners = np.stack(corners)
    centres = corners.mean(axis=1)
    radii = np.linalg.norm(corners - centres[:, None], axis=2).max(axis=1)
    tree = cKDTree(centres)
    candidates = tree.query_pairs(r=2.0 * float(radii.max()), output_type="ndarray")

    survivors = []
    for i, j in candidates:
        if np.linalg.norm(centres[i] - centres[j]) > radii[i] + radii[j]:
            continue
        (A0, b0), (A1, b1) = halfspaces[i], halfspaces[j]
        if _separated_by_a_face(A0, b0, corners[j]) or _separated_by_a_face(A1, b1, corners[i]):
            continue
        survivors.append((int(i), int(j)) if names[i] < names[j] else (int(j), int(i)))
    # The k-d tree's pair order is not specified: solve in name order, so that the result
    # does not depend on it (nor, up to solver round-off, on the order of ``images``).
    survivors.sort(key=lambda pair: (names[pair[0]], names[pair[1]]))
    radius = {}
    for start in range(0, len(survivors), batch_size):
        batch = survivors[start:start + batch_size]
        values = chebyshev_radii([(np.vstack([halfspaces[i][0], halfspaces[j][0]]),
                                   np.concatenate([halfspaces[i][1], halfspaces[j][1]]))
                                  for i, j in batch])
        for (i, j), r in zip(batch, values):
            if r > 0 and (min_radius is None or r >= min_radius):
                radius[(i, j)] = float(r)

    if top_n_per_image is not None:
        per_image: dict[int, list[tuple[float, str, tuple[int, int]]]] = {}
        for (a, b), r in radius.items():
            # Ties broken by the other image's name so that the choice is deterministic.
            per_image.setdefault(a, []).append((-r, names[b], (a, b)))
            per_image.setdefault(b, []).append((-r, names[a], (a, b)))
        keep = set()
        for entries in per_image.values():
            keep.update(pair for _, _, pair in sorted(entries)[:top_n_per_image])
        radius = {pair: radius[pair] for pair in keep}
    return sorted(((names[a], names[b], r) for (a, b), r in radius.items()),
                  key=lambda item: (item[0], item[1]))


def frustum_pairs(dataset, options, include_queries: bool) -> list[tuple[str, str]]:
    """Pairs of a Dataset's mapping images (and its queries too) whose viewing frusta overlap,
    selected as FrustumOptions say (the rules map_pairs and ground_truth_pairs)."""
    images = dataset.mapping + (dataset.queries if include_queries else [])
    cameras = [(im.name, dataset.camera_of(im).calibration_matrix(), im.rotation, im.tvec,
                (dataset.camera_of(im).width, dataset.camera_of(im).height)) for im in images]
    selected = select_pairs_by_frustum(cameras, far=options.far_m,
                                       min_radius=options.min_radius_m,
                                       top_n_per_image=options.top_n_per_image)
    log.info("%d pairs among %d images (%.1f per image)", len(selected), len(images),
             2 * len(selected) / max(1, len(images)))
    return [(a, b) for a, b, _ in selected]
