# Local features: one extraction job per image shard of a dataset x feature (the dataset's
# `shards.features`), each file written image by image; one index presents the shards as the
# single features file every later stage reads.


def feature_shards(dataset, feature):
    return [LAYOUT.feature_shard(dataset, feature, part)
            for part in part_names(shard_counts(dataset).features)]


rule extract_local_features:
    """Detect and describe local features in one shard of a dataset's images."""
    input:
        dataset=dataset_json,
    output:
        features=LAYOUT.feature_shard("{dataset}", "{feature}", "{part}"),
    params:
        options=lambda w: stage_options("extract_local_features", config, w.dataset, feature=w.feature),
    log:
        job_log("extract_local_features"),
    benchmark:
        job_benchmark("extract_local_features")
    threads: 2
    resources:
        mem_mb=6000,
        runtime=120,
    script:
        "../scripts/extract_local_features.py"


rule link_local_feature_shards:
    """Present a feature's image shards as one features file, by links (no copy)."""
    input:
        parts=lambda w: feature_shards(w.dataset, w.feature),
    output:
        features=LAYOUT.features("{dataset}", "{feature}"),
    log:
        LAYOUT.log("{dataset}", "link_local_feature_shards_{feature}"),
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    script:
        "../scripts/link_local_feature_shards.py"
