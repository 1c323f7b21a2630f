"""Rule map_pairs: locbench.stages.map_pairs."""
from locbench import logs
from locbench.options import FrustumOptions
from locbench.stages import map_pairs

logs.setup(snakemake.log[0], snakemake.threads)
map_pairs(**snakemake.input, **snakemake.output,
   options=FrustumOptions.from_config(snakemake.params.map_pairs))
