# One difficulty sweep end to end on a small grid (issue 28, point 5): the handheld scene's
# viewpoint gap at three levels (0, 2 and 4 m: 0, 21 and 61 of its 120 database images
# withheld), GeM and NetVLAD and the bounds, SIFT, every task at k = 5 (DenseVLAD left out:
# its vocabulary and PCA alone took over 10 minutes on the shared 2-core machine it was
# measured on, and grid.descriptors' first entry holds every descriptor's Task 2 matches):
#   snakemake fig_difficulty --cores 2 --configfile config/sweep_gap_handheld.yaml
run: sweep-gap-handheld   # its tables and figures: results/runs/sweep-gap-handheld/

datasets:
  handheld-gap:
    format: sweep
    of: synthetic-handheld
    sweep: viewpoint_gap
    levels: [0, 2, 4]

grid:
  datasets: [handheld-gap]
  descriptors: [gem, netvlad, oracle, random]
  features: [sift]
  k:
    retrieval: [1, 5, 10]
    task1: [1, 5]
    task2a: [5]
    task2b: [5]
