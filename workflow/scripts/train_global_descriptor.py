"""Rule train_global_descriptor: locbench.stages.train_global_descriptor."""
from locbench import logs
from locbench.options import DescriptorSpec
from locbench.stages import train_global_descriptor

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
train_global_descriptor(**snakemake.output, datasets=p.datasets, features=p.features,
                        observations=p.observations,
                        descriptor=DescriptorSpec.from_config(snakemake.wildcards.descriptor,
                                                              p.entry, p.seed))
