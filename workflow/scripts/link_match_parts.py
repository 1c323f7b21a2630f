"""Rule link_match_parts: locbench.stages.link_match_parts."""
from locbench.infra import logs
from locbench.stages import link_match_parts

logs.setup(snakemake.log[0], snakemake.threads)
link_match_parts(parts=list(snakemake.input.parts), **snakemake.output)
