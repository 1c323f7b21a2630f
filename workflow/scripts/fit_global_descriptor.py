"""Rule fit_global_descriptor: locbench.stages.fit_global_descriptor."""
from locbench.infra import logs
from locbench.stages import fit_global_descriptor

logs.setup(snakemake.log[0], snakemake.threads)
fit_global_descriptor(**snakemake.input, **snakemake.output, **snakemake.params.options,
                      threads=snakemake.threads)
