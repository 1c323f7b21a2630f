"""Rule figure_difficulty: locbench.stages.figure_difficulty."""
from locbench.infra import logs
from locbench.stages import figure_difficulty

logs.setup(snakemake.log[0], snakemake.threads)
figure_difficulty(**snakemake.input, **snakemake.output, **snakemake.params)
