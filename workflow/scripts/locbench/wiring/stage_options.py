"""What each rule's stage takes from the configuration, built in this one place.

``stage_options(rule, config, dataset, ...)`` returns the keyword arguments that the stage of
``rule`` reads from the validated configuration: its typed options (``locbench.infra.options``) and
the plain values it is given (ks, methods, seed, thresholds, a descriptor's spec). A dataset's
own overrides (its ``map_pairs`` and ``triangulation`` sections) are merged here and nowhere else. The rule passes
the result as one param (``options``) and its adapter hands it to the stage unchanged; the
acceptance helper, the performance harness and the tools call the same function, so that a
stage reading one more configuration key changes the schema, ``locbench.infra.options`` (when the
key belongs to a typed option) and the stage, and nothing that connects them.

What a stage takes from elsewhere stays with the rule: paths (the file layout), the job's
wildcards and threads, and what the workflow derives from its own plan (run records, the
descriptors a figure draws). Plain Python: no Snakemake in here.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from locbench.infra.options import (BootstrapOptions, DescriptorSpec, FeatureSpec, FrustumOptions,
                                    LightGlueOptions, LocalModelOptions, MatchingOptions,
                                    PoseEstimationOptions, PoseRelevanceOptions, RetrievalOptions,
                                    SubmissionNaming, SyntheticSceneOptions, TriangulationOptions,
                                    thresholds_from_config)
from locbench.infra.config import training_split


class UnknownRule(KeyError):
    """A rule that no entry of this module builds options for (a typo, or a rule whose stage
    takes nothing from the configuration)."""

    def __str__(self) -> str:
        return self.args[0]


class MissingWildcard(ValueError):
    """A rule's options depend on a dataset, descriptor or feature that the call did not name."""


@dataclass(frozen=True)
class _Source:
    """The validated configuration and the wildcards one job's options depend on."""
    rule: str
    config: Mapping
    dataset: str | None
    descriptor: str | None
    feature: str | None

    def _named(self, kind: str) -> str:
        name = getattr(self, kind)
        if name is None:
            raise MissingWildcard(f"stage_options({self.rule!r}): the options depend on the "
                                  f"{kind}; name it ({kind}=...)")
        return name

    @property
    def seed(self) -> int:
        return self.config["seed"]

    def dataset_entry(self) -> Mapping:
        name = self._named("dataset")
        if name not in self.config["datasets"]:
            raise KeyError(f"stage_options({self.rule!r}): no dataset {name!r} in the "
                           "configuration (a harness's own dataset: add it with with_dataset)")
        return self.config["datasets"][name]

    def overridden(self, section: str) -> dict:
        """A section (map_pairs, triangulation) with the dataset's own overrides (RobotCar:
        top-N map pairs). Without a dataset (a harness's scene that the configuration does not
        define), the section as configured."""
        own = self.dataset_entry().get(section, {}) if self.dataset is not None else {}
        return {**self.config[section], **own}

    def ks(self, task: str) -> list[int]:
        """The grid's k values of a task (or of the retrieval metrics), ascending."""
        return sorted(self.config["grid"]["k"][task])

    def tasks2(self) -> list[str]:
        return [task for task in ("task2a", "task2b") if task in self.config["grid"]["tasks"]]

    def thresholds(self) -> list[tuple[float, float]]:
        return thresholds_from_config(self.config["evaluation"])

    def bootstrap(self) -> BootstrapOptions:
        return BootstrapOptions.from_config(self.config["correlation"], seed=self.seed)

    def with_dataset_paths(self, entry: Mapping) -> dict:
        """``entry`` with ``{dataset}`` and ``{dataset_path}`` replaced in its string values
        (a descriptor's or feature's files kept per dataset)."""
        def placeholders(value) -> bool:
            if isinstance(value, str):
                return "{dataset" in value
            return isinstance(value, list) and any(placeholders(v) for v in value)

        if self.dataset is None:
            if any(placeholders(value) for value in entry.values()):
                self._named("dataset")  # raises: the entry names files of a dataset
            return dict(entry)
        name, path = self.dataset, self.dataset_entry().get("path", "")

        def fill(value):
            if isinstance(value, str):
                return value.replace("{dataset_path}", path).replace("{dataset}", name)
            if isinstance(value, list):
                return [fill(v) for v in value]
            return value

        return {key: fill(value) for key, value in entry.items()}

    def descriptor_spec(self, entry: Mapping | None = None) -> DescriptorSpec:
        name = self._named("descriptor")
        entry = self.config["descriptors"][name] if entry is None else entry
        return DescriptorSpec.from_config(name, entry, self.seed)

    def matching(self) -> dict:
        """What both matching stages take: the matching options, LightGlue's where the
        feature's matcher is LightGlue, and the feature's kind (which LightGlue weights)."""
        feature = self._named("feature")
        matching = self.config["matching"]
        return {"options": MatchingOptions.from_config(matching),
                "lightglue": LightGlueOptions.of_matcher(
                    matching, matching["matchers"].get(feature, "nn")),
                "lightglue_weights": self.config["features"][feature]["kind"]}


_BUILDERS: dict[str, Callable[[_Source], dict[str, Any]]] = {}


def _builds(*rules: str):
    """Registers a function as the options of the named rules (rules sharing one stage)."""
    def register(build):
        for rule in rules:
            if rule in _BUILDERS:
                raise RuntimeError(f"two option builders for rule {rule!r}")
            _BUILDERS[rule] = build
        return build
    return register


# -- datasets ---------------------------------------------------------------------------------

@_builds("generate_synthetic_scene")
def _generate_synthetic_scene(s: _Source) -> dict:
    return {"scene": SyntheticSceneOptions.from_config(s.dataset_entry())}


@_builds("import_dataset")
def _import_dataset(s: _Source) -> dict:
    return {"entry": s.dataset_entry()}


@_builds("derive_sweep_level")
def _derive_sweep_level(s: _Source) -> dict:
    return {"entry": s.dataset_entry(), "seed": s.seed}


# -- global descriptors and training ----------------------------------------------------------

@_builds("fit_global_descriptor", "fine_tune_global_descriptor")
def _descriptor_of_the_config(s: _Source) -> dict:
    return {"descriptor": s.descriptor_spec()}


@_builds("train_global_descriptor")
def _train_global_descriptor(s: _Source) -> dict:
    # The model trained on the training split is the same whether or not an evaluated dataset
    # fine-tunes it afterwards: the switch is not part of what it trains.
    entry = s.config["descriptors"][s._named("descriptor")]
    # The held-out training scenes take no gradient step; their loss chooses the epoch kept.
    heldout = s.config["grid"].get("heldout", [])
    return {"descriptor": s.descriptor_spec({k: v for k, v in entry.items()
                                             if k != "fine_tune"}),
            "heldout": [d for d in training_split(s.config) if d in heldout]}


@_builds("encode_global_descriptors", "import_precomputed_descriptors")
def _descriptor_of_the_dataset(s: _Source) -> dict:
    entry = s.config["descriptors"][s._named("descriptor")]
    return {"descriptor": s.descriptor_spec(s.with_dataset_paths(entry))}


# -- retrieval and ground truth ---------------------------------------------------------------

@_builds("retrieve")
def _retrieve(s: _Source) -> dict:
    options = {"descriptor": s.descriptor_spec(),
               "options": RetrievalOptions.from_config(s.config["retrieval"]),
               "task1_thresholds": None}
    if options["descriptor"].kind == "rerank":
        # Whether the shared matches are verified already, and RANSAC's threshold if not;
        # only a rerank's, so that no other ranking's job sees a change of matching.
        options["matching"] = MatchingOptions.from_config(s.config["matching"])
    return options


@_builds("retrieve_for_task1")
def _retrieve_for_task1(s: _Source) -> dict:
    # The oracle's ranking for Task 1: database poses within the accuracy thresholds first.
    return {**_retrieve(s), "task1_thresholds": s.thresholds()}


@_builds("retrieval_metrics")
def _retrieval_metrics(s: _Source) -> dict:
    return {"ks": s.ks("retrieval")}


@_builds("adaptive_k")
def _adaptive_k(s: _Source) -> dict:
    # The images a query retrieves at every k any stage of the grid reads.
    return {"ks": sorted({int(k) for ks in s.config["grid"]["k"].values() for k in ks})}


@_builds("pose_relevance")
def _pose_relevance(s: _Source) -> dict:
    return {"options": PoseRelevanceOptions.from_config(s.config["relevance"])}


@_builds("map_pairs", "ground_truth_pairs")
def _frustum_pairs(s: _Source) -> dict:
    return {"options": FrustumOptions.from_config(s.overridden("map_pairs"))}


@_builds("build_global_map", "build_global_map_part", "ground_truth_model")
def _known_pose_triangulation(s: _Source) -> dict:
    return {"options": TriangulationOptions.from_config(s.overridden("triangulation")), "seed": s.seed}


@_builds("map_partition")
def _map_partition(s: _Source) -> dict:
    maps = map_parts_section(s.dataset_entry())
    return {"parts": maps["parts"], "overlap_m": maps["overlap_m"]}


# -- local features and matching --------------------------------------------------------------

@_builds("extract_local_features")
def _extract_local_features(s: _Source) -> dict:
    feature = s._named("feature")
    return {"feature": FeatureSpec.from_config(
        feature, s.with_dataset_paths(s.config["features"][feature]))}


@_builds("match_features", "match_retrieval_pairs")
def _match(s: _Source) -> dict:
    return s.matching()


@_builds("retrieval_pairs")
def _retrieval_pairs(s: _Source) -> dict:
    # The pairs of the largest k of the grid's Task 2: a smaller k reads a subset of them.
    tasks = s.tasks2()
    return {"query_k": max([max(s.ks(task)) for task in tasks], default=0),
            "local_sfm_k": max(s.ks("task2a")) if "task2a" in tasks else 0}


# -- localization -----------------------------------------------------------------------------

@_builds("approximate_poses")
def _approximate_poses(s: _Source) -> dict:
    return {"methods": list(s.config["grid"]["task1_methods"]), "ks": s.ks("task1"),
            "alpha": s.config["task1"]["alpha"], "thresholds": s.thresholds()}


@_builds("approximate_poses_of_bound")
def _approximate_poses_of_bound(s: _Source) -> dict:
    # The oracle and random rankings, and those made from other rankings (fusion, diverse, rerank),
    # have no vectors for BDI and CSI to weigh.
    return {**_approximate_poses(s), "methods": ["ewb"]}


@_builds("localize_local_sfm")
def _localize_local_sfm(s: _Source) -> dict:
    task2a = s.config["task2a"]
    return {"ks": s.ks("task2a"),
            "pose": PoseEstimationOptions.from_config(task2a, seed=s.seed),
            "model": LocalModelOptions.from_config(task2a),
            "triangulation": TriangulationOptions.from_config(s.overridden("triangulation"))}


@_builds("localize_global_map")
def _localize_global_map(s: _Source) -> dict:
    return {"ks": s.ks("task2b"),
            "options": PoseEstimationOptions.from_config(s.config["task2b"], seed=s.seed)}


@_builds("gather_localization")
def _gather_localization(s: _Source) -> dict:
    return {"thresholds": s.thresholds()}


@_builds("write_submission")
def _write_submission(s: _Source) -> dict:
    return {"naming": SubmissionNaming.from_config(s.dataset_entry())}


# -- tables and analyses ----------------------------------------------------------------------

@_builds("correlation_table", "predictiveness_table", "failures_table")
def _bootstrapped_table(s: _Source) -> dict:
    return {"thresholds": s.thresholds(), "options": s.bootstrap()}


@_builds("descriptor_comparison_table")
def _descriptor_comparison_table(s: _Source) -> dict:
    return {**_bootstrapped_table(s), "retrieval_ks": s.ks("retrieval")}


@_builds("difficulty_table")
def _difficulty_table(s: _Source) -> dict:
    tasks = s.config["grid"]["tasks"]
    return {"thresholds": s.thresholds(), "ks": {task: s.ks(task) for task in tasks},
            "k": s.config["figures"]["difficulty_k"]}


@_builds("gallery")
def _gallery(s: _Source) -> dict:
    return {"queries": s.config["gallery"]["queries"]}


# -- the interface ----------------------------------------------------------------------------

MAP_PARTS_DEFAULTS = {"parts": 1, "overlap_m": 25.0}


def map_parts_section(entry: Mapping) -> dict:
    """A dataset entry's ``maps`` section with the schema's defaults (the validated config has
    them; a harness's own entry may not)."""
    return {**MAP_PARTS_DEFAULTS, **(entry.get("maps") or {})}


def stage_options(rule: str, config: Mapping, dataset: str | None = None, *,
                  descriptor: str | None = None, feature: str | None = None) -> dict[str, Any]:
    """The keyword arguments the stage of ``rule`` takes from the validated ``config``, for a
    job of ``dataset`` (and ``descriptor`` / ``feature`` where its options depend on them).

    A rule whose options depend on a wildcard that is not given raises MissingWildcard; the
    exception is the dataset of a rule that reads it only for its overrides (the map_pairs
    and triangulation rules): without one, the options are the configured sections', as for a
    harness's scene that the configuration does not define. An unknown rule raises UnknownRule.
    """
    try:
        build = _BUILDERS[rule]
    except KeyError:
        raise UnknownRule(f"stage_options: no options are built for rule {rule!r}; the rules "
                          f"with options: {', '.join(sorted(_BUILDERS))}") from None
    return build(_Source(rule, config, dataset, descriptor, feature))


def rules_with_options() -> list[str]:
    """The rules ``stage_options`` builds options for."""
    return sorted(_BUILDERS)


def with_dataset(config: Mapping, name: str, entry: Mapping) -> dict:
    """``config`` with one more dataset entry (or another one under ``name``): how a harness
    that makes a dataset of its own gets that dataset's options from ``stage_options``."""
    return {**config, "datasets": {**config["datasets"], name: dict(entry)}}
