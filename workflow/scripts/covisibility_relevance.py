"""Rule covisibility_relevance: locbench.stages.covisibility_relevance."""
from locbench.infra import logs
from locbench.stages import covisibility_relevance

logs.setup(snakemake.log[0], snakemake.threads)
covisibility_relevance(**snakemake.input, **snakemake.output, source=snakemake.params.source,
                       feature=snakemake.params.feature)
