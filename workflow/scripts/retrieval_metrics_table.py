"""Rule retrieval_metrics_table: locbench.stages.retrieval_metrics_table."""
from locbench.infra import logs
from locbench.stages import retrieval_metrics_table

logs.setup(snakemake.log[0], snakemake.threads)
retrieval_metrics_table(**snakemake.input, **snakemake.output)
