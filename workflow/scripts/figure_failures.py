"""Rule figure_failures: locbench.stages.figure_failures."""
from locbench.infra import logs
from locbench.stages import figure_failures

logs.setup(snakemake.log[0], snakemake.threads)
figure_failures(**snakemake.input, **snakemake.output, **snakemake.params)
