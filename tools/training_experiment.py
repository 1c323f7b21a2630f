"""The measured evidence: train both descriptors on synthetic training scenes, compare them on
separately seeded evaluation scenes with the untrained ``gem`` / ``netvlad`` kinds.

    python tools/training_experiment.py --work /tmp/locbench-training --out results.json

Training split: one scene of each kind (seeds 101-103, 80 mapping + 20 query images of
640 x 480, every image a training image). Evaluation: seeds 201-203 (120 / 100 / 100 mapping
images and 40 queries, the default workflow's sizes). Scenes and backbone features are kept in
``--work`` and reused when present; timings are of this process (one thread).

Rows: ``gem`` and ``netvlad`` as the benchmark runs them (``netvlad``'s k-means and PCA
learned on the evaluated mapping images), ``untrained head`` (the trained descriptors' common
starting point: k-means / PCA whitening on the training split, no training), the two trained
descriptors, and each fine-tuned on the evaluated dataset's mapping images and poses.
"""
from __future__ import annotations

import sys
from pathlib import Path as _Path

REPO = _Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "workflow" / "scripts"))
sys.path.insert(0, str(REPO))  # tools.harness, when run as python tools/training_experiment.py

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
import torch

from locbench.global_descriptors import encode_images as gd_encode
from locbench.global_descriptors import fit_descriptor
from locbench.formats.kapture import read_kapture_dataset
from locbench.synthetic import SUBSETS, generate_scene
from locbench.global_descriptors.training import (
    extract_features,
    fine_tune,
    load_features,
    plot_loss_curves,
    read_observations,
    resolve,
    save_features,
    train_descriptor,
    training_set,
)
from locbench.global_descriptors.training.features import stack
from locbench.global_descriptors.training.head import initial_head
from locbench.global_descriptors.training.model import TrainedModel
from tools.harness.training_check import retrieval_report

TRAIN = (("handheld", 101, 80, 20), ("driving", 102, 80, 20), ("indoor", 103, 80, 20))
EVAL = (("handheld", 201, 120, 40), ("driving", 202, 100, 40), ("indoor", 203, 100, 40))
COLUMNS = ("R@1 pose", "R@5 pose", "R@1 covisibility", "R@5 covisibility", "task1 EWB@3",
           "task1 EWB@5", "task1 CSI@3", "task1 CSI@5", "task1 CSI@5 median m", "db cos mean",
           "db cos std")


def _scene(work: Path, prefix: str, kind: str, seed: int, n_mapping: int, n_query: int, log):
    root = work / f"{prefix}-{kind}-{seed}"
    if not (root / "scene.json").is_file():
        start = time.perf_counter()
        generate_scene(kind, root, seed=seed, n_mapping=n_mapping, n_query=n_query,
                       width=640, height=480)
        log.info("generated %s in %.1f s", root.name, time.perf_counter() - start)
    subsets = {s: f"subsets/{s}.txt" for s in SUBSETS[kind]}
    return root, read_kapture_dataset(root.name, root, subsets)


def _features(root: Path, ds, max_side: int, timings: dict, log):
    path = root.parent / f"{root.name}.features-{max_side}.npz"
    if path.is_file():
        return load_features(path, max_side)
    start = time.perf_counter()
    ims = ds.mapping + ds.queries
    features = extract_features([i.name for i in ims], [i.path for i in ims], max_side)
    save_features(path, features)
    timings[f"extract {root.name}"] = round(time.perf_counter() - start, 1)
    log.info("backbone features of %d images of %s in %.1f s", len(ims), root.name,
             timings[f"extract {root.name}"])
    return features


def _encode_head(head, features, names):
    with torch.no_grad():
        x, mask = stack(features.subset(names, "experiment").locals)
        return head(x, mask).numpy().astype(np.float64)


def run(work: Path, seed: int = 0, params: dict | None = None, log=None) -> dict:
    log = log or logging.getLogger("locbench.global_descriptors.training.experiment")
    work.mkdir(parents=True, exist_ok=True)
    params = dict(params or {})
    base = resolve({"objective": "localization", **params})
    timings: dict = {}
    sets = []
    for kind, s, m, q in TRAIN:
        root, ds = _scene(work, "train", kind, s, m, q, log)
        features = _features(root, ds, base["max_side"], timings, log)
        sets.append(training_set(ds, read_observations(root), base, features=features))
    models: dict[str, TrainedModel] = {}
    for objective in ("place-recognition", "localization"):
        start = time.perf_counter()
        models[objective] = train_descriptor(sets, {**params, "objective": objective}, seed,
                                             out_path=work / f"model-{objective}.npz", logger=log)
        timings[f"train {objective}"] = round(time.perf_counter() - start, 1)
    untrained = initial_head([f for ts in sets for f in ts.features.locals], base["clusters"],
                             base["dim"], seed, base["max_training_descriptors"],
                             base["kmeans_iterations"], base["whiten_regularization"],
                             "untrained head")
    results: dict = {}
    for kind, s, m, q in EVAL:
        root, ds = _scene(work, "eval", kind, s, m, q, log)
        observed = read_observations(root)
        features = _features(root, ds, base["max_side"], {}, log)
        db = [d.name for d in ds.mapping]
        qs = [x.name for x in ds.queries]
        rows = {}
        for name in ("gem", "netvlad"):
            fitted = fit_descriptor(name, {}, [d.path for d in ds.mapping], seed)
            rows[name] = retrieval_report(
                ds, gd_encode(name, {}, fitted, [d.path for d in ds.mapping]),
                gd_encode(name, {}, fitted, [x.path for x in ds.queries]), observed)
        rows["untrained head"] = retrieval_report(ds, _encode_head(untrained, features, db),
                                                  _encode_head(untrained, features, qs), observed)
        for objective, model in models.items():
            head = model.head()
            rows[objective] = retrieval_report(ds, _encode_head(head, features, db),
                                               _encode_head(head, features, qs), observed)
            start = time.perf_counter()
            tuned = fine_tune(model, [training_set(ds, observed, base, features=features,
                                                   roles=("mapping",))], seed=seed, logger=log)
            timings[f"fine-tune {objective} on {root.name}"] = round(
                time.perf_counter() - start, 1)
            head = tuned.head()
            rows[f"{objective} + fine-tune"] = retrieval_report(
                ds, _encode_head(head, features, db), _encode_head(head, features, qs), observed)
        results[root.name] = rows
    return {"results": results, "timings": timings, "params": base, "seed": seed,
            "history": {k: v.history for k, v in models.items()}}


def table(results: dict, columns=COLUMNS) -> str:
    lines = []
    for scene, rows in results.items():
        lines.append(f"\n{scene}\n| descriptor | " + " | ".join(columns) + " |")
        lines.append("|---" * (len(columns) + 1) + "|")
        for name, values in rows.items():
            lines.append(f"| {name} | " + " | ".join(f"{values[c]:.3f}" for c in columns) + " |")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", type=Path, required=True, help="scenes, features, models")
    parser.add_argument("--out", type=Path, help="JSON of the results (and loss curves beside)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--params", default="{}", help="JSON of training parameters")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    torch.set_num_threads(1)
    out = run(args.work, args.seed, json.loads(args.params))
    print(table(out["results"]))
    print(json.dumps(out["timings"], indent=1))
    if args.out:
        args.out.write_text(json.dumps(out, indent=1, sort_keys=True))
        plot_loss_curves(out["history"], args.out.with_suffix(".pdf"),
                         args.out.with_suffix(".png"))


if __name__ == "__main__":
    main()
