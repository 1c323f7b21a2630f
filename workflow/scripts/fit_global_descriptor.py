"""Rule script: learn what a global descriptor needs from the mapping images."""
import numpy as np

from locbench import logs
from locbench.dataset import Dataset
from locbench.global_descriptors import fit_descriptor, save_image_cache
from locbench.io_utils import atomic_path

log = logs.setup(snakemake.log[0], snakemake.threads)
entry = dict(snakemake.params.entry)
kind, seed = entry.pop("kind"), entry.pop("seed")
dataset = Dataset.read(snakemake.input.dataset)
fitted = fit_descriptor(kind, entry, [im.path for im in dataset.mapping], seed=seed)
with atomic_path(snakemake.output.model) as tmp, open(tmp, "wb") as out:
    np.savez(out, **fitted)
with atomic_path(snakemake.output.image_cache) as tmp:
    n_cached = save_image_cache(tmp)
log.info("%s on %s: fitted %s; %d per-image arrays kept for the encoding",
         snakemake.wildcards.descriptor, dataset.name, {k: v.shape for k, v in fitted.items()},
         n_cached)
