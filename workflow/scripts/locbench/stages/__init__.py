"""The stage layer: the functions the workflow's rules run, named as their rules.

A stage takes paths (its rule's inputs and outputs, by the rule's names for them) and typed
options (``locbench.infra.options``, built for each rule from the configuration by
``locbench.wiring.stage_options.stage_options``), and writes its outputs. The rule scripts in workflow/scripts/ are adapters that hand a job's
input, params, output and threads to their stage; the tests and the performance harness call
the same functions. Each rule ``X`` of workflow/rules/<file>.smk that runs a script runs
workflow/scripts/<S>.py and its stage ``stages.<S>``, defined in ``stages/<file>.py``, where
``S`` is ``X``, or, for rules that share one adapter, the start of each of their names
(``retrieve_for_task1`` runs ``retrieve``). tests/test_stage_table.py holds the rules files,
the adapters and the table below to it.
"""
from importlib import import_module

# Each stage's module, imported on first use: a job imports only its own stage's dependencies
# (torch, pycolmap, pandas, matplotlib are each a few tenths of a second to a second), which
# is most of the fixed cost of a small job.
_MODULES = {
    "analysis": ["descriptor_comparison_table", "difficulty_table", "failures_table", "gallery",
                 "predictiveness_table"],
    "datasets": ["derive_sweep_level", "generate_synthetic_scene", "import_dataset"],
    "figures": ["figure_correlation", "figure_cost_accuracy", "figure_difficulty",
                "figure_failures", "figure_oracle_gap",
                "figure_predictiveness", "figure_relevance", "figure_retrieval", "figure_task1",
                "figure_task2"],
    "global_features": ["encode_global_descriptors", "fit_global_descriptor",
                        "import_precomputed_descriptors"],
    "ground_truth": ["covisibility_relevance", "ground_truth_model", "ground_truth_pairs",
                     "pose_relevance"],
    "local_features": ["extract_local_features", "link_local_feature_shards"],
    "localization": ["approximate_poses", "gather_localization", "localize_global_map",
                     "localize_local_sfm", "write_submission"],
    "maps": ["build_global_map", "build_global_map_part", "map_partition"],
    "matching": ["link_match_parts", "map_pairs", "match_features", "match_retrieval_pairs",
                 "retrieval_pairs"],
    "retrieval": ["adaptive_k", "retrieval_metrics", "retrieve"],
    "tables": ["correlation_table", "cost_per_query_table", "cost_table", "localization_table",
               "maps_table",
               "query_outcomes_table", "retrieval_metrics_table"],
    "training": ["describe_images", "fine_tune_global_descriptor",
                 "train_global_descriptor"],
}
_MODULE_OF = {name: module for module, names in _MODULES.items() for name in names}
__all__ = sorted(_MODULE_OF)  # noqa: PLE0605 (built from the table above, kept in sync)


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
