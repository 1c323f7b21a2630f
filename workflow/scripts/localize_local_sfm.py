"""Rule localize_local_sfm: locbench.stages.localize_local_sfm."""
from locbench import logs
from locbench.options import (LocalModelOptions, PoseEstimationOptions,
                              TriangulationOptions)
from locbench.stages import localize_local_sfm

p, w = snakemake.params, snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
localize_local_sfm(**snakemake.input, **snakemake.output, ks=p.ks,
                   pose=PoseEstimationOptions.from_config(p.task2a, seed=p.seed),
                   model=LocalModelOptions.from_config(p.task2a),
                   triangulation=TriangulationOptions.from_config(p.triangulation),
                   descriptor=w.descriptor, feature=w.feature, part=w.part)
