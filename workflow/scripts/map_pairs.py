"""Rule map_pairs: locbench.stages.map_pairs."""
from locbench.infra import logs
from locbench.stages import map_pairs

logs.setup(snakemake.log[0], snakemake.threads)
map_pairs(**snakemake.input, **snakemake.output, **snakemake.params.options)
