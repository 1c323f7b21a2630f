"""Rule retrieval_metrics: locbench.stages.retrieval_metrics."""
from locbench.infra import logs
from locbench.stages import retrieval_metrics

logs.setup(snakemake.log[0], snakemake.threads)
retrieval_metrics(**snakemake.input, **snakemake.output, **snakemake.params.options,
                  descriptor=snakemake.wildcards.descriptor)
