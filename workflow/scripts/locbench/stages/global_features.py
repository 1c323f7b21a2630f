"""Stages of workflow/rules/global_features.smk: fit, encode or import global descriptors."""
from __future__ import annotations

import logging

import numpy as np

from ..formats.dataset import Dataset
from ..formats.features_io import write_global_descriptors
from ..infra.logs import Progress
from ..infra.options import DescriptorSpec

log = logging.getLogger("locbench")


def _use_backbone_maps(paths: list[str]) -> None:
    if paths:
        from ..global_descriptors.training.features import use_backbone_maps

        log.info("backbone maps of %d images from %s", use_backbone_maps(paths),
                 ", ".join(paths))


def fit_global_descriptor(*, datasets: list[str], model: str, descriptor: DescriptorSpec,
                          threads: int = 1, backbone: list[str] = ()) -> None:
    """Learn a descriptor's vocabulary, clusters and PCA whitening on the images of the
    training split (``datasets``), as the methods' authors learned theirs on Pittsburgh or
    Tokyo: nothing is fitted on a dataset that is evaluated. ``backbone``: the split's
    backbone-maps files, for a descriptor that reads them (NetVLAD)."""
    from ..global_descriptors import fit_descriptor
    from ..infra.io_utils import write_npz

    _use_backbone_maps(list(backbone))
    splits = [Dataset.read(path) for path in datasets]
    paths = [im.path for data in splits for im in data.images if im.pose is not None]
    fitted = fit_descriptor(descriptor.kind, descriptor.params, paths, seed=descriptor.seed,
                            threads=threads)
    write_npz(model, fitted)
    log.info("%s on the training split (%s, %d images): fitted %s", descriptor.name,
             ", ".join(d.name for d in splits), len(paths),
             {k: v.shape for k, v in fitted.items()})


def encode_global_descriptors(*, dataset: str, model: str, descriptors: str,
                              descriptor: DescriptorSpec, threads: int = 1,
                              backbone: list[str] = ()) -> None:
    """Describe every mapping and query image with one global descriptor: ``model`` is what
    the fit learned on the training split, or a trained descriptor's model file; ``backbone``:
    the dataset's backbone-maps file, for a descriptor that reads it (NetVLAD, the trained
    heads)."""
    from ..global_descriptors import TRAINED_KINDS, encode_images, fit_descriptor

    _use_backbone_maps(list(backbone))
    data = Dataset.read(dataset)
    params = dict(descriptor.params)
    if descriptor.kind in TRAINED_KINDS:
        params["model"] = model
        fitted = fit_descriptor(descriptor.kind, params, [], seed=descriptor.seed)
    else:
        with np.load(model) as npz:
            fitted = {k: npz[k] for k in npz.files}
    images = data.mapping + data.queries
    progress = Progress(log, len(images), f"{descriptor.name} images")
    desc = encode_images(descriptor.kind, params, fitted, [im.path for im in images],
                         threads=threads, progress=progress)
    n = len(data.mapping)
    write_global_descriptors(descriptors, [im.name for im in data.mapping], desc[:n],
                             [im.name for im in data.queries], desc[n:],
                             attrs={"descriptor": descriptor.name, "kind": descriptor.kind})
    log.info("%d descriptors of dimension %d", len(desc), desc.shape[1])


def import_precomputed_descriptors(*, dataset: str, descriptors: str,
                                   descriptor: DescriptorSpec) -> None:
    """Read global descriptors another tool wrote (kapture global_features, hloc's or this
    workflow's HDF5, VPR-methods-evaluation's arrays: locbench.formats.precomputed)."""
    from ..formats.precomputed import read_precomputed_descriptors

    data = Dataset.read(dataset)
    mapping_names = [im.name for im in data.mapping]
    query_names = [im.name for im in data.queries]
    params = descriptor.params
    source = params["path"]
    mapping, query = read_precomputed_descriptors(
        source, mapping_names, query_names, params.get("type"), layout=params.get("layout", "auto"),
        query_path=params.get("query_path"),
        vpr_database_folder=params.get("vpr_database_folder"),
        vpr_queries_folder=params.get("vpr_queries_folder"))
    write_global_descriptors(descriptors, mapping_names, mapping, query_names, query,
                             attrs={"descriptor": descriptor.name, "kind": "precomputed",
                                    "source": source})
    log.info("imported %d + %d descriptors of dimension %d from %s", len(mapping), len(query),
             mapping.shape[1], source)
