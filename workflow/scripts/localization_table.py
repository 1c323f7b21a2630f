"""Rule localization_table: locbench.stages.localization_table."""
from locbench.infra import logs
from locbench.stages import localization_table

logs.setup(snakemake.log[0], snakemake.threads)
localization_table(**snakemake.input, **snakemake.output)
