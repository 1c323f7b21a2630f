"""Rule generate_synthetic_scene: locbench.stages.generate_synthetic_scene."""
from locbench.infra import logs
from locbench.stages import generate_synthetic_scene

logs.setup(snakemake.log[0], snakemake.threads)
generate_synthetic_scene(**snakemake.output, **snakemake.params.options)
