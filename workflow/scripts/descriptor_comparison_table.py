"""Rule descriptor_comparison_table: locbench.stages.descriptor_comparison_table."""
from locbench.infra import logs
from locbench.stages import descriptor_comparison_table

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
descriptor_comparison_table(**snakemake.output, outcomes=snakemake.input.outcomes,
                            cells=p.cells, datasets=p.datasets, rankings=p.rankings,
                            relevance=p.relevance, bounds=p.bounds, order=p.order,
                            oracles=p.oracles, **p.options)
