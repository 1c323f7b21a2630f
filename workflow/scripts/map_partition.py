"""Rule map_partition: locbench.stages.map_partition."""
from locbench.infra import logs
from locbench.stages import map_partition

logs.setup(snakemake.log[0], snakemake.threads)
map_partition(**snakemake.input, **snakemake.output, **snakemake.params.options)
