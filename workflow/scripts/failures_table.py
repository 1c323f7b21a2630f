"""Rule failures_table: locbench.stages.failures_table."""
from locbench.infra import logs
from locbench.stages import failures_table

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
failures_table(**snakemake.output, outcomes=snakemake.input.outcomes,
               cells=p.cells, datasets=p.datasets, rankings=p.rankings,
               relevance=p.relevance, relevance_kind=p.relevance_kind, oracle=p.oracle,
               **p.options)
