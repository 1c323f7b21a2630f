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
