"""Rule ground_truth_model: locbench.stages.ground_truth_model."""
from locbench import logs
from locbench.options import TriangulationOptions
from locbench.stages import ground_truth_model

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
ground_truth_model(**snakemake.input, **snakemake.output, feature=snakemake.wildcards.feature,
   options=TriangulationOptions.from_config(p.triangulation), seed=p.seed,
   threads=snakemake.threads)
