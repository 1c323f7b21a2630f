"""Rule build_global_map: locbench.stages.build_global_map."""
from locbench.infra import logs
from locbench.stages import build_global_map

logs.setup(snakemake.log[0], snakemake.threads)
build_global_map(**snakemake.input, **snakemake.output, **snakemake.params.options,
                 feature=snakemake.wildcards.feature, threads=snakemake.threads)
