# Local features: one extraction job per dataset x feature over all images.


rule extract_local_features:
    """Detect and describe local features in every mapping and query image."""
    input:
        dataset=dataset_json,
    output:
        features=f"{RESULTS}/{{dataset}}/features/{{feature}}.h5",
    params:
        entry=lambda w: with_dataset_paths(FEATURES[w.feature], w.dataset),
    log:
        f"{LOGS}/{{dataset}}/extract_local_features_{{feature}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/extract_local_features_{{feature}}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
        runtime=120,
    script:
        "../scripts/extract_local_features.py"
