"""Rule maps_table: locbench.stages.maps_table."""
from locbench.infra import logs
from locbench.stages import maps_table

logs.setup(snakemake.log[0], snakemake.threads)
maps_table(**snakemake.input, **snakemake.output)
