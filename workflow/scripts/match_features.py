"""Rule match_features: locbench.stages.match_features."""
from locbench import logs
from locbench.options import LightGlueOptions, MatchingOptions
from locbench.stages import match_features

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
lightglue = (LightGlueOptions.from_config(p.matching["lightglue"])
             if p.matcher == "lightglue" else None)
match_features(**snakemake.input, **snakemake.output, feature=snakemake.wildcards.feature,
               options=MatchingOptions.from_config(p.matching), lightglue=lightglue,
               lightglue_weights=p.kind, verify_queries_with_poses=p.verify_queries_with_poses,
               part=snakemake.wildcards.part, threads=snakemake.threads)
