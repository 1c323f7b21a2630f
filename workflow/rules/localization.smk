# Localization: Task 1 (pose approximation), Task 2a (local SfM) and Task 2b (global map), and
# the submission file of one cell, in that order.


# Task 1, pose approximation: a weighted combination of the top-k database poses.
# One job per dataset x descriptor writes every method and k: each costs milliseconds, a job
# costs a process start and the reading of its inputs (about half a core-second).


rule approximate_poses:
    """Approximate each query pose from its top-k retrieved poses with EWB, BDI and CSI, for every k."""
    input:
        dataset=dataset_json,
        ranking=LAYOUT.ranking("{dataset}", "{descriptor}"),
        descriptors=LAYOUT.global_descriptors("{dataset}", "{descriptor}"),
    output:
        **job_outputs("task1"),
    wildcard_constraints:
        descriptor=wildcard_pattern([n for n in DESCRIPTORS if n not in WITHOUT_VECTORS]),
    params:
        options=stage_options("approximate_poses", config),
    log:
        LAYOUT.log("{dataset}", "task1/{descriptor}"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/approximate_poses.py"


rule approximate_poses_of_bound:
    """Approximate each query pose by EWB of a ranking without vectors (oracle, random, fusion, diverse), for every k."""
    input:
        dataset=dataset_json,
        ranking=lambda w: ranking_file(w.dataset, w.descriptor, "task1"),
    output:
        **job_outputs("task1"),
    wildcard_constraints:
        descriptor=wildcard_pattern(WITHOUT_VECTORS),
    params:
        options=stage_options("approximate_poses_of_bound", config),
    log:
        LAYOUT.log("{dataset}", "task1/{descriptor}"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/approximate_poses.py"


# Task 2a, local SfM (the paper's version): a model triangulated on the fly from the top-k
# database images with their poses fixed, the query registered in it by PnP. One job per query
# shard (a dataset's `shards.localization`), gathered into the job files by gather_localization.


rule localize_local_sfm:
    """Localize one shard of the queries against local models of their top-k retrieved images."""
    input:
        dataset=dataset_json,
        features=LAYOUT.features("{dataset}", "{feature}"),
        ranking=LAYOUT.ranking("{dataset}", "{descriptor}"),
        matches=lambda w: (query_match_parts(w.dataset, w.feature, w.descriptor, w.part)
                           + database_match_indexes(w.dataset, w.feature, w.descriptor)),
    output:
        poses=localization_shard("task2a"),
    params:
        options=lambda w: stage_options("localize_local_sfm", config, w.dataset),
    log:
        job_log("localize_local_sfm"),
    benchmark:
        job_benchmark("localize_local_sfm")
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/localize_local_sfm.py"


# Task 2b, global map: query keypoints matched to the top-k images, lifted to 2D-3D through the
# map's tracks, PnP. One job per query shard, reading only its own queries' matches; gathered
# into the job files by gather_localization. A map in parts (`maps.parts`): each query in every
# part that holds one of its top k, the pose with the most inliers kept, the part recorded.


rule localize_global_map:
    """Localize one shard of the queries against the global map through their top-k retrieved images."""
    input:
        dataset=dataset_json,
        features=LAYOUT.features("{dataset}", "{feature}"),
        ranking=LAYOUT.ranking("{dataset}", "{descriptor}"),
        matches=lambda w: query_match_parts(w.dataset, w.feature, w.descriptor, w.part),
        index=lambda w: map_indexes(w.dataset, w.feature),
        partition=lambda w: ([] if map_parts(w.dataset) == 1
                             else [LAYOUT.map_partition(w.dataset)]),
    output:
        poses=localization_shard("task2b"),
        map_parts=LAYOUT.map_part_choices("{dataset}", "{descriptor}", "{feature}", "{part}"),
    params:
        options=stage_options("localize_global_map", config),
    log:
        job_log("localize_global_map"),
    benchmark:
        job_benchmark("localize_global_map")
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/localize_global_map.py"


rule gather_localization:
    """Gather a Task 2 job's query shards into its poses, errors and accuracy files."""
    input:
        dataset=dataset_json,
        shards=lambda w: [localization_shard(w.task).format(**w, part=part)
                          for part in part_names(shard_counts(w.dataset).localization)],
    output:
        **job_outputs("{task}"),
    wildcard_constraints:
        task="task2a|task2b",
    params:
        options=stage_options("gather_localization", config),
    log:
        LAYOUT.log("{dataset}", "{task}/{descriptor}_{feature}_gather"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/gather_localization.py"


# The visuallocalization.net submission file of one cell, from its job's poses. `all` asks for
# them where they are the results (datasets without query ground truth); elsewhere they are
# made on request, by their path.


def submission_method(wildcards):
    return cell_labels(wildcards.task, wildcards.variant)[0]


rule write_submission:
    """Write one cell's visuallocalization.net submission file from its job's poses."""
    input:
        poses=lambda w: LAYOUT.job_file(w.dataset, w.task, w.descriptor, w.variant, "poses"),
    output:
        submission=LAYOUT.submission("{dataset}", "{task}", "{descriptor}", "{variant}", "{k}"),
    wildcard_constraints:
        task="task1|task2a|task2b",
        variant=wildcard_pattern([*GRID.task1_methods, *FEATURES]),
    params:
        method=submission_method,
        options=lambda w: stage_options("write_submission", config, w.dataset),
    log:
        LAYOUT.log("{dataset}", "{task}/{descriptor}_{variant}_k{k}_submission"),
    localrule: True
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    script:
        "../scripts/write_submission.py"
