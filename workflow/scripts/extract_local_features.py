"""Rule extract_local_features: locbench.stages.extract_local_features."""
from locbench import logs
from locbench.options import FeatureSpec
from locbench.stages import extract_local_features

logs.setup(snakemake.log[0], snakemake.threads)
extract_local_features(**snakemake.input, **snakemake.output, part=snakemake.wildcards.part,
                       threads=snakemake.threads,
                       feature=FeatureSpec.from_config(snakemake.wildcards.feature,
                                                       snakemake.params.entry))
