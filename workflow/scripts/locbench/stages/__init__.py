"""The stage layer: one function per workflow rule, named as the rule.

A stage takes paths (its rule's inputs and outputs, by the rule's names for them) and typed
options (``locbench.options``, built from the configuration by their ``from_config``), and
writes its outputs. The rule scripts in workflow/scripts/ are adapters that hand a job's
input, params, output and threads to their stage; the tests and the performance harness call
the same functions. Rule ``X`` of workflow/rules/<file>.smk runs ``stages.X``, defined in
``stages/<file>.py`` (Task 1, 2a and 2b in ``localization``; the gathering rules in ``tables``).
"""
from .analysis import failures_table, gallery, predictiveness_table
from .datasets import generate_synthetic_scene, import_dataset
from .descriptors import (encode_global_descriptors, fit_global_descriptor,
                          import_precomputed_descriptors)
from .features import extract_local_features
from .figures import (figure_correlation, figure_failures, figure_oracle_gap,
                      figure_predictiveness, figure_relevance, figure_retrieval, figure_task1,
                      figure_task2)
from .ground_truth import covisibility_relevance, pose_relevance
from .localization import approximate_poses, localize_global_map, localize_local_sfm
from .maps import build_global_map, ground_truth_model
from .matching import ground_truth_pairs, map_pairs, match_features, retrieval_pairs
from .retrieval import retrieval_metrics, retrieve
from .tables import (correlation_table, cost_table, localization_table, maps_table,
                     retrieval_metrics_table)
from .training import (describe_training_images, fine_tune_global_descriptor,
                       train_global_descriptor)

__all__ = ["approximate_poses", "build_global_map", "correlation_table", "cost_table",
           "covisibility_relevance", "describe_training_images", "encode_global_descriptors",
           "extract_local_features", "failures_table", "figure_correlation", "figure_failures",
           "figure_oracle_gap", "figure_predictiveness", "figure_relevance", "figure_retrieval",
           "figure_task1", "figure_task2", "fine_tune_global_descriptor", "fit_global_descriptor",
           "gallery", "generate_synthetic_scene", "ground_truth_model", "ground_truth_pairs",
           "import_dataset", "import_precomputed_descriptors", "localization_table",
           "localize_global_map", "localize_local_sfm", "map_pairs", "maps_table",
           "match_features", "pose_relevance", "predictiveness_table", "retrieval_metrics",
           "retrieval_metrics_table", "retrieval_pairs", "retrieve", "train_global_descriptor"]
