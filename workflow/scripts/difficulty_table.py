"""Rule difficulty_table: locbench.stages.difficulty_table."""
from locbench.infra import logs
from locbench.stages import difficulty_table

logs.setup(snakemake.log[0], snakemake.threads)
difficulty_table(**snakemake.input, **snakemake.output, **snakemake.params.options,
                 levels=snakemake.params.levels)
