# Datasets: synthetic scenes are generated as kapture; every format is imported into one
# canonical file, LAYOUT.dataset_json (results/{dataset}/dataset.json), that all later rules read.


def import_inputs(wildcards):
    """The files a dataset entry names (so that editing one reruns the import)."""
    entry = DATASETS[wildcards.dataset]
    if entry["format"] == "synthetic":
        return {"kapture": LAYOUT.synthetic_kapture(wildcards.dataset)}
    if entry["format"] == "kapture":
        root = entry["path"]
        files = {f"{role}_records": f"{root}/{role}/sensors/records_camera.txt"
                 for role in ("mapping", "query")}
        files.update({f"subset_{name}": os.path.join(root, path)
                      for name, path in entry.get("subsets", {}).items()})
        return files
    return {"model": entry["model"], "queries": entry["queries"]}


rule generate_synthetic_scene:
    """Render a synthetic scene with exact visibility and write it as kapture."""
    output:
        kapture=directory(LAYOUT.synthetic_kapture("{dataset}")),
    wildcard_constraints:
        dataset=wildcard_pattern(SYNTHETIC),
    params:
        options=lambda w: stage_options("generate_synthetic_scene", config, w.dataset),
    log:
        job_log("generate_synthetic_scene"),
    benchmark:
        job_benchmark("generate_synthetic_scene")
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    script:
        "../scripts/generate_synthetic_scene.py"


rule import_dataset:
    """Read a kapture, COLMAP or synthetic dataset into the canonical dataset file."""
    input:
        unpack(import_inputs),
    output:
        dataset=LAYOUT.dataset_json("{dataset}"),
    wildcard_constraints:
        dataset=wildcard_pattern(IMPORTED),
    params:
        options=lambda w: stage_options("import_dataset", config, w.dataset),
    log:
        LAYOUT.log("{dataset}", "import_dataset"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/import_dataset.py"


rule derive_sweep_level:
    """Make a difficulty sweep's level from its base dataset: a database subset, or its
    queries degraded or rendered again at another light (locbench.sweeps)."""
    input:
        base=lambda w: LAYOUT.dataset_json(DATASETS[w.dataset]["of"]),
    output:
        dataset=LAYOUT.dataset_json("{dataset}"),
        images=directory(LAYOUT.sweep_images("{dataset}")),
        stats=LAYOUT.sweep_stats("{dataset}"),
    wildcard_constraints:
        dataset=wildcard_pattern(SWEEP_LEVELS),
    params:
        options=lambda w: stage_options("derive_sweep_level", config, w.dataset),
    log:
        LAYOUT.log("{dataset}", "derive_sweep_level"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    script:
        "../scripts/derive_sweep_level.py"
