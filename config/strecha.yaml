# The small real dataset in ../shared/data/strecha (3 scenes pooled, 35 database and 11 query
# images with metric ground truth): snakemake all --cores 2 --configfile config/strecha.yaml
run: strecha   # its tables and figures: results/runs/strecha/
grid:
  datasets: [strecha]
  k:
    retrieval: [1, 2, 3, 5, 10]
    task1: [1, 2, 3, 5, 10]
    task2a: [5]
    task2b: [5]
