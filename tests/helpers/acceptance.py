"""The workflow's stages, run in-process on one dataset, for the acceptance tests.

Each method of ``Run`` does what one rule script does (workflow/scripts/*.py): the same library
functions, the parameters of config/config.yaml with config/schema.yaml's defaults filled in
(loaded and validated the way the Snakefile does), and the same files written and read back,
so that the tests check what a user of ``snakemake all`` gets. What is deliberately different:

- a run keeps its outputs in a per-session temporary folder and computes each one once
  (``functools.lru_cache`` on the constructors), so that test_acceptance_retrieval, _maps and
  _localization share SIFT, DenseVLAD, the matches and the maps when they run in one session;
- the retrieval shards match only the pairs the tested k needs (the workflow matches those
  of the grid's largest k). Each pair is matched independently of the others, so the matches
  of those pairs, and every result at that k, are the same;
- compute threads default to 1 (LOCBENCH_TEST_THREADS overrides; the workflow gives the heavy
  jobs 2): the CI machine has two cores and is shared. Features are extracted per image and
  DenseVLAD came out bit-identical at 1 and 2 threads on Strecha.
"""
from __future__ import annotations

import atexit
import functools
import os
import shutil
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import yaml

from locbench.dataset import Dataset
from locbench.features_io import (LocalFeatureReader, canonical_pair, merge_matches,
                                  read_global_descriptors, read_matches, read_pairs,
                                  write_global_descriptors, write_local_features, write_matches,
                                  write_pairs)
from locbench.frustum import select_pairs_by_frustum
from locbench.geometry import viewing_direction
from locbench.global_descriptors import encode_images, fit_descriptor
from locbench.kapture import read_kapture_dataset, read_observed_points
from locbench.local_features import check_weights, extract_features
from locbench.localize import localize_with_global_map, localize_with_local_model
from locbench.matching import match_pairs
from locbench.pose_approximation import approximate_poses
from locbench.query_results import QueryPose, read_query_poses, write_run
from locbench.relevance import (covisibility_relevance, pose_relevance, read_relevance,
                                write_relevance)
from locbench.retrieval import (oracle_scores, random_scores, rank_database, rank_scores,
                                read_retrieval, write_retrieval)
from locbench.retrieval_metrics import precision_recall_at_k
from locbench.sfm import (MapIndex, model_statistics, point_observations, read_model,
                          triangulate_known_poses, write_model)
from locbench.synthetic import SUBSETS, generate_scene
from locbench.verification import verify_pairs_with_known_poses

REPO = Path(__file__).resolve().parents[2]
THREADS = max(1, int(os.environ.get("LOCBENCH_TEST_THREADS", "1")))
RETRIEVAL_KS = (1, 2, 3, 5, 10)
BOUND_KINDS = ("oracle", "random")


@functools.lru_cache(maxsize=None)
def config() -> dict:
    """config/config.yaml with the schema's defaults filled in, as the Snakefile validates it."""
    from snakemake.utils import validate

    with open(REPO / "config" / "config.yaml", encoding="utf-8") as f:
        cfg = yaml.safe_load(f)
    validate(cfg, str(REPO / "config" / "schema.yaml"))
    return cfg


@functools.lru_cache(maxsize=None)
def session_dir() -> Path:
    path = Path(tempfile.mkdtemp(prefix="locbench-acceptance-"))
    atexit.register(shutil.rmtree, path, True)
    return path


def thresholds() -> list[tuple[float, float]]:
    return [tuple(t) for t in config()["evaluation"]["thresholds"]]


class Run:
    """One dataset's results folder; every stage computed at most once."""

    def __init__(self, name: str, dataset: Dataset, entry: dict, kapture_root: Path | None = None):
        self.name = name
        self.entry = entry
        self.kapture_root = kapture_root  # synthetic scenes: the generator's kapture (exact GT)
        self.root = session_dir() / name
        self.root.mkdir(parents=True, exist_ok=True)
        # import_dataset writes dataset.json; every later rule reads it back.
        path = self.root / "dataset.json"
        dataset.write(path)
        self.dataset = Dataset.read(path)
        self._cache: dict = {}

    def _once(self, key, compute):
        if key not in self._cache:
            self._cache[key] = compute()
        return self._cache[key]

    @property
    def global_map_options(self) -> dict:
        return {**config()["global_map"], **self.entry.get("global_map", {})}

    # -- local features, pairs, matches, maps ---------------------------------------------------

    def features_path(self, feature: str = "sift") -> Path:
        """extract_local_features.py"""
        def compute():
            entry = dict(config()["features"][feature])
            kind = entry.pop("kind")
            check_weights(kind, entry)
            images = self.dataset.mapping + self.dataset.queries
            features = extract_features(kind, entry, [im.path for im in images],
                                        [im.name for im in images], threads=THREADS)
            dim = next(iter(features.values())).descriptors.shape[1]
            path = self.root / "features" / f"{feature}.h5"
            path.parent.mkdir(exist_ok=True)
            write_local_features(path, features, {"feature": feature, "kind": kind,
                                                  "descriptor_dim": dim})
            return path
        return self._once(("features", feature), compute)

    def frustum_pairs(self, include_queries: bool) -> list[tuple[str, str]]:
        """frustum_pairs.py: pairs/map.txt (database only) or pairs/groundtruth.txt."""
        shard = "groundtruth" if include_queries else "map"

        def compute():
            ds, o = self.dataset, self.global_map_options
            images = ds.mapping + (ds.queries if include_queries else [])
            cams = [(im.name, ds.camera_of(im).calibration_matrix(), im.rotation, im.tvec,
                     (ds.camera_of(im).width, ds.camera_of(im).height)) for im in images]
            selected = select_pairs_by_frustum(cams, far=o["far_m"], min_radius=o["min_radius_m"],
                                               top_n_per_image=o["top_n_per_image"])
            path = self.root / "pairs" / f"{shard}.txt"
            path.parent.mkdir(exist_ok=True)
            write_pairs(path, [(a, b) for a, b, _ in selected])
            return path
        return read_pairs(self._once(("pairs", shard), compute))

    def _match(self, shard: str, pairs, feature: str, verify_queries_with_poses: bool) -> Path:
        """match_features.py on one shard of pairs."""
        p, ds = config()["matching"], self.dataset
        pairs_path = self.root / "pairs" / f"{shard}.txt"
        if not pairs_path.exists():
            pairs_path.parent.mkdir(exist_ok=True)
            write_pairs(pairs_path, pairs)
        pairs = read_pairs(pairs_path)
        with LocalFeatureReader(self.features_path(feature)) as features:
            matches = match_pairs(features, pairs, ratio=p["ratio"], batch_size=p["batch_size"],
                                  threads=THREADS)
            inlier, _ = verify_pairs_with_known_poses(ds, features, matches,
                                                      p["max_sampson_error_px"],
                                                      include_queries=verify_queries_with_poses)
        matches.inlier = inlier
        path = self.root / "matches" / feature / f"{shard}.h5"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_matches(path, matches, {"feature": feature,
                                      "ratio": -1.0 if p["ratio"] is None else p["ratio"]})
        return path

    def matches_path(self, shard: str, feature: str = "sift") -> Path:
        """matches/{feature}/map.h5 or groundtruth.h5 (the GT shard may verify query pairs)."""
        return self._once(("matches", shard, feature), lambda: self._match(
            shard, self.frustum_pairs(shard == "groundtruth"), feature,
            verify_queries_with_poses=shard == "groundtruth"))

    def model_path(self, shard: str = "map", feature: str = "sift") -> tuple[Path, dict]:
        """build_map.py: maps/{feature}/model (shard map) or ground_truth/model_{feature}."""
        def compute():
            o = self.global_map_options
            pairs = self.frustum_pairs(shard == "groundtruth")
            matches = read_matches(self.matches_path(shard, feature))
            options = {"min_tri_angle_deg": o["min_triangulation_angle_deg"],
                       "max_reproj_error_px": o["max_reprojection_error_px"],
                       "num_threads": THREADS}
            with LocalFeatureReader(self.features_path(feature)) as features, \
                    tempfile.TemporaryDirectory(dir=self.root) as work_dir:
                model = triangulate_known_poses(self.dataset, None, features, matches, pairs,
                                                work_dir, options)
            folder = self.root / ("maps" if shard == "map" else "ground_truth") / \
                f"{shard}_{feature}_model"
            write_model(model, folder)
            stats = {"dataset": self.dataset.name, "feature": feature, "pairs": len(pairs),
                     **model_statistics(model)}
            return folder, stats
        return self._once(("model", shard, feature), compute)

    def model(self, shard: str = "map", feature: str = "sift"):
        """(pycolmap.Reconstruction read back from disk, stats.json's content)."""
        folder, stats = self.model_path(shard, feature)
        return read_model(folder), stats

    # -- relevance ------------------------------------------------------------------------------

    def relevance(self, kind: str, source: str | None = None):
        """pose_relevance.py / covisibility_relevance.py, read back.

        Covisibility ``source``: "exact" (the generator's observations; what the workflow uses
        for synthetic scenes) or "model" (the known-pose triangulation of database and query
        images; what it uses for real data). Default: what the workflow uses for this dataset.
        """
        if kind == "covisibility" and source is None:
            source = "exact" if self.kapture_root is not None else "model"

        def compute():
            ds = self.dataset
            db, queries = ds.mapping, ds.queries
            path = self.root / "ground_truth" / f"{kind}{'_' + source if source else ''}.h5"
            path.parent.mkdir(exist_ok=True)
            names = ([q.name for q in queries], [d.name for d in db])
            if kind == "pose":
                r = config()["relevance"]
                relevant = pose_relevance(
                    ds.centers(queries), np.array([viewing_direction(q.qvec) for q in queries]),
                    ds.centers(db), np.array([viewing_direction(d.qvec) for d in db]),
                    r["max_distance_m"], r["max_angle_deg"])
                write_relevance(path, *names, relevant,
                                {"kind": "pose", "max_distance_m": r["max_distance_m"],
                                 "max_angle_deg": r["max_angle_deg"]})
                return path
            observed = self.observed_points(source)
            relevant, iou = covisibility_relevance([observed.get(q.name, set()) for q in queries],
                                                   [observed.get(d.name, set()) for d in db])
            write_relevance(path, *names, relevant,
                            {"kind": "covisibility", "source": source, "iou": iou})
            return path
        return read_relevance(self._once(("relevance", kind, source), compute))

    def observed_points(self, source: str) -> dict[str, set[int]]:
        if source == "exact":
            observed = read_observed_points(self.kapture_root / "mapping")
            observed.update(read_observed_points(self.kapture_root / "query"))
            return observed
        feature = config()["relevance"]["covisibility_feature"]
        model, _ = self.model("groundtruth", feature)
        return point_observations(model)

    # -- global descriptors and retrieval -----------------------------------------------------

    def descriptors_path(self, descriptor: str) -> Path:
        """fit_global_descriptor.py + encode_global_descriptors.py"""
        def compute():
            entry = dict(config()["descriptors"][descriptor])
            entry.setdefault("seed", config()["seed"])
            kind, seed = entry.pop("kind"), entry.pop("seed")
            ds = self.dataset
            fitted = fit_descriptor(kind, entry, [im.path for im in ds.mapping], seed=seed,
                                    threads=THREADS)
            images = ds.mapping + ds.queries
            desc = encode_images(kind, entry, fitted, [im.path for im in images],
                                 threads=THREADS)
            n = len(ds.mapping)
            path = self.root / "global" / descriptor / "descriptors.h5"
            path.parent.mkdir(parents=True, exist_ok=True)
            write_global_descriptors(path, [im.name for im in ds.mapping], desc[:n],
                                     [im.name for im in ds.queries], desc[n:],
                                     attrs={"descriptor": descriptor, "kind": kind})
            return path
        return self._once(("descriptors", descriptor), compute)

    def retrieval(self, descriptor: str):
        """retrieve.py, read back."""
        def compute():
            cfg = config()
            entry = cfg["descriptors"][descriptor]
            kind = entry["kind"]
            seed = entry.get("seed", cfg["seed"])
            top_k, chunk = cfg["retrieval"]["top_k"], cfg["retrieval"]["chunk_size"]
            ds = self.dataset
            db_names = [im.name for im in ds.mapping]
            query_names = [im.name for im in ds.queries]
            if kind == "random":
                indices, scores = rank_scores(random_scores(len(query_names), len(db_names),
                                                            seed), top_k)
            elif kind == "oracle":
                relevance = self.relevance(entry.get("relevance", "pose"))
                indices, scores = rank_scores(
                    oracle_scores(ds, relevance.extra.get("kind", "pose"), relevance), top_k)
            else:
                desc = read_global_descriptors(self.descriptors_path(descriptor))
                assert desc["mapping"][0] == db_names and desc["query"][0] == query_names
                indices, scores = rank_database(desc["query"][1], desc["mapping"][1], top_k,
                                                chunk)
            path = self.root / "retrieval" / f"{descriptor}.h5"
            path.parent.mkdir(exist_ok=True)
            write_retrieval(path, query_names, db_names, indices, scores,
                            {"descriptor": descriptor, "kind": kind, "seed": seed})
            return path
        return read_retrieval(self._once(("retrieval", descriptor), compute))

    def retrieval_metrics(self, descriptor: str, ks=RETRIEVAL_KS) -> list[dict]:
        """retrieval_metrics.py: rows {relevance, subset, k, P@k, R@k, n_queries, ...}."""
        ranking = self.retrieval(descriptor)
        rows = []
        for relevance_kind in ("covisibility", "pose"):
            relevance = self.relevance(relevance_kind)
            assert list(relevance.query_names) == list(ranking.query_names)
            for subset in self.dataset.subsets:
                members = {q.name for q in self.dataset.queries_in(subset)}
                mask = np.array([n in members for n in ranking.query_names])
                for r in precision_recall_at_k(ranking.indices[mask], relevance.relevant[mask],
                                               ks):
                    rows.append({"relevance": relevance_kind, "subset": subset, **r})
        return rows

    # -- localization ---------------------------------------------------------------------------

    def retrieval_shard(self, descriptor: str, k: int, feature: str = "sift") -> Path:
        """retrieval_pairs.py + match_features.py for the top-k pairs of one descriptor: the
        query pairs (not verified: localization never sees query poses) and the database pairs
        among the top k (verified), less the map's pairs."""
        def compute():
            ranking = self.retrieval(descriptor)
            held = {canonical_pair(a, b) for a, b in self.frustum_pairs(False)}
            needed = set()
            for qi, query in enumerate(ranking.query_names):
                top = ranking.retrieved_names(qi, k)
                needed.update(canonical_pair(query, d) for d in top)
                needed.update(canonical_pair(a, b) for i, a in enumerate(top) for b in top[i + 1:])
            return self._match(f"retrieval-{descriptor}-k{k}", sorted(needed - held), feature,
                               verify_queries_with_poses=False)
        return self._once(("retrieval_shard", descriptor, k, feature), compute)

    def _run_outputs(self, task: str, descriptor: str, variant: str, k: int):
        folder = self.root / task / descriptor / variant / f"k{k}"
        folder.mkdir(parents=True, exist_ok=True)
        return SimpleNamespace(**{part: folder / f"{part}.{ext}" for part, ext in
                                  (("poses", "csv"), ("submission", "txt"), ("errors", "csv"),
                                   ("accuracy", "csv"))})

    def localize(self, task: str, descriptor: str, k: int, feature: str = "sift"):
        """localize.py (task2a, task2b); returns the run's output paths."""
        def compute():
            cfg, ds = config(), self.dataset
            ranking = self.retrieval(descriptor)
            shards = [self.matches_path("map", feature), self.retrieval_shard(descriptor, k,
                                                                                feature)]
            matches = merge_matches([read_matches(path) for path in shards])
            options = dict(cfg[task])
            options["seed"] = cfg["seed"]
            if task == "task2b":
                folder, _ = self.model_path("map", feature)
                index = MapIndex.from_reconstruction(read_model(folder))
            else:
                t = self.global_map_options
                options["triangulation"] = {
                    "min_tri_angle_deg": t["min_triangulation_angle_deg"],
                    "max_reproj_error_px": t["max_reprojection_error_px"]}
            results = []
            with LocalFeatureReader(self.features_path(feature)) as features, \
                    tempfile.TemporaryDirectory(dir=self.root) as work_dir:
                for qi, query in enumerate(ds.queries):
                    retrieved = ranking.retrieved_names(qi, k)
                    camera = ds.camera_of(query)
                    if task == "task2b":
                        r = localize_with_global_map(query.name, features[query.name], camera,
                                                     retrieved, index, features, matches,
                                                     options)
                    else:
                        r = localize_with_local_model(query.name, features[query.name], camera,
                                                      retrieved, features, ds, matches, matches,
                                                      {**options, "work_dir": work_dir})
                    results.append(QueryPose(
                        query.name, query.subsets,
                        None if r.qvec is None else tuple(r.qvec),
                        None if r.tvec is None else tuple(r.tvec),
                        r.reason, r.n_retrieved_used, r.n_matches, r.n_correspondences,
                        r.n_inliers, r.n_model_points, retrieved))
            outputs = self._run_outputs(task, descriptor, feature, k)
            labels = {"dataset": ds.name, "descriptor": descriptor, "feature": feature,
                      "task": task, "method": "local-sfm" if task == "task2a" else "global-sfm",
                      "k": k}
            write_run(outputs, ds, results, cfg["evaluation"]["thresholds"], labels, self.entry)
            return outputs
        return self._once(("localize", task, descriptor, k, feature), compute)

    def approximate(self, descriptor: str, method: str, k: int):
        """approximate_poses.py (Task 1); returns the run's output paths."""
        def compute():
            cfg, ds = config(), self.dataset
            ranking = self.retrieval(descriptor)
            db_poses = np.array([im.pose for im in ds.mapping], dtype=np.float64)
            if method != "ewb":
                desc = read_global_descriptors(self.descriptors_path(descriptor))
                query_desc, db_desc = desc["query"][1], desc["mapping"][1]
            else:
                query_desc = db_desc = None
            estimates = approximate_poses(method, ranking.indices, query_desc, db_desc, db_poses,
                                          k, alpha=cfg["task1"]["alpha"])
            results = []
            for qi, (query, (qvec, tvec, _)) in enumerate(zip(ds.queries, estimates)):
                used = [ranking.db_names[j] for j in ranking.indices[qi, :k]]
                results.append(QueryPose(query.name, query.subsets, tuple(qvec), tuple(tvec),
                                         n_retrieved=len(used), retrieved=used))
            outputs = self._run_outputs("task1", descriptor, method, k)
            labels = {"dataset": ds.name, "descriptor": descriptor, "feature": "none",
                      "task": "task1", "method": method, "k": k}
            write_run(outputs, ds, results, cfg["evaluation"]["thresholds"], labels, self.entry)
            return outputs
        return self._once(("task1", descriptor, method, k), compute)


def read_outputs(outputs):
    """(per-query poses, errors DataFrame, accuracy DataFrame) of one localization run."""
    import pandas as pd

    return (read_query_poses(outputs.poses), pd.read_csv(outputs.errors),
            pd.read_csv(outputs.accuracy))


def accuracy_of(outputs, subset: str, threshold: tuple[float, float]) -> tuple[float, int, int]:
    """(accuracy, localized within the threshold, queries) of a subset at (m, deg)."""
    from locbench.evaluation import format_threshold

    _, _, accuracy = read_outputs(outputs)
    row = accuracy[(accuracy.subset == subset)
                   & (accuracy.threshold == format_threshold(*threshold))]
    assert len(row) == 1, f"{outputs.accuracy}: no row for {subset} {threshold}"
    value, n = float(row.accuracy.iloc[0]), int(row.n_queries.iloc[0])
    return value, int(round(value * n)), n


@functools.lru_cache(maxsize=None)
def strecha_run(root: str) -> Run:
    """The Strecha dataset as import_dataset.py reads a kapture entry."""
    entry = config()["datasets"]["strecha"]
    dataset = read_kapture_dataset("strecha", root, entry.get("subsets"))
    return Run("strecha", dataset, {**entry, "path": root})


@functools.lru_cache(maxsize=None)
def synthetic_run(kind: str, seed: int, n_mapping: int, n_query: int, width: int,
                  height: int) -> Run:
    """generate_synthetic_scene.py + import_dataset.py for a scene of the given size."""
    name = f"synthetic-{kind}-{seed}-{n_mapping}x{n_query}-{width}x{height}"
    kapture_root = session_dir() / name / "kapture"
    generate_scene(kind, kapture_root, seed=seed, n_mapping=n_mapping, n_query=n_query,
                   width=width, height=height)
    subsets = {s: f"subsets/{s}.txt" for s in SUBSETS[kind]}
    dataset = read_kapture_dataset(name, kapture_root, subsets)
    entry = {"format": "synthetic", "scene": kind, "seed": seed, "n_mapping": n_mapping,
             "n_query": n_query, "width": width, "height": height}
    # The default config's own options for this scene (the corridor's shorter frusta).
    for defined in config()["datasets"].values():
        if defined.get("scene") == kind and "global_map" in defined:
            entry["global_map"] = dict(defined["global_map"])
    return Run(name, dataset, entry, kapture_root)


# -- checks shared by the tests ---------------------------------------------------------------

# The synthetic scenes of the acceptance tests: config.yaml's kinds and seeds, at sizes a
# two-core CI machine affords (the workflow's default is 100 + 40 images at 640x480).
SCENES = {
    "handheld": ("handheld", 1, 60, 20, 480, 360),
    "driving": ("driving", 2, 80, 20, 480, 360),
    "indoor": ("indoor", 3, 30, 10, 480, 360),
}


def scene_run(kind: str) -> Run:
    return synthetic_run(*SCENES[kind])


@functools.lru_cache(maxsize=None)
def scene_of(kind: str, seed: int):
    from locbench.synthetic import build_scene

    return build_scene(kind, seed)


def true_depth(run: Run, name: str) -> np.ndarray:
    """The rendered depth (camera z, inf where no surface) of a synthetic scene's image."""
    from locbench.synthetic import render

    def compute():
        image = run.dataset.image(name)
        camera = run.dataset.camera_of(image)
        return render(scene_of(run.entry["scene"], run.entry["seed"]),
                      camera.calibration_matrix(), image.rotation, image.tvec, camera.width,
                      camera.height)[1]
    return run._once(("depth", name), compute)


def visible_points_of(run: Run, max_range: float, max_incidence: float) -> dict[str, set[int]]:
    """Image name -> surface points it sees, by the generator's own visibility test with other
    limits (the generator writes those of synthetic.OBSERVATION_RANGE and
    OBSERVATION_INCIDENCE). The people drawn in front of indoor queries are not in the rendered
    depth, so for those queries the set also holds points the people hide: a superset of what
    the image shows."""
    from locbench.synthetic import visible_points

    scene = scene_of(run.entry["scene"], run.entry["seed"])
    observed = {}
    for image in run.dataset.images:
        camera = run.dataset.camera_of(image)
        ids, _ = visible_points(scene, camera.calibration_matrix(), image.rotation, image.tvec,
                                camera.width, camera.height, true_depth(run, image.name),
                                max_range=max_range, max_incidence=max_incidence)
        observed[image.name] = set(ids.tolist())
    return observed


def surface_errors(run: Run, model) -> np.ndarray:
    """Distance (m) of every 3D point of a model from the true surface along its ray.

    The ray is the one from the first image of the point's track: the true surface point on
    it lies at the rendered depth of the pixel the point projects to (depth is the camera z of
    the surface at the pixel centre, so a point exactly on a slanted surface is off by a
    fraction of the pixel's footprint). A point whose pixel shows no surface (sky) or that
    projects outside the image gets inf.
    """
    errors = np.empty(model.num_points3D())
    for j, point in enumerate(model.points3D.values()):
        name = model.images[point.track.elements[0].image_id].name
        image = run.dataset.image(name)
        camera = run.dataset.camera_of(image)
        K = camera.calibration_matrix()
        depth = true_depth(run, name)
        x_cam = image.rotation @ point.xyz + image.tvec
        u = K[0, 0] * x_cam[0] / x_cam[2] + K[0, 2]
        v = K[1, 1] * x_cam[1] / x_cam[2] + K[1, 2]
        col, row = int(np.floor(u)), int(np.floor(v))
        if x_cam[2] <= 0 or not (0 <= col < camera.width and 0 <= row < camera.height) \
                or not np.isfinite(depth[row, col]):
            errors[j] = np.inf
            continue
        errors[j] = abs(1.0 - depth[row, col] / x_cam[2]) * np.linalg.norm(point.xyz - image.center)
    return errors


def check_one_row_per_query(run: Run, outputs) -> None:
    """poses.csv and errors.csv hold exactly one row per dataset query, in dataset order; a
    failed query has a reason from the fixed vocabulary, a localized one a finite pose; the
    submission lists each localized query once."""
    from locbench.localize import FAILURE_REASONS

    names = [q.name for q in run.dataset.queries]
    poses, errors, _ = read_outputs(outputs)
    assert [p.name for p in poses] == names, outputs.poses
    assert list(errors["query"]) == names, outputs.errors
    for p in poses:
        if p.localized:
            assert p.reason == "" and np.all(np.isfinite(p.qvec + p.tvec)), (outputs.poses, p)
        else:
            assert p.reason in FAILURE_REASONS, (outputs.poses, p)
    submitted = [line.split()[0] for line in Path(outputs.submission).read_text().splitlines()]
    assert submitted == [p.name for p in poses if p.localized], outputs.submission
