"""Stages of workflow/rules/local_features.smk: local features of one image shard of a
dataset, and the index that presents a feature's shards as one file."""
from __future__ import annotations

import logging

from ..formats.dataset import Dataset
from ..formats.features_io import LocalFeatureWriter, link_local_features
from ..infra.logs import Progress
from ..infra.options import FeatureSpec
from ..infra.sharding import part_of

log = logging.getLogger("locbench")

# Images extracted per call of the extractor and written before the next: the job holds the
# features of this many images (R2D2 at 20k keypoints: about 10 MB each), not of its shard,
# while a call's set-up (a network's weights) is paid once per batch, not per image.
IMAGES_PER_BATCH = 32


def extract_local_features(*, dataset: str, features: str, feature: FeatureSpec,
                           part: str = "1of1", threads: int = 1) -> None:
    """Detect and describe local features in one shard (``part``, e.g. ``2of3``) of a
    dataset's mapping and query images, in dataset order, written image by image."""
    from ..local_features import check_weights, extract_features

    check_weights(feature.kind, feature.params)
    data = Dataset.read(dataset)
    images = part_of(data.mapping + data.queries, part)
    progress = Progress(log, len(images), f"{feature.name} images ({part})")
    counts, dim = [], None
    attrs = {"feature": feature.name, "kind": feature.kind}
    with LocalFeatureWriter(features, attrs) as writer:
        for start in range(0, len(images), IMAGES_PER_BATCH):
            batch = images[start:start + IMAGES_PER_BATCH]
            extracted = extract_features(
                feature.kind, feature.params, [im.path for im in batch],
                [im.name for im in batch], threads=threads,
                progress=lambda done, _total, offset=start: progress(offset + done, len(images)))
            for image in batch:
                local = extracted[image.name]
                dim = local.descriptors.shape[1] if dim is None else dim
                writer.write(image.name, local)
                counts.append(len(local))
        # The dimension comes from the first image; a shard without images knows none (0).
        writer.set_attrs(descriptor_dim=0 if dim is None else int(dim))
    if counts:
        counts.sort()
        log.info("%d images, median %d keypoints (min %d)", len(counts),
                 counts[len(counts) // 2], counts[0])
    else:
        log.info("no images in shard %s", part)


def link_local_feature_shards(*, parts: list[str], features: str) -> None:
    """Present a feature's image shards as one features file, by links (no copy)."""
    link_local_features(features, parts)
    log.info("%s: %d shards linked", features, len(parts))
