"""Rule import_precomputed_descriptors: locbench.stages.import_precomputed_descriptors."""
from locbench import logs
from locbench.options import DescriptorSpec
from locbench.stages import import_precomputed_descriptors

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
import_precomputed_descriptors(
    **snakemake.input, **snakemake.output,
    descriptor=DescriptorSpec.from_config(snakemake.wildcards.descriptor, p.entry, p.seed))
