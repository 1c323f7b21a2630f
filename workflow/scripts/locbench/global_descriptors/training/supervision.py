"""What the training knows about a training dataset: poses, shared surface, positives, negatives.

Every image of a training dataset that has a pose (mapping and query alike) is a training image.
For each ordered pair (i, j) of images of ONE dataset (images of different datasets are never
paired: their coordinates mean nothing to each other):

- ``distance_m[i, j]``: distance between the camera centres;
- ``angle_deg[i, j]``: angle between the optical axes (roll does not count), as the pose
  relevance of the evaluation measures it;
- ``overlap[i, j]``: the share of image i's observed surface points that image j also observes,
  ``|P_i & P_j| / |P_i|`` (asymmetric: how much of the query i's surface the candidate j covers,
  which is what Task 2 needs from a retrieved image); only when observations are known (the
  synthetic scenes' exact visibility, a COLMAP model's tracks), else None;
- ``positives`` (NetVLAD's "potential positives"): nearby (``distance <= positive_distance_m``
  and ``angle < positive_angle_deg``) or sharing at least ``positive_min_overlap`` of i's
  surface;
- ``negatives``: neither nearby (``distance > negative_distance_m``) nor covisible (no shared
  point at all, when observations are known). Pairs that are neither (say 15 m apart) are left
  out of the triplet loss, as in NetVLAD, whose GPS tags cannot tell.

The diagonal is never positive nor negative.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...formats.dataset import Dataset
from ...geometry.rigid import viewing_direction
from ...retrieval.relevance import pose_distances
from .params import resolve

SUPERVISION_KEYS = ("positive_distance_m", "positive_angle_deg", "positive_min_overlap",
                    "negative_distance_m")


@dataclass
class Supervision:
    name: str
    image_names: list[str]
    image_paths: list[str]
    qvecs: np.ndarray            # (N, 4) world-to-camera (w, x, y, z)
    centers: np.ndarray          # (N, 3) metres
    directions: np.ndarray       # (N, 3) unit optical axes in the world
    distance_m: np.ndarray       # (N, N)
    angle_deg: np.ndarray        # (N, N)
    overlap: np.ndarray | None   # (N, N) float32 in [0, 1], row = the query
    positives: np.ndarray        # (N, N) bool
    negatives: np.ndarray        # (N, N) bool
    scale_m: float               # camera spacing: median distance to the 3rd nearest image
    settings: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.image_names)

    def summary(self) -> dict:
        off = ~np.eye(len(self), dtype=bool)
        return {"name": self.name, "n_images": len(self),
                "has_overlap": self.overlap is not None,
                "scale_m": round(float(self.scale_m), 6),
                "mean_positives": round(float(self.positives.sum(1).mean()), 3),
                "mean_negatives": round(float(self.negatives.sum(1).mean()), 3),
                "queries_with_triplets": int((self.positives.any(1)
                                              & self.negatives.any(1)).sum()),
                "pairs": int(off.sum())}


def overlap_matrix(observed: list[set[int] | frozenset | np.ndarray]) -> np.ndarray:
    """(N, N) float32: ``|P_i & P_j| / |P_i|`` (0 for an image that observes nothing)."""
    import scipy.sparse as sp

    ids = [np.unique(np.fromiter(p, np.int64, len(p))) if not isinstance(p, np.ndarray)
           else np.unique(p.astype(np.int64)) for p in observed]
    sizes = np.array([len(p) for p in ids], np.int64)
    flat = np.concatenate(ids + [np.zeros(0, np.int64)])
    _, columns = np.unique(flat, return_inverse=True)
    indptr = np.concatenate([[0], np.cumsum(sizes)])
    incidence = sp.csr_matrix((np.ones(len(columns), np.float64), columns.ravel(), indptr),
                              shape=(len(ids), max(1, int(columns.max(initial=-1)) + 1)))
    shared = (incidence @ incidence.T).toarray()
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(sizes[:, None] > 0, shared / np.maximum(sizes[:, None], 1), 0.0)
    return share.astype(np.float32)


def camera_spacing(centers: np.ndarray, neighbour: int = 3) -> float:
    """Median distance of an image to its ``neighbour``-th nearest other image (metres), the
    length that normalises the Task 1 term: errors count in camera spacings, so that a 300 m
    street and a 40 m square weigh alike."""
    n = len(centers)
    if n < 2:
        return 1.0
    d = np.linalg.norm(centers[:, None] - centers[None], axis=2)
    d[np.arange(n), np.arange(n)] = np.inf
    d.sort(1)
    value = float(np.median(d[:, min(neighbour, n - 1) - 1]))
    # Coincident cameras (a rig, a stationary sequence) must not make the scale vanish.
    return max(value, 0.1)


def build_supervision(dataset: Dataset, observed: dict[str, set[int]] | None = None,
                      params: dict | None = None, roles=("mapping", "query")) -> Supervision:
    """Supervision of one training dataset: its images of ``roles`` with a pose, in dataset
    order. Fine-tuning on an evaluated dataset passes ``roles=("mapping",)``: its queries are
    never trained on.

    ``observed`` maps image names to observed 3D point ids (``read_observations``); images
    missing from it observe nothing. ``params``: the descriptor's parameters (only the
    supervision thresholds are read; defaults otherwise)."""
    p = resolve(dict(params or {}, objective=(params or {}).get("objective") or "localization"))
    bad = sorted(set(roles) - {"mapping", "query"})
    if bad or not roles:
        raise ValueError(f"build_supervision: roles must be among 'mapping', 'query', got "
                         f"{list(roles)!r}")
    images = [im for im in dataset.images if im.pose is not None and im.role in roles]
    if len(images) < 2:
        raise ValueError(f"training dataset {dataset.name!r}: {len(images)} {'/'.join(roles)} "
                         "image(s) with a pose; training needs at least 2")
    qvecs = np.array([im.qvec for im in images])
    centers = dataset.centers(images)
    directions = np.array([viewing_direction(q) for q in qvecs])
    distance, angle = pose_distances(centers, directions, centers, directions)
    overlap = None
    n = len(images)
    off = ~np.eye(n, dtype=bool)
    nearby = (distance <= p["positive_distance_m"]) & (angle < p["positive_angle_deg"])
    far = distance > p["negative_distance_m"]
    if observed is not None:
        unknown = [im.name for im in images if im.name not in observed]
        if len(unknown) == n:
            raise ValueError(f"training dataset {dataset.name!r}: the observations name none of "
                             f"its images (first image: {images[0].name!r}); wrong "
                             "reconstruction folder?")
        overlap = overlap_matrix([observed.get(im.name, set()) for im in images])
        covisible = (overlap > 0) | (overlap.T > 0)
        positives = (nearby | (overlap >= max(p["positive_min_overlap"], 1e-12))) & off
        negatives = far & ~covisible & off
    else:
        positives = nearby & off
        negatives = far & off
    settings = {k: p[k] for k in SUPERVISION_KEYS}
    return Supervision(dataset.name, [im.name for im in images], [im.path for im in images],
                       qvecs, centers, directions, distance, angle, overlap,
                       positives, negatives, camera_spacing(centers), settings)


def read_observations(kapture_root=None, colmap_model=None) -> dict[str, set[int]] | None:
    """Observed 3D point ids by image name from a dataset folder's kaptures (``mapping/`` and
    ``query/``, each with ``reconstruction/observations.txt``: the synthetic scenes' exact
    visibility) or a COLMAP model's tracks; None when neither is given.

    A kapture folder without observations gives None (supervision by pose only): real kapture
    datasets rarely ship them."""
    from pathlib import Path

    from ...formats.kapture import read_observed_points

    if kapture_root is not None and colmap_model is not None:
        raise ValueError("read_observations: give a kapture folder or a COLMAP model, not both")
    if kapture_root is not None:
        root = Path(kapture_root)
        if not root.is_dir():
            raise FileNotFoundError(f"{root}: training dataset folder not found")
        roots = [root / role for role in ("mapping", "query")
                 if (root / role / "reconstruction" / "observations.txt").is_file()]
        if (root / "reconstruction" / "observations.txt").is_file():
            roots.append(root)
        if not roots:
            return None
        observed: dict[str, set[int]] = {}
        for r in roots:
            for name, points in read_observed_points(r).items():
                observed.setdefault(name, set()).update(points)
        return observed
    if colmap_model is not None:
        from ...geometry.sfm import point_observations, read_model
        return point_observations(read_model(colmap_model))
    return None
