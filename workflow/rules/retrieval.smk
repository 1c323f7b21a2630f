# Retrieval: every query's ranked top-K database images, and P@k / R@k on the same queries.

from locbench.retrieval import ORACLE_RELEVANCE

def retrieval_inputs(wildcards):
    kind = descriptor_kind(wildcards.descriptor)
    inputs = {"dataset": dataset_json(wildcards)}
    if kind == "oracle":
        relevance = DESCRIPTORS[wildcards.descriptor].get("relevance", ORACLE_RELEVANCE)
        inputs["relevance"] = f"{RESULTS}/{wildcards.dataset}/ground_truth/{relevance}.h5"
    elif kind != "random":
        inputs["descriptors"] = (f"{RESULTS}/{wildcards.dataset}/global/"
                                 f"{wildcards.descriptor}/descriptors.h5")
    return inputs


rule retrieve:
    """Rank the database images of every query by descriptor similarity (top K)."""
    input:
        unpack(retrieval_inputs),
    output:
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
        pairs=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}_pairs.txt",
    params:
        options=lambda w: stage_options("retrieve", config, w.dataset, descriptor=w.descriptor),
    log:
        f"{LOGS}/{{dataset}}/retrieve_{{descriptor}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/retrieve_{{descriptor}}.tsv"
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
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}@task1.h5",
        pairs=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}@task1_pairs.txt",
    wildcard_constraints:
        descriptor=wildcard_pattern(TASK1_ORACLES),
    params:
        options=lambda w: stage_options("retrieve_for_task1", config, w.dataset, descriptor=w.descriptor),
    log:
        f"{LOGS}/{{dataset}}/retrieve_{{descriptor}}@task1.log",
    benchmark:
        f"{COSTS}/{{dataset}}/retrieve_{{descriptor}}@task1.tsv"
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
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
        covisibility=f"{RESULTS}/{{dataset}}/ground_truth/covisibility.h5",
        pose=f"{RESULTS}/{{dataset}}/ground_truth/pose.h5",
    output:
        metrics=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}_metrics.csv",
    params:
        options=stage_options("retrieval_metrics", config),
    log:
        f"{LOGS}/{{dataset}}/retrieval_metrics_{{descriptor}}.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/retrieval_metrics.py"
