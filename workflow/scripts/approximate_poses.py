"""Rules approximate_poses and approximate_poses_of_bound: locbench.stages.approximate_poses."""
from locbench import logs
from locbench.options import thresholds_from_config
from locbench.stages import approximate_poses

p, w = snakemake.params, snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
approximate_poses(**snakemake.input, **snakemake.output, methods=p.methods, ks=p.ks,
                  alpha=p.task1["alpha"], thresholds=thresholds_from_config(p.evaluation),
                  descriptor=w.descriptor)
