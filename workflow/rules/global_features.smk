# Global descriptors: what a kind learns (vocabulary, PCA, clusters) is fitted once on the
# training split; trained descriptors come from training.smk; then one encoding job per
# evaluated dataset x descriptor.

FITTED_DESCRIPTORS = [n for n in IMAGE_DESCRIPTORS if n not in TRAINED]


def descriptor_model(wildcards):
    """What an encoding reads: the fit on the training split, the model trained on it, or
    that model fine-tuned on the dataset's own mapping images."""
    name = wildcards.descriptor
    if name in FINE_TUNED:
        return LAYOUT.trained_model(name, wildcards.dataset)
    if name in TRAINED:
        return LAYOUT.trained_model(name)
    return LAYOUT.fitted_model(name)


rule fit_global_descriptor:
    """Learn a descriptor's vocabulary, clusters and PCA whitening on the training split."""
    input:
        datasets=[LAYOUT.dataset_json(d) for d in GRID.training],
        backbone=lambda w: backbone_maps(w.descriptor, GRID.training),
    output:
        model=LAYOUT.fitted_model("{descriptor}"),
    wildcard_constraints:
        descriptor=wildcard_pattern(FITTED_DESCRIPTORS),
    params:
        options=lambda w: stage_options("fit_global_descriptor", config, descriptor=w.descriptor),
    log:
        job_log("fit_global_descriptor"),
    benchmark:
        job_benchmark("fit_global_descriptor")
    # NetVLAD's fit on one thread, as the trained heads' training job runs it for their start
    # (training.smk): BLAS rounds its k-means products differently with two threads, and the
    # start must be this descriptor bit for bit.
    threads: lambda w: 1 if descriptor_kind(w.descriptor) == "netvlad" else 2
    resources:
        mem_mb=6000,
        runtime=60,
    script:
        "../scripts/fit_global_descriptor.py"


rule encode_global_descriptors:
    """Describe every mapping and query image with one global descriptor."""
    input:
        dataset=dataset_json,
        model=descriptor_model,
        backbone=lambda w: backbone_maps(w.descriptor, [w.dataset]),
    output:
        descriptors=LAYOUT.global_descriptors("{dataset}", "{descriptor}"),
    wildcard_constraints:
        descriptor=wildcard_pattern(IMAGE_DESCRIPTORS),
    params:
        options=lambda w: stage_options("encode_global_descriptors", config, w.dataset, descriptor=w.descriptor),
    log:
        job_log("encode_global_descriptors"),
    benchmark:
        job_benchmark("encode_global_descriptors")
    threads: 2
    resources:
        mem_mb=6000,
        runtime=120,
    script:
        "../scripts/encode_global_descriptors.py"


rule import_precomputed_descriptors:
    """Read global descriptors another tool computed (kapture, hloc, VPR-methods-evaluation)."""
    input:
        dataset=dataset_json,
    output:
        descriptors=LAYOUT.global_descriptors("{dataset}", "{descriptor}"),
    wildcard_constraints:
        descriptor=wildcard_pattern([n for n, d in DESCRIPTORS.items()
                                     if d["kind"] == "precomputed"]),
    params:
        options=lambda w: stage_options("import_precomputed_descriptors", config, w.dataset, descriptor=w.descriptor),
    log:
        LAYOUT.log("{dataset}", "import_precomputed_descriptors_{descriptor}"),
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/import_precomputed_descriptors.py"
