"""The heavy jobs of the workflow, listed once: each heavy rule's job name, from which come its
log, its ``benchmark:`` file and its record in the cost table (rule cost_table).

A job's name is a pattern over its rule's wildcards (``retrieve_{descriptor}``) inside a scope
(its dataset, or ``training`` or ``tables`` for the jobs of no one dataset). A rule gives its
wildcards as themselves and gets its patterns; the cost table gives values and gets files.
"""
from __future__ import annotations

from dataclasses import dataclass

from .layout import Layout


class _KeepWildcards(dict):
    """Format values that leave each wildcard not given as the wildcard itself."""

    def __missing__(self, key):
        return "{" + key + "}"


@dataclass(frozen=True)
class HeavyJob:
    """One heavy rule: the stage it is counted under in the cost table, and its job's name."""

    rule: str
    stage: str
    name: str
    scope: str = "{dataset}"

    def _filled(self, values: dict) -> tuple[str, str]:
        known = _KeepWildcards(values)
        return self.scope.format_map(known), self.name.format_map(known)

    def log(self, layout: Layout, **values) -> str:
        return layout.log(*self._filled(values))

    def benchmark(self, layout: Layout, **values) -> str:
        return layout.benchmark(*self._filled(values))

    def cost_record(self, layout: Layout, **values) -> dict:
        """{file, dataset, stage, job} of one job, as the cost table lists it (``dataset`` is
        the job's scope: its dataset, or ``training``)."""
        scope, name = self._filled(values)
        return {"file": layout.benchmark(scope, name), "dataset": scope, "stage": self.stage,
                "job": name}


HEAVY_JOBS = {job.rule: job for job in (
    HeavyJob("generate_synthetic_scene", "generate_synthetic_scene", "generate_synthetic_scene"),
    HeavyJob("describe_images", "describe_images", "describe_images_{side}"),
    HeavyJob("fit_global_descriptor", "fit_global_descriptor",
             "fit_global_descriptor_{descriptor}", scope="training"),
    HeavyJob("train_global_descriptor", "train_global_descriptor",
             "train_global_descriptor_{descriptor}", scope="training"),
    HeavyJob("fine_tune_global_descriptor", "fine_tune_global_descriptor",
             "fine_tune_global_descriptor_{descriptor}"),
    HeavyJob("encode_global_descriptors", "encode_global_descriptors",
             "encode_global_descriptors_{descriptor}"),
    HeavyJob("retrieve", "retrieve", "retrieve_{descriptor}"),
    # Task 1's oracle ranking is a retrieval too, and counted as one.
    HeavyJob("retrieve_for_task1", "retrieve", "retrieve_{descriptor}@task1"),
    HeavyJob("ground_truth_model", "ground_truth_model", "ground_truth_model_{feature}"),
    HeavyJob("extract_local_features", "extract_local_features",
             "extract_local_features_{feature}_{part}"),
    HeavyJob("match_features", "match_features", "match_features_{feature}_{pairs}_{part}"),
    # The matching of the pairs retrieval adds is matching, whichever rule does it.
    HeavyJob("match_retrieval_pairs", "match_features",
             "match_retrieval_pairs_{feature}_{descriptor}_{part}"),
    HeavyJob("build_global_map", "build_global_map", "build_global_map_{feature}"),
    # A part of the map is counted as the map it is a part of.
    HeavyJob("build_global_map_part", "build_global_map", "build_global_map_{feature}_{part}"),
    HeavyJob("localize_local_sfm", "task2a", "task2a/{descriptor}_{feature}_{part}"),
    HeavyJob("localize_global_map", "task2b", "task2b/{descriptor}_{feature}_{part}"),
    HeavyJob("correlation_table", "correlation_table", "correlation", scope="tables"),
    HeavyJob("predictiveness_table", "predictiveness_table", "predictiveness", scope="tables"),
    HeavyJob("descriptor_comparison_table", "descriptor_comparison_table",
             "descriptor_comparison", scope="tables"),
)}

# The Task 2 rule of each task, whose jobs the cost table counts under the task's name.
LOCALIZATION_RULES = {"task2a": "localize_local_sfm", "task2b": "localize_global_map"}
