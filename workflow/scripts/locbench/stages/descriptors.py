"""Stages of workflow/rules/global_features.smk: fit, encode or import global descriptors."""
from __future__ import annotations

import logging

import numpy as np

from ..dataset import Dataset
from ..features_io import write_global_descriptors
from ..io_utils import atomic_path
from ..logs import Progress
from ..options import DescriptorSpec

log = logging.getLogger("locbench")


def fit_global_descriptor(*, dataset: str, model: str, image_cache: str,
                          descriptor: DescriptorSpec, threads: int = 1) -> None:
    """Learn a descriptor's vocabulary, clusters and PCA whitening on the mapping images;
    keep what the fit computed per image for the encoding (``image_cache``)."""
    from ..global_descriptors import fit_descriptor, save_image_cache

    data = Dataset.read(dataset)
    fitted = fit_descriptor(descriptor.kind, descriptor.params,
                            [im.path for im in data.mapping], seed=descriptor.seed,
                            threads=threads)
    with atomic_path(model) as tmp, open(tmp, "wb") as out:
        np.savez(out, **fitted)
    with atomic_path(image_cache) as tmp:
        n_cached = save_image_cache(tmp)
    log.info("%s on %s: fitted %s; %d per-image arrays kept for the encoding", descriptor.name,
             data.name, {k: v.shape for k, v in fitted.items()}, n_cached)


def encode_global_descriptors(*, dataset: str, model: str, image_cache: str, descriptors: str,
                              descriptor: DescriptorSpec, threads: int = 1) -> None:
    """Describe every mapping and query image with one global descriptor."""
    from ..global_descriptors import encode_images, load_image_cache

    data = Dataset.read(dataset)
    with np.load(model) as npz:
        fitted = {k: npz[k] for k in npz.files}
    log.info("%d per-image arrays from the fit", load_image_cache(image_cache))
    images = data.mapping + data.queries
    progress = Progress(log, len(images), f"{descriptor.name} images")
    desc = encode_images(descriptor.kind, descriptor.params, fitted, [im.path for im in images],
                         threads=threads, progress=progress)
    n = len(data.mapping)
    write_global_descriptors(descriptors, [im.name for im in data.mapping], desc[:n],
                             [im.name for im in data.queries], desc[n:],
                             attrs={"descriptor": descriptor.name, "kind": descriptor.kind})
    log.info("%d descriptors of dimension %d", len(desc), desc.shape[1])


def import_precomputed_descriptors(*, dataset: str, descriptors: str,
                                   descriptor: DescriptorSpec) -> None:
    """Read global descriptors another tool wrote (kapture global_features or HDF5)."""
    from ..precomputed import read_precomputed_descriptors

    data = Dataset.read(dataset)
    mapping_names = [im.name for im in data.mapping]
    query_names = [im.name for im in data.queries]
    source = descriptor.params["path"]
    mapping, query = read_precomputed_descriptors(source, mapping_names, query_names,
                                                  descriptor.params.get("type"))
    write_global_descriptors(descriptors, mapping_names, mapping, query_names, query,
                             attrs={"descriptor": descriptor.name, "kind": "precomputed",
                                    "source": source})
    log.info("imported %d + %d descriptors of dimension %d from %s", len(mapping), len(query),
             mapping.shape[1], source)
