"""Rule pose_relevance: locbench.stages.pose_relevance."""
from locbench import logs
from locbench.options import PoseRelevanceOptions
from locbench.stages import pose_relevance

logs.setup(snakemake.log[0], snakemake.threads)
pose_relevance(**snakemake.input, **snakemake.output,
               options=PoseRelevanceOptions.from_config(snakemake.params.relevance))
