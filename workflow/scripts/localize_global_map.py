"""Rule localize_global_map: locbench.stages.localize_global_map."""
from locbench import logs
from locbench.options import PoseEstimationOptions
from locbench.stages import localize_global_map

p, w = snakemake.params, snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
localize_global_map(**snakemake.input, **snakemake.output, ks=p.ks,
                    options=PoseEstimationOptions.from_config(p.task2b, seed=p.seed),
                    descriptor=w.descriptor, feature=w.feature, part=w.part)
