# Task 2b's global map: database images triangulated with their known poses, poses fixed in BA.

rule build_global_map:
    """Triangulate the database images' matches with known poses and bundle-adjust the points."""
    input:
        dataset=dataset_json,
        features=LAYOUT.features("{dataset}", "{feature}"),
        pairs=LAYOUT.pairs("{dataset}", "map"),
        matches=lambda w: match_index(w.dataset, w.feature, "map"),
    output:
        model=directory(LAYOUT.map_model("{dataset}", "{feature}")),
        stats=LAYOUT.map_stats("{dataset}", "{feature}"),
        index=LAYOUT.map_index("{dataset}", "{feature}"),
    params:
        options=lambda w: stage_options("build_global_map", config, w.dataset),
    log:
        job_log("build_global_map"),
    benchmark:
        job_benchmark("build_global_map")
    threads: 2
    resources:
        mem_mb=8000,
        runtime=120,
    script:
        "../scripts/build_global_map.py"


# A dataset whose `maps.parts` is above 1: its database images cut into spatial parts (one
# partition for every feature), each part triangulated by its own job (README, "Map parts").


def map_parts(dataset):
    """How many spatial parts the dataset's global map is built in (1: one map)."""
    return map_parts_section(DATASETS[dataset])["parts"]


def map_indexes(dataset, feature):
    """The map index files a Task 2b job reads: the one map's, or every part's."""
    if map_parts(dataset) == 1:
        return [LAYOUT.map_index(dataset, feature)]
    return [LAYOUT.map_part_index(dataset, feature, part)
            for part in part_names(map_parts(dataset))]


def map_stats_files(dataset, feature):
    """The statistics of the one map, or of every part, for the maps table."""
    if map_parts(dataset) == 1:
        return [LAYOUT.map_stats(dataset, feature)]
    return [LAYOUT.map_part_stats(dataset, feature, part)
            for part in part_names(map_parts(dataset))]


rule map_partition:
    """Cut the database images into the spatial parts of the global map, each with its margin."""
    input:
        dataset=dataset_json,
    output:
        partition=LAYOUT.map_partition("{dataset}"),
    params:
        options=lambda w: stage_options("map_partition", config, w.dataset),
    log:
        LAYOUT.log("{dataset}", "map_partition"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/map_partition.py"


rule build_global_map_part:
    """Triangulate one spatial part of the global map: its map pairs, from their matched keypoints."""
    input:
        dataset=dataset_json,
        features=LAYOUT.features("{dataset}", "{feature}"),
        pairs=LAYOUT.pairs("{dataset}", "map"),
        matches=lambda w: match_index(w.dataset, w.feature, "map"),
        partition=LAYOUT.map_partition("{dataset}"),
    output:
        model=directory(LAYOUT.map_part_model("{dataset}", "{feature}", "{part}")),
        stats=LAYOUT.map_part_stats("{dataset}", "{feature}", "{part}"),
        index=LAYOUT.map_part_index("{dataset}", "{feature}", "{part}"),
    params:
        options=lambda w: stage_options("build_global_map_part", config, w.dataset),
    log:
        job_log("build_global_map_part"),
    benchmark:
        job_benchmark("build_global_map_part")
    threads: 2
    resources:
        mem_mb=8000,
        runtime=120,
    script:
        "../scripts/build_global_map_part.py"
