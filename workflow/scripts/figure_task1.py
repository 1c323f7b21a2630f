"""Rule figure_task1: locbench.stages.figure_task1."""
from locbench.infra import logs
from locbench.stages import figure_task1

logs.setup(snakemake.log[0], snakemake.threads)
figure_task1(**snakemake.input, **snakemake.output, **snakemake.params)
