"""Ground-truth relevance of database images to queries (for P@k / R@k).

Two definitions, as in the paper:

- **pose** (supplementary, after Torii et al. PAMI'15): "taken within 25 meters from each other
  and the camera orientations are less than 45 degrees apart". Two readings of "orientations
  apart" (``ANGLES``): ``optical_axis``, the angle between the two optical axes (camera +z in
  world coordinates, ``geometry.viewing_direction``; roll about the axis does not count), and
  ``rotation``, the angle of the full relative rotation ``arccos((trace(R_q^T R_i) - 1) / 2)``,
  as the authors' pairing code (kapture-localization) computes it. Edges: distance ``<= 25 m``
  is within, angle ``< 45 deg`` is relevant ("less than"); exactly 45 deg is not.
- **covisibility** (main paper, after Radenovic et al.): IoU of the sets of 3D points the two
  images observe; relevant iff IoU > 0, i.e. at least one shared point.

Relevance file, ``results/{dataset}/relevance/{kind}.h5``::

    query_names  utf-8 (Q,)   db_names utf-8 (N,)
    relevant     bool (Q, N)  (stored as uint8, gzip)
    extra/<key>  arrays (e.g. iou float32 (Q, N), distance_m, angle_deg); scalars as attributes
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import h5py
import numpy as np
import scipy.sparse as sp

from ..geometry.rigid import viewing_direction
from ..infra.io_utils import atomic_path

STRING = h5py.string_dtype("utf-8")


class RelevanceError(ValueError):
    """Bad relevance input or file; the message names the file or parameter."""


@dataclass
class Relevance:
    query_names: list[str]
    db_names: list[str]
    relevant: np.ndarray  # (Q, N) bool
    extra: dict = field(default_factory=dict)

    @property
    def n_relevant(self) -> np.ndarray:
        return self.relevant.sum(axis=1)


def _unit_rows(v, name: str) -> np.ndarray:
    v = np.asarray(v, np.float64).reshape(-1, 3)
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    if not np.all(np.isfinite(v)) or np.any(norm < 1e-12):
        raise RelevanceError(f"{name}: viewing directions must be finite non-zero 3-vectors")
    return v / norm


ANGLES = ("optical_axis", "rotation")


def relative_rotation_angles_deg(query_rotations, db_rotations) -> np.ndarray:
    """(Q, N) angles in degrees of the relative rotations R_q^T R_i (world-to-camera R)."""
    qr = np.asarray(query_rotations, np.float64).reshape(-1, 3, 3)
    dr = np.asarray(db_rotations, np.float64).reshape(-1, 3, 3)
    trace = np.einsum("qij,dij->qd", qr, dr)  # trace(R_q^T R_i) = sum of elementwise products
    return np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))


def pose_distances(query_centers, query_dirs, db_centers, db_dirs
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Centre distances in metres and optical-axis angles in degrees, both (Q, N) float64."""
    qc = np.asarray(query_centers, np.float64).reshape(-1, 3)
    dc = np.asarray(db_centers, np.float64).reshape(-1, 3)
    if not (np.all(np.isfinite(qc)) and np.all(np.isfinite(dc))):
        raise RelevanceError("camera centres must be finite")
    qd, dd = _unit_rows(query_dirs, "query directions"), _unit_rows(db_dirs, "database directions")
    if len(qd) != len(qc) or len(dd) != len(dc):
        raise RelevanceError(f"{len(qc)} query centres but {len(qd)} directions, or {len(dc)} "
                             f"database centres but {len(dd)} directions")
    distance = np.empty((len(qc), len(dc)))
    angle = np.empty((len(qc), len(dc)))
    # Differences rather than |a|^2 + |b|^2 - 2ab: exact enough to decide 24.9 vs 25.1 m edges.
    step = max(1, 2_000_000 // max(1, len(dc)))
    for start in range(0, len(qc), step):
        stop = start + step
        distance[start:stop] = np.linalg.norm(qc[start:stop, None] - dc[None], axis=2)
        angle[start:stop] = np.degrees(np.arccos(np.clip(qd[start:stop] @ dd.T, -1.0, 1.0)))
    return distance, angle


def pose_relevance(query_centers, query_dirs, db_centers, db_dirs,
                   max_distance_m: float, max_angle_deg: float) -> np.ndarray:
    """Relevant (Q, N) iff centre distance <= max_distance_m and axis angle < max_angle_deg."""
    if not (max_distance_m >= 0 and 0 <= max_angle_deg <= 180):
        raise RelevanceError(f"pose relevance thresholds must be max_distance_m >= 0 and "
                             f"0 <= max_angle_deg <= 180, got {max_distance_m}, {max_angle_deg}")
    distance, angle = pose_distances(query_centers, query_dirs, db_centers, db_dirs)
    return (distance <= max_distance_m) & (angle < max_angle_deg)


def dataset_pose_relevance(dataset, max_distance_m: float, max_angle_deg: float,
                           angle: str = "optical_axis"
                           ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Pose relevance of a Dataset's queries (needs their poses), with the angle between
    optical axes or of the relative rotation (``ANGLES``); returns (relevant, extra)."""
    if angle not in ANGLES:
        raise RelevanceError(f"pose relevance: angle must be one of {ANGLES}, got {angle!r}")
    missing = [q.name for q in dataset.queries if q.pose is None]
    if missing:
        raise RelevanceError(f"dataset {dataset.name!r}: pose relevance needs query poses; "
                             f"{len(missing)} queries have none (first: {missing[0]!r})")
    queries, mapping = dataset.queries, dataset.mapping
    qdirs = np.array([viewing_direction(im.qvec) for im in queries]).reshape(-1, 3)
    ddirs = np.array([viewing_direction(im.qvec) for im in mapping]).reshape(-1, 3)
    distance, degrees = pose_distances(dataset.centers(queries), qdirs, dataset.centers(mapping),
                                       ddirs)
    if angle == "rotation":
        degrees = relative_rotation_angles_deg([im.rotation for im in queries],
                                               [im.rotation for im in mapping])
    relevant = (distance <= max_distance_m) & (degrees < max_angle_deg)
    return relevant, {"distance_m": distance.astype(np.float32),
                      "angle_deg": degrees.astype(np.float32), "angle": angle,
                      "max_distance_m": float(max_distance_m),
                      "max_angle_deg": float(max_angle_deg)}


def _point_ids(points) -> np.ndarray:
    ids = np.fromiter(points, np.int64, len(points))
    # A list may repeat an id; a repeated id must not count twice in the intersection.
    return ids if isinstance(points, (set, frozenset)) else np.unique(ids)


def covisibility_relevance(query_points: list[set[int]], db_points: list[set[int]]
                           ) -> tuple[np.ndarray, np.ndarray]:
    """(relevant bool (Q, N), IoU float32 (Q, N)) of observed 3D point sets.

    Intersections come from one sparse product of the image x point incidence matrices, so
    thousands of images with thousands of points each stay cheap. Two empty sets have IoU 0.
    """
    query_points = [_point_ids(p) for p in query_points]
    db_points = [_point_ids(p) for p in db_points]
    q_size = np.array([len(p) for p in query_points], np.int64)
    d_size = np.array([len(p) for p in db_points], np.int64)
    flat = np.concatenate(query_points + db_points + [np.zeros(0, np.int64)])
    # Point ids can be anything (kapture ids, hashes): compact them to columns 0..P-1.
    unique, columns = np.unique(flat, return_inverse=True)
    n_points = max(1, len(unique))
    n_q = int(q_size.sum())

    def incidence(cols, sizes):
        indptr = np.concatenate([[0], np.cumsum(sizes)])
        return sp.csr_matrix((np.ones(len(cols), np.int32), cols, indptr),
                             shape=(len(sizes), n_points))

    A = incidence(columns[:n_q], q_size)
    B = incidence(columns[n_q:], d_size)
    intersection = (A @ B.T).toarray()
    union = q_size[:, None] + d_size[None, :] - intersection
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, intersection / np.maximum(union, 1), 0.0)
    return intersection > 0, iou.astype(np.float32)


def write_relevance(path: str | os.PathLike, query_names, db_names, relevant,
                    extra: dict | None = None) -> None:
    relevant = np.asarray(relevant, bool)
    query_names, db_names = list(query_names), list(db_names)
    if relevant.shape != (len(query_names), len(db_names)):
        raise RelevanceError(f"{path}: relevance has shape {relevant.shape}, expected "
                             f"({len(query_names)}, {len(db_names)})")
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        h5.create_dataset("query_names", data=np.array(query_names, dtype=object), dtype=STRING)
        h5.create_dataset("db_names", data=np.array(db_names, dtype=object), dtype=STRING)
        h5.create_dataset("relevant", data=relevant.astype(np.uint8), compression="gzip")
        group = h5.create_group("extra")
        for key, value in (extra or {}).items():
            if np.ndim(value) == 0 or isinstance(value, str):
                group.attrs[key] = value
            else:
                group.create_dataset(key, data=np.asarray(value), compression="gzip")


def read_relevance(path: str | os.PathLike) -> Relevance:
    try:
        with h5py.File(path, "r") as h5:
            names = [[v.decode() if isinstance(v, bytes) else str(v) for v in h5[key][()]]
                     for key in ("query_names", "db_names")]
            relevant = h5["relevant"][()].astype(bool)
            extra = {}
            if "extra" in h5:
                extra.update({k: (v.item() if hasattr(v, "item") else v)
                              for k, v in h5["extra"].attrs.items()})
                extra.update({k: h5["extra"][k][()] for k in h5["extra"]})
    except (OSError, KeyError) as error:
        raise RelevanceError(f"{path}: not a readable relevance file: {error}") from error
    if relevant.shape != (len(names[0]), len(names[1])):
        raise RelevanceError(f"{path}: relevance shape {relevant.shape} does not match "
                             f"{len(names[0])} queries x {len(names[1])} database images")
    return Relevance(names[0], names[1], relevant, extra)
