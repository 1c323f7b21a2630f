"""Rule gather_localization: locbench.stages.gather_localization."""
from locbench.infra import logs
from locbench.stages import gather_localization

w = snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
gather_localization(dataset=snakemake.input.dataset, shards=list(snakemake.input.shards),
                    **snakemake.output, **snakemake.params.options, task=w.task,
                    descriptor=w.descriptor, feature=w.feature)
