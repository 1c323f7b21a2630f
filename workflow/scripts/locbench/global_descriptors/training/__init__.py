"""Training of two global descriptors on a training split, on the CPU, deterministically.

Both are the same head over the frozen ImageNet EfficientNet-Lite0 (``blocks`` map, 320
channels): NetVLAD (K clusters, k-means initialised) -> intra-norm, L2 -> linear projection to
D (initialised by PCA whitening) -> L2. Only the objective differs:

* ``place-recognition``: NetVLAD's weakly supervised triplet ranking loss (positives nearby or
  covisible, the best under the current model; hard negatives far and not covisible);
* ``localization``: similarities whose softmax matches a target proportional to the shared
  surface times pose proximity (listwise KL), plus a differentiable Task 1 term: the CSI-
  weighted centre and axis of the top-k must land on the query's.

    observed = read_observations(kapture_root)                  # or colmap_model=..., or None
    ts = training_set(dataset, observed, params)                # supervision + backbone maps
    model = train_descriptor([ts, ...], params, seed, out_path="model.npz", logger=log)
    desc = encode_images(model_or_path, image_paths, threads=1) # (N, D) float32, unit rows
    tuned = fine_tune(model, [training_set(evaluated, observed, params, roles=("mapping",))])
    plot_loss_curves({"place-recognition": model.history}, "loss.pdf", "loss.png")

The ``trained`` global-descriptor kind (``locbench.global_descriptors``) reads the model file
named by its ``model`` parameter (see ``kind``).
"""
from .encode import encode_images
from .features import Features, extract_features, load_features, save_features
from .model import ModelFileError, TrainedModel, load_model, save_model
from .params import KIND, OBJECTIVES, SPEC, fine_tune_params, resolve, training_params
from .plots import plot_loss_curves
from .supervision import Supervision, build_supervision, overlap_matrix, read_observations
from .train import TrainingSet, fine_tune, train_descriptor, training_set

__all__ = ["KIND", "OBJECTIVES", "SPEC", "Features", "ModelFileError", "Supervision",
           "TrainedModel", "TrainingSet", "build_supervision", "encode_images",
           "extract_features", "fine_tune", "fine_tune_params", "load_features", "load_model",
           "overlap_matrix", "plot_loss_curves", "read_observations", "resolve",
           "save_features", "save_model", "train_descriptor", "training_params",
           "training_set"]
