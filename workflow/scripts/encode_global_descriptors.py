"""Rule encode_global_descriptors: locbench.stages.encode_global_descriptors."""
from locbench.infra import logs
from locbench.stages import encode_global_descriptors

logs.setup(snakemake.log[0], snakemake.threads)
encode_global_descriptors(**snakemake.input, **snakemake.output, **snakemake.params.options,
                          threads=snakemake.threads)
