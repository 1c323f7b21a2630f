# Global descriptors: what a kind learns on the mapping images (vocabulary, PCA, clusters) is a
# job of its own, then one encoding job per dataset x descriptor.


def descriptor_entry(wildcards):
    return with_dataset_paths(DESCRIPTORS[wildcards.descriptor], wildcards.dataset)


rule fit_global_descriptor:
    """Learn a descriptor's vocabulary, clusters and PCA whitening on the mapping images."""
    input:
        dataset=dataset_json,
    output:
        model=f"{RESULTS}/{{dataset}}/global/{{descriptor}}/model.npz",
        # What the fit computed per mapping image, so that the encoding need not recompute it.
        image_cache=f"{RESULTS}/{{dataset}}/global/{{descriptor}}/mapping_cache.npz",
    wildcard_constraints:
        descriptor=wildcard_pattern(IMAGE_DESCRIPTORS),
    params:
        entry=descriptor_entry,
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/fit_global_descriptor_{{descriptor}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/fit_global_descriptor_{{descriptor}}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
        runtime=60,
    script:
        "../scripts/fit_global_descriptor.py"


rule encode_global_descriptors:
    """Describe every mapping and query image with one global descriptor."""
    input:
        dataset=dataset_json,
        model=f"{RESULTS}/{{dataset}}/global/{{descriptor}}/model.npz",
        image_cache=f"{RESULTS}/{{dataset}}/global/{{descriptor}}/mapping_cache.npz",
    output:
        descriptors=f"{RESULTS}/{{dataset}}/global/{{descriptor}}/descriptors.h5",
    wildcard_constraints:
        descriptor=wildcard_pattern(IMAGE_DESCRIPTORS),
    params:
        entry=descriptor_entry,
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/encode_global_descriptors_{{descriptor}}.log",
    benchmark:
        f"{COSTS}/{{dataset}}/encode_global_descriptors_{{descriptor}}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
        runtime=120,
    script:
        "../scripts/encode_global_descriptors.py"


rule import_precomputed_descriptors:
    """Read global descriptors written by another tool (kapture global_features or HDF5)."""
    input:
        dataset=dataset_json,
    output:
        descriptors=f"{RESULTS}/{{dataset}}/global/{{descriptor}}/descriptors.h5",
    wildcard_constraints:
        descriptor=wildcard_pattern([n for n, d in DESCRIPTORS.items()
                                     if d["kind"] == "precomputed"]),
    params:
        entry=descriptor_entry,
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/import_precomputed_descriptors_{{descriptor}}.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/import_precomputed_descriptors.py"
