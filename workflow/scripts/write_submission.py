"""Rule write_submission: locbench.stages.write_submission."""
from locbench.infra import logs
from locbench.stages import write_submission

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
write_submission(**snakemake.input, **snakemake.output, **p.options, method=p.method,
                 k=int(snakemake.wildcards.k))
