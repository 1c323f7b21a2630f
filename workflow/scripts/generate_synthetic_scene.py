"""Rule generate_synthetic_scene: locbench.stages.generate_synthetic_scene."""
from locbench import logs
from locbench.options import SyntheticSceneOptions
from locbench.stages import generate_synthetic_scene

logs.setup(snakemake.log[0], snakemake.threads)
generate_synthetic_scene(**snakemake.output,
                         scene=SyntheticSceneOptions.from_config(snakemake.params.scene))
