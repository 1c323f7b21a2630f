"""Rule adaptive_k: locbench.stages.adaptive_k."""
from locbench.infra import logs
from locbench.stages import adaptive_k

logs.setup(snakemake.log[0], snakemake.threads)
adaptive_k(**snakemake.input, **snakemake.output, **snakemake.params.options)
