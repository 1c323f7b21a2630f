"""Rule retrieve: locbench.stages.retrieve."""
from locbench import logs
from locbench.options import DescriptorSpec, RetrievalOptions, thresholds_from_config
from locbench.stages import retrieve

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
retrieve(**snakemake.input, **snakemake.output,
         descriptor=DescriptorSpec.from_config(snakemake.wildcards.descriptor, p.entry, p.seed),
         options=RetrievalOptions.from_config(p.retrieval),
         # Only the rule retrieve_for_task1 passes thresholds: the oracle's ranking for Task 1.
         task1_thresholds=(thresholds_from_config({"thresholds": p.thresholds})
                           if "thresholds" in p.keys() else None))
