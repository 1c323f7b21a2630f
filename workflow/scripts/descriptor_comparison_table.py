"""Rule descriptor_comparison_table: locbench.stages.descriptor_comparison_table."""
from locbench import logs
from locbench.options import BootstrapOptions, thresholds_from_config
from locbench.stages import descriptor_comparison_table

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
descriptor_comparison_table(**snakemake.output, outcomes=snakemake.input.outcomes,
                            cells=p.cells, datasets=p.datasets, rankings=p.rankings,
                            relevance=p.relevance,
                            thresholds=thresholds_from_config(p.evaluation),
                            retrieval_ks=p.retrieval_ks, bounds=p.bounds, order=p.order,
                            oracles=p.oracles,
                            options=BootstrapOptions.from_config(p.correlation, seed=p.seed))
