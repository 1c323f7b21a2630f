"""Rule train_global_descriptor: locbench.stages.train_global_descriptor."""
from locbench.infra import logs
from locbench.stages import train_global_descriptor

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
train_global_descriptor(**snakemake.output, datasets=p.datasets, features=p.features,
                        observations=p.observations, **p.options)
