"""Rule localize_local_sfm: locbench.stages.localize_local_sfm."""
from locbench.infra import logs
from locbench.stages import localize_local_sfm

w = snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
localize_local_sfm(**snakemake.input, **snakemake.output, **snakemake.params.options,
                   descriptor=w.descriptor, feature=w.feature, part=w.part)
