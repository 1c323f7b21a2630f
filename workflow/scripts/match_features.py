"""Rule match_features: locbench.stages.match_features."""
from locbench import logs
from locbench.options import LightGlueOptions, MatchingOptions
from locbench.stages import match_features

p, w = snakemake.params, snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
match_features(**snakemake.input, **snakemake.output, feature=w.feature, part=w.part,
               options=MatchingOptions.from_config(p.matching),
               lightglue=LightGlueOptions.of_matcher(p.matching, p.matcher),
               lightglue_weights=p.lightglue_weights,
               verify_queries_with_poses=p.verify_queries_with_poses,
               threads=snakemake.threads)
