"""Rule ground_truth_pairs: locbench.stages.ground_truth_pairs."""
from locbench.infra import logs
from locbench.stages import ground_truth_pairs

logs.setup(snakemake.log[0], snakemake.threads)
ground_truth_pairs(**snakemake.input, **snakemake.output, **snakemake.params.options)
