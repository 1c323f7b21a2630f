"""Stage of workflow/rules/local_features.smk: local features of every image of a dataset."""
from __future__ import annotations

import logging

from ..dataset import Dataset
from ..features_io import write_local_features
from ..logs import Progress
from ..options import FeatureSpec

log = logging.getLogger("locbench")


def extract_local_features(*, dataset: str, features: str, feature: FeatureSpec,
                           threads: int = 1) -> None:
    """Detect and describe local features in every mapping and query image."""
    from ..local_features import check_weights, extract_features

    check_weights(feature.kind, feature.params)
    data = Dataset.read(dataset)
    images = data.mapping + data.queries
    progress = Progress(log, len(images), f"{feature.name} images")
    extracted = extract_features(feature.kind, feature.params, [im.path for im in images],
                                 [im.name for im in images], threads=threads, progress=progress)
    dim = next(iter(extracted.values())).descriptors.shape[1] if extracted else 0
    write_local_features(features, extracted,
                         {"feature": feature.name, "kind": feature.kind, "descriptor_dim": dim})
    counts = sorted(len(f) for f in extracted.values())
    log.info("%d images, median %d keypoints (min %d)", len(counts), counts[len(counts) // 2],
             counts[0])
