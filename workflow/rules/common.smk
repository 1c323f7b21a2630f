# The layout, wildcard constraints, and what the grid asks of every stage.
import os

from locbench.infra.config import BOUND_KINDS, POSTPROCESSED_KINDS, with_bases
from locbench.localization.evaluation import format_threshold, cell_labels
from locbench.infra.sharding import PART_PATTERN, ShardCounts, part_names
from locbench.sweeps.levels import sweep_levels
from locbench.wiring.jobs import HEAVY_JOBS, LOCALIZATION_RULES
from locbench.wiring.stage_options import map_parts_section, stage_options

# LAYOUT, every file of the workflow, is made in the Snakefile (the run folder's check needs it).

DATASETS = config["datasets"]
DESCRIPTORS = config["descriptors"]
FEATURES = config["features"]
SYNTHETIC = [name for name, d in DATASETS.items() if d["format"] == "synthetic"]
# The levels of the difficulty sweeps (locbench.sweeps.levels: each a dataset derived from its
# base's by derive_sweep_level); every other dataset is imported.
SWEEP_LEVELS = [name for name, d in DATASETS.items() if d["format"] == "sweep"]
IMPORTED = [name for name in DATASETS if name not in SWEEP_LEVELS]
BOUNDS = [n for n, d in DESCRIPTORS.items() if d["kind"] in BOUND_KINDS]
# Rankings made from other descriptors' rankings (fusion, diverse, rerank): data points like any
# descriptor, but with no vectors, so Task 1 runs them as it runs the bounds (EWB only).
POSTPROCESSED = [n for n, d in DESCRIPTORS.items() if d["kind"] in POSTPROCESSED_KINDS]
WITHOUT_VECTORS = BOUNDS + POSTPROCESSED
# Adaptive rankings: a k of each query's own, stored in the ranking file (read by every task)
# and recorded per query by rule adaptive_k.
ADAPTIVE = [n for n, d in DESCRIPTORS.items() if d["kind"] == "adaptive"]
IMAGE_DESCRIPTORS = [n for n, d in DESCRIPTORS.items()
                     if d["kind"] not in (*BOUND_KINDS, *POSTPROCESSED_KINDS, "precomputed")]
TRAINED = [n for n, d in DESCRIPTORS.items() if d["kind"] == "trained"]
# Oracles whose Task 1 reads a ranking of its own (retrieval/<oracle>@task1.h5): every top k
# chosen greedily so that its EWB pose meets the most evaluation thresholds, so that the bound
# ranks by what Task 1 counts as a success (its other tasks and the retrieval metrics read its
# `relevance` ranking).
TASK1_ORACLES = [n for n, d in DESCRIPTORS.items()
                 if d["kind"] == "oracle" and d.get("task1", "within-thresholds") == "within-thresholds"]
FINE_TUNED = [n for n in TRAINED if DESCRIPTORS[n].get("fine_tune")]
FINE_TUNE_KEYS = ("fine_tune", "fine_tune_epochs", "fine_tune_learning_rate")
# The tables' spelling of the thresholds the figures and the gallery show (section figures).
FIGURE_THRESHOLD = format_threshold(*config["figures"]["threshold"])
TASK2_FIGURE_THRESHOLDS = [format_threshold(*t) for t in config["figures"]["task2_thresholds"]]


def base_model_of(name):
    """The trained entry whose model a fine-tuned one starts from: its twin (the same entry
    without the fine-tuning keys) where the config defines one, so that the training split's
    model is trained once; else itself (trained under its own name)."""
    def without_fine_tuning(entry):
        return {k: v for k, v in entry.items() if k not in FINE_TUNE_KEYS}

    base = without_fine_tuning(DESCRIPTORS[name])
    twins = [n for n in TRAINED
             if n not in FINE_TUNED and without_fine_tuning(DESCRIPTORS[n]) == base]
    return twins[0] if twins else name
TASK2 = [task for task in ("task2a", "task2b") if task in GRID.tasks]

wildcard_constraints:
    dataset=wildcard_pattern(DATASETS),
    descriptor=wildcard_pattern(DESCRIPTORS),
    feature=wildcard_pattern(FEATURES),
    k=r"\d+",
    part=PART_PATTERN,


def shard_counts(dataset):
    """How many jobs the dataset's extraction, database matching and localization take."""
    return ShardCounts.for_dataset(DATASETS[dataset], config["sharding"])


def dataset_json(wildcards):
    return LAYOUT.dataset_json(wildcards.dataset)


def ranking_file(dataset, descriptor, task=None):
    """The ranking a task reads of a descriptor (task None: the retrieval metrics' ranking)."""
    return LAYOUT.ranking(dataset, descriptor,
                          for_task1=task == "task1" and descriptor in TASK1_ORACLES)


def job_log(rule):
    """The log pattern of a heavy rule's jobs, named as the job (locbench.wiring.jobs)."""
    return HEAVY_JOBS[rule].log(LAYOUT)


def job_benchmark(rule):
    """The benchmark pattern of a heavy rule's jobs, which the cost table gathers."""
    return HEAVY_JOBS[rule].benchmark(LAYOUT)


def has_query_ground_truth(dataset):
    """Synthetic scenes always have it; real datasets only if every query has a pose.

    Known from the config before any job runs: kapture and COLMAP datasets declare it with
    `query_ground_truth` (default true), so that the DAG never depends on file contents.
    """
    entry = DATASETS[dataset]
    return entry["format"] == "synthetic" or entry["query_ground_truth"]


def evaluated_datasets():
    return [d for d in GRID.datasets if has_query_ground_truth(d)]


def descriptor_kind(name):
    return DESCRIPTORS[name]["kind"]


def grid_descriptors(dataset):
    """Descriptors of the grid that apply to a dataset (the oracle needs query ground truth)."""
    return [d for d in GRID.descriptors
            if descriptor_kind(d) != "oracle" or has_query_ground_truth(dataset)]


def ranked_descriptors(descriptors):
    """The descriptors, then the bases their post-processed rankings read (transitively),
    which are encoded and ranked whether or not the grid names them."""
    return with_bases(descriptors, DESCRIPTORS)


def task1_methods(descriptor):
    """Task 1 methods of a descriptor: the bounds and the post-processed rankings have no
    vectors for BDI and CSI."""
    return ["ewb"] if descriptor in WITHOUT_VECTORS else GRID.task1_methods


def localization_cells(datasets=None):
    """(dataset, task, descriptor, variant, k) of every cell of the grid: one localization
    result, the variant being Task 1's method or Task 2's local feature."""
    cells = []
    for dataset in GRID.datasets if datasets is None else datasets:
        for descriptor in grid_descriptors(dataset):
            if "task1" in GRID.tasks:
                cells += [(dataset, "task1", descriptor, method, k)
                          for method in task1_methods(descriptor) for k in GRID.k["task1"]]
            for task in TASK2:
                cells += [(dataset, task, descriptor, feature, k)
                          for feature in GRID.features for k in GRID.k[task]]
    return cells


def job_outputs(task):
    """The files of one localization job, for its rule's output: one file per job, not per
    cell, since Snakemake's planning time grows with the files it tracks."""
    return LAYOUT.job_files("{dataset}", task, "{descriptor}", "{feature}")


def localization_shard(task):
    """The poses of one query shard of a Task 2 job (``{part}``), gathered into the job's."""
    return LAYOUT.localization_shard("{dataset}", task, "{descriptor}", "{feature}", "{part}")


def localization_targets(task):
    """Every job's poses of a task; for a dataset without query ground truth (whose results
    are the files it submits to visuallocalization.net) also every cell's submission."""
    cells = [cell for cell in localization_cells() if cell[1] == task]
    jobs = [LAYOUT.job_file(*cell[:4], "poses") for cell in cells]
    submissions = [LAYOUT.submission(*cell) for cell in cells
                   if not has_query_ground_truth(cell[0])]
    return list(dict.fromkeys(jobs)) + submissions


def heavy_jobs_of_all():
    """(rule, wildcards) of every heavy job `all` runs, in the cost table's order."""
    jobs = []

    def add(rule, **wildcards):
        jobs.append((rule, wildcards))

    learners = [d for d in ranked_descriptors(GRID.descriptors) if d in IMAGE_DESCRIPTORS]
    for d in dict.fromkeys(base_model_of(d) if d in TRAINED else d for d in learners):
        add("train_global_descriptor" if d in TRAINED else "fit_global_descriptor", descriptor=d)
    described = backbone_files_read()
    for dataset in GRID.training if learners else []:
        if DATASETS[dataset]["format"] == "synthetic":
            add("generate_synthetic_scene", dataset=dataset)
        if backbone_file(dataset) in described:
            add("describe_images", dataset=dataset, side=TRAINING_SIDE)
    for dataset in GRID.datasets:
        if DATASETS[dataset]["format"] == "synthetic":
            add("generate_synthetic_scene", dataset=dataset)
        descriptors = grid_descriptors(dataset)
        if backbone_file(dataset) in described:
            add("describe_images", dataset=dataset, side=TRAINING_SIDE)
        for d in ranked_descriptors(descriptors):
            if d in FINE_TUNED:
                add("fine_tune_global_descriptor", dataset=dataset, descriptor=d)
            if d in IMAGE_DESCRIPTORS:
                add("encode_global_descriptors", dataset=dataset, descriptor=d)
            add("retrieve", dataset=dataset, descriptor=d)
            if d in TASK1_ORACLES and "task1" in GRID.tasks:
                add("retrieve_for_task1", dataset=dataset, descriptor=d)
        counts = shard_counts(dataset)
        for f in GRID.features if TASK2 else []:
            for part in part_names(counts.features):
                add("extract_local_features", dataset=dataset, feature=f, part=part)
            for part in part_names(counts.matching):
                add("match_features", dataset=dataset, feature=f, pairs="map", part=part)
            for d in descriptors:
                for part in part_names(counts.localization):
                    add("match_retrieval_pairs", dataset=dataset, feature=f, descriptor=d,
                        part=part)
            if "task2b" in TASK2 and map_parts(dataset) == 1:
                add("build_global_map", dataset=dataset, feature=f)
            elif "task2b" in TASK2:
                for part in part_names(map_parts(dataset)):
                    add("build_global_map_part", dataset=dataset, feature=f, part=part)
            for task in TASK2:
                for d in descriptors:
                    for part in part_names(counts.localization):
                        add(LOCALIZATION_RULES[task], dataset=dataset, descriptor=d, feature=f,
                            part=part)
    return jobs


def cost_measurements():
    """{file, dataset, stage, job} of every heavy job `all` runs, for the cost table: each
    record named by the job list that names the rules' benchmark files."""
    records = [HEAVY_JOBS[rule].cost_record(LAYOUT, **wildcards)
               for rule, wildcards in heavy_jobs_of_all()]
    for record, (rule, wildcards) in zip(records, heavy_jobs_of_all()):
        # A post-processed ranking's retrieve job is the post-processing's own cost.
        if rule == "retrieve" and wildcards["descriptor"] in POSTPROCESSED:
            record["stage"] = "postprocess"
    return records
