# The trained descriptors: a head over the frozen EfficientNet-Lite0 trained on the training
# split (the model a file target, so that a changed objective retrains only what depends on
# it), and the variant fine-tuned on an evaluated dataset's own mapping images and poses.

# The backbone's input size of the trained descriptors (every trained entry shares the maps).
TRAINING_SIDE = 480


def backbone_file(dataset):
    """The file of a dataset's backbone maps at the shared size (rule describe_images). Not
    under training/: evaluated datasets have them too, for their encodings."""
    return LAYOUT.backbone_maps(dataset, TRAINING_SIDE)


def backbone_maps(descriptor, datasets):
    """The backbone-maps files a fit or an encoding of ``descriptor`` reads instead of running
    the network: those of the descriptors over EfficientNet-Lite0's 320-channel block output
    at the shared size (NetVLAD, the trained heads; the defaults of locbench's
    global_descriptors.cnn and training.params), else none."""
    entry = DESCRIPTORS[descriptor]
    reads_them = (entry["kind"] == "trained"
                  or (entry["kind"] == "netvlad" and entry.get("layer", "blocks") == "blocks"))
    if not reads_them or entry.get("max_side", TRAINING_SIDE) != TRAINING_SIDE:
        return []
    return [backbone_file(d) for d in datasets]


def backbone_files_read():
    """Every backbone-maps file a job of the grid reads, from what each reading rule asks for:
    the training of the heads (training_inputs), their fine-tuning on an evaluated dataset,
    and the fits and encodings of backbone_maps. The cost table names a describe_images job
    where, and only where, one runs."""
    learners = [d for d in ranked_descriptors(GRID.descriptors) if d in IMAGE_DESCRIPTORS]
    files = set()
    if any(d in TRAINED for d in learners):
        files.update(training_inputs(GRID.training)["features"])
    for d in learners:
        files.update(backbone_maps(d, GRID.training))
    for dataset in GRID.datasets:
        for d in ranked_descriptors(grid_descriptors(dataset)):
            if d in FINE_TUNED:
                files.add(backbone_file(dataset))
            if d in IMAGE_DESCRIPTORS:
                files.update(backbone_maps(d, [dataset]))
    return files


def observations_of(dataset):
    """Where a dataset keeps what its images see, for the training's shared-surface
    supervision: a synthetic scene's exact visibility, a kapture's observations (when it has
    them); None means pose supervision only."""
    entry = DATASETS[dataset]
    if entry["format"] == "synthetic":
        return LAYOUT.synthetic_kapture(dataset)
    if entry["format"] == "kapture":
        return entry["path"]
    return None


def training_inputs(datasets):
    return {"datasets": [LAYOUT.dataset_json(d) for d in datasets],
            "features": [backbone_file(d) for d in datasets],
            "observed": [o for o in map(observations_of, datasets) if o is not None]}


def training_figures():
    """The loss curves of every model trained on the training split, and of every fine-tuning."""
    trained = sorted({base_model_of(d) for d in GRID.descriptors if d in TRAINED})
    return ([LAYOUT.loss_curve(d, "pdf") for d in trained]
            + [LAYOUT.loss_curve(d, "pdf", dataset) for d in GRID.descriptors
               if d in FINE_TUNED for dataset in GRID.datasets])


rule describe_images:
    """Compute the frozen backbone's maps of a dataset's images, once for every descriptor
    that reads them."""
    input:
        dataset=dataset_json,
    output:
        features=LAYOUT.backbone_maps("{dataset}", "{side}"),
    wildcard_constraints:
        side=r"\d+",
    log:
        job_log("describe_images"),
    benchmark:
        job_benchmark("describe_images")
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/describe_images.py"


rule train_global_descriptor:
    """Train a descriptor's head on the training split; its model, loss per epoch and curves."""
    input:
        **training_inputs(GRID.training),
    output:
        model=LAYOUT.trained_model("{descriptor}"),
        loss=LAYOUT.loss_curve("{descriptor}", "csv"),
        pdf=report(LAYOUT.loss_curve("{descriptor}", "pdf"), category="Training",
                   caption="../report/training_loss.rst"),
        png=LAYOUT.loss_curve("{descriptor}", "png"),
    wildcard_constraints:
        descriptor=wildcard_pattern(TRAINED),
    params:
        datasets=[LAYOUT.dataset_json(d) for d in GRID.training],
        features=training_inputs(GRID.training)["features"],
        observations=[observations_of(d) for d in GRID.training],
        options=lambda w: stage_options("train_global_descriptor", config, descriptor=w.descriptor),
    log:
        job_log("train_global_descriptor"),
    benchmark:
        job_benchmark("train_global_descriptor")
    threads: 1
    resources:
        mem_mb=6000,
        runtime=60,
    script:
        "../scripts/train_global_descriptor.py"


rule fine_tune_global_descriptor:
    """Fine-tune a trained descriptor on an evaluated dataset's mapping images and poses."""
    input:
        base=lambda w: LAYOUT.trained_model(base_model_of(w.descriptor)),
        dataset=dataset_json,
        features=lambda w: backbone_file(w.dataset),
        observed=lambda w: [o for o in [observations_of(w.dataset)] if o is not None],
    output:
        model=LAYOUT.trained_model("{descriptor}", "{dataset}"),
        loss=LAYOUT.loss_curve("{descriptor}", "csv", "{dataset}"),
        pdf=LAYOUT.loss_curve("{descriptor}", "pdf", "{dataset}"),
        png=LAYOUT.loss_curve("{descriptor}", "png", "{dataset}"),
    wildcard_constraints:
        descriptor=wildcard_pattern(FINE_TUNED),
    params:
        observations=lambda w: observations_of(w.dataset),
        options=lambda w: stage_options("fine_tune_global_descriptor", config, w.dataset, descriptor=w.descriptor),
    log:
        job_log("fine_tune_global_descriptor"),
    benchmark:
        job_benchmark("fine_tune_global_descriptor")
    threads: 1
    resources:
        mem_mb=6000,
        runtime=60,
    script:
        "../scripts/fine_tune_global_descriptor.py"
