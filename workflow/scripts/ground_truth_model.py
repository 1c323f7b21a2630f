"""Rule ground_truth_model: locbench.stages.ground_truth_model."""
from locbench.infra import logs
from locbench.stages import ground_truth_model

logs.setup(snakemake.log[0], snakemake.threads)
ground_truth_model(**snakemake.input, **snakemake.output, **snakemake.params.options,
                   feature=snakemake.wildcards.feature, threads=snakemake.threads)
