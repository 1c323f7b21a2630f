"""The workflow's stages, run in-process on one dataset, for the acceptance tests.

Each method of ``Run`` calls the stage function of one rule (locbench.stages) with the options
the rule passes (locbench.wiring.stage_options.stage_options) for config/config.yaml, validated
against config/schema.yaml as the Snakefile does, and writes the file the workflow's own
layout (locbench.wiring.layout) names, so that the tests check what a user of
``snakemake all`` gets. What is deliberately different:

- a run keeps its outputs in a per-session temporary folder, the layout's results root, and
  computes each one once (``functools.lru_cache`` on the constructors), so that
  test_acceptance_retrieval, _maps and _localization share SIFT, DenseVLAD, the matches and the
  maps when they run in one session;
- a run's dataset is added to the configuration (``defaults.config_with_dataset``) at the
  size a test asks for;
- a localization job computes the tested method and k only, so its files sit in that cell's
  folder (the workflow's job files, one folder up, hold every k); the retrieval shards hold only
  the pairs that k needs (the workflow matches those of the grid's largest k), filed as the
  retrieval of ``<descriptor>-k<k>``. Each pair is matched independently of the others, so the
  matches of those pairs, and every result at that k, are the same;
- a covisibility ground truth from the other source than the workflow's for the dataset is
  kept beside it as ``<kind>_<source>``;
- compute threads default to 2, or fewer where the machine has fewer cores
  (LOCBENCH_TEST_THREADS overrides): the tests run one at a time, and on the 2-core CI machine
  a one-thread stage left the second core idle (results do not depend on it: the acceptance
  tests passed with 1 and with 2 threads).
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
import pandas as pd

from locbench import stages
from locbench.formats.dataset import Dataset
from locbench.localization.evaluation import cell_labels
from locbench.formats.features_io import read_pairs
from locbench.infra.config import BOUND_KINDS, POSTPROCESSED_KINDS
from locbench.infra.options import DescriptorSpec
from locbench.localization.query_results import read_query_poses
from locbench.retrieval.relevance import read_relevance
from locbench.retrieval.ranking import ORACLE_RELEVANCE, read_retrieval
from locbench.geometry.sfm import read_model
from locbench.infra.sharding import part_names
from locbench.wiring.layout import Layout
from locbench.wiring.stage_options import stage_options

from .defaults import config, config_with_dataset

REPO = Path(__file__).resolve().parents[2]
THREADS = max(1, int(os.environ.get("LOCBENCH_TEST_THREADS",
                                    min(2, len(os.sched_getaffinity(0))))))
RETRIEVAL_KS = (1, 2, 3, 5, 10)


# A job's one query shard, and the one matching part of the map's pairs: the workflow's names
# for a dataset whose `shards` are all 1 (the default's).
(ONE_PART,) = part_names(1)


@functools.lru_cache(maxsize=None)
def session_dir() -> Path:
    path = Path(tempfile.mkdtemp(prefix="locbench-acceptance-"))
    atexit.register(shutil.rmtree, path, True)
    return path


@functools.lru_cache(maxsize=None)
def layout() -> Layout:
    """The workflow's layout with the session's folder as its root."""
    root = session_dir()
    return Layout(results=root, logs=root / "logs", costs=root / "costs", run="acceptance")


def _file(path: str) -> str:
    """A layout path whose folder exists, for a stage to write."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return path


def thresholds() -> list[tuple[float, float]]:
    return stage_options("gather_localization", config())["thresholds"]


class Run:
    """One dataset's results folder; every stage computed at most once."""

    def __init__(self, name: str, entry: dict, kapture_root: Path | None = None):
        self.name = name
        self.entry = entry
        self.kapture_root = kapture_root  # synthetic scenes: the generator's kapture (exact GT)
        self.config = config_with_dataset(name, entry)
        self.layout = layout()
        self.dataset_path = _file(self.layout.dataset_json(name))
        stages.import_dataset(dataset=str(self.dataset_path), name=name,
                              kapture=None if kapture_root is None else str(kapture_root),
                              **self.options("import_dataset"))
        self.dataset = Dataset.read(self.dataset_path)
        self._cache: dict = {}

    def _once(self, key, compute):
        if key not in self._cache:
            self._cache[key] = compute()
        return self._cache[key]

    def _output(self, where, *args, **kwargs) -> str:
        """This dataset's file ``where`` of the layout (its folder made), for a stage to write."""
        return _file(where(self.name, *args, **kwargs))

    def options(self, rule: str, **wildcards) -> dict:
        """What the rule passes its stage for this dataset (``wildcards``: descriptor, feature)."""
        return stage_options(rule, self.config, self.name, **wildcards)

    # -- local features, pairs, matches, maps ---------------------------------------------------

    def features_path(self, feature: str = "sift") -> str:
        """extract_local_features"""
        def compute():
            path = self._output(self.layout.features, feature)
            stages.extract_local_features(
                dataset=str(self.dataset_path), features=path, threads=THREADS,
                **self.options("extract_local_features", feature=feature))
            return path
        return self._once(("features", feature), compute)

    def pairs_path(self, shard: str) -> str:
        """map_pairs (pairs/map.txt, database only) or ground_truth_pairs (pairs/groundtruth.txt)."""
        def compute():
            path = self._output(self.layout.pairs, shard)
            rule = "ground_truth_pairs" if shard == "groundtruth" else "map_pairs"
            getattr(stages, rule)(dataset=str(self.dataset_path), pairs=path, **self.options(rule))
            return path
        return self._once(("pairs", shard), compute)

    def frustum_pairs(self, include_queries: bool) -> list[tuple[str, str]]:
        return read_pairs(self.pairs_path("groundtruth" if include_queries else "map"))

    def _match(self, shard: str, pairs_path: str, feature: str, path: str) -> str:
        """match_features on one shard of pairs (the GT shard may verify query pairs)."""
        path = _file(path)
        stages.match_features(dataset=str(self.dataset_path), features=self.features_path(feature),
                              pairs=pairs_path, matches=path, feature=feature,
                              **self.options("match_features", feature=feature),
                              verify_queries_with_poses=shard == "groundtruth", threads=THREADS)
        return path

    def matches_path(self, shard: str, feature: str = "sift") -> str:
        """The matches of the map's or the ground truth's pairs, in one part (its own index)."""
        path = self.layout.match_part(self.name, feature, shard, ONE_PART)
        return self._once(("matches", shard, feature),
                          lambda: self._match(shard, self.pairs_path(shard), feature, path))

    def model_path(self, shard: str = "map", feature: str = "sift") -> tuple[str, dict]:
        """build_global_map (shard map) or ground_truth_model: the model and its stats."""
        def compute():
            import json

            if shard == "map":
                folder = self.layout.map_model(self.name, feature)
                stats = self._output(self.layout.map_stats, feature)
                rule, index = "build_global_map", {"index": self.layout.map_index(self.name,
                                                                                  feature)}
            else:
                folder = self.layout.ground_truth_model(self.name, feature)
                stats = self._output(self.layout.ground_truth_model_stats, feature)
                rule, index = "ground_truth_model", {}
            getattr(stages, rule)(
                dataset=str(self.dataset_path), features=self.features_path(feature),
                pairs=self.pairs_path(shard), matches=self.matches_path(shard, feature),
                model=folder, stats=stats, feature=feature, threads=THREADS,
                **self.options(rule), **index)
            with open(stats) as f:
                return folder, json.load(f)
        return self._once(("model", shard, feature), compute)

    def map_index_path(self, feature: str = "sift") -> str:
        """build_global_map's index of the map's tracks (the map built first)."""
        self.model_path("map", feature)
        return self.layout.map_index(self.name, feature)

    def model(self, shard: str = "map", feature: str = "sift"):
        """(pycolmap.Reconstruction read back from disk, stats.json's content)."""
        folder, stats = self.model_path(shard, feature)
        return read_model(folder), stats

    # -- relevance ------------------------------------------------------------------------------

    def relevance_path(self, kind: str, source: str | None = None) -> str:
        """pose_relevance / covisibility_relevance.

        Covisibility ``source``: "exact" (the generator's observations; what the workflow uses
        for synthetic scenes) or "model" (the known-pose triangulation of database and query
        images; what it uses for real data). Default: what the workflow uses for this dataset.
        """
        workflow_source = "exact" if self.kapture_root is not None else "model"
        if kind == "covisibility" and source is None:
            source = workflow_source

        def compute():
            other_source = kind == "covisibility" and source != workflow_source
            path = self._output(self.layout.relevance,
                                f"{kind}_{source}" if other_source else kind)
            if kind == "pose":
                stages.pose_relevance(dataset=str(self.dataset_path), relevance=path,
                                      **self.options("pose_relevance"))
            elif source == "exact":
                stages.covisibility_relevance(dataset=str(self.dataset_path), relevance=path,
                                              kapture=str(self.kapture_root))
            else:
                # The workflow's choice for a dataset without observations of its own: the
                # configured feature, else the grid's first (covisibility_source).
                feature = (self.config["relevance"]["covisibility_feature"]
                           or self.config["grid"]["features"][0])
                model, _ = self.model_path("groundtruth", feature)
                stages.covisibility_relevance(dataset=str(self.dataset_path), relevance=path,
                                              model=model)
            return path
        return self._once(("relevance", kind, source), compute)

    def relevance(self, kind: str, source: str | None = None):
        return read_relevance(self.relevance_path(kind, source))

    # -- global descriptors and retrieval -----------------------------------------------------

    def descriptor(self, name: str) -> DescriptorSpec:
        return self.options("retrieve", descriptor=name)["descriptor"]

    def descriptors_path(self, descriptor: str) -> str:
        """fit_global_descriptor (on the training split) + encode_global_descriptors"""
        def compute():
            path = self._output(self.layout.global_descriptors, descriptor)
            stages.encode_global_descriptors(dataset=str(self.dataset_path),
                                             model=fitted_model(descriptor), descriptors=path,
                                             threads=THREADS,
                                             **self.options("encode_global_descriptors",
                                                            descriptor=descriptor))
            return path
        return self._once(("descriptors", descriptor), compute)

    def retrieval_path(self, descriptor: str) -> str:
        """retrieve"""
        def compute():
            spec = self.descriptor(descriptor)
            inputs = {}
            if spec.kind == "oracle":
                inputs["relevance"] = self.relevance_path(spec.params.get("relevance", ORACLE_RELEVANCE))
            elif spec.kind in POSTPROCESSED_KINDS:
                inputs["bases"] = [self.retrieval_path(base) for base in spec.params["of"]]
            elif spec.kind != "random":
                inputs["descriptors"] = self.descriptors_path(descriptor)
            path = self._output(self.layout.ranking, descriptor)
            stages.retrieve(dataset=str(self.dataset_path), ranking=path,
                            pairs=self.layout.ranking_pairs(self.name, descriptor),
                            **self.options("retrieve", descriptor=descriptor), **inputs)
            return path
        return self._once(("retrieval", descriptor), compute)

    def task1_ranking_path(self, descriptor: str) -> str:
        """retrieve_for_task1 for an oracle that ranks Task 1 by its own success (the rule's
        retrieval/<oracle>@task1.h5); else the descriptor's one ranking."""
        spec = self.descriptor(descriptor)
        if spec.kind != "oracle" or spec.params.get("task1", "within-thresholds") != "within-thresholds":
            return self.retrieval_path(descriptor)

        def compute():
            path = self._output(self.layout.ranking, descriptor, for_task1=True)
            stages.retrieve(dataset=str(self.dataset_path), ranking=path,
                            pairs=self.layout.ranking_pairs(self.name, descriptor, for_task1=True),
                            **self.options("retrieve_for_task1", descriptor=descriptor))
            return path
        return self._once(("retrieval@task1", descriptor), compute)

    def retrieval(self, descriptor: str):
        return read_retrieval(self.retrieval_path(descriptor))

    def retrieval_metrics(self, descriptor: str, ks=RETRIEVAL_KS) -> list[dict]:
        """retrieval_metrics: rows {relevance, subset, k, P@k, R@k, n_queries, ...}."""
        path = self._output(self.layout.retrieval_metrics, descriptor)
        stages.retrieval_metrics(dataset=str(self.dataset_path),
                                 ranking=self.retrieval_path(descriptor),
                                 covisibility=self.relevance_path("covisibility"),
                                 pose=self.relevance_path("pose"), metrics=path,
                                 descriptor=descriptor, ks=list(ks))
        table = pd.read_csv(path)
        wide = table.pivot_table(index=["relevance", "subset", "k", "n_queries",
                                        "n_without_relevant"], columns="metric", values="value")
        return [dict(zip(["relevance", "subset", "k", "n_queries", "n_without_relevant"], key),
                     **{metric: float(row[metric]) for metric in ("P@k", "R@k")})
                for key, row in wide.iterrows()]

    # -- localization ---------------------------------------------------------------------------

    def retrieval_shard(self, descriptor: str, k: int, feature: str = "sift") -> list[str]:
        """retrieval_pairs + match_features for the top-k pairs of one descriptor: the query
        pairs (not verified: localization never sees query poses) and the database pairs
        among the top k (verified), less the map's pairs; their two match files."""
        def compute():
            label = f"{descriptor}-k{k}"
            pairs = {side: self._output(self.layout.retrieval_pairs, label, side)
                     for side in ("query", "database")}
            stages.retrieval_pairs(map_pairs=self.pairs_path("map"),
                                   rankings=[self.retrieval_path(descriptor)],
                                   query_pairs=pairs["query"], database_pairs=pairs["database"],
                                   query_k=k, local_sfm_k=k)
            return [self._match(f"retrieval-{label}-{side}", path, feature,
                                self.layout.retrieval_matches(self.name, feature, label, side,
                                                              ONE_PART))
                    for side, path in pairs.items()]
        return self._once(("retrieval_shard", descriptor, k, feature), compute)

    def _run_outputs(self, task: str, descriptor: str, variant: str, k: int):
        """The files of a job serving one cell (the workflow's job files), its submission, and
        the cell's method and k (the key of its rows)."""
        submission = self._output(self.layout.submission, task, descriptor, variant, k)
        folder = Path(self.layout.cell_folder(self.name, task, descriptor, variant, k))
        method, _ = cell_labels(task, variant)
        return SimpleNamespace(**{name: str(folder / Path(path).name) for name, path in
                                  self.layout.job_files(self.name, task, descriptor,
                                                        variant).items()},
                               submission=submission, method=method, k=k)

    def _write_submission(self, outputs) -> None:
        stages.write_submission(poses=outputs.poses, method=outputs.method, k=outputs.k,
                                submission=outputs.submission, **self.options("write_submission"))

    def localize(self, task: str, descriptor: str, k: int, feature: str = "sift"):
        """localize_local_sfm (task2a) or localize_global_map (task2b) at one k; the cell's
        outputs."""
        def compute():
            outputs = self._run_outputs(task, descriptor, feature, k)
            # One query shard holding every query, gathered into the job files as the
            # workflow's gather_localization does.
            shard = _file(str(Path(outputs.poses).parent / "shards" / f"{ONE_PART}.csv"))
            common = dict(dataset=str(self.dataset_path), features=self.features_path(feature),
                          ranking=self.retrieval_path(descriptor),
                          matches=[self.matches_path("map", feature),
                                   *self.retrieval_shard(descriptor, k, feature)],
                          descriptor=descriptor, feature=feature, poses=shard)
            if task == "task2b":
                stages.localize_global_map(index=self.map_index_path(feature), **common,
                                           **{**self.options("localize_global_map"), "ks": [k]})
            else:
                stages.localize_local_sfm(**common,
                                          **{**self.options("localize_local_sfm"), "ks": [k]})
            stages.gather_localization(dataset=str(self.dataset_path), shards=[shard], task=task,
                                       descriptor=descriptor, feature=feature,
                                       **self.options("gather_localization"), poses=outputs.poses,
                                       errors=outputs.errors, accuracy=outputs.accuracy)
            self._write_submission(outputs)
            return outputs
        return self._once(("localize", task, descriptor, k, feature), compute)

    def approximate(self, descriptor: str, method: str, k: int):
        """approximate_poses (Task 1); the cell's outputs."""
        def compute():
            outputs = self._run_outputs("task1", descriptor, method, k)
            # As the rules: the bounds and the post-processed rankings have no vectors.
            bound = self.descriptor(descriptor).kind in (*BOUND_KINDS, *POSTPROCESSED_KINDS)
            inputs = {} if bound else {"descriptors": self.descriptors_path(descriptor)}
            rule = "approximate_poses_of_bound" if bound else "approximate_poses"
            stages.approximate_poses(
                dataset=str(self.dataset_path), ranking=self.task1_ranking_path(descriptor),
                descriptor=descriptor, poses=outputs.poses, errors=outputs.errors,
                accuracy=outputs.accuracy, **inputs,
                **{**self.options(rule), "methods": [method], "ks": [k]})
            self._write_submission(outputs)
            return outputs
        return self._once(("task1", descriptor, method, k), compute)


def read_outputs(outputs):
    """(per-query poses, errors DataFrame, accuracy DataFrame) of one localization cell."""
    import pandas as pd

    def of_run(frame):
        return frame[(frame.method == outputs.method) & (frame.k == outputs.k)]

    return (read_query_poses(outputs.poses, outputs.method, outputs.k),
            of_run(pd.read_csv(outputs.errors)), of_run(pd.read_csv(outputs.accuracy)))


def accuracy_of(outputs, subset: str, threshold: tuple[float, float]) -> tuple[float, int, int]:
    """(accuracy, localized within the threshold, queries) of a subset at (m, deg)."""
    from locbench.localization.evaluation import format_threshold

    _, _, accuracy = read_outputs(outputs)
    row = accuracy[(accuracy.subset == subset)
                   & (accuracy.threshold == format_threshold(*threshold))]
    assert len(row) == 1, f"{outputs.accuracy}: no row for {subset} {threshold}"
    value, n = float(row.accuracy.iloc[0]), int(row.n_queries.iloc[0])
    return value, int(round(value * n)), n


@functools.lru_cache(maxsize=None)
def strecha_run(root: str) -> Run:
    """The Strecha dataset as import_dataset reads a kapture entry."""
    return Run("strecha", {**config()["datasets"]["strecha"], "path": root})


@functools.lru_cache(maxsize=None)
def synthetic_run(kind: str, seed: int, n_mapping: int, n_query: int, width: int,
                  height: int) -> Run:
    """generate_synthetic_scene + import_dataset for a scene of the given size."""
    name = f"synthetic-{kind}-{seed}-{n_mapping}x{n_query}-{width}x{height}"
    kapture_root = Path(layout().synthetic_kapture(name))
    entry = {"format": "synthetic", "scene": kind, "seed": seed, "n_mapping": n_mapping,
             "n_query": n_query, "width": width, "height": height, "layout": {}}
    stages.generate_synthetic_scene(kapture=str(kapture_root), **stage_options(
        "generate_synthetic_scene", config_with_dataset(name, entry), name))
    # The default config's own options for this scene (the corridor's shorter frusta).
    for defined in config()["datasets"].values():
        if defined.get("scene") == kind:
            for section in ("map_pairs", "triangulation"):
                if section in defined:
                    entry[section] = dict(defined[section])
    return Run(name, entry, kapture_root)


# The training split of the acceptance tests: config.yaml's training scenes (their seeds and
# layouts) at the sizes of the evaluated test scenes.
TRAINING_SIZE = {"n_mapping": 30, "n_query": 6, "width": 480, "height": 360}


@functools.lru_cache(maxsize=None)
def training_split() -> tuple[str, ...]:
    """generate_synthetic_scene + import_dataset of each training scene; their dataset files."""
    paths = []
    for name in config()["grid"]["training"]:
        entry = {**config()["datasets"][name], **TRAINING_SIZE}
        sized = config_with_dataset(name, entry)
        kapture, dataset = layout().synthetic_kapture(name), _file(layout().dataset_json(name))
        stages.generate_synthetic_scene(kapture=kapture,
                                        **stage_options("generate_synthetic_scene", sized, name))
        stages.import_dataset(dataset=dataset, name=name, kapture=kapture,
                              **stage_options("import_dataset", sized, name))
        paths.append(dataset)
    return tuple(paths)


@functools.lru_cache(maxsize=None)
def fitted_model(descriptor: str) -> str:
    """fit_global_descriptor: what a descriptor learns, learned on the training split."""
    path = _file(layout().fitted_model(descriptor))
    stages.fit_global_descriptor(datasets=list(training_split()), model=path, threads=THREADS,
                                 **stage_options("fit_global_descriptor", config(),
                                                 descriptor=descriptor))
    return path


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
    from locbench.localization.pose_estimation import FAILURE_REASONS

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
