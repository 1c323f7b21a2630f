"""Rule gallery: locbench.stages.gallery."""
from locbench.infra import logs
from locbench.stages import gallery

p = snakemake.params
logs.setup(snakemake.log[0], snakemake.threads)
gallery(**snakemake.output, dataset=snakemake.input.dataset, outcomes=snakemake.input.outcomes,
        cells=p.cells, pages=p.pages,
        rankings=p.rankings, relevance=p.relevance, threshold=p.threshold,
        relevance_kind=p.relevance_kind, **p.options)
