"""Rule ground_truth_pairs: locbench.stages.ground_truth_pairs."""
from locbench import logs
from locbench.options import FrustumOptions
from locbench.stages import ground_truth_pairs

logs.setup(snakemake.log[0], snakemake.threads)
ground_truth_pairs(**snakemake.input, **snakemake.output,
   options=FrustumOptions.from_config(snakemake.params.map_pairs))
