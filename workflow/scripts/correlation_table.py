"""Rule correlation_table: locbench.stages.correlation_table."""
from locbench.infra import logs
from locbench.stages import correlation_table

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
correlation_table(**snakemake.output, outcomes=snakemake.input.outcomes,
                  cells=p.cells, datasets=p.datasets, rankings=p.rankings,
                  relevance=p.relevance, bounds=p.bounds, **p.options)
