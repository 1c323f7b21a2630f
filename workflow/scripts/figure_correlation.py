"""Rule figure_correlation: locbench.stages.figure_correlation."""
from locbench.infra import logs
from locbench.stages import figure_correlation

logs.setup(snakemake.log[0], snakemake.threads)
figure_correlation(**snakemake.input, **snakemake.output, **snakemake.params)
