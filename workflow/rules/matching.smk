# Image pairs and their matches. Each pair is matched once per feature: the map's frustum pairs
# first, then, in grid order, the pairs each descriptor's retrieval adds that no earlier shard
# has. A descriptor appended to the grid therefore adds one matching job and reruns no other.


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


def match_shards(dataset, feature, descriptor):
    return ([f"{RESULTS}/{dataset}/matches/{feature}/map.h5"]
            + [f"{RESULTS}/{dataset}/matches/{feature}/retrieval-{d}.h5"
               for d in descriptor_chain(descriptor)])


rule map_pairs:
    """Select database pairs whose viewing frusta overlap (the global map's pairs)."""
    input:
        dataset=dataset_json,
    output:
        pairs=f"{RESULTS}/{{dataset}}/pairs/map.txt",
    params:
        global_map=lambda w: global_map_section(w.dataset),
    log:
        f"{LOGS}/{{dataset}}/map_pairs.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/map_pairs.py"


rule retrieval_pairs:
    """List the pairs a descriptor's retrieval needs that no earlier shard holds."""
    input:
        map_pairs=f"{RESULTS}/{{dataset}}/pairs/map.txt",
        rankings=lambda w: [f"{RESULTS}/{w.dataset}/retrieval/{d}.h5"
                            for d in descriptor_chain(w.descriptor)],
    output:
        pairs=f"{RESULTS}/{{dataset}}/pairs/retrieval-{{descriptor}}.txt",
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
    """Match the local features of one shard of pairs; verify database pairs by known poses."""
    input:
        dataset=dataset_json,
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
        pairs=f"{RESULTS}/{{dataset}}/pairs/{{shard}}.txt",
    output:
        matches=f"{RESULTS}/{{dataset}}/matches/{{feature}}/{{shard}}.h5",
    wildcard_constraints:
        shard="map|groundtruth|retrieval-(" + wildcard_pattern(DESCRIPTORS) + ")",
    params:
        matching=config["matching"],
        # The GT model may use query poses; localization shards must never see them.
        verify_queries_with_poses=lambda w: w.shard == "groundtruth",
        matcher=lambda w: config["matching"]["matchers"].get(w.feature, "nn"),
        kind=lambda w: FEATURES[w.feature]["kind"],
    log:
        f"{LOGS}/{{dataset}}/match_features_{{feature}}_{{shard}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/match_features_{{feature}}_{{shard}}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
        runtime=120,
    script:
        "../scripts/match_features.py"
