"""Rule cost_per_query_table: locbench.stages.cost_per_query_table."""
from locbench.infra import logs
from locbench.stages import cost_per_query_table

logs.setup(snakemake.log[0], snakemake.threads)
cost_per_query_table(**snakemake.input, **snakemake.output, **snakemake.params)
