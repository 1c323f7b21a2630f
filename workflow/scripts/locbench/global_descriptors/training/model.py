"""The trained-descriptor model file: head weights + what made them, byte-reproducible.

``model.npz`` (a zip of .npy members with fixed timestamps, see ``store``):

    assign_weight (K, 320), assign_bias (K,), centroids (K, 320)   NetVLAD layer
    projection_weight (D, K*320), projection_bias (D,)             projection
    meta  ()  unicode: JSON with sorted keys --
          format, version, objective, objective_text, params (every training parameter),
          seed, backbone {network, layer, channels, max_side}, training [per dataset: name,
          n_images, has_overlap, scale_m, ...], heldout [the same, per held-out dataset],
          selected_epoch (the epoch whose weights these are), history [per epoch: loss on
          the training queries, heldout_loss on the held-out ones], fine_tuned (null, or
          {from: the base model's summary, params, seed, training, history}), torch version.

No time, host or path goes into the file: two runs of the same training give the same bytes.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass

import numpy as np

from .head import STATE_KEYS, TrainedHead
from .params import OBJECTIVES
from .store import read_npz, write_npz

MODEL_FORMAT = "locbench-trained-descriptor"
MODEL_VERSION = 1


class ModelFileError(ValueError):
    """A model file that exists but is not a usable trained model; the message names it."""


@dataclass
class TrainedModel:
    arrays: dict[str, np.ndarray]
    meta: dict

    @property
    def objective(self) -> str:
        return self.meta["objective"]

    @property
    def params(self) -> dict:
        return self.meta["params"]

    @property
    def dim(self) -> int:
        return int(self.arrays["projection_weight"].shape[0])

    @property
    def history(self) -> list[dict]:
        fine = self.meta.get("fine_tuned")
        return fine["history"] if fine else self.meta["history"]

    def head(self, where: str = "trained model") -> TrainedHead:
        return TrainedHead.from_arrays(self.arrays, where).eval()

    def digest(self) -> str:
        """SHA-1 of the weights (not of the metadata): identifies the trained head."""
        h = hashlib.sha1()
        for k in STATE_KEYS:
            a = np.ascontiguousarray(self.arrays[k], np.float32)
            h.update(k.encode())
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
        return h.hexdigest()

    def file_arrays(self) -> dict[str, np.ndarray]:
        out = {k: np.ascontiguousarray(self.arrays[k], np.float32) for k in STATE_KEYS}
        out["meta"] = np.array(json.dumps(self.meta, sort_keys=True, allow_nan=False))
        return out


def save_model(model: TrainedModel, path: str | os.PathLike) -> None:
    write_npz(path, model.file_arrays())


def model_from_arrays(arrays: dict[str, np.ndarray], where: str,
                      objective: str | None = None) -> TrainedModel:
    """A TrainedModel from a model file's arrays (or a fitted dict carrying them)."""
    if "meta" not in arrays:
        raise ModelFileError(f"{where}: not a trained-descriptor model (no 'meta' entry)")
    try:
        meta = json.loads(str(np.asarray(arrays["meta"])))
    except json.JSONDecodeError as error:
        raise ModelFileError(f"{where}: unreadable model metadata: {error}") from error
    if meta.get("format") != MODEL_FORMAT or meta.get("version") != MODEL_VERSION:
        raise ModelFileError(f"{where}: model format {meta.get('format')!r} version "
                             f"{meta.get('version')!r}; expected {MODEL_FORMAT!r} version "
                             f"{MODEL_VERSION}")
    if meta.get("objective") not in OBJECTIVES:
        raise ModelFileError(f"{where}: unknown objective {meta.get('objective')!r}")
    if objective is not None and meta["objective"] != objective:
        raise ModelFileError(f"{where}: the model was trained for objective "
                             f"{meta['objective']!r}, not {objective!r}")
    try:
        head = TrainedHead.from_arrays(arrays, where)
    except ValueError as error:
        raise ModelFileError(str(error)) from error
    # The head has min(dim, N - 1) output dimensions for N training images (head.initial_head).
    if head.clusters != meta["params"]["clusters"] or head.dim > meta["params"]["dim"]:
        raise ModelFileError(f"{where}: weights for {head.clusters} clusters and {head.dim} "
                             f"dimensions, but the metadata says {meta['params']['clusters']} "
                             f"and at most {meta['params']['dim']}")
    return TrainedModel({k: np.asarray(arrays[k], np.float32) for k in STATE_KEYS}, meta)


def load_model(path: str | os.PathLike, objective: str | None = None) -> TrainedModel:
    """Read a model file; FileNotFoundError / ModelFileError naming ``path`` otherwise, and
    a ModelFileError if ``objective`` is given and the model was trained for another."""
    try:
        arrays = read_npz(path, "trained-descriptor model file")
    except FileNotFoundError:
        raise
    except ValueError as error:
        raise ModelFileError(str(error)) from error
    return model_from_arrays(arrays, str(path), objective)
