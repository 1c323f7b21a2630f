# Image pairs and their matches. Each pair is matched once per feature: the map's frustum pairs
# first, then, in grid order, the pairs each descriptor's retrieval adds that no earlier
# descriptor has. A descriptor appended to the grid therefore adds its own matching jobs and
# reruns no other. A descriptor's new pairs are matched in the query shards of localization
# (its queries' pairs, and a part of the new database pairs, in two files: Task 2b reads only
# the first); the map's and the ground truth's in the dataset's matching parts (config: a
# dataset's `shards`).


def descriptor_chain(descriptor):
    """The grid descriptors up to and including this one (the shards its pairs are spread over)."""
    order = list(GRID.descriptors)
    if descriptor not in order:
        order.append(descriptor)
    return order[: order.index(descriptor) + 1]


def match_parts(dataset, feature, pairs):
    """The match files of the map's or the ground truth's pairs: the dataset's matching parts."""
    return [LAYOUT.match_part(dataset, feature, pairs, part)
            for part in part_names(shard_counts(dataset).matching)]


def match_index(dataset, feature, pairs):
    """The one file that links a list of match parts (`map`, `groundtruth`, or
    `retrieval-<descriptor>/database`): a job that reads hundreds of parts names one input.
    A list of one part is its own index (no job to link it)."""
    parts = indexed_parts(dataset, feature, pairs)
    return parts[0] if len(parts) == 1 else LAYOUT.match_index(dataset, feature, pairs)


def indexed_parts(dataset, feature, pairs):
    descriptor = LAYOUT.descriptor_of_database_list(pairs)
    if descriptor is not None:
        return [LAYOUT.retrieval_matches(dataset, feature, descriptor, "database", part)
                for part in part_names(shard_counts(dataset).localization)]
    return match_parts(dataset, feature, pairs)


def query_match_parts(dataset, feature, descriptor, part):
    """The matches of one query shard's query pairs under a descriptor (its own and those
    earlier descriptors of the chain matched first): all that Task 2b reads."""
    return [LAYOUT.retrieval_matches(dataset, feature, d, "query", part)
            for d in descriptor_chain(descriptor)]


def database_match_indexes(dataset, feature, descriptor):
    """Every database pair's matches a descriptor's local models may use, one index per list of
    parts: the map's, and those each descriptor of the chain added."""
    return [match_index(dataset, feature, "map")] + [
        match_index(dataset, feature, LAYOUT.retrieval_database_list(d))
        for d in descriptor_chain(descriptor)]


rule map_pairs:
    """Select database pairs whose viewing frusta overlap (the global map's pairs)."""
    input:
        dataset=dataset_json,
    output:
        pairs=LAYOUT.pairs("{dataset}", "map"),
    params:
        options=lambda w: stage_options("map_pairs", config, w.dataset),
    log:
        LAYOUT.log("{dataset}", "map_pairs"),
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/map_pairs.py"


rule retrieval_pairs:
    """List the query and database pairs a descriptor's retrieval needs that no earlier one holds."""
    input:
        map_pairs=LAYOUT.pairs("{dataset}", "map"),
        rankings=lambda w: [LAYOUT.ranking(w.dataset, d) for d in descriptor_chain(w.descriptor)],
    output:
        query_pairs=LAYOUT.retrieval_pairs("{dataset}", "{descriptor}", "query"),
        database_pairs=LAYOUT.retrieval_pairs("{dataset}", "{descriptor}", "database"),
    params:
        options=stage_options("retrieval_pairs", config),
    log:
        LAYOUT.log("{dataset}", "retrieval_pairs_{descriptor}"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/retrieval_pairs.py"


rule match_features:
    """Match the local features of one part of the map's or the ground truth's pairs, verified by known poses."""
    input:
        dataset=dataset_json,
        features=LAYOUT.features("{dataset}", "{feature}"),
        pairs=LAYOUT.pairs("{dataset}", "{pairs}"),
    output:
        matches=LAYOUT.match_part("{dataset}", "{feature}", "{pairs}", "{part}"),
    wildcard_constraints:
        pairs="map|groundtruth",
    params:
        options=lambda w: stage_options("match_features", config, w.dataset, feature=w.feature),
        # The GT model may use query poses; localization shards must never see them.
        verify_queries_with_poses=lambda w: w.pairs == "groundtruth",
    log:
        job_log("match_features"),
    benchmark:
        job_benchmark("match_features")
    threads: 2
    resources:
        mem_mb=6000,
        runtime=120,
    script:
        "../scripts/match_features.py"


rule match_retrieval_pairs:
    """Match one query shard's new retrieval pairs and its part of the new database pairs."""
    input:
        dataset=dataset_json,
        features=LAYOUT.features("{dataset}", "{feature}"),
        query_pairs=LAYOUT.retrieval_pairs("{dataset}", "{descriptor}", "query"),
        database_pairs=LAYOUT.retrieval_pairs("{dataset}", "{descriptor}", "database"),
    output:
        query_matches=LAYOUT.retrieval_matches("{dataset}", "{feature}", "{descriptor}", "query",
                                               "{part}"),
        database_matches=LAYOUT.retrieval_matches("{dataset}", "{feature}", "{descriptor}",
                                                  "database", "{part}"),
    params:
        options=lambda w: stage_options("match_retrieval_pairs", config, w.dataset, feature=w.feature),
    log:
        job_log("match_retrieval_pairs"),
    benchmark:
        job_benchmark("match_retrieval_pairs")
    threads: 2
    resources:
        mem_mb=6000,
        runtime=120,
    script:
        "../scripts/match_retrieval_pairs.py"


rule link_match_parts:
    """Link a list of match parts into one file that every reader of them names."""
    input:
        parts=lambda w: indexed_parts(w.dataset, w.feature, w.pairs),
    output:
        index=LAYOUT.match_index("{dataset}", "{feature}", "{pairs}"),
    wildcard_constraints:
        pairs="map|groundtruth|" + LAYOUT.retrieval_database_list(
            "(" + wildcard_pattern(DESCRIPTORS) + ")"),
    log:
        LAYOUT.log("{dataset}", "link_match_parts_{feature}_{pairs}"),
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    script:
        "../scripts/link_match_parts.py"
