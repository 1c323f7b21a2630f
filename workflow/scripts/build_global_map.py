"""Rule build_global_map: locbench.stages.build_global_map."""
from locbench import logs
from locbench.options import TriangulationOptions
from locbench.stages import build_global_map

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
build_global_map(**snakemake.input, **snakemake.output, feature=snakemake.wildcards.feature,
   options=TriangulationOptions.from_config(p.triangulation), seed=p.seed,
   threads=snakemake.threads)
