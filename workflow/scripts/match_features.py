"""Rule match_features: locbench.stages.match_features."""
from locbench.infra import logs
from locbench.stages import match_features

p, w = snakemake.params, snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
match_features(**snakemake.input, **snakemake.output, **p.options, feature=w.feature,
               part=w.part, verify_queries_with_poses=p.verify_queries_with_poses,
               threads=snakemake.threads)
