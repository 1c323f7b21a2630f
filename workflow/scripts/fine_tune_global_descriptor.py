"""Rule fine_tune_global_descriptor: locbench.stages.fine_tune_global_descriptor."""
from locbench.infra import logs
from locbench.stages import fine_tune_global_descriptor

p, i = snakemake.params, snakemake.input
logs.setup(snakemake.log[0], snakemake.threads)
fine_tune_global_descriptor(**snakemake.output, base=i.base, dataset=i.dataset,
                            features=i.features, observations=p.observations, **p.options)
