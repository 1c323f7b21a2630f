"""Placeholder copies of the paper's datasets: kapture text files of the real sizes, no images.

The paper's grid (config/paper.yaml) needs Aachen Day-Night v1.1, RobotCar Seasons and Baidu
Mall, tens of gigabytes that a test machine does not have. A dry run (``snakemake -n``) reads
only the kapture text files and the query subset lists, so these placeholders let the whole
DAG of the paper's grid be built and timed anywhere. They are laid out as the kapture
downloader and the README's preparation steps leave the real ones::

    <base>/Aachen-Day-Night-v1.1/   mapping/ query/ query_day.txt query_night.txt
    <base>/RobotCar_Seasons-v1/     mapping/ query/ query_day.txt query_night.txt
    <base>/baidu-mall/              mapping/ query/          (queries with poses)

Sizes are the real ones (Aachen v1.1: 6,697 database, 824 day + 191 night queries; RobotCar
Seasons v1: 20,862 database images = 6,954 timestamps x 3 cameras, 11,934 queries = 3,978 x 3;
Baidu Mall: 689 database, 2,292 queries). Image names, cameras and sensor ids follow the real
layouts (Aachen ``db/``, ``sequences/``, ``query/day|night/<phone>/``; RobotCar
``<condition>/<left|rear|right>/<timestamp>.jpg``; Baidu ``<camera folder>/...``); how the images
spread over folders, phones and conditions, and every pose, are made up (plausible: cameras at
eye or roof height, looking horizontally, over an area of the dataset's extent). Importing a
placeholder fails on its missing images, as it should: it exists for dry runs only.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from locbench.formats.dataset import Camera
from locbench.geometry.rigid import look_at, pose_from_center, rotation_to_quaternion
from locbench.infra.io_utils import atomic_write_text
from locbench.formats.kapture import write_kapture


@dataclass(frozen=True)
class PlaceholderSpec:
    """What one placeholder dataset holds; ``query_subsets`` maps subset name -> query count."""
    kind: str
    folder: str
    n_mapping: int
    query_subsets: dict[str, int]
    query_poses: bool

    @property
    def n_query(self) -> int:
        return sum(self.query_subsets.values())


# Keys are the dataset names of config/paper.yaml.
PAPER_DATASETS = {
    "aachen": PlaceholderSpec("aachen", "Aachen-Day-Night-v1.1", 6697, {"day": 824, "night": 191},
                              query_poses=False),
    "robotcar": PlaceholderSpec("robotcar", "RobotCar_Seasons-v1", 20862,
                                {"day": 9282, "night": 2652}, query_poses=False),
    "baidu": PlaceholderSpec("baidu", "baidu-mall", 689, {"all": 2292}, query_poses=True),
}

ROBOTCAR_CAMERAS = ("left", "rear", "right")
# Yaw of each RobotCar camera relative to the driving direction (degrees, counter-clockwise).
ROBOTCAR_YAW = {"left": 90.0, "rear": 180.0, "right": -90.0}
ROBOTCAR_DAY = ("dawn", "dusk", "overcast-summer", "overcast-winter", "rain", "snow", "sun")
ROBOTCAR_NIGHT = ("night", "night-rain")
AACHEN_DB = 4328            # Aachen v1.0 database images (db/); v1.1 added 2,369 sequence frames
AACHEN_DAY_PHONES = ("milestone", "nexus4", "nexus5x")
AACHEN_NIGHT_PHONES = ("milestone", "nexus5x", "nexus5x_additional_night")
BAIDU_PHONES = ("cdm", "lp", "mi", "qf", "sx", "wh", "wj", "wl", "xyf")


class PlaceholderError(ValueError):
    """A placeholder specification that cannot be written (the message names it)."""


def _pose(center, yaw_deg: float, pitch_deg: float = 0.0) -> tuple[float, ...]:
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    direction = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), np.sin(pitch)])
    R = look_at(center, np.asarray(center) + direction)
    return tuple(rotation_to_quaternion(R).tolist() + pose_from_center(R, center).tolist())


def _radial(width: int, height: int, rng) -> Camera:
    focal = float(rng.uniform(0.9, 1.3) * max(width, height))
    return Camera("SIMPLE_RADIAL", width, height,
                  (focal, width / 2.0, height / 2.0, float(rng.uniform(-0.05, 0.05))))


def _aachen(spec: PlaceholderSpec, rng):
    """Every image its own camera, as in the v1.1 COLMAP model and the query intrinsics lists."""
    mapping = {"cameras": {}, "records": [], "poses": {}}
    n_db = min(AACHEN_DB, spec.n_mapping)
    for i in range(spec.n_mapping):
        if i < n_db:
            name, size = f"db/{i + 1}.jpg", (1600, 1200) if i % 3 else (1200, 1600)
        elif i % 2:
            name, size = f"sequences/gopro3_undistorted/frame_{i:05d}.png", (1280, 720)
        else:
            seq = 1 + (i // 300) % 8
            name, size = f"sequences/nexus4_sequences/sequence_{seq}/frame_{i:05d}.png", (1280, 720)
        cam = f"cam_{i:05d}"
        mapping["cameras"][cam] = _radial(*size, rng)
        mapping["records"].append((i, cam, name))
        center = (rng.uniform(-250, 250), rng.uniform(-250, 250), rng.uniform(1.4, 1.8))
        mapping["poses"][(i, cam)] = _pose(center, rng.uniform(0, 360), rng.uniform(-5, 10))
    query = {"cameras": {}, "records": [], "poses": {}, "subsets": {}}
    i = 0
    for subset, phones in (("day", AACHEN_DAY_PHONES), ("night", AACHEN_NIGHT_PHONES)):
        names = []
        for j in range(spec.query_subsets.get(subset, 0)):
            phone = phones[j % len(phones)]
            name = f"query/{subset}/{phone}/IMG_{i:05d}.jpg"
            cam = f"query_{i:05d}"
            query["cameras"][cam] = _radial(*((1600, 1200) if phone == "milestone" else (1280, 960)),
                                            rng)
            query["records"].append((i, cam, name))
            names.append(name)
            i += 1
        query["subsets"][subset] = names
    return mapping, query


def _robotcar_route(n: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Positions and headings (degrees) of ``n`` timestamps along a ~10 km winding route."""
    s = np.linspace(0.0, 10000.0, n)
    heading = np.cumsum(rng.normal(0.0, 0.8, n))           # slowly turning
    step = np.diff(s, prepend=0.0)
    xy = np.cumsum(np.stack([step * np.cos(np.radians(heading)),
                             step * np.sin(np.radians(heading))], 1), 0)
    return xy, heading


def _robotcar(spec: PlaceholderSpec, rng):
    if spec.n_mapping % 3 or spec.n_query % 3:
        raise PlaceholderError(f"{spec.folder}: image counts must be multiples of 3 (one image per "
                               f"camera {', '.join(ROBOTCAR_CAMERAS)} and timestamp), got "
                               f"{spec.n_mapping} database and {spec.n_query} query images")
    cameras = {cam: Camera("PINHOLE", 1024, 1024, (400.0, 400.0, 500.1, 511.5))
               for cam in ROBOTCAR_CAMERAS}
    mapping = {"cameras": cameras, "records": [], "poses": {}}
    n_ts = spec.n_mapping // 3
    xy, heading = _robotcar_route(n_ts, rng)
    t0 = 1417176458999821                                   # microseconds, as the real names
    for k in range(n_ts):
        ts = t0 + 250000 * k
        for cam in ROBOTCAR_CAMERAS:
            mapping["records"].append((ts, cam, f"overcast-reference/{cam}/{ts}.jpg"))
            center = (xy[k, 0], xy[k, 1], 2.0)
            mapping["poses"][(ts, cam)] = _pose(center, heading[k] + ROBOTCAR_YAW[cam])
    query = {"cameras": cameras, "records": [], "poses": {},
             "subsets": {subset: [] for subset in spec.query_subsets}}
    night_triplets = spec.query_subsets.get("night", 0) // 3
    day_triplets = spec.query_subsets.get("day", 0) // 3
    conditions = ([ROBOTCAR_NIGHT[k % len(ROBOTCAR_NIGHT)] for k in range(night_triplets)]
                  + [ROBOTCAR_DAY[k % len(ROBOTCAR_DAY)] for k in range(day_triplets)])
    t1 = 1418235223450115
    for k, condition in enumerate(conditions):
        ts = t1 + 250000 * k
        subset = "night" if condition in ROBOTCAR_NIGHT else "day"
        for cam in ROBOTCAR_CAMERAS:
            name = f"{condition}/{cam}/{ts}.jpg"
            query["records"].append((ts, cam, name))
            query["subsets"][subset].append(name)
    return mapping, query


def _baidu(spec: PlaceholderSpec, rng):
    mapping = {"cameras": {}, "records": [], "poses": {}}
    for cam in ("nikon5300a", "nikon5300b"):
        mapping["cameras"][cam] = Camera("PINHOLE", 1824, 1216, (1520.0, 1520.0, 912.0, 608.0))
    for i in range(spec.n_mapping):
        folder, cam = ("00", "nikon5300a") if i % 2 == 0 else ("01", "nikon5300b")
        mapping["records"].append((i, cam, f"{folder}/{cam}_{i:04d}.jpg"))
        # Database images parallel or perpendicular to the mall's main corridor.
        center = (rng.uniform(0, 240), rng.uniform(-12, 12), 1.6)
        mapping["poses"][(i, cam)] = _pose(center, 90.0 * rng.integers(0, 4))
    query = {"cameras": {}, "records": [], "poses": {}, "subsets": {}}
    for phone in BAIDU_PHONES:
        query["cameras"][phone] = Camera("PINHOLE", 1280, 960, (1100.0, 1100.0, 640.0, 480.0))
    names = []
    for j in range(spec.n_query):
        phone = BAIDU_PHONES[j % len(BAIDU_PHONES)]
        ts = spec.n_mapping + j
        name = f"{phone}/{phone}_{j:04d}.jpg"
        query["records"].append((ts, phone, name))
        if spec.query_poses:
            center = (rng.uniform(0, 240), rng.uniform(-12, 12), rng.uniform(1.2, 1.8))
            query["poses"][(ts, phone)] = _pose(center, rng.uniform(0, 360), rng.uniform(-15, 15))
        names.append(name)
    query["subsets"]["all"] = names
    return mapping, query


BUILDERS = {"aachen": _aachen, "robotcar": _robotcar, "baidu": _baidu}
SUBSETS = {"aachen": {"day", "night"}, "robotcar": {"day", "night"}, "baidu": {"all"}}


def write_placeholder(root: str | os.PathLike, spec: PlaceholderSpec, seed: int = 0) -> dict:
    """Write one placeholder dataset into ``root``; returns a summary (counts, subset files).

    Subset lists ``query_<subset>.txt`` are written beside ``mapping/`` and ``query/`` unless the
    only subset is ``all`` (then the dataset needs no ``subsets`` entry).
    """
    if spec.kind not in BUILDERS:
        raise PlaceholderError(f"placeholder kind {spec.kind!r} unknown; known: "
                               f"{', '.join(BUILDERS)}")
    if not spec.query_subsets or not set(spec.query_subsets) <= SUBSETS[spec.kind]:
        raise PlaceholderError(f"{spec.folder}: query subsets of a {spec.kind} placeholder are "
                               f"{sorted(SUBSETS[spec.kind])}, got {sorted(spec.query_subsets)}")
    if spec.n_mapping < 2 or spec.n_query < 1:
        raise PlaceholderError(f"{spec.folder}: needs at least 2 database and 1 query images, "
                               f"got {spec.n_mapping} and {spec.n_query}")
    rng = np.random.default_rng([seed, sorted(BUILDERS).index(spec.kind)])
    mapping, query = BUILDERS[spec.kind](spec, rng)
    root = Path(root)
    write_kapture(root / "mapping", mapping["cameras"], mapping["records"], mapping["poses"])
    write_kapture(root / "query", query["cameras"], query["records"],
                  query["poses"] if spec.query_poses else {})
    subset_files = {}
    if set(query["subsets"]) != {"all"}:
        for subset, names in query["subsets"].items():
            subset_files[subset] = f"query_{subset}.txt"
            atomic_write_text(root / subset_files[subset], "".join(f"{n}\n" for n in names))
    return {"root": str(root), "n_mapping": len(mapping["records"]),
            "n_query": len(query["records"]),
            "subsets": {s: len(n) for s, n in query["subsets"].items()},
            "subset_files": subset_files}


def write_paper_placeholders(base: str | os.PathLike, seed: int = 0,
                             specs: dict[str, PlaceholderSpec] | None = None) -> dict[str, dict]:
    """Write every placeholder of ``specs`` (default: the paper's three) under ``base``."""
    specs = PAPER_DATASETS if specs is None else specs
    return {name: write_placeholder(Path(base) / spec.folder, spec, seed)
            for name, spec in specs.items()}
