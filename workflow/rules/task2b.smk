# Task 2b, global map: query keypoints matched to the top-k images, lifted to 2D-3D through the
# map's tracks, PnP.



rule localize_global_map:
    """Localize every query against the global map through its top-k retrieved images."""
    input:
        dataset=dataset_json,
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
        matches=lambda w: match_shards(w.dataset, w.feature, w.descriptor),
        index=f"{RESULTS}/{{dataset}}/maps/{{feature}}/index.npz",
    output:
        **job_outputs("task2b"),
    params:
        ks=GRID.k["task2b"],
        task2b=config["task2b"],
        seed=config["seed"],
        evaluation=config["evaluation"],
    log:
        f"{LOGS}/{{dataset}}/task2b/{{descriptor}}_{{feature}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/task2b/{{descriptor}}_{{feature}}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/localize_global_map.py"
