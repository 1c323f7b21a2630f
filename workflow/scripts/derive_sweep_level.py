"""Rule derive_sweep_level: locbench.stages.derive_sweep_level."""
from locbench.infra import logs
from locbench.stages import derive_sweep_level

logs.setup(snakemake.log[0], snakemake.threads)
derive_sweep_level(**snakemake.input, **snakemake.output, **snakemake.params.options,
                   name=snakemake.wildcards.dataset)
