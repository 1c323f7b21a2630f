"""Rule figure_retrieval: locbench.stages.figure_retrieval."""
from locbench.infra import logs
from locbench.stages import figure_retrieval

logs.setup(snakemake.log[0], snakemake.threads)
figure_retrieval(**snakemake.input, **snakemake.output, **snakemake.params)
