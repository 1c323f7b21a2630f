# Task 2b, global map: query keypoints matched to the top-k images, lifted to 2D-3D through the
# map's tracks, PnP. One job per query shard, reading only its own queries' matches; gathered
# into the job files by gather_localization.


rule localize_global_map:
    """Localize one shard of the queries against the global map through their top-k retrieved images."""
    input:
        dataset=dataset_json,
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
        matches=lambda w: query_match_parts(w.dataset, w.feature, w.descriptor, w.part),
        index=f"{RESULTS}/{{dataset}}/maps/{{feature}}/index.npz",
    output:
        poses=localization_shard("task2b"),
    params:
        ks=GRID.k["task2b"],
        task2b=config["task2b"],
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/task2b/{{descriptor}}_{{feature}}_{{part}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/task2b/{{descriptor}}_{{feature}}_{{part}}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/localize_global_map.py"


rule gather_localization:
    """Gather a Task 2 job's query shards into its poses, errors and accuracy files."""
    input:
        dataset=dataset_json,
        shards=lambda w: [localization_shard(w.task).format(**w, part=part)
                          for part in part_names(shard_counts(w.dataset).localization)],
    output:
        **job_outputs("{task}"),
    wildcard_constraints:
        task="task2a|task2b",
    params:
        evaluation=config["evaluation"],
    log:
        f"{LOGS}/{{dataset}}/{{task}}/{{descriptor}}_{{feature}}_gather.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/gather_localization.py"
