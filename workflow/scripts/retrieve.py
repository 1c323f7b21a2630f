"""Rules retrieve and retrieve_for_task1: locbench.stages.retrieve."""
from locbench.infra import logs
from locbench.stages import retrieve

logs.setup(snakemake.log[0], snakemake.threads)
retrieve(**snakemake.input, **snakemake.output, **snakemake.params.options)
