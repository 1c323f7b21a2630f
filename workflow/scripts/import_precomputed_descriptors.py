"""Rule import_precomputed_descriptors: locbench.stages.import_precomputed_descriptors."""
from locbench.infra import logs
from locbench.stages import import_precomputed_descriptors

logs.setup(snakemake.log[0], snakemake.threads)
import_precomputed_descriptors(**snakemake.input, **snakemake.output,
                               **snakemake.params.options)
