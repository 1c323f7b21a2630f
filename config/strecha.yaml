# The small real dataset in ../shared/data/strecha (3 scenes pooled, 35 database and 11 query
# images with metric ground truth): snakemake all --cores 2 --configfile config/strecha.yaml
run: strecha   # its tables and figures: results/runs/strecha/
grid:
  datasets: [strecha]
  # The default's descriptors without its post-processed rankings: Task 2 at k = 5 matches
  # each query with its top 5 only, fewer than the rerank's 20 candidates.
  descriptors: [densevlad, densevlad-mono, gem, netvlad, netvlad-pr, netvlad-loc, oracle, random]
  k:
    retrieval: [1, 2, 3, 5, 10]
    task1: [1, 2, 3, 5, 10]
    task2a: [5]
    task2b: [5]
