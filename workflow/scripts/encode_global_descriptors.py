"""Rule script: encode mapping and query images with one global descriptor."""
import numpy as np

from locbench import logs
from locbench.dataset import Dataset
from locbench.features_io import write_global_descriptors
from locbench.global_descriptors import encode_images, load_image_cache

log = logs.setup(snakemake.log[0], snakemake.threads)
entry = dict(snakemake.params.entry)
kind = entry.pop("kind")
entry.pop("seed")
dataset = Dataset.read(snakemake.input.dataset)
with np.load(snakemake.input.model) as npz:
    fitted = {k: npz[k] for k in npz.files}
n_cached = load_image_cache(snakemake.input.image_cache)
log.info("%d per-image arrays from the fit", n_cached)
images = dataset.mapping + dataset.queries
progress = logs.Progress(log, len(images), f"{snakemake.wildcards.descriptor} images")
desc = encode_images(kind, entry, fitted, [im.path for im in images], threads=snakemake.threads,
                     progress=progress)
n = len(dataset.mapping)
write_global_descriptors(snakemake.output[0], [im.name for im in dataset.mapping], desc[:n],
                         [im.name for im in dataset.queries], desc[n:],
                         attrs={"descriptor": snakemake.wildcards.descriptor, "kind": kind})
log.info("%d descriptors of dimension %d", len(desc), desc.shape[1])
