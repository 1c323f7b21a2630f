"""Rule match_retrieval_pairs: locbench.stages.match_retrieval_pairs."""
from locbench import logs
from locbench.options import LightGlueOptions, MatchingOptions
from locbench.stages import match_retrieval_pairs

p, w = snakemake.params, snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
match_retrieval_pairs(**snakemake.input, **snakemake.output, feature=w.feature, part=w.part,
                      options=MatchingOptions.from_config(p.matching),
                      lightglue=LightGlueOptions.of_matcher(p.matching, p.matcher),
                      lightglue_weights=p.lightglue_weights,
                      threads=snakemake.threads)
