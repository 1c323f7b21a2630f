# Retrieval: every query's ranked top-K database images, and P@k / R@k on the same queries.

from locbench.retrieval.ranking import ORACLE_RELEVANCE

def retrieval_inputs(wildcards):
    kind = descriptor_kind(wildcards.descriptor)
    inputs = {"dataset": dataset_json(wildcards)}
    if kind == "oracle":
        relevance = DESCRIPTORS[wildcards.descriptor].get("relevance", ORACLE_RELEVANCE)
        inputs["relevance"] = LAYOUT.relevance(wildcards.dataset, relevance)
    elif kind in POSTPROCESSED_KINDS:
        # Files, in the order of `of`: a change to a base reruns the ranking made from it.
        inputs["bases"] = [LAYOUT.ranking(wildcards.dataset, base)
                           for base in DESCRIPTORS[wildcards.descriptor]["of"]]
        if kind == "rerank":
            # The base's query matches of every query shard, shared with its Task 2 (no pair
            # matched twice; locbench.infra.config.check_reranked).
            entry = DESCRIPTORS[wildcards.descriptor]
            inputs["features"] = LAYOUT.features(wildcards.dataset, entry["feature"])
            inputs["matches"] = [
                path for part in part_names(shard_counts(wildcards.dataset).localization)
                for path in query_match_parts(wildcards.dataset, entry["feature"],
                                              entry["of"][0], part)]
    elif kind != "random":
        inputs["descriptors"] = LAYOUT.global_descriptors(wildcards.dataset,
                                                          wildcards.descriptor)
    return inputs


rule retrieve:
    """Rank the database images of every query by descriptor similarity (top K), or from the
    rankings of a fusion's, diverse or rerank entry's bases (a rerank's with their matches)."""
    input:
        unpack(retrieval_inputs),
    output:
        ranking=LAYOUT.ranking("{dataset}", "{descriptor}"),
        pairs=LAYOUT.ranking_pairs("{dataset}", "{descriptor}"),
    params:
        options=lambda w: stage_options("retrieve", config, w.dataset, descriptor=w.descriptor),
    log:
        job_log("retrieve"),
    benchmark:
        job_benchmark("retrieve")
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/retrieve.py"


rule retrieve_for_task1:
    """Rank the database images of every query as Task 1's oracle: poses within the thresholds first."""
    input:
        dataset=dataset_json,
    output:
        ranking=LAYOUT.ranking("{dataset}", "{descriptor}", for_task1=True),
        pairs=LAYOUT.ranking_pairs("{dataset}", "{descriptor}", for_task1=True),
    wildcard_constraints:
        descriptor=wildcard_pattern(TASK1_ORACLES),
    params:
        options=lambda w: stage_options("retrieve_for_task1", config, w.dataset, descriptor=w.descriptor),
    log:
        job_log("retrieve_for_task1"),
    benchmark:
        job_benchmark("retrieve_for_task1")
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/retrieve.py"


rule retrieval_metrics:
    """P@k and R@k of one descriptor under both relevance definitions, per query subset."""
    input:
        dataset=dataset_json,
        ranking=LAYOUT.ranking("{dataset}", "{descriptor}"),
        covisibility=LAYOUT.relevance("{dataset}", "covisibility"),
        pose=LAYOUT.relevance("{dataset}", "pose"),
    output:
        metrics=LAYOUT.retrieval_metrics("{dataset}", "{descriptor}"),
    params:
        options=stage_options("retrieval_metrics", config),
    log:
        LAYOUT.log("{dataset}", "retrieval_metrics_{descriptor}"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/retrieval_metrics.py"


rule adaptive_k:
    """Record an adaptive ranking's per-query k (stored in its ranking file, which every task
    reads), one row per query with the images it retrieves at each k of the grid."""
    input:
        dataset=dataset_json,
        ranking=LAYOUT.ranking("{dataset}", "{descriptor}"),
    output:
        table=LAYOUT.query_k("{dataset}", "{descriptor}"),
    wildcard_constraints:
        descriptor=wildcard_pattern(ADAPTIVE),
    params:
        options=stage_options("adaptive_k", config),
    log:
        LAYOUT.log("{dataset}", "adaptive_k_{descriptor}"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/adaptive_k.py"
