"""Rule write_submission: locbench.stages.write_submission."""
from locbench import logs
from locbench.options import SubmissionNaming
from locbench.stages import write_submission

p, w = snakemake.params, snakemake.wildcards
logs.setup(snakemake.log[0], snakemake.threads)
write_submission(**snakemake.input, **snakemake.output, method=p.method, k=int(w.k),
                 naming=SubmissionNaming.from_config(p.naming))
