"""Rule figure_relevance: locbench.stages.figure_relevance."""
from locbench.infra import logs
from locbench.stages import figure_relevance

logs.setup(snakemake.log[0], snakemake.threads)
figure_relevance(**snakemake.input, **snakemake.output, **snakemake.params)
