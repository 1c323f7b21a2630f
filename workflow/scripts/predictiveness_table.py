"""Rule predictiveness_table: locbench.stages.predictiveness_table."""
from locbench.infra import logs
from locbench.stages import predictiveness_table

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
predictiveness_table(**snakemake.output, outcomes=snakemake.input.outcomes,
                     cells=p.cells, datasets=p.datasets, rankings=p.rankings,
                     relevance=p.relevance, bounds=p.bounds, **p.options)
