"""Choose the trained heads' epochs and regularisation on the held-out training scene.

    python -m tools.training_sweep --objective localization --set weight_decay=0,20,200 \
        --set epochs=10 --out sweep.json [--config config/config.yaml] [--dry-run]

Reads the training split that a run of the workflow has built (``results/<dataset>/``: the
dataset file, its backbone maps and, for synthetic scenes, the exact visibility), trains one
head per combination of the ``--set`` values with the config's other parameters, and reports
per combination: the objective per epoch on the training queries and on the held-out scene's
(``grid.heldout``), the epoch the model keeps, and on the held-out scene (its mapping images
the database, its queries the queries, nothing of an evaluated dataset) R@k and Task 1 with
the benchmark's definitions (``tools.harness.training_check.retrieval_report``), for the start
(epoch 0, the ``netvlad`` descriptor) and for the kept model.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path as _Path

# One BLAS thread, as the workflow's training job (threads: 1) and netvlad's fit run: the
# start's k-means rounds differently with more, and the sweep must train what the job trains.
for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_variable] = "1"

REPO = _Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "workflow" / "scripts"))
sys.path.insert(0, str(REPO))

import argparse
import itertools
import json
import logging
import time

import numpy as np
import torch
import yaml

from locbench.formats.dataset import Dataset
from locbench.global_descriptors.training import (load_features, read_observations,
                                                  train_descriptor, training_set)
from locbench.global_descriptors.training.features import stack
from locbench.global_descriptors.training.head import initial_head
from locbench.global_descriptors.training.params import resolve
from locbench.infra.config import training_split
from locbench.wiring.layout import Layout
from tools.harness.training_check import retrieval_report


def _value(text: str):
    return yaml.safe_load(text)


def _grid(sets: list[str]) -> list[dict]:
    axes = []
    for item in sets:
        key, values = item.split("=", 1)
        axes.append([(key, _value(v)) for v in values.split(",")])
    return [dict(combo) for combo in itertools.product(*axes)] or [{}]


def _descriptors(head, ts, names):
    with torch.no_grad():
        x, mask = stack(ts.features.subset(names, "held-out").locals)
        return head(x, mask).numpy().astype(np.float64)


def held_out_report(head, ts, dataset, observed) -> dict:
    db, qs = [d.name for d in dataset.mapping], [q.name for q in dataset.queries]
    return retrieval_report(dataset, _descriptors(head, ts, db), _descriptors(head, ts, qs),
                            observed)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default="config/config.yaml")
    parser.add_argument("--results", default="results")
    parser.add_argument("--objective", choices=["localization", "place-recognition"],
                        required=True)
    parser.add_argument("--descriptor", help="the descriptors entry whose parameters to start "
                        "from (default: the config's trained entry with this objective)")
    parser.add_argument("--set", action="append", default=[],
                        help="key=v1,v2,...: parameter values to sweep (repeatable)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--dry-run", action="store_true",
                        help="list the trainings and the files they read; train nothing")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    log = logging.getLogger("sweep")
    torch.set_num_threads(1)

    config = yaml.safe_load(open(args.config))
    entries = config["descriptors"]
    name = args.descriptor or next(n for n, e in entries.items() if e.get("kind") == "trained"
                                   and e.get("objective") == args.objective)
    base = {k: v for k, v in entries[name].items() if k not in ("kind", "seed", "fine_tune")}
    seed = int(entries[name].get("seed", config.get("seed", 0)))
    split = training_split(config)
    heldout = list(config["grid"].get("heldout", []))
    if not heldout:
        raise SystemExit("the config's grid.heldout is empty: there is no held-out scene")
    layout = Layout(results=args.results)
    p0 = resolve(base)
    if args.dry_run:
        for combo in _grid(args.set):
            resolve(dict(base, **combo))                      # a bad value fails here
            print(f"{name}: train {dict(base, **combo)}, held out {heldout}")
        for d in split:
            print(f"reads {layout.dataset_json(d)}, {layout.backbone_maps(d, p0['max_side'])}, "
                  f"{layout.synthetic_kapture(d)}")
        return 0
    sets, datasets, observed = [], {}, {}
    for d in split:
        data = Dataset.read(layout.dataset_json(d))
        obs = read_observations(kapture_root=layout.synthetic_kapture(d))
        sets.append(training_set(data, obs, base,
                                 features=load_features(layout.backbone_maps(d, p0["max_side"]),
                                                        p0["max_side"])))
        datasets[d], observed[d] = data, obs
    held = [ts for ts in sets if ts.supervision.name in heldout]
    start = initial_head([f for ts in sets for f in ts.features.locals], p0["clusters"],
                         p0["dim"], seed, p0["max_training_descriptors"],
                         p0["kmeans_iterations"], p0["whiten_regularization"], "start")
    out = {"descriptor": name, "split": split, "heldout": heldout,
           "start": {d: held_out_report(start, ts, datasets[d], observed[d])
                     for d, ts in zip(heldout, held)}, "runs": []}
    for combo in _grid(args.set):
        params = dict(base, **combo)
        t0 = time.perf_counter()
        model = train_descriptor(sets, params, seed=seed, logger=log, heldout=heldout)
        seconds = time.perf_counter() - t0
        head = model.head()
        run = {"set": combo, "seconds": round(seconds, 1),
               "selected_epoch": model.meta["selected_epoch"],
               "loss": [h["loss"] for h in model.history],
               "heldout_loss": [h["heldout_loss"] for h in model.history],
               "heldout": {d: held_out_report(head, ts, datasets[d], observed[d])
                           for d, ts in zip(heldout, held)}}
        log.info("%s: %.0f s, kept epoch %d, held-out %s", combo, seconds,
                 run["selected_epoch"], {k: round(v, 3) for k, v in
                                         run["heldout"][heldout[0]].items() if "median" not in k})
        out["runs"].append(run)
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
