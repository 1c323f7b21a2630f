"""Rule pose_relevance: locbench.stages.pose_relevance."""
from locbench.infra import logs
from locbench.stages import pose_relevance

logs.setup(snakemake.log[0], snakemake.threads)
pose_relevance(**snakemake.input, **snakemake.output, **snakemake.params.options)
