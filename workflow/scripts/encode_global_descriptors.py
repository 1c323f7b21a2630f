"""Rule encode_global_descriptors: locbench.stages.encode_global_descriptors."""
from locbench import logs
from locbench.options import DescriptorSpec
from locbench.stages import encode_global_descriptors

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
encode_global_descriptors(**snakemake.input, **snakemake.output, threads=snakemake.threads,
                          descriptor=DescriptorSpec.from_config(snakemake.wildcards.descriptor,
                                                                p.entry, p.seed))
