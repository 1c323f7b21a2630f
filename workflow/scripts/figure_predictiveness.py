"""Rule figure_predictiveness: locbench.stages.figure_predictiveness."""
from locbench.infra import logs
from locbench.stages import figure_predictiveness

logs.setup(snakemake.log[0], snakemake.threads)
figure_predictiveness(**snakemake.input, **snakemake.output, **snakemake.params)
