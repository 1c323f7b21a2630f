"""Training and fine-tuning of the head, deterministically on the CPU.

Every step takes a batch of training queries of ONE training dataset, encodes every image of
that dataset with the current head (a few hundred cached backbone maps: milliseconds of
head), and applies the objective to the batch's similarity rows; hard negatives and the top-k
are thus mined exactly, under the current model, at every step.

Determinism (same seed -> same weight bytes, same file bytes):
- everything random comes from numpy generators seeded by (seed, purpose): the k-means
  sample and seeding, the order of the batches; torch draws nothing (``manual_seed`` is set
  all the same, for any future op that would);
- torch runs on one thread inside training (reductions then have one order; a different
  thread count changes oneDNN's and BLAS's rounding);
- Adam, the decay towards the start and the cosine schedule are deterministic functions of
  the step.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import torch

from ...formats.dataset import Dataset
from .._common import report, thread_limit
from .features import Features, crop_masks, extract_features, stack
from .head import TrainedHead, initial_head
from .model import MODEL_FORMAT, MODEL_VERSION, ModelFileError, TrainedModel, save_model
from .objectives import OBJECTIVE_TEXT, localization_loss, triplet_loss
from .params import (
    BACKBONE_CHANNELS,
    BACKBONE_LAYER,
    FINE_TUNE_KEYS,
    SPEC,
    resolve,
    training_params,
)
from .supervision import SUPERVISION_KEYS, Supervision, build_supervision

LOGGER = logging.getLogger("locbench.global_descriptors.training")


@dataclass
class TrainingSet:
    """One training dataset: its supervision and the backbone features of the same images."""
    supervision: Supervision
    features: Features

    def __post_init__(self):
        if self.features.image_names != self.supervision.image_names:
            raise ValueError(f"training dataset {self.supervision.name!r}: the features are of "
                             "other images (or in another order) than the supervision")


def training_set(dataset: Dataset, observed=None, params: dict | None = None,
                 features: Features | None = None, roles=("mapping", "query"),
                 progress=None) -> TrainingSet:
    """Supervision of ``dataset`` and its images' features (extracted unless given; a given
    ``Features`` may hold more images, e.g. a dataset's cache file)."""
    sup = build_supervision(dataset, observed, params, roles)
    p = resolve(dict(params or {}, objective=(params or {}).get("objective") or "localization"))
    if features is None:
        features = extract_features(sup.image_names, sup.image_paths, p["max_side"], progress)
    else:
        if features.max_side != p["max_side"]:
            raise ValueError(f"training dataset {dataset.name!r}: features at max_side "
                             f"{features.max_side}, parameter 'max_side' is {p['max_side']}")
        features = features.subset(sup.image_names, f"training dataset {dataset.name!r}")
    return TrainingSet(sup, features)


# -- the optimisation loop ---------------------------------------------------------------------

def _batches(sets: list[TrainingSet], batch: int, rng: np.random.Generator):
    """One epoch: every training image once as a query, batches within one dataset, the
    datasets' batches interleaved in a seeded order."""
    out = []
    for s, ts in enumerate(sets):
        order = rng.permutation(len(ts.supervision))
        out += [(s, np.sort(order[i:i + batch])) for i in range(0, len(order), batch)]
    return [out[i] for i in rng.permutation(len(out))]


def _objective(objective: str, S, rows, sup, p):
    if objective == "place-recognition":
        return triplet_loss(S, rows, sup, p["margin"], p["negatives"])
    return localization_loss(S, rows, sup, p)


def _evaluate(head: TrainedHead, tensors, sets, objective, p) -> dict:
    """The objective over every training query with the current head (no update)."""
    total, count, parts_sum = 0.0, 0, {}
    with torch.no_grad():
        for (x, mask), ts in zip(tensors, sets):
            D = head(x, mask)
            n = len(ts.supervision)
            for start in range(0, n, p["batch"]):
                rows = np.arange(start, min(n, start + p["batch"]))
                loss, parts, used = _objective(objective, D[rows] @ D.T, rows, ts.supervision, p)
                total += float(loss) * used
                count += used
                for k, v in parts.items():
                    parts_sum[k] = parts_sum.get(k, 0.0) + v * used
    if count == 0:
        raise ValueError(f"{objective}: no training query has what the objective needs (a "
                         "positive and a negative, or an image sharing its surface); check the "
                         "training datasets and the supervision thresholds")
    return {"loss": total / count, "queries": count,
            **{k: v / count for k, v in parts_sum.items()}}


def _round(entry: dict) -> dict:
    # JSON-safe, and short in the model file; 9 significant digits keep curves exact enough.
    return {k: (float(f"{v:.9g}") if isinstance(v, float) else v) for k, v in entry.items()}


# The head's parameters that each ``trainable`` value lets learn (the others stay the start).
TRAINABLE = {"vlad": ("assign_weight", "assign_bias", "centroids"),
             "projection": ("projection_weight", "projection_bias"),
             "all": ("assign_weight", "assign_bias", "centroids", "projection_weight",
                     "projection_bias")}


def step_similarities(head: TrainedHead, tensors, rows: np.ndarray, shapes, crop: float,
                      rng: np.random.Generator) -> torch.Tensor:
    """(B, N) similarities of one training step: the batch's queries (``rows``), each seen
    through a random crop keeping ``crop`` of each side of its map (none when ``crop`` is 1),
    against every image of the dataset WHOLE, as the targets and the evaluation see them."""
    x, mask = tensors
    D = head(x, mask)
    if crop >= 1.0:
        return D[rows] @ D.T
    index = torch.from_numpy(np.asarray(rows, np.int64))
    window = crop_masks([shapes[i] for i in rows], mask.shape[1], crop, rng)
    return head(x[index], mask[index] * window) @ D.T


def _optimise(head: TrainedHead, sets: list[TrainingSet], p: dict, epochs: int, lr: float,
              seed: int, logger: logging.Logger, progress, what: str,
              heldout: list[TrainingSet] = ()) -> tuple[list[dict], int]:
    """Adam over the ``sets``; after each epoch the objective over every training query and,
    when given, over every query of the ``heldout`` sets (``heldout_loss``). Returns the
    history and the epoch whose weights ``head`` holds at the end: the one of the lowest
    held-out objective (epoch 0, the start, included) under ``select_epoch: heldout``, else
    the last."""
    objective = p["objective"]
    torch.manual_seed(seed)
    rng = np.random.default_rng([int(seed), 3])
    crop_rng = np.random.default_rng([int(seed), 5])
    tensors = [stack(ts.features.locals) for ts in sets]
    held_tensors = [stack(ts.features.locals) for ts in heldout]
    # Adam, with decoupled weight decay (AdamW's form) towards the STARTING weights rather
    # than towards zero (L2-SP, Li et al., ICML 2018): the start is the ``netvlad`` fit of the
    # training split (or the model being fine-tuned), a meaningful prior for a few hundred
    # training images, whereas a zero projection is no descriptor at all.
    learning = [q for name, q in head.named_parameters() if name in TRAINABLE[p["trainable"]]]
    for name, q in head.named_parameters():
        q.requires_grad_(name in TRAINABLE[p["trainable"]])
    optimiser = torch.optim.Adam(learning, lr=lr, foreach=False)
    anchors = [q.detach().clone() for q in learning]
    steps_per_epoch = sum(math.ceil(len(ts.supervision) / p["batch"]) for ts in sets)
    total_steps = epochs * steps_per_epoch

    def evaluated(epoch: int, **extra) -> dict:
        entry = {"epoch": epoch, **_evaluate(head, tensors, sets, objective, p)}
        if heldout:
            held = _evaluate(head, held_tensors, list(heldout), objective, p)
            entry.update({f"heldout_{k}": v for k, v in held.items()})
        return _round({**entry, **extra})

    select = p["select_epoch"] == "heldout" and bool(heldout)
    history = [evaluated(0)]
    best_epoch, best_state = 0, ({k: v.clone() for k, v in head.state_dict().items()}
                                 if select else None)
    logger.info("%s: %s, epoch 0 (the start): loss %.5f%s", what, objective,
                history[0]["loss"], f", held-out {history[0]['heldout_loss']:.5f}"
                if heldout else "")
    step = 0
    for epoch in range(1, epochs + 1):
        start = time.perf_counter()
        running, used_sum = 0.0, 0
        head.train()
        for s, rows in _batches(sets, p["batch"], rng):
            # Cosine decay to zero over the whole run (per step, so the run's length alone
            # sets the schedule).
            for group in optimiser.param_groups:
                group["lr"] = lr * 0.5 * (1.0 + math.cos(math.pi * step / total_steps))
            S = step_similarities(head, tensors[s], rows, sets[s].features.shapes, p["crop"],
                                  crop_rng)
            loss, _parts, used = _objective(objective, S, rows, sets[s].supervision, p)
            step += 1
            if used == 0:
                continue
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            if p["weight_decay"] > 0:
                with torch.no_grad():
                    rate = min(1.0, optimiser.param_groups[0]["lr"] * p["weight_decay"])
                    for q, anchor in zip(learning, anchors):
                        q.sub_(rate * (q - anchor))
            running += float(loss.detach()) * used
            used_sum += used
        head.eval()
        entry = evaluated(epoch, running_loss=running / max(used_sum, 1))
        history.append(entry)
        if select and entry["heldout_loss"] < history[best_epoch]["heldout_loss"]:
            best_epoch = epoch
            best_state = {k: v.clone() for k, v in head.state_dict().items()}
        extra = ", ".join(f"{k} {v:.4f}" for k, v in entry.items()
                          if k not in ("epoch", "loss", "queries", "heldout_queries"))
        logger.info("%s: %s, epoch %d/%d: loss %.5f (%s) [%.1f s]", what, objective, epoch,
                    epochs, entry["loss"], extra, time.perf_counter() - start)
        report(progress, epoch, epochs)
    for q in head.parameters():
        q.requires_grad_(True)
    if select:
        head.load_state_dict(best_state)
        logger.info("%s: keeping epoch %d, the lowest held-out objective (%.5f)", what,
                    best_epoch, history[best_epoch]["heldout_loss"])
        return history, best_epoch
    return history, epochs


def _datasets_meta(sets: list[TrainingSet]) -> list[dict]:
    return [ts.supervision.summary() for ts in sets]


def _check_sets(sets, p, what):
    if not sets:
        raise ValueError(f"{what}: no training datasets")
    for ts in sets:
        if not isinstance(ts, TrainingSet):
            raise ValueError(f"{what}: expected TrainingSet items (see training_set), got "
                             f"{type(ts).__name__}")
        if ts.features.max_side != p["max_side"]:
            raise ValueError(f"{what}: dataset {ts.supervision.name!r} has features at max_side "
                             f"{ts.features.max_side}, parameter 'max_side' is {p['max_side']}")
        # The model file records p: the supervision must have been built with the same
        # thresholds, or the record would not describe the training.
        diff = [f"{k} {ts.supervision.settings[k]!r} vs {p[k]!r}" for k in SUPERVISION_KEYS
                if ts.supervision.settings.get(k) != p[k]]
        if diff:
            raise ValueError(f"{what}: dataset {ts.supervision.name!r} was supervised with other "
                             f"thresholds than the parameters ({'; '.join(diff)}); build its "
                             "training_set with the same parameters")


def _check_seed(seed, what):
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{what}: seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def train_descriptor(sets: list[TrainingSet], params: dict, seed: int = 0,
                     out_path=None, logger: logging.Logger | None = None,
                     progress=None, heldout: tuple[str, ...] | list[str] = ()) -> TrainedModel:
    """Train the head with ``params['objective']`` on the training sets; returns the model
    (its ``history``: the objective over all training queries after each epoch, epoch 0 =
    the start, and over the held-out sets' queries as ``heldout_loss``) and writes it to
    ``out_path`` if given.

    ``sets`` is the whole training split in the split's order: the start (the ``netvlad``
    fit) learns from all of its images, as every fitted descriptor does. The sets named in
    ``heldout`` then take no gradient step: their objective is what ``select_epoch`` and the
    choice of epochs and regularisation read."""
    logger = logger or LOGGER
    p = resolve(params)
    seed = _check_seed(seed, "train_descriptor")
    _check_sets(sets, p, "train_descriptor")
    names = [ts.supervision.name for ts in sets]
    unknown = sorted(set(heldout) - set(names))
    if unknown:
        raise ValueError(f"train_descriptor: held-out dataset(s) {unknown} are not among the "
                         f"training sets {names}")
    trained = [ts for ts in sets if ts.supervision.name not in heldout]
    held = [ts for ts in sets if ts.supervision.name in heldout]
    if not trained:
        raise ValueError("train_descriptor: every training set is held out; nothing to train on")
    start = time.perf_counter()
    with thread_limit(1):
        torch.manual_seed(seed)
        head = initial_head([f for ts in sets for f in ts.features.locals], p["clusters"],
                            p["dim"], seed, p["max_training_descriptors"],
                            p["kmeans_iterations"], p["whiten_regularization"],
                            f"trained ({p['objective']})")
        logger.info("the start (netvlad fit): %d clusters, %d dimensions, from %d training "
                    "images of %d dataset(s) [%.1f s]", head.clusters, head.dim,
                    sum(len(ts.supervision) for ts in sets), len(sets),
                    time.perf_counter() - start)
        history, selected = _optimise(head, trained, p, p["epochs"], p["learning_rate"], seed,
                                      logger, progress, "train", held)
    meta = {"format": MODEL_FORMAT, "version": MODEL_VERSION, "objective": p["objective"],
            "objective_text": OBJECTIVE_TEXT[p["objective"]], "params": training_params(p),
            "seed": seed,
            "backbone": {"network": "EfficientNet-Lite0 (ImageNet; efficientnet-lite0-pytorch-"
                                    "model wheel), frozen", "layer": BACKBONE_LAYER,
                         "channels": BACKBONE_CHANNELS, "max_side": p["max_side"]},
            "training": _datasets_meta(trained), "heldout": _datasets_meta(held),
            "selected_epoch": selected, "history": history, "fine_tuned": None,
            "torch": torch.__version__.split("+")[0]}
    model = TrainedModel(head.arrays(), meta)
    logger.info("trained %s in %.1f s: loss %.5f -> %.5f (epoch %d kept)", p["objective"],
                time.perf_counter() - start, history[0]["loss"], history[selected]["loss"],
                selected)
    if out_path is not None:
        save_model(model, out_path)
    return model


def fine_tune(model: TrainedModel, sets: list[TrainingSet], epochs: int | None = None,
              learning_rate: float | None = None, seed: int = 0, out_path=None,
              logger: logging.Logger | None = None, progress=None) -> TrainedModel:
    """Continue training ``model`` (same objective, supervision thresholds and head) on other
    datasets' supervision -- in the workflow the evaluated dataset's MAPPING images and poses
    (``training_set(..., roles=("mapping",))``), never its queries.

    ``epochs`` / ``learning_rate`` default to the parameters ``fine_tune_epochs`` /
    ``fine_tune_learning_rate``. The base model's record is kept under ``fine_tuned.from``."""
    logger = logger or LOGGER
    if model.meta.get("fine_tuned"):
        raise ModelFileError("fine_tune: the model is already fine-tuned; fine-tune its base "
                             "model instead (one fine-tuning per model keeps the record flat)")
    seed = _check_seed(seed, "fine_tune")
    p = resolve({**model.params,
                 "fine_tune_epochs": SPEC["fine_tune_epochs"][0] if epochs is None else epochs,
                 "fine_tune_learning_rate": (SPEC["fine_tune_learning_rate"][0]
                                             if learning_rate is None else learning_rate)})
    _check_sets(sets, p, "fine_tune")
    start = time.perf_counter()
    with thread_limit(1):
        head = model.head().train()
        history, _last = _optimise(head, sets, p, p["fine_tune_epochs"],
                                   p["fine_tune_learning_rate"], seed, logger, progress,
                                   "fine-tune")
    base = {k: model.meta[k] for k in ("objective", "params", "seed", "training")}
    base["digest"] = model.digest()
    meta = dict(model.meta)
    meta["fine_tuned"] = {"from": base, "params": {k: p[k] for k in FINE_TUNE_KEYS},
                          "seed": seed, "training": _datasets_meta(sets), "history": history}
    tuned = TrainedModel(head.arrays(), meta)
    logger.info("fine-tuned %s in %.1f s: loss %.5f -> %.5f", p["objective"],
                time.perf_counter() - start, history[0]["loss"], history[-1]["loss"])
    if out_path is not None:
        save_model(tuned, out_path)
    return tuned
