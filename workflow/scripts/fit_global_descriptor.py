"""Rule fit_global_descriptor: locbench.stages.fit_global_descriptor."""
from locbench import logs
from locbench.options import DescriptorSpec
from locbench.stages import fit_global_descriptor

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
fit_global_descriptor(**snakemake.input, **snakemake.output, threads=snakemake.threads,
                      descriptor=DescriptorSpec.from_config(snakemake.wildcards.descriptor,
                                                            p.entry, p.seed))
