"""Stages of workflow/rules/training.smk: the trained descriptors, learned on the training split
(and, as a separate variant, fine-tuned on an evaluated dataset's mapping images and poses)."""
from __future__ import annotations

import logging

import pandas as pd

from ..formats.dataset import Dataset
from ..infra.io_utils import atomic_path
from ..infra.logs import Progress
from ..infra.options import DescriptorSpec

log = logging.getLogger("locbench")


def describe_images(*, dataset: str, features: str, max_side: int, threads: int = 1) -> None:
    """The frozen backbone's maps of every image of a dataset, computed once for every
    descriptor that reads them: the training of the heads (on a training dataset's posed
    images), a fine-tuning (on an evaluated dataset's mapping images), NetVLAD's fit, and
    the encodings of NetVLAD and the trained heads."""
    from ..global_descriptors.training import extract_features, save_features

    data = Dataset.read(dataset)
    images = list(data.images)
    progress = Progress(log, len(images), f"{data.name} backbone maps")
    # One thread whatever the job has: the maps then come out the same bit for bit on any
    # machine (the training is deterministic only if its inputs are).
    extracted = extract_features([im.name for im in images], [im.path for im in images],
                                 max_side=max_side, progress=progress)
    save_features(features, extracted)
    log.info("%s: backbone maps of %d images", data.name, len(images))


def _training_sets(datasets, features, observations, params, roles):
    from ..global_descriptors.training import load_features, read_observations, training_set

    sets = []
    for dataset, maps, observed in zip(datasets, features, observations):
        data = Dataset.read(dataset)
        sets.append(training_set(data, read_observations(kapture_root=observed)
                                 if observed else None, params,
                                 features=load_features(maps, params.get("max_side")),
                                 roles=roles))
    return sets


def _write_loss(model, label: str, loss: str, pdf: str, png: str) -> None:
    from ..global_descriptors.training import plot_loss_curves

    with atomic_path(loss) as tmp:
        pd.DataFrame(model.history).to_csv(tmp, index=False, float_format="%.6g")
    plot_loss_curves({label: model}, pdf, png)


def train_global_descriptor(*, datasets: list[str], features: list[str],
                            observations: list[str | None], model: str, loss: str, pdf: str,
                            png: str, descriptor: DescriptorSpec,
                            heldout: list[str] = ()) -> None:
    """Train a descriptor's head on the training split (``datasets[i]`` with its backbone maps
    ``features[i]`` and, where it has them, the observations folder ``observations[i]``): the
    model file, its loss per epoch (loss.csv: on the training queries, and on the queries of
    the ``heldout`` datasets, which take no gradient step) and the loss curves."""
    from ..global_descriptors.training import train_descriptor

    sets = _training_sets(datasets, features, observations, descriptor.params,
                          ("mapping", "query"))
    trained = train_descriptor(sets, descriptor.params, seed=descriptor.seed, out_path=model,
                               logger=log, heldout=list(heldout))
    _write_loss(trained, f"{descriptor.name} ({trained.objective})", loss, pdf, png)


def fine_tune_global_descriptor(*, base: str, dataset: str, features: str,
                                observations: str | None, model: str, loss: str, pdf: str,
                                png: str, descriptor: DescriptorSpec) -> None:
    """Fine-tune a trained descriptor on an evaluated dataset's mapping images and their poses
    (never its queries): the variant's own model file and loss curves."""
    from ..global_descriptors.training import fine_tune, load_model, resolve

    p = resolve(descriptor.params)
    sets = _training_sets([dataset], [features], [observations], descriptor.params,
                          ("mapping",))
    tuned = fine_tune(load_model(base, p["objective"]), sets, epochs=p["fine_tune_epochs"],
                      learning_rate=p["fine_tune_learning_rate"], seed=descriptor.seed,
                      out_path=model, logger=log)
    _write_loss(tuned, f"{descriptor.name} fine-tuned on {sets[0].supervision.name}", loss,
                pdf, png)
