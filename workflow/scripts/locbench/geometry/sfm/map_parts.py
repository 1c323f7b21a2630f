"""Spatial parts of the global map (Task 2b), so that each part is triangulated by a job whose
memory is bounded by the part, and how a query chooses among the parts.

**The split.** The database images with a pose are cut into ``parts`` spatially compact cores
by recursive bisection at the median along the principal axis of their camera centres: a set
of images to cut into n parts is projected on the leading eigenvector of its centres'
covariance, ordered by (projection, dataset order), and cut after round(len * floor(n/2) / n)
images; each side is cut again into floor(n/2) and ceil(n/2) parts. The cores are therefore
disjoint, cover every posed database image, hold the same number of images within one image
(what bounds a job's memory, unlike k-means, whose clusters follow the capture density), are
compact (each cut is a plane across the longest spread of its set: along a route the cuts fall
across it, as RobotCar Seasons' 49 reference submodels do), and are deterministic: no random
seed, the same poses give the same parts on every machine (ties in the projection go by
dataset order; the eigenvector's sign is fixed by its largest component).

**The overlap.** A part is its core plus every database image whose camera centre lies within
``overlap_m`` of a camera centre of the core, so that a query near a border, whose retrieved
images straddle it, still finds a whole map around it in the part. The default margin (25 m)
is the pose relevance radius (``relevance.max_distance_m``): a database image relevant to a
query at a core's border lies in that part.

A part's map pairs are the map pairs with both images in the part.

**Choosing the part of a query (Task 2b, no ground truth).** For each k, a query is localized
in every part that holds at least one of its top-k retrieved images, each part using the
retrieved images it holds, and the pose with the most PnP inliers is kept; parts are tried in
the order (most of the top k held, lowest part number), which also breaks ties of inliers, and
when no part localizes the query its failure is the first part's (the part holding most of
its top k). Why not only the part holding most of the top k: with overlapping parts, a query's
top k spread over two parts more often than not near a border, and its majority part may hold
the images that do not see it (a wrong retrieval, far away, counts as much as a right one). The
part with most inliers is never worse in inliers than the majority part, which it includes;
it reads only the query's own matches and ranking, never its pose; and it costs one more PnP
per part touched, a small share of a Task 2b job (seconds per query at 20k keypoints), which
is itself under 1% of the grid's CPU-hours. The chosen part of every query and k is written
beside the shard's poses (``shards/<part>_map_parts.csv``).
"""
from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ...formats.dataset import Dataset
from ...infra.sharding import part_names

PARTITION_METHOD = "principal-axis median bisection"


@dataclass(frozen=True)
class MapPartition:
    """Cores (disjoint, covering) and members (core + overlap margin) of every part, each a
    list of database image names in dataset order; part i (1-based) is named ``i``of``n``."""
    cores: tuple[tuple[str, ...], ...]
    members: tuple[tuple[str, ...], ...]
    overlap_m: float

    @property
    def count(self) -> int:
        return len(self.cores)

    @property
    def names(self) -> list[str]:
        return part_names(self.count)

    def index_of(self, part: str) -> int:
        try:
            return self.names.index(part)
        except ValueError:
            raise ValueError(f"no map part {part!r}: the partition has {self.names}") from None

    def members_of(self, part: str) -> tuple[str, ...]:
        return self.members[self.index_of(part)]

    def pairs_of(self, part: str, pairs: Sequence[tuple[str, str]]) -> list[tuple[str, str]]:
        """The map pairs with both images in ``part`` (in the given order)."""
        inside = set(self.members_of(part))
        return [p for p in pairs if p[0] in inside and p[1] in inside]

    def parts_to_try(self, retrieved: Sequence[str]) -> list[str]:
        """The parts holding at least one of ``retrieved``, in the order a query tries them:
        most of the retrieved images held first, then the lowest part number."""
        wanted = set(retrieved)
        if not hasattr(self, "_sets"):
            object.__setattr__(self, "_sets", [frozenset(m) for m in self.members])
        held = [(len(wanted & members), i) for i, members in enumerate(self._sets)]
        order = sorted((-n, i) for n, i in held if n > 0)
        return [self.names[i] for _, i in order]

    # -- file ---------------------------------------------------------------------------------

    def to_json(self) -> dict:
        return {"method": PARTITION_METHOD, "parts": self.count, "overlap_m": self.overlap_m,
                "core_images": [len(c) for c in self.cores],
                "member_images": [len(m) for m in self.members],
                "cores": [list(c) for c in self.cores],
                "members": [list(m) for m in self.members]}

    def write(self, path: str | os.PathLike) -> None:
        from ...infra.io_utils import atomic_write_text

        atomic_write_text(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def read(cls, path: str | os.PathLike) -> "MapPartition":
        with open(path) as f:
            data = json.load(f)
        try:
            cores, members = data["cores"], data["members"]
            overlap = float(data["overlap_m"])
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"{path}: not a map partition (maps/partition.json of "
                             f"map_partition): {error}") from error
        if len(cores) != len(members) or not cores:
            raise ValueError(f"{path}: {len(cores)} cores but {len(members)} member lists")
        return cls(tuple(tuple(c) for c in cores), tuple(tuple(m) for m in members), overlap)


def _principal_axis(points: np.ndarray) -> np.ndarray:
    centred = points - points.mean(axis=0)
    values, vectors = np.linalg.eigh(centred.T @ centred)
    axis = vectors[:, int(np.argmax(values))]
    return axis if axis[int(np.argmax(np.abs(axis)))] >= 0 else -axis


def _bisect(order: np.ndarray, centers: np.ndarray, parts: int) -> list[np.ndarray]:
    """``order`` (indices into ``centers``) cut into ``parts`` cores, each in index order."""
    if parts == 1 or len(order) <= 1:
        return [np.sort(order)] + [np.zeros(0, np.int64)] * (parts - 1)
    left_parts = parts // 2
    axis = _principal_axis(centers[order])
    projection = centers[order] @ axis
    ranked = order[np.lexsort((order, projection))]
    cut = int(round(len(order) * left_parts / parts))
    return (_bisect(ranked[:cut], centers, left_parts)
            + _bisect(ranked[cut:], centers, parts - left_parts))


def partition_centers(names: Sequence[str], centers, parts: int,
                      overlap_m: float) -> MapPartition:
    """Split images (``names``, camera ``centers`` (N, 3), in dataset order) into ``parts``
    compact cores by principal-axis median bisection, each extended by ``overlap_m`` (module
    docstring)."""
    from scipy.spatial import cKDTree

    centers = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    if len(names) != len(centers):
        raise ValueError(f"partition: {len(names)} names but {len(centers)} centres")
    if int(parts) < 1:
        raise ValueError(f"partition: parts must be >= 1, got {parts}")
    if overlap_m < 0 or not np.isfinite(overlap_m):
        raise ValueError(f"partition: overlap_m must be >= 0, got {overlap_m}")
    if len(names) < 2 * int(parts):
        raise ValueError(f"partition: {len(names)} posed database images cannot make "
                         f"{parts} map parts of at least two images each")
    if not np.all(np.isfinite(centers)):
        raise ValueError("partition: non-finite camera centres")
    cores = _bisect(np.arange(len(names)), centers, int(parts))
    tree = cKDTree(centers)
    members = []
    for core in cores:
        near = tree.query_ball_point(centers[core], r=float(overlap_m))
        inside = np.unique(np.concatenate([core] + [np.asarray(n, np.int64) for n in near]))
        members.append(inside)
    return MapPartition(tuple(tuple(names[i] for i in c) for c in cores),
                        tuple(tuple(names[i] for i in m) for m in members), float(overlap_m))


def partition_dataset(dataset: Dataset, parts: int, overlap_m: float) -> MapPartition:
    """The map parts of a dataset's database images with a pose (those a map can hold)."""
    posed = [im for im in dataset.mapping if im.pose is not None]
    return partition_centers([im.name for im in posed], dataset.centers(posed), parts,
                             overlap_m)
