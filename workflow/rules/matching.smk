# Image pairs and their matches. Each pair is matched once per feature: the map's frustum pairs
# first, then, in grid order, the pairs each descriptor's retrieval adds that no earlier
# descriptor has. A descriptor appended to the grid therefore adds its own matching jobs and
# reruns no other. A descriptor's new pairs are matched in the query shards of localization
# (its queries' pairs, and a part of the new database pairs, in two files: Task 2b reads only
# the first); the map's and the ground truth's in the dataset's matching parts (config: a
# dataset's `shards`).


def query_k():
    return max([max(GRID.k[t]) for t in TASK2], default=0)


def local_sfm_k():
    return max(GRID.k["task2a"]) if "task2a" in TASK2 else 0


def descriptor_chain(descriptor):
    """The grid descriptors up to and including this one (the shards its pairs are spread over)."""
    order = list(GRID.descriptors)
    if descriptor not in order:
        order.append(descriptor)
    return order[: order.index(descriptor) + 1]


def match_parts(dataset, feature, pairs):
    """The match files of the map's or the ground truth's pairs: the dataset's matching parts."""
    return [f"{RESULTS}/{dataset}/matches/{feature}/{pairs}/{part}.h5"
            for part in part_names(shard_counts(dataset).matching)]


def retrieval_matches(dataset, feature, descriptor, side, part):
    """The matches a descriptor's retrieval added in one query shard: its queries' pairs
    (side `query`), or that shard's part of the new database pairs (side `database`)."""
    return f"{RESULTS}/{dataset}/matches/{feature}/retrieval-{descriptor}/{side}-{part}.h5"


def match_index_file(dataset, feature, pairs):
    return f"{RESULTS}/{dataset}/matches/{feature}/{pairs}.h5"


def match_index(dataset, feature, pairs):
    """The one file that links a list of match parts (`map`, `groundtruth`, or
    `retrieval-<descriptor>/database`): a job that reads hundreds of parts names one input.
    A list of one part is its own index (no job to link it)."""
    parts = indexed_parts(dataset, feature, pairs)
    return parts[0] if len(parts) == 1 else match_index_file(dataset, feature, pairs)


def indexed_parts(dataset, feature, pairs):
    if pairs.endswith("/database"):
        descriptor = pairs[len("retrieval-"):-len("/database")]
        return [retrieval_matches(dataset, feature, descriptor, "database", part)
                for part in part_names(shard_counts(dataset).localization)]
    return match_parts(dataset, feature, pairs)


def query_match_parts(dataset, feature, descriptor, part):
    """The matches of one query shard's query pairs under a descriptor (its own and those
    earlier descriptors of the chain matched first): all that Task 2b reads."""
    return [retrieval_matches(dataset, feature, d, "query", part)
            for d in descriptor_chain(descriptor)]


def database_match_indexes(dataset, feature, descriptor):
    """Every database pair's matches a descriptor's local models may use, one index per list of
    parts: the map's, and those each descriptor of the chain added."""
    return [match_index(dataset, feature, "map")] + [
        match_index(dataset, feature, f"retrieval-{d}/database")
        for d in descriptor_chain(descriptor)]


rule map_pairs:
    """Select database pairs whose viewing frusta overlap (the global map's pairs)."""
    input:
        dataset=dataset_json,
    output:
        pairs=f"{RESULTS}/{{dataset}}/pairs/map.txt",
    params:
        map_pairs=lambda w: map_pairs_section(w.dataset),
    log:
        f"{LOGS}/{{dataset}}/map_pairs.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/map_pairs.py"


rule retrieval_pairs:
    """List the query and database pairs a descriptor's retrieval needs that no earlier one holds."""
    input:
        map_pairs=f"{RESULTS}/{{dataset}}/pairs/map.txt",
        rankings=lambda w: [f"{RESULTS}/{w.dataset}/retrieval/{d}.h5"
                            for d in descriptor_chain(w.descriptor)],
    output:
        query_pairs=f"{RESULTS}/{{dataset}}/pairs/retrieval-{{descriptor}}-query.txt",
        database_pairs=f"{RESULTS}/{{dataset}}/pairs/retrieval-{{descriptor}}-database.txt",
    params:
        query_k=query_k(),
        local_sfm_k=local_sfm_k(),
    log:
        f"{LOGS}/{{dataset}}/retrieval_pairs_{{descriptor}}.log",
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
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
        pairs=f"{RESULTS}/{{dataset}}/pairs/{{pairs}}.txt",
    output:
        matches=f"{RESULTS}/{{dataset}}/matches/{{feature}}/{{pairs}}/{{part}}.h5",
    wildcard_constraints:
        pairs="map|groundtruth",
    params:
        matching=config["matching"],
        # The GT model may use query poses; localization shards must never see them.
        verify_queries_with_poses=lambda w: w.pairs == "groundtruth",
        matcher=lambda w: config["matching"]["matchers"].get(w.feature, "nn"),
        # LightGlue's weights are named by the feature's kind (aliked, disk); read only when
        # the matcher is lightglue.
        lightglue_weights=lambda w: FEATURES[w.feature]["kind"],
    log:
        f"{LOGS}/{{dataset}}/match_features_{{feature}}_{{pairs}}_{{part}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/match_features_{{feature}}_{{pairs}}_{{part}}.tsv"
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
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
        query_pairs=f"{RESULTS}/{{dataset}}/pairs/retrieval-{{descriptor}}-query.txt",
        database_pairs=f"{RESULTS}/{{dataset}}/pairs/retrieval-{{descriptor}}-database.txt",
    output:
        query_matches=retrieval_matches("{dataset}", "{feature}", "{descriptor}", "query",
                                        "{part}"),
        database_matches=retrieval_matches("{dataset}", "{feature}", "{descriptor}",
                                           "database", "{part}"),
    params:
        matching=config["matching"],
        matcher=lambda w: config["matching"]["matchers"].get(w.feature, "nn"),
        # LightGlue's weights are named by the feature's kind (aliked, disk); read only when
        # the matcher is lightglue.
        lightglue_weights=lambda w: FEATURES[w.feature]["kind"],
    log:
        f"{LOGS}/{{dataset}}/match_retrieval_pairs_{{feature}}_{{descriptor}}_{{part}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/match_retrieval_pairs_{{feature}}_{{descriptor}}_{{part}}.tsv"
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
        index=match_index_file("{dataset}", "{feature}", "{pairs}"),
    wildcard_constraints:
        pairs="map|groundtruth|retrieval-(" + wildcard_pattern(DESCRIPTORS) + ")/database",
    log:
        f"{LOGS}/{{dataset}}/link_match_parts_{{feature}}_{{pairs}}.log",
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    script:
        "../scripts/link_match_parts.py"
