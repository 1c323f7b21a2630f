"""Rule extract_local_features: locbench.stages.extract_local_features."""
from locbench.infra import logs
from locbench.stages import extract_local_features

logs.setup(snakemake.log[0], snakemake.threads)
extract_local_features(**snakemake.input, **snakemake.output, **snakemake.params.options,
                       part=snakemake.wildcards.part, threads=snakemake.threads)
