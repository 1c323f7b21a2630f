"""The ``trained`` global-descriptor kind: fit = read and check the model file, encode = run it.

    descriptors:
      netvlad-pr:  {kind: trained, objective: place-recognition}
      netvlad-loc: {kind: trained, objective: localization}

The workflow trains each such entry on the training split (one job, ``train_descriptor``) and
passes the model file's path as the parameter ``model``. ``fit`` then reads that file, checks
that it was trained with this entry's objective and every training parameter (a changed entry
with a stale model is an error naming the file and the parameters that differ) and returns the
model's arrays as the fitted dict, so that the encoding job needs only the fit's file. With
``fine_tune: true`` the model must be a fine-tuned one with this entry's
``fine_tune_epochs`` / ``fine_tune_learning_rate``.
"""
from __future__ import annotations

import json

import numpy as np

from .._common import check_tag, tag
from .encode import encode_images as _encode
from .model import ModelFileError, load_model, model_from_arrays
from .params import FINE_TUNE_KEYS, KIND, resolve, training_params


def _config(p: dict, digest: str) -> str:
    return json.dumps({"params": training_params(p), "fine_tune": p["fine_tune"],
                       "fine_tune_params": {k: p[k] for k in FINE_TUNE_KEYS} if p["fine_tune"]
                       else None, "digest": digest}, sort_keys=True)


def _differences(recorded: dict, wanted: dict) -> list[str]:
    return [f"{k}: model {recorded.get(k)!r} vs entry {v!r}" for k, v in wanted.items()
            if recorded.get(k) != v]


def check_model(model, p: dict, where: str) -> None:
    """The model was trained for exactly these parameters; ModelFileError naming ``where``."""
    if model.objective != p["objective"]:
        raise ModelFileError(f"{where}: the model was trained for objective "
                             f"{model.objective!r}, but the descriptor's objective is "
                             f"{p['objective']!r}")
    diff = _differences(model.params, training_params(p))
    if diff:
        raise ModelFileError(f"{where}: trained with other parameters than the descriptor's "
                             f"({'; '.join(diff)}); train again")
    fine = model.meta.get("fine_tuned")
    if p["fine_tune"] and not fine:
        raise ModelFileError(f"{where}: the descriptor asks for a fine-tuned model "
                             "(fine_tune: true), but this model was not fine-tuned")
    if not p["fine_tune"] and fine:
        raise ModelFileError(f"{where}: a fine-tuned model, but the descriptor has "
                             "fine_tune: false")
    if fine:
        diff = _differences(fine["params"], {k: p[k] for k in FINE_TUNE_KEYS})
        if diff:
            raise ModelFileError(f"{where}: fine-tuned with other parameters ({'; '.join(diff)})")


def fit(params: dict, mapping_paths, seed: int) -> dict[str, np.ndarray]:
    """The model file's arrays (checked against ``params``) as the fitted dict. Nothing is
    learned on the mapping images here: training happened on the training split (or, for the
    fine-tuned variant, in the workflow's fine-tuning job on the mapping images and poses)."""
    p = resolve(params)
    if p["model"] is None:
        raise ValueError(f"{KIND}: parameter 'model' (the trained model file) is required; the "
                         "workflow sets it to its training job's output")
    model = load_model(p["model"])
    check_model(model, p, p["model"])
    fitted = model.file_arrays()
    fitted.update(tag(KIND, _config(p, model.digest())))
    return fitted


def encode(params: dict, fitted: dict, paths, threads: int = 1, progress=None) -> np.ndarray:
    p = resolve(params)
    if "meta" not in fitted:
        raise ValueError(f"{KIND}: the fitted data carries no trained model; fit again")
    model = model_from_arrays(fitted, f"{KIND}: fitted data", p["objective"])
    check_tag(fitted, KIND, _config(p, model.digest()))
    return _encode(model, paths, threads, progress)
