"""Rule localize_global_map: locbench.stages.localize_global_map."""
from locbench.infra import logs
from locbench.stages import localize_global_map

w = snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
localize_global_map(**snakemake.input, **snakemake.output, **snakemake.params.options,
                    descriptor=w.descriptor, feature=w.feature, part=w.part)
