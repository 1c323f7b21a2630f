"""Rule match_features: locbench.stages.match_features."""
from locbench import logs
from locbench.options import MatchingOptions
from locbench.stages import match_features

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
match_features(**snakemake.input, **snakemake.output, feature=snakemake.wildcards.feature,
               options=MatchingOptions.from_config(p.matching),
               verify_queries_with_poses=p.verify_queries_with_poses, threads=snakemake.threads)
