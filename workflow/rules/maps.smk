# Task 2b's global map: database images triangulated with their known poses, poses fixed in BA.

rule build_global_map:
    """Triangulate the database images' matches with known poses and bundle-adjust the points."""
    input:
        dataset=dataset_json,
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
        pairs=f"{RESULTS}/{{dataset}}/pairs/map.txt",
        matches=lambda w: match_index(w.dataset, w.feature, "map"),
    output:
        model=directory(f"{RESULTS}/{{dataset}}/maps/{{feature}}/model"),
        stats=f"{RESULTS}/{{dataset}}/maps/{{feature}}/stats.json",
        index=f"{RESULTS}/{{dataset}}/maps/{{feature}}/index.npz",
    params:
        triangulation=lambda w: triangulation_section(w.dataset),
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/build_global_map_{{feature}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/build_global_map_{{feature}}.tsv"
    threads: 2
    resources:
        mem_mb=8000,
        runtime=120,
    script:
        "../scripts/build_global_map.py"
