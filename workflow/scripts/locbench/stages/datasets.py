"""Stages of workflow/rules/datasets.smk: a synthetic scene, and the canonical dataset file."""
from __future__ import annotations

import logging

from ..infra.options import SyntheticSceneOptions

log = logging.getLogger("locbench")


def generate_synthetic_scene(*, kapture: str, scene: SyntheticSceneOptions) -> dict:
    """Render a synthetic scene with exact visibility and write it as kapture."""
    from ..synthetic import generate_scene

    summary = generate_scene(scene.scene, kapture, seed=scene.seed, n_mapping=scene.n_mapping,
                             n_query=scene.n_query, width=scene.width, height=scene.height,
                             layout=scene.layout)
    log.info("generated %s: %s", kapture, summary)
    return summary


def import_dataset(*, dataset: str, name: str, entry: dict, kapture: str | None = None,
                   threads: int = 1, **_listed_inputs) -> None:
    """Read a kapture, COLMAP or synthetic dataset into the canonical dataset file.

    ``entry`` is the dataset's configuration; ``kapture`` the generated scene of a synthetic
    one. The files the entry names are also the rule's inputs (so that an edit reruns it);
    they arrive as ``_listed_inputs`` and are read through the entry.
    """
    from ..formats.colmap_io import read_colmap_dataset
    from ..formats.image_check import check_dataset_images
    from ..formats.kapture import read_kapture_dataset
    from ..synthetic import SUBSETS

    if entry["format"] == "synthetic":
        subsets = {s: f"subsets/{s}.txt" for s in SUBSETS[entry["scene"]]}
        result = read_kapture_dataset(name, kapture, subsets)
    elif entry["format"] == "kapture":
        result = read_kapture_dataset(name, entry["path"], entry.get("subsets"))
    else:
        result = read_colmap_dataset(name, entry["model"], entry["images"], entry["queries"],
                                     entry.get("subsets"))
    if entry.get("query_ground_truth", True) and not result.has_query_poses:
        missing = [q.name for q in result.queries if q.pose is None]
        raise SystemExit(f"dataset {name}: {len(missing)} queries have no ground-truth pose "
                         f"(first: {missing[0]}); set datasets.{name}.query_ground_truth: false "
                         "to run without metrics")
    check_dataset_images(result, decode=entry.get("decode_images", True), threads=threads)
    result.write(dataset)
    log.info("%s: %d mapping, %d query images, subsets %s", name, len(result.mapping),
             len(result.queries), result.subsets)


def derive_sweep_level(*, base: str, dataset: str, images: str, stats: str, name: str,
                       entry: dict, seed: int) -> dict:
    """Make a sweep level's canonical dataset from its base's (locbench.sweeps.derive): its
    database subset, or its queries degraded or relit (files under ``images``); ``stats``
    records what changed (database images kept and withheld, each query's distance to its
    nearest database image)."""
    import json
    import os

    from ..formats.dataset import Dataset
    from ..formats.image_check import check_dataset_images
    from ..infra.io_utils import atomic_write_text
    from ..sweeps.derive import derive_level

    os.makedirs(images, exist_ok=True)
    derived, summary = derive_level(Dataset.read(base), name, entry, images, seed)
    check_dataset_images(derived, decode=True)
    derived.write(dataset)
    atomic_write_text(stats, json.dumps(summary, indent=1, sort_keys=True) + "\n")
    log.info("%s: %s", name, summary)
    return summary
