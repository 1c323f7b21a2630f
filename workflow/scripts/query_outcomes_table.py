"""Rule query_outcomes_table: locbench.stages.query_outcomes_table."""
from locbench.infra import logs
from locbench.stages import query_outcomes_table

logs.setup(snakemake.log[0], snakemake.threads)
query_outcomes_table(**snakemake.output, cells=snakemake.params.cells)
