"""Rule match_retrieval_pairs: locbench.stages.match_retrieval_pairs."""
from locbench import logs
from locbench.options import LightGlueOptions, MatchingOptions
from locbench.stages import match_retrieval_pairs

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
lightglue = (LightGlueOptions.from_config(p.matching["lightglue"])
             if p.matcher == "lightglue" else None)
match_retrieval_pairs(**snakemake.input, **snakemake.output, feature=snakemake.wildcards.feature,
                      options=MatchingOptions.from_config(p.matching), lightglue=lightglue,
                      lightglue_weights=p.kind, part=snakemake.wildcards.part,
                      threads=snakemake.threads)
