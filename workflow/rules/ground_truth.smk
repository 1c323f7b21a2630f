# Ground-truth relevance of database images to queries: by pose, and by covisibility, made from
# what each dataset has (covisibility_source): a synthetic scene's exact visibility, a kapture
# dataset's own observations, else a known-pose triangulation of database and query images with
# a local feature the grid extracts anyway, so that a dataset with features of its own (the
# kapture-localization tutorial's R2D2) pays for no other.

SHIPPED_OBSERVATIONS = "reconstruction/observations.txt"


def ships_observations(dataset):
    """A kapture dataset whose mapping and query kaptures both ship observations (the input
    data, which exists before any job runs)."""
    entry = DATASETS[dataset]
    return entry["format"] == "kapture" and all(
        os.path.isfile(os.path.join(entry["path"], part, SHIPPED_OBSERVATIONS))
        for part in ("mapping", "query"))


def covisibility_source(dataset):
    """(source, local feature or None) of a dataset's covisibility ground truth."""
    if DATASETS[dataset]["format"] == "synthetic":
        return "exact visibility", None
    if dataset in SWEEP_LEVELS:
        return f"its base's, {DATASETS[dataset]['of']}", None
    chosen = config["relevance"]["covisibility_feature"]
    if chosen is None and ships_observations(dataset):
        return "the dataset's own observations", None
    feature = chosen or (GRID.features[0] if GRID.features else "sift")
    return f"a known-pose triangulation of {feature} features", feature


if workflow.is_main_process:
    # Said once per run, for each evaluated dataset that is not synthetic: which ground truth
    # defines covisibility, and whether it costs a feature extraction of its own.
    for _dataset in evaluated_datasets():
        if DATASETS[_dataset]["format"] in ("synthetic", "sweep"):
            continue
        _source, _feature = covisibility_source(_dataset)
        _extra = ("" if _feature is None or _feature in GRID.features else
                  f"; {_feature!r} is not among grid.features {GRID.features}, so it is "
                  "extracted for the ground truth alone")
        print(f"Covisibility ground truth of {_dataset}: {_source} (relevance."
              f"covisibility_feature){_extra}.", file=sys.stderr)


def observations_input(wildcards):
    source, feature = covisibility_source(wildcards.dataset)
    if wildcards.dataset in SWEEP_LEVELS:
        return {"base_relevance": LAYOUT.relevance(DATASETS[wildcards.dataset]["of"],
                                                   "covisibility")}
    if feature is None:
        kapture = (LAYOUT.synthetic_kapture(wildcards.dataset)
                   if DATASETS[wildcards.dataset]["format"] == "synthetic"
                   else DATASETS[wildcards.dataset]["path"])
        return {"kapture": kapture}
    return {"model": LAYOUT.ground_truth_model(wildcards.dataset, feature)}


rule pose_relevance:
    """Mark database images within the distance and angle of each query as relevant."""
    input:
        dataset=dataset_json,
    output:
        relevance=LAYOUT.relevance("{dataset}", "pose"),
    params:
        options=stage_options("pose_relevance", config),
    log:
        LAYOUT.log("{dataset}", "pose_relevance"),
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
        relevance=LAYOUT.relevance("{dataset}", "covisibility"),
    params:
        source=lambda w: covisibility_source(w.dataset)[0],
        feature=lambda w: covisibility_source(w.dataset)[1],
    log:
        LAYOUT.log("{dataset}", "covisibility_relevance"),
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
        pairs=LAYOUT.pairs("{dataset}", "groundtruth"),
    params:
        options=lambda w: stage_options("ground_truth_pairs", config, w.dataset),
    log:
        LAYOUT.log("{dataset}", "ground_truth_pairs"),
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
        features=LAYOUT.features("{dataset}", "{feature}"),
        pairs=LAYOUT.pairs("{dataset}", "groundtruth"),
        matches=lambda w: match_index(w.dataset, w.feature, "groundtruth"),
    output:
        model=directory(LAYOUT.ground_truth_model("{dataset}", "{feature}")),
        stats=LAYOUT.ground_truth_model_stats("{dataset}", "{feature}"),
    params:
        options=lambda w: stage_options("ground_truth_model", config, w.dataset),
    log:
        job_log("ground_truth_model"),
    benchmark:
        job_benchmark("ground_truth_model")
    threads: 2
    resources:
        mem_mb=8000,
        runtime=120,
    script:
        "../scripts/ground_truth_model.py"
