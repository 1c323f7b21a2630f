"""Scale benchmark: one job of each heavy stage at three sizes, its peak memory and time, fitted
and extrapolated to the paper's per-job sizes (config/paper.yaml's ``shards``).

    python -m tools.perf.scale --out results/scale [--quick] [--threads N]

Data are generated (no dataset needed): a straight street of posed cameras (1024 x 768,
f = 800 px) facing a wall of 3D points, each image's keypoints the projections of the points it
sees (a ``track_fraction`` of its budget) plus random keypoints, descriptors a per-point random
unit vector plus noise (so that the real matcher finds the true matches) or random; matches of
the pairs the stages read are generated from the geometry (verified: a few hundred to two
thousand inliers per pair, 20% outliers). Every stage is the library's own function
(locbench.stages.*, or the function a stage calls), run in a forkserver child (memory.py) that
reports its peak resident set and work time:

- extract_local_features: R2D2 at the paper's setting (float32, pyramid 256..1024 px, 20k
  budget) on Strecha images (../shared/data/strecha); batch of 1 image, so that its memory
  shown flat in the shard size is the streaming writer's; a batch of 32 adds 32 images'
  features (analytic);
- match_features: pairs of one map part at 4,000 keypoints (three pair counts) and at three
  keypoint counts (the FLOP law N^2 fitted: matching extrapolates by keypoint products);
- query_ransac: two-view RANSAC of query pairs (verify_query_pairs_by_ransac, part of
  match_retrieval_pairs) on generated matches of 20k-keypoint images;
- localize_local_sfm: a Task 2a shard at k = 50 (three query counts) and at k = 5, 10, 20;
- localize_global_map: a Task 2b shard at every k of the grid (three query counts), and the
  map index's memory at three map sizes (MapIndex.read: what a Task 2b job holds of the map);
- build_global_map: the map of 3 sizes at 20k keypoints and 50 pairs per image (``global_map``),
  and one part of it (``global_map_part``: build_global_map_part, matched keypoints only) at 3
  part sizes, at a high matched share, and through the exact path, on CPU time;
- retrieval_pairs: the fourth descriptor's job (four rankings, k = 50) at three query counts of
  RobotCar's 20,862 database names.

Each quantity is fitted affine in the stage's size (y = a + b x, least squares; the residual at
each measured point is written beside it) and extrapolated to the paper's per-job size; the
markdown table says per stage and dataset whether a job meets 16 GB and 12 h at the threads the
SLURM profile gives the rule. Writes ``scale.csv`` (every measured point), ``scale_fits.csv``,
``scale_jobs.csv`` / ``scale_jobs.md`` (the paper's jobs) and ``scale.json`` (the fits, read by
projection.py's ``project_from_scale``).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import REPO

GB = 1e9
TARGET_MEMORY_GB = 16.0
TARGET_HOURS = 12.0
WIDTH, HEIGHT, FOCAL = 1024, 768, 800.0
WALL_DEPTH_M = 20.0
SPACING_M = 0.5  # between database cameras: 50 neighbours overlap by half or more
OUTLIER_SHARE = 0.2  # of a generated pair's matches
TASK2A_KS = (3, 4, 5, 10, 20, 50)
TASK2B_KS = (1, 2, 3, 4, 5, 10, 20, 50)
PROFILE = "profiles/slurm/config.v8+.yaml"


# -- fits ------------------------------------------------------------------------------------------

@dataclass
class Fit:
    """y = a + b x, least squares over the measured points, with each point's residual."""
    a: float
    b: float
    x: list
    y: list

    @classmethod
    def of(cls, x, y) -> "Fit":
        x, y = np.asarray(x, float), np.asarray(y, float)
        if len(x) < 2 or np.ptp(x) == 0:
            return cls(float(np.mean(y)), 0.0, x.tolist(), y.tolist())
        b, a = np.polyfit(x, y, 1)
        return cls(float(a), float(b), x.tolist(), y.tolist())

    def __call__(self, x) -> float:
        return float(self.a + self.b * x)

    @property
    def residuals(self) -> list:
        """(measured - fitted) / measured at each point."""
        return [(yi - self(xi)) / yi if yi else 0.0 for xi, yi in zip(self.x, self.y)]

    @property
    def max_residual(self) -> float:
        return max((abs(r) for r in self.residuals), default=0.0)

    def text(self, unit: str, per: str) -> str:
        return (f"{self.a:.4g} {unit} + {self.b:.4g} {unit}/{per}; residuals "
                + ", ".join(f"{100 * r:+.0f}%" for r in self.residuals))


def fit_power(x, y) -> tuple[float, float]:
    """(c, p) of y = c x^p, least squares in log-log (the matcher's keypoint law)."""
    p, logc = np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)
    return float(math.exp(logc)), float(p)


# -- the generated street ----------------------------------------------------------------------------

@dataclass
class Street:
    """Database cameras every SPACING_M along x, queries between them, all facing +z at a
    wall of points; image i's keypoints are the points it sees first, then random ones."""
    n_db: int
    n_query: int
    keypoints: int
    dim: int = 128
    track_fraction: float = 0.12
    seed: int = 0
    points: np.ndarray = field(init=False, repr=False)
    point_desc: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        rng = np.random.default_rng(self.seed)
        half_w = WALL_DEPTH_M * WIDTH / 2 / FOCAL
        half_h = WALL_DEPTH_M * HEIGHT / 2 / FOCAL
        x0, x1 = -half_w - 1, (self.n_db - 1) * SPACING_M + half_w + 1
        density = self.track_fraction * self.keypoints / (4 * half_w * half_h)
        n = int(density * (x1 - x0) * 2 * half_h)
        self.points = np.stack([rng.uniform(x0, x1, n), rng.uniform(-half_h, half_h, n),
                                WALL_DEPTH_M + rng.uniform(-3, 3, n)], axis=1)
        self.point_desc = rng.standard_normal((n, self.dim)).astype(np.float32)
        self.point_desc /= np.linalg.norm(self.point_desc, axis=1, keepdims=True)

    def names(self):
        return ([f"db/{i:05d}.jpg" for i in range(self.n_db)]
                + [f"query/{j:05d}.jpg" for j in range(self.n_query)])

    def center(self, index: int) -> np.ndarray:
        if index < self.n_db:
            return np.array([index * SPACING_M, 0.0, 0.0])
        j = index - self.n_db  # queries spread over the street, off the database's line
        span = max(1, self.n_db - 1) * SPACING_M
        return np.array([(j + 0.5) * span / max(1, self.n_query), 0.3, -1.0])

    def observed(self, index: int):
        """(point ids, pixel coordinates) of the points image ``index`` sees."""
        rel = self.points - self.center(index)
        uv = FOCAL * rel[:, :2] / rel[:, 2:3] + np.array([WIDTH / 2, HEIGHT / 2])
        seen = np.flatnonzero((uv[:, 0] >= 0) & (uv[:, 0] < WIDTH) & (uv[:, 1] >= 0)
                              & (uv[:, 1] < HEIGHT) & (rel[:, 2] > 0))
        return seen, uv[seen]

    def features(self, index: int):
        from locbench.formats.features_io import LocalFeatures

        rng = np.random.default_rng(self.seed * 100003 + index + 1)
        ids, uv = self.observed(index)
        ids, uv = ids[:self.keypoints], uv[:self.keypoints]
        extra = self.keypoints - len(ids)
        kp = np.concatenate([uv + rng.normal(0, 0.5, uv.shape),
                             rng.uniform([0, 0], [WIDTH, HEIGHT], (extra, 2))]).astype(np.float32)
        desc = np.concatenate([self.point_desc[ids] + rng.normal(
            0, 0.15 / math.sqrt(self.dim), (len(ids), self.dim)).astype(np.float32),
            rng.standard_normal((extra, self.dim)).astype(np.float32)])
        desc /= np.linalg.norm(desc, axis=1, keepdims=True)
        return LocalFeatures(kp, desc.astype(np.float32),
                             rng.uniform(0, 1, self.keypoints).astype(np.float32)), ids

    def write(self, folder: Path) -> dict:
        """dataset.json and features.h5 under ``folder``; returns their paths and each image's
        observed point ids (keypoint i of an image is its i-th observed point)."""
        from locbench.formats.dataset import Camera, Dataset, Image
        from locbench.formats.features_io import LocalFeatureWriter

        folder.mkdir(parents=True, exist_ok=True)
        camera = Camera("PINHOLE", WIDTH, HEIGHT, (FOCAL, FOCAL, WIDTH / 2, HEIGHT / 2))
        images, observed = [], {}
        features = folder / "features.h5"
        with LocalFeatureWriter(features, {"feature": "generated", "kind": "generated",
                                           "descriptor_dim": self.dim}) as writer:
            for i, name in enumerate(self.names()):
                local, ids = self.features(i)
                writer.write(name, local)
                observed[name] = ids
                c = self.center(i)
                images.append(Image(name, "mapping" if i < self.n_db else "query",
                                    str(folder / name), "cam", (1.0, 0.0, 0.0, 0.0, *(-c)),
                                    () if i < self.n_db else ("all",)))
        dataset = folder / "dataset.json"
        Dataset(f"scale-{self.n_db}", {"cam": camera}, images, ["all"]).write(dataset)
        return {"dataset": str(dataset), "features": str(features), "observed": observed}


def pair_matches(observed: dict, pairs, seed: int = 0, max_matches: int | None = None):
    """Verified PairMatches of ``pairs`` from the geometry: the keypoints of the points both
    images see (inliers), plus OUTLIER_SHARE random pairs of keypoints (outliers)."""
    from locbench.formats.features_io import build_pair_matches

    rng = np.random.default_rng(seed)
    per, scores, inl = [], [], []
    for a, b in pairs:
        ia, ib = observed[a], observed[b]
        common, pa, pb = np.intersect1d(ia, ib, assume_unique=True, return_indices=True)
        m = np.stack([pa, pb], axis=1)
        if max_matches is not None and len(m) > max_matches:
            m = m[rng.choice(len(m), max_matches, replace=False)]
        n_out = int(len(m) * OUTLIER_SHARE / (1 - OUTLIER_SHARE))
        out = np.stack([rng.integers(0, max(1, len(ia)), n_out),
                        rng.integers(0, max(1, len(ib)), n_out)], axis=1)
        per.append(np.concatenate([m, out]).astype(np.int32))
        scores.append(np.ones(len(per[-1]), np.float32))
        inl.append(np.r_[np.ones(len(m), bool), np.zeros(n_out, bool)])
    return build_pair_matches(list(pairs), per, scores, inl)


def neighbour_pairs(names: list[str], per_side: int) -> list[tuple[str, str]]:
    return [(names[i], names[j]) for i in range(len(names))
            for j in range(i + 1, min(len(names), i + per_side + 1))]


# -- the children's work (module-level: memory.py's child finds them by name) ----------------------

def _config(paper: bool = True) -> dict:
    from .projection import load_paper_config
    from .timings import load_config

    config = load_config(REPO)
    return load_paper_config(REPO, config) if paper else config


def work_extract(dataset, features, params, part, threads, batch) -> None:
    from locbench import stages
    from locbench.infra.options import FeatureSpec
    from locbench.stages import features as feature_stage

    feature_stage.IMAGES_PER_BATCH = int(batch)
    stages.extract_local_features(dataset=dataset, features=features,
                                  feature=FeatureSpec("r2d2", "r2d2", params), part=part,
                                  threads=threads)


def work_match(dataset, features, pairs, matches, threads) -> None:
    from locbench import stages
    from locbench.wiring.stage_options import stage_options

    # The generated features are matched as SIFT is, by mutual nearest neighbours.
    stages.match_features(dataset=dataset, features=features, pairs=pairs, matches=matches,
                          **stage_options("match_features", _config(), feature="sift"),
                          feature="generated", verify_queries_with_poses=False, threads=threads)


def work_ransac(dataset, features, matches) -> None:
    from locbench.formats.dataset import Dataset
    from locbench.formats.features_io import LocalFeatureReader, read_matches
    from locbench.matching.verification import verify_query_pairs_by_ransac
    from locbench.wiring.stage_options import stage_options

    options = stage_options("match_features", _config(), feature="sift")["options"]
    data, matched = Dataset.read(dataset), read_matches(matches)
    inlier = np.ones(len(matched.matches), bool)
    with LocalFeatureReader(features) as reader:
        verify_query_pairs_by_ransac(data, reader, matched, inlier,
                                     options.query_ransac_threshold_px, options.query_min_inliers)


def work_task2(task, dataset, features, ranking, matches, ks, part, folder, index=None) -> None:
    from .memory import localize_shard

    localize_shard(task, _config(), index, dataset=dataset, features=features, ranking=ranking,
                   matches=matches, ks=list(ks), descriptor="generated", feature="generated",
                   poses=f"{folder}/poses-{task}.csv", part=part)


def work_map_index(index) -> None:
    from locbench.geometry.sfm import MapIndex

    MapIndex.read(index)


def work_global_map(dataset, features, pairs, matches, folder, threads) -> None:
    from locbench import stages
    from locbench.wiring.stage_options import stage_options

    stages.build_global_map(dataset=dataset, features=features, pairs=pairs, matches=matches,
                            model=f"{folder}/model", stats=f"{folder}/stats.json",
                            index=f"{folder}/index.npz", feature="generated",
                            **stage_options("build_global_map", _config()), threads=threads)


def work_global_map_part(dataset, features, pairs, matches, partition, folder, threads) -> None:
    from locbench import stages
    from locbench.wiring.stage_options import stage_options

    stages.build_global_map_part(dataset=dataset, features=features, pairs=pairs,
                                 matches=matches, partition=partition, part="1of1",
                                 model=f"{folder}/model", stats=f"{folder}/stats.json",
                                 index=f"{folder}/index.npz", feature="generated",
                                 **stage_options("build_global_map_part", _config()),
                                 threads=threads)


def work_retrieval_pairs(map_pairs, rankings, query_pairs, database_pairs, query_k,
                         local_sfm_k) -> None:
    from locbench import stages

    stages.retrieval_pairs(map_pairs=map_pairs, rankings=rankings, query_pairs=query_pairs,
                           database_pairs=database_pairs, query_k=query_k,
                           local_sfm_k=local_sfm_k)


# -- the plan -----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ScalePlan:
    name: str
    extract_images: tuple = (1, 2, 3)
    r2d2: dict = field(default_factory=lambda: {"max_keypoints": 20000, "min_size": 256,
                                                "max_size": 1024, "precision": "float32"})
    match_pairs: tuple = (4, 8, 16)
    match_keypoints: int = 4000
    match_kp_sizes: tuple = (2000, 4000, 8000)
    match_kp_pairs: int = 4
    keypoints: int = 20000  # Task 2, RANSAC, global map: the paper's R2D2 budget
    ransac_pairs: tuple = (50, 100, 200)
    task2a_queries: tuple = (1, 2, 4)
    task2a_ks: tuple = (5, 10, 20)
    task2b_queries: tuple = (2, 4, 8)
    task2_db: int = 80
    map_index_images: tuple = (1000, 2000, 4000)
    map_images: tuple = (20, 40, 80)
    map_per_side: int = 25  # 50 pairs per image
    map_part_images: tuple = (125, 250, 500, 1000)  # one part of the map (matched keypoints only)
    map_part_high_images: tuple = (125,)
    map_part_exact_images: tuple = (125,)
    map_part_track_fraction: tuple = (0.12, 0.4)  # the map's density, and the matched share high
    retrieval_queries: tuple = (1000, 2000, 4000)
    retrieval_db: int = 20862
    descriptors: int = 4
    top_k: int = 50


FULL = ScalePlan("full")
QUICK = ScalePlan("quick", extract_images=(1, 2), r2d2={"max_keypoints": 500, "min_size": 128,
                                                         "max_size": 160,
                                                         "precision": "float32"},
                  match_pairs=(2, 4, 6), match_keypoints=500, match_kp_sizes=(250, 500, 1000),
                  match_kp_pairs=2, keypoints=1000, ransac_pairs=(5, 10, 20),
                  task2a_queries=(1, 2), task2a_ks=(3, 5), task2b_queries=(1, 2), task2_db=12,
                  map_index_images=(10, 20, 40), map_images=(8, 12, 16), map_per_side=4,
                  map_part_images=(8, 12, 16), map_part_high_images=(8,),
                  map_part_exact_images=(8,),
                  retrieval_queries=(50, 100, 200), retrieval_db=500, top_k=10)


@dataclass
class Point:
    stage: str
    variant: str
    size_name: str
    size: float
    peak_gb: float
    increment_gb: float
    seconds: float
    note: str = ""


class Bench:
    def __init__(self, plan: ScalePlan, tmp: Path, threads: int, log):
        self.plan, self.tmp, self.threads, self.log = plan, tmp, threads, log
        self.points: list[Point] = []
        self.save = None
        from .memory import peak_memory

        self.baseline = peak_memory("baseline", {})[0]

    def child(self, stage, variant, size_name, size, work, kwargs, note="",
              clock="wall") -> Point:
        from .memory import peak_memory

        peak, seconds = peak_memory(f"tools.perf.scale:{work}", kwargs, timeout_s=3000,
                                    clock=clock)
        p = Point(stage, variant, size_name, float(size), peak / GB,
                  max(0, peak - self.baseline) / GB, seconds, note)
        self.points.append(p)
        if self.save is not None:
            self.save()  # each point kept as soon as it is measured (a long run may be cut)
        self.log(f"  {stage:22s} {variant:14s} {size_name}={size:<8g} peak {p.peak_gb:6.3f} GB "
                 f"(+{p.increment_gb:.3f}) {seconds:8.2f} s")
        return p

    def select(self, stage, variant=None):
        return [p for p in self.points if p.stage == stage and (variant is None
                                                                 or p.variant == variant)]


def strecha_images(n: int) -> list[str]:
    root = REPO.parent / "shared" / "data" / "strecha"
    found = sorted(p for p in root.rglob("*") if p.suffix.lower() in (".jpg", ".png"))
    if not found:
        raise FileNotFoundError(f"{root}: no images (R2D2's extraction is timed on them)")
    return [str(found[i % len(found)]) for i in range(n)]


def bench_extraction(b: Bench) -> None:
    from locbench.formats.dataset import Camera, Dataset, Image

    n = max(b.plan.extract_images)
    paths = strecha_images(n)
    folder = b.tmp / "extract"
    folder.mkdir(parents=True, exist_ok=True)
    weights = str(REPO.parent / "shared" / "weights" / "r2d2_WASF_N16.pt")
    params = {"weights": weights, **b.plan.r2d2}
    for size in b.plan.extract_images:
        images = [Image(f"img{i:03d}.jpg", "mapping", paths[i], "cam", (1, 0, 0, 0, 0, 0, 0))
                  for i in range(size)]
        path = folder / f"dataset-{size}.json"
        Dataset("strecha", {"cam": Camera("PINHOLE", 3072, 2048, (2760, 2760, 1536, 1024))},
                images, ["all"]).write(path)
        p = b.child("extract_local_features", "r2d2-f32", "images", size, "work_extract",
                    {"dataset": str(path), "features": str(folder / f"f-{size}.h5"),
                     "params": params, "part": "1of1", "threads": b.threads, "batch": 1},
                    note="R2D2 float32, pyramid %(min_size)d..%(max_size)d px, budget "
                         "%(max_keypoints)d, Strecha images, 1 image per batch" % b.plan.r2d2)
        import h5py

        with h5py.File(folder / f"f-{size}.h5", "r") as h5:
            p.note += f"; {np.mean([len(h5[k]['keypoints']) for k in h5]):.0f} keypoints/image"


def bench_matching(b: Bench) -> None:
    from locbench.formats.features_io import write_pairs

    plan = b.plan
    for variant, kp, sizes in (("pairs", plan.match_keypoints, plan.match_pairs),
                               ("keypoints", None, plan.match_kp_sizes)):
        for size in sizes:
            keypoints = kp or int(size)
            n_pairs = size if kp else plan.match_kp_pairs
            street = Street(n_pairs + 1, 0, keypoints, seed=1)
            folder = b.tmp / f"match-{variant}-{size}"
            files = street.write(folder)
            names = street.names()
            pairs = [(names[i], names[i + 1]) for i in range(n_pairs)]
            write_pairs(folder / "pairs.txt", pairs)
            b.child("match_features", variant, "pairs" if kp else "keypoints", size,
                    "work_match", {"dataset": files["dataset"], "features": files["features"],
                                   "pairs": str(folder / "pairs.txt"),
                                   "matches": str(folder / "m.h5"), "threads": b.threads},
                    note=f"{n_pairs} pairs at {keypoints} keypoints, D 128, matcher + "
                         "verification with known poses")
            import shutil

            shutil.rmtree(folder)


def bench_ransac(b: Bench) -> None:
    from locbench.formats.features_io import write_matches

    plan = b.plan
    n = max(plan.ransac_pairs)
    street = Street(12, n, plan.keypoints, seed=2)
    files = street.write(b.tmp / "ransac")
    names = street.names()
    db, queries = names[:12], names[12:]
    for size in plan.ransac_pairs:
        pairs = [(queries[j], db[j % 12]) for j in range(size)]
        matched = pair_matches(files["observed"], pairs, seed=size)
        path = b.tmp / "ransac" / f"m-{size}.h5"
        write_matches(path, matched)
        b.child("query_ransac", "pairs", "query pairs", size, "work_ransac",
                {"dataset": files["dataset"], "features": files["features"],
                 "matches": str(path)},
                note=f"{len(matched.matches) / size:.0f} matches per pair "
                     f"({100 * OUTLIER_SHARE:.0f}% outliers), {plan.keypoints} keypoints")


def _task2_inputs(b: Bench):
    """A street of task2_db database images and the largest query count of either task, their
    ranking (nearest database images first), and the matches both tasks read."""
    from locbench.formats.features_io import canonical_unique_pairs, pairs_among, write_matches
    from locbench.retrieval.ranking import write_retrieval

    plan = b.plan
    nq = max(plan.task2a_queries + plan.task2b_queries)
    street = Street(plan.task2_db, nq, plan.keypoints, seed=3)
    folder = b.tmp / "task2"
    files = street.write(folder)
    names = street.names()
    db, queries = names[:plan.task2_db], names[plan.task2_db:]
    k = min(plan.top_k, plan.task2_db)
    centers = np.array([street.center(i)[0] for i in range(plan.task2_db)])
    order = np.stack([np.argsort(np.abs(centers - street.center(plan.task2_db + j)[0]),
                                 kind="stable")[:k] for j in range(nq)])
    write_retrieval(folder / "ranking.h5", queries, db, order,
                    -np.arange(k, dtype=np.float32)[None].repeat(nq, 0))
    query_pairs = [(q, db[i]) for q, row in zip(queries, order) for i in row]
    db_pairs = canonical_unique_pairs(p for row in order for p in pairs_among([db[i] for i in row]))
    write_matches(folder / "query.h5", pair_matches(files["observed"], query_pairs, seed=4))
    write_matches(folder / "database.h5", pair_matches(files["observed"], db_pairs, seed=5))
    files.update(ranking=str(folder / "ranking.h5"), folder=str(folder), street=street,
                 matches=[str(folder / "query.h5"), str(folder / "database.h5")], nq=nq, k=k,
                 db_pairs=len(db_pairs))
    return files


def _parts(count: int, nq: int) -> str:
    """The part name holding the first ``count`` of ``nq`` queries (``1of<nq // count>``)."""
    if nq % count:
        raise ValueError(f"query counts must divide {nq}: {count}")
    return f"1of{nq // count}"


def bench_task2(b: Bench) -> None:
    from locbench.geometry.sfm import MapIndex

    plan = b.plan
    inputs = _task2_inputs(b)
    nq, k = inputs["nq"], inputs["k"]
    common = {"dataset": inputs["dataset"], "features": inputs["features"],
              "ranking": inputs["ranking"], "matches": inputs["matches"],
              "folder": inputs["folder"]}
    for size in plan.task2a_queries:
        b.child("localize_local_sfm", "k=50", "queries", size, "work_task2",
                {**common, "task": "task2a", "ks": [k], "part": _parts(size, nq)},
                note=f"k = {k}, {plan.keypoints} keypoints")
    for kk in plan.task2a_ks:
        b.child("localize_local_sfm", "per k", "k", kk, "work_task2",
                {**common, "task": "task2a", "ks": [kk], "part": _parts(1, nq)},
                note="one query")
    # Task 2b's map: the street's points, each database keypoint of an observed point on it.
    street, observed = inputs["street"], inputs["observed"]
    db = street.names()[:plan.task2_db]
    per_image = {}
    for name in db:
        lookup = np.full(plan.keypoints, -1, np.int64)
        lookup[:len(observed[name])] = observed[name]
        per_image[name] = lookup
    ids = np.unique(np.concatenate([observed[n] for n in db]))
    index = Path(inputs["folder"]) / "index.npz"
    MapIndex(per_image, ids, street.points[ids]).write(index)
    ks = [kk for kk in TASK2B_KS if kk <= k]
    for size in plan.task2b_queries:
        b.child("localize_global_map", "every k", "queries", size, "work_task2",
                {**common, "task": "task2b", "ks": ks, "part": _parts(size, nq),
                 "index": str(index), "matches": inputs["matches"][:1]},
                note=f"k = {ks}, {plan.keypoints} keypoints")
    # What a Task 2b job holds of a larger map: its index, at three map sizes.
    rng = np.random.default_rng(6)
    for size in plan.map_index_images:
        n_points = int(size * plan.keypoints * 0.3 / 4)  # 30% of keypoints, tracks of 4
        per_image = {f"db/{i:06d}.jpg": np.where(
            rng.random(plan.keypoints) < 0.3, rng.integers(0, n_points, plan.keypoints), -1)
            for i in range(size)}
        path = b.tmp / f"index-{size}.npz"
        MapIndex(per_image, np.arange(n_points), rng.random((n_points, 3))).write(path)
        del per_image
        b.child("map_index", "read", "map images", size, "work_map_index",
                {"index": str(path)},
                note=f"{plan.keypoints} keypoints/image, 30% with a point, {n_points} points")
        path.unlink()


def bench_global_map(b: Bench) -> None:
    from locbench.formats.features_io import write_matches, write_pairs

    plan = b.plan
    for size in plan.map_images:
        street = Street(size, 0, plan.keypoints, seed=7)
        folder = b.tmp / f"map-{size}"
        files = street.write(folder)
        pairs = neighbour_pairs(street.names(), plan.map_per_side)
        write_pairs(folder / "pairs.txt", pairs)
        matched = pair_matches(files["observed"], pairs, seed=8)
        write_matches(folder / "m.h5", matched)
        b.child("build_global_map", "images", "database images", size, "work_global_map",
                {"dataset": files["dataset"], "features": files["features"],
                 "pairs": str(folder / "pairs.txt"), "matches": str(folder / "m.h5"),
                 "folder": str(folder), "threads": b.threads},
                note=f"{len(pairs)} pairs, {len(matched.matches) / len(pairs):.0f} matches/pair, "
                     f"{plan.keypoints} keypoints")
        import shutil

        shutil.rmtree(folder)


def bench_global_map_part(b: Bench) -> None:
    """One part of the global map (build_global_map_part: only the keypoints a verified match
    uses go to COLMAP) at three part sizes, at the largest share of matched keypoints
    (``map_part_track_fraction``), and the same data through the exact path; descriptors of 4
    dimensions, since a map reads keypoints and matches only. Its time is the child's CPU time
    (the stage is single-threaded at the profile's threads' efficiency assumed): wall time on a
    machine shared by other work says nothing of the job."""
    from locbench.formats.features_io import write_matches, write_pairs
    from locbench.geometry.sfm import MapPartition

    plan = b.plan
    # The same data through the exact path (every keypoint to COLMAP): what matched keypoints
    # save; then the matched share high; then the part at its three sizes.
    runs = [("part, all keypoints", size, plan.map_part_track_fraction[0])
            for size in plan.map_part_exact_images]
    runs += [("part, matched share high", size, plan.map_part_track_fraction[1])
             for size in plan.map_part_high_images]
    runs += [("part", size, plan.map_part_track_fraction[0]) for size in plan.map_part_images]
    for variant, size, fraction in runs:
        street = Street(size, 0, plan.keypoints, dim=4, track_fraction=fraction, seed=7)
        folder = b.tmp / f"map-part-{size}"
        files = street.write(folder)
        names = street.names()
        pairs = neighbour_pairs(names, plan.map_per_side)
        write_pairs(folder / "pairs.txt", pairs)
        matched = pair_matches(files["observed"], pairs, seed=8)
        write_matches(folder / "m.h5", matched)
        n_matches = len(matched.matches)
        del matched, files["observed"]
        MapPartition((tuple(names),), (tuple(names),), 0.0).write(folder / "partition.json")
        exact = variant.endswith("all keypoints")
        b.child("build_global_map", variant, "part images", size,
                "work_global_map" if exact else "work_global_map_part",
                {"dataset": files["dataset"], "features": files["features"],
                 "pairs": str(folder / "pairs.txt"), "matches": str(folder / "m.h5"),
                 **({} if exact else {"partition": str(folder / "partition.json")}),
                 "folder": str(folder), "threads": b.threads},
                note=f"{len(pairs)} pairs, {n_matches / len(pairs):.0f} matches/pair, "
                     f"{plan.keypoints} keypoints, track fraction {fraction}; CPU seconds",
                clock="cpu")
        import json as _json

        stats = _json.loads((folder / "stats.json").read_text())
        kept = (f"kept keypoints {stats['kept_keypoints'] / stats['feature_keypoints']:.3f}, "
                if "kept_keypoints" in stats else "every keypoint, ")
        b.points[-1].note += f"; {kept}{stats['num_points']} points"
        import shutil

        shutil.rmtree(folder)


def bench_retrieval_pairs(b: Bench) -> None:
    """Rankings of queries along RobotCar's route: each descriptor's top k the nearest database
    images, perturbed per descriptor (the pose oracle's locality, the best case of sharing)."""
    from locbench.formats.features_io import write_pairs
    from locbench.retrieval.ranking import write_retrieval

    plan = b.plan
    n = plan.retrieval_db
    db = [f"db/{i:06d}.jpg" for i in range(n)]
    folder = b.tmp / "retrieval-pairs"
    folder.mkdir(parents=True, exist_ok=True)
    map_pairs = neighbour_pairs(db, 25)
    write_pairs(folder / "map.txt", map_pairs)
    rng = np.random.default_rng(9)
    k = plan.top_k
    for size in plan.retrieval_queries:
        nq = int(size)
        queries = [f"query/{j:06d}.jpg" for j in range(nq)]
        # RobotCar's query density: its 11,934 queries over its 20,862 database images.
        position = rng.uniform(0, n, nq) if nq else np.zeros(0)
        rankings = []
        for d in range(plan.descriptors):
            # Each descriptor: k of the 2k + 1 database images around the query, its own draw.
            offsets = np.argsort(rng.random((nq, 2 * k + 1)), axis=1)[:, :k] - k
            rows = (np.round(position).astype(np.int64)[:, None] + offsets) % n
            path = folder / f"r{size}-{d}.h5"
            write_retrieval(path, queries, db, rows, -np.arange(k, dtype=np.float32)[None]
                            .repeat(nq, 0))
            rankings.append(str(path))
        b.child("retrieval_pairs", "4th descriptor", "queries", nq, "work_retrieval_pairs",
                {"map_pairs": str(folder / "map.txt"), "rankings": rankings,
                 "query_pairs": str(folder / f"q{size}.txt"),
                 "database_pairs": str(folder / f"d{size}.txt"), "query_k": k,
                 "local_sfm_k": k},
                note=f"{plan.descriptors} rankings at k = {k}, {n} database names, "
                     f"{len(map_pairs)} map pairs")
        from locbench.formats.features_io import iter_pairs

        new_db = sum(1 for _ in iter_pairs(folder / f"d{size}.txt"))
        b.points[-1].note += (f"; the 4th descriptor's new database pairs: {new_db} "
                              f"({new_db / max(1, nq * k * (k - 1) / 2):.3f} per asked)")


STAGES = {"extraction": bench_extraction, "matching": bench_matching, "ransac": bench_ransac,
          "task2": bench_task2, "global_map": bench_global_map,
          "global_map_part": bench_global_map_part, "retrieval_pairs": bench_retrieval_pairs}


def write_points(points: list[Point], path: Path) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["stage", "variant", "size_name", "size", "peak_gb", "increment_gb",
                         "seconds", "note"])
        for p in points:
            writer.writerow([p.stage, p.variant, p.size_name, f"{p.size:g}", f"{p.peak_gb:.4f}",
                             f"{p.increment_gb:.4f}", f"{p.seconds:.3f}", p.note])


STAGE_NAMES = {"extraction": ("extract_local_features",), "matching": ("match_features",),
               "ransac": ("query_ransac",),
               "task2": ("localize_local_sfm", "localize_global_map", "map_index"),
               "global_map": ("build_global_map",), "global_map_part": ("build_global_map",),
               "retrieval_pairs": ("retrieval_pairs",)}
# The whole map and one part of it are points of the same stage, told apart by their variant.
PART_VARIANT = "part"


def measured_by(point: "Point", name: str) -> bool:
    """Whether measuring the group ``name`` of STAGES makes ``point`` again."""
    if point.stage not in STAGE_NAMES[name]:
        return False
    if name == "global_map":
        return not point.variant.startswith(PART_VARIANT)
    if name == "global_map_part":
        return point.variant.startswith(PART_VARIANT)
    return True


def read_points(path: Path) -> list[Point]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [Point(r["stage"], r["variant"], r["size_name"], float(r["size"]),
                      float(r["peak_gb"]), float(r["increment_gb"]), float(r["seconds"]),
                      r["note"]) for r in csv.DictReader(f)]


def run_scale(out: str | os.PathLike, plan: ScalePlan = FULL, threads: int = 1,
              stages=tuple(STAGES), log=print) -> dict:
    """Measure every stage of ``stages`` at the plan's sizes; write scale.csv, then the fits and
    the paper's jobs (scale_fits.csv, scale_jobs.csv / .md, scale.json)."""
    from .machine import set_compute_threads

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    set_compute_threads(threads)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="locbench-scale.") as tmp:
        bench = Bench(plan, Path(tmp), threads, log)
        log(f"baseline child: {bench.baseline / GB:.3f} GB")
        # The points of the stages not measured now, from an earlier run into the same --out.
        bench.points = [p for p in read_points(out / "scale.csv")
                        if not any(measured_by(p, name) for name in stages)]
        bench.save = lambda: write_points(bench.points, out / "scale.csv")
        for name in stages:
            log(f"{name} [{time.perf_counter() - started:.0f} s]")
            STAGES[name](bench)
            write_points(bench.points, out / "scale.csv")
    result = {"plan": asdict(plan), "threads": threads, "baseline_gb": bench.baseline / GB,
              "points": [asdict(p) for p in bench.points],
              "seconds": round(time.perf_counter() - started, 1),
              "load_average": list(os.getloadavg())}
    from .scale_model import write_model_outputs

    result.update(write_model_outputs(result, out))
    (out / "scale.json").write_text(json.dumps(result, indent=1, default=str) + "\n")
    return result


def dry_run(out: str | os.PathLike, plan: ScalePlan, stages: tuple, refit: bool) -> str:
    """What a run would do: the stages and the plan's sizes, or the refit's input, and the
    files it writes (the paper's per-job sizes come from config/paper.yaml, checked here)."""
    out = Path(out)
    _config(paper=True)  # config/paper.yaml must load and validate
    lines = [f"python -m tools.perf.scale (dry run, plan {plan.name!r})"]
    if refit:
        source = out / "scale.json"
        lines.append(f"refit from {source}" + ("" if source.is_file() else
                                               " (absent: run the benchmark first)"))
    else:
        lines += [f"  measure {stage}" for stage in stages]
        lines.append(f"  sizes: {plan}")
    outputs = ("scale.json", "scale_fits.csv", "scale_jobs.csv", "scale_jobs.md") if refit \
        else ("scale.csv", "scale.json", "scale_fits.csv", "scale_jobs.csv", "scale_jobs.md")
    lines.append(f"would write {', '.join(str(out / name) for name in outputs)}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.perf.scale",
                                     description="One job of each heavy stage at three sizes: "
                                                 "peak memory and time, fitted and extrapolated "
                                                 "to the paper's per-job sizes.")
    parser.add_argument("--out", required=True, help="output folder (e.g. results/scale)")
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke run")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--stages", nargs="+", choices=list(STAGES), default=list(STAGES))
    parser.add_argument("--refit", action="store_true",
                        help="recompute the fits and tables from --out's scale.json, measure "
                             "nothing")
    parser.add_argument("--dry-run", action="store_true",
                        help="print what would be measured or refitted and written; measure "
                             "and write nothing")
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads must be >= 1, got {args.threads}")
    if args.dry_run:
        print(dry_run(args.out, QUICK if args.quick else FULL, tuple(args.stages), args.refit))
        return 0
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.threads)
    if args.refit:
        from .scale_model import write_model_outputs

        path = Path(args.out) / "scale.json"
        result = json.loads(path.read_text())
        result.update(write_model_outputs(result, Path(args.out)))
        path.write_text(json.dumps(result, indent=1, default=str) + "\n")
    else:
        result = run_scale(args.out, QUICK if args.quick else FULL, args.threads,
                           tuple(args.stages), log=lambda m: print(m, flush=True))
    print(result.get("jobs_markdown", ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
