"""Rule describe_training_images: locbench.stages.describe_training_images."""
from locbench import logs
from locbench.stages import describe_training_images

logs.setup(snakemake.log[0], snakemake.threads)
describe_training_images(**snakemake.input, **snakemake.output, roles=snakemake.params.roles,
                         max_side=int(snakemake.wildcards.side), threads=snakemake.threads)
