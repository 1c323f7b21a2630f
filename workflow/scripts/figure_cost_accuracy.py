"""Rule figure_cost_accuracy: locbench.stages.figure_cost_accuracy."""
from locbench.infra import logs
from locbench.stages import figure_cost_accuracy

logs.setup(snakemake.log[0], snakemake.threads)
figure_cost_accuracy(**snakemake.input, **snakemake.output, **snakemake.params)
