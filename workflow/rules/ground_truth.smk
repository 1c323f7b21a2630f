# Ground-truth relevance of database images to queries: by pose, and by covisibility (exact
# visibility for synthetic scenes; a known-pose triangulation of database and queries otherwise).

GT_FEATURE = config["relevance"]["covisibility_feature"]
_REAL = [d for d in evaluated_datasets() if DATASETS[d]["format"] != "synthetic"]
if _REAL and workflow.is_main_process:
    # Said once per run: the ground truth of real datasets costs a feature of its own.
    _extra = "" if GT_FEATURE in GRID.features else (
        f"; it is not among grid.features {GRID.features}, so it is extracted for the ground "
        "truth alone")
    print(f"Covisibility ground truth of {', '.join(_REAL)}: a known-pose triangulation of "
          f"database and query images with the local feature {GT_FEATURE!r} "
          f"(relevance.covisibility_feature){_extra}.", file=sys.stderr)


def observations_input(wildcards):
    if DATASETS[wildcards.dataset]["format"] == "synthetic":
        return {"kapture": f"{RESULTS}/{wildcards.dataset}/kapture"}
    return {"model": f"{RESULTS}/{wildcards.dataset}/ground_truth/model_{GT_FEATURE}"}


rule pose_relevance:
    """Mark database images within the distance and angle of each query as relevant."""
    input:
        dataset=dataset_json,
    output:
        relevance=f"{RESULTS}/{{dataset}}/ground_truth/pose.h5",
    params:
        relevance=config["relevance"],
    log:
        f"{LOGS}/{{dataset}}/pose_relevance.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    script:
        "../scripts/pose_relevance.py"


rule covisibility_relevance:
    """Mark database images that observe a 3D point in common with each query as relevant."""
    input:
        unpack(observations_input),
        dataset=dataset_json,
    output:
        relevance=f"{RESULTS}/{{dataset}}/ground_truth/covisibility.h5",
    params:
        feature=lambda w: None if DATASETS[w.dataset]["format"] == "synthetic" else GT_FEATURE,
    log:
        f"{LOGS}/{{dataset}}/covisibility_relevance.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    script:
        "../scripts/covisibility_relevance.py"


rule ground_truth_pairs:
    """Pairs of all images (database and queries) whose frusta overlap, for the GT model."""
    input:
        dataset=dataset_json,
    output:
        pairs=f"{RESULTS}/{{dataset}}/pairs/groundtruth.txt",
    params:
        global_map=lambda w: global_map_section(w.dataset),
    log:
        f"{LOGS}/{{dataset}}/ground_truth_pairs.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/ground_truth_pairs.py"


rule ground_truth_model:
    """Triangulate database and query images with their known poses (covisibility GT)."""
    input:
        dataset=dataset_json,
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
        pairs=f"{RESULTS}/{{dataset}}/pairs/groundtruth.txt",
        matches=f"{RESULTS}/{{dataset}}/matches/{{feature}}/groundtruth.h5",
    output:
        model=directory(f"{RESULTS}/{{dataset}}/ground_truth/model_{{feature}}"),
        stats=f"{RESULTS}/{{dataset}}/ground_truth/model_{{feature}}_stats.json",
    params:
        global_map=lambda w: global_map_section(w.dataset),
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/ground_truth_model_{{feature}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/ground_truth_model_{{feature}}.tsv"
    threads: 2
    resources:
        mem_mb=8000,
        runtime=120,
    script:
        "../scripts/ground_truth_model.py"
