"""Rule retrieval_pairs: locbench.stages.retrieval_pairs."""
from locbench import logs
from locbench.stages import retrieval_pairs

logs.setup(snakemake.log[0], snakemake.threads)
retrieval_pairs(**snakemake.input, **snakemake.output, query_k=snakemake.params.query_k,
                local_sfm_k=snakemake.params.local_sfm_k)
