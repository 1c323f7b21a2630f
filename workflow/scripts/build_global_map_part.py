"""Rule build_global_map_part: locbench.stages.build_global_map_part."""
from locbench.infra import logs
from locbench.stages import build_global_map_part

logs.setup(snakemake.log[0], snakemake.threads)
build_global_map_part(**snakemake.input, **snakemake.output, **snakemake.params.options,
                      feature=snakemake.wildcards.feature, part=snakemake.wildcards.part,
                      threads=snakemake.threads)
