"""Rule match_retrieval_pairs: locbench.stages.match_retrieval_pairs."""
from locbench.infra import logs
from locbench.stages import match_retrieval_pairs

w = snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
match_retrieval_pairs(**snakemake.input, **snakemake.output, **snakemake.params.options,
                      feature=w.feature, part=w.part, threads=snakemake.threads)
