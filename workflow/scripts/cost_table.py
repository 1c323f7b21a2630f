"""Rule cost_table: locbench.stages.cost_table."""
from locbench.infra import logs
from locbench.stages import cost_table

logs.setup(snakemake.log[0], snakemake.threads)
cost_table(**snakemake.input, **snakemake.output, jobs=snakemake.params.jobs)
