"""Rule import_dataset: locbench.stages.import_dataset."""
from locbench.infra import logs
from locbench.stages import import_dataset

logs.setup(snakemake.log[0], snakemake.threads)
import_dataset(**snakemake.input, **snakemake.output, **snakemake.params.options,
               name=snakemake.wildcards.dataset, threads=snakemake.threads)
