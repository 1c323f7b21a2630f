"""Rule retrieve: locbench.stages.retrieve."""
from locbench import logs
from locbench.options import DescriptorSpec, RetrievalOptions
from locbench.stages import retrieve

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
retrieve(**snakemake.input, **snakemake.output,
         descriptor=DescriptorSpec.from_config(snakemake.wildcards.descriptor, p.entry, p.seed),
         options=RetrievalOptions.from_config(p.retrieval))
