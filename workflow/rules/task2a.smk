# Task 2a, local SfM (the paper's version): a model triangulated on the fly from the top-k
# database images with their poses fixed, the query registered in it by PnP.



rule localize_local_sfm:
    """Localize every query against a local model of its top-k retrieved images."""
    input:
        dataset=dataset_json,
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
        matches=lambda w: match_shards(w.dataset, w.feature, w.descriptor),
    output:
        **job_outputs("task2a"),
    params:
        ks=GRID.k["task2a"],
        task2a=config["task2a"],
        global_map=lambda w: global_map_section(w.dataset),
        seed=config["seed"],
        evaluation=config["evaluation"],
    log:
        f"{LOGS}/{{dataset}}/task2a/{{descriptor}}_{{feature}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/task2a/{{descriptor}}_{{feature}}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/localize_local_sfm.py"
