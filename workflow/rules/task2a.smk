# Task 2a, local SfM (the paper's version): a model triangulated on the fly from the top-k
# database images with their poses fixed, the query registered in it by PnP. One job per query
# shard (a dataset's `shards.localization`), gathered into the job files by gather_localization.


rule localize_local_sfm:
    """Localize one shard of the queries against local models of their top-k retrieved images."""
    input:
        dataset=dataset_json,
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
        matches=lambda w: (query_match_parts(w.dataset, w.feature, w.descriptor, w.part)
                           + database_match_parts(w.dataset, w.feature, w.descriptor)),
    output:
        poses=localization_shard("task2a"),
    params:
        ks=GRID.k["task2a"],
        task2a=config["task2a"],
        global_map=lambda w: global_map_section(w.dataset),
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/task2a/{{descriptor}}_{{feature}}_{{part}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/task2a/{{descriptor}}_{{feature}}_{{part}}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/localize_local_sfm.py"
