"""Rule link_local_feature_shards: locbench.stages.link_local_feature_shards."""
from locbench.infra import logs
from locbench.stages import link_local_feature_shards

logs.setup(snakemake.log[0], snakemake.threads)
link_local_feature_shards(parts=list(snakemake.input.parts), **snakemake.output)
