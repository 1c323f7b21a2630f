"""Parameters of the trained descriptors (the ``trained`` global-descriptor kind).

One spec serves the training job and the descriptor kind: the model file records the resolved
values, and a descriptor entry whose values differ from its model file's is an error, so that a
config change can never pair a model with parameters it was not trained with.

Defaults are sized for a 2-core CPU (the default split's 600 training images of 640 x 480, a
held-out scene among them); see the README for the measured times.
"""
from __future__ import annotations

import os

from .._common import choice, integer, number, resolve_params

KIND = "trained"
OBJECTIVES = ("place-recognition", "localization")
BACKBONE_LAYER = "blocks"        # EfficientNet-Lite0's 320-channel last MBConv output
BACKBONE_CHANNELS = 320
# Chosen on the held-out training scene (tools/training_sweep.py; README, "The trained
# descriptors"), never on an evaluated dataset: with 10 epochs of batches of 64 and decay 20,
# the held-out localization objective is lowest after 2 epochs when the whole head learns
# (4.50, from 9.18 at the start; 4.65 after 3 when only the NetVLAD layer does), the
# place-recognition one after 6 (0.083 from 0.086; it never falls below the start when only the
# NetVLAD layer learns). The default config's netvlad-pr sets its own 6 epochs.
EPOCHS = 4
BATCH = 64
WEIGHT_DECAY = 20.0
TRAINABLE = "all"


def _required_objective(kind, name, value):
    if value is None:
        raise ValueError(f"{kind}: parameter {name!r} is required: one of "
                         f"{', '.join(map(repr, OBJECTIVES))}")
    return choice(*OBJECTIVES)(kind, name, value)


def _optional_model(kind, name, value):
    if value is None:
        return None
    if not isinstance(value, (str, os.PathLike)) or not str(value):
        raise ValueError(f"{kind}: parameter {name!r} must be the path of a trained model file, "
                         f"got {value!r}")
    return str(value)


def _boolean(kind, name, value):
    if not isinstance(value, bool):
        raise ValueError(f"{kind}: parameter {name!r} must be true or false, got {value!r}")
    return value


# name: (default, check). Grouped: what the head is, how supervision is defined, how it learns.
SPEC = {
    "objective": (None, _required_objective),
    # -- the head: NetVLAD (K clusters) -> intra-norm, L2 -> linear K*320 -> dim -> L2 --------
    "max_side": (480, integer(32, 4096)),
    # The start is the ``netvlad`` kind's fit on the training split, with its defaults (64
    # clusters, 50 000 sampled descriptors, 30 k-means iterations, plain whitening) and
    # ``dim`` = its ``pca_dim`` (the default config's ``netvlad`` entry sets 256): the
    # untrained head IS that descriptor. ``dim`` must stay well below the N - 1 directions
    # of N training images: whitened in all of them, the training images' own cosines are
    # all -1 / (N - 1) and the objectives have nothing to read (DESIGN, learned parts).
    "clusters": (64, integer(2, 1024)),
    "dim": (256, integer(8, 4096)),
    "max_training_descriptors": (50_000, integer(100)),
    "kmeans_iterations": (30, integer(1, 1000)),
    # Damps the whitening of the projection's initial PCA (sqrt(eig + r * largest eig)); 0 is
    # the plain whitening of the ``netvlad`` kind.
    "whiten_regularization": (0.0, number(0.0)),
    # -- supervision (metres, degrees; overlap = share of the query's surface points) -------
    "positive_distance_m": (10.0, number(0.0)),
    "positive_angle_deg": (45.0, number(0.0, 180.0)),
    "positive_min_overlap": (0.3, number(0.0, 1.0)),
    "negative_distance_m": (25.0, number(0.0)),
    # -- optimisation ------------------------------------------------------------------------
    "epochs": (EPOCHS, integer(1, 10_000)),
    "batch": (BATCH, integer(1, 100_000)),
    "learning_rate": (1e-3, number(strictly_positive=True)),
    # What learns: the NetVLAD layer (soft-assignment and centres, 41k parameters for 64
    # clusters), the projection (the whitening, N - 1 x 20 480), or both. Chosen on the
    # held-out scene; the frozen part stays exactly the ``netvlad`` start.
    "trainable": (TRAINABLE, choice("vlad", "projection", "all")),
    # Decoupled decay towards the initial (or fine-tuned-from) weights, per unit learning rate:
    # each step moves the weights lr_t * weight_decay of the way back to the start (NetVLAD's
    # 0.001 towards zero would be 1e-6 here, which does nothing). Chosen on the held-out scene.
    "weight_decay": (WEIGHT_DECAY, number(0.0)),
    # Augmentation of the QUERY side only: each training query is seen through a random crop
    # keeping this share of each side of its backbone map (1: whole images); the images it is
    # compared with stay whole, as the targets and the evaluation see them.
    "crop": (0.5, number(0.05, 1.0)),
    # Which epoch's weights the model keeps: the one of the lowest objective on the held-out
    # training scene(s) (epoch 0, the start, included), or the last one. Without a held-out
    # scene the last one is kept.
    "select_epoch": ("heldout", choice("heldout", "last")),
    # -- place recognition: NetVLAD's triplet ranking loss -----------------------------------
    "margin": (0.1, number(strictly_positive=True)),
    "negatives": (10, integer(1, 1000)),
    # -- localization: listwise shared-surface x pose target + differentiable CSI term -------
    "target_distance_m": (5.0, number(strictly_positive=True)),
    "target_angle_deg": (20.0, number(strictly_positive=True)),
    "task1_weight": (1.0, number(0.0)),
    "task1_k": (5, integer(2, 100)),
    "alpha": (8.0, number(strictly_positive=True)),
    # -- fine-tuning variant: continue on the evaluated dataset's mapping images ------------
    "fine_tune": (False, _boolean),
    "fine_tune_epochs": (4, integer(1, 10_000)),
    "fine_tune_learning_rate": (2e-4, number(strictly_positive=True)),
    # -- where the trained model is (descriptor kind only; the workflow fills it in) ---------
    "model": (None, _optional_model),
}

FINE_TUNE_KEYS = ("fine_tune_epochs", "fine_tune_learning_rate")
# What the base training reads (and its model file records); ``model`` only locates the file.
TRAINING_KEYS = tuple(k for k in SPEC if k not in ("model", "fine_tune") + FINE_TUNE_KEYS)


def resolve(params: dict | None) -> dict:
    """Defaults filled in and checked; unknown names and bad values raise ValueError naming the
    parameter."""
    return resolve_params(KIND, params, SPEC)


def training_params(params: dict | None) -> dict:
    """The resolved parameters that define a base training run (what a model file records)."""
    p = resolve(params)
    return {k: p[k] for k in TRAINING_KEYS}


def fine_tune_params(params: dict | None) -> dict:
    p = resolve(params)
    return {k: p[k] for k in FINE_TUNE_KEYS}
