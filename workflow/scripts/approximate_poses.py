"""Rules approximate_poses and approximate_poses_of_bound: locbench.stages.approximate_poses."""
from locbench.infra import logs
from locbench.stages import approximate_poses

logs.setup(snakemake.log[0], snakemake.threads)
approximate_poses(**snakemake.input, **snakemake.output, **snakemake.params.options,
                  descriptor=snakemake.wildcards.descriptor)
