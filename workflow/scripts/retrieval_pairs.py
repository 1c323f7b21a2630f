"""Rule retrieval_pairs: locbench.stages.retrieval_pairs."""
from locbench.infra import logs
from locbench.stages import retrieval_pairs

logs.setup(snakemake.log[0], snakemake.threads)
retrieval_pairs(**snakemake.input, **snakemake.output, **snakemake.params.options)
