"""Rule describe_images: locbench.stages.describe_images."""
from locbench.infra import logs
from locbench.stages import describe_images

logs.setup(snakemake.log[0], snakemake.threads)
describe_images(**snakemake.input, **snakemake.output, max_side=int(snakemake.wildcards.side),
                threads=snakemake.threads)
