# The default grid with the three descriptors it leaves out for time (config/config.yaml): DenseVLAD
# at one region width, GeM over ImageNet EfficientNet-Lite0, and the place-recognition head:
#   snakemake all --cores 2 --configfile config/more_descriptors.yaml
run: more-descriptors   # its tables and figures: results/runs/more-descriptors/

grid:
  descriptors: [densevlad, densevlad-mono, gem, netvlad, netvlad-pr, netvlad-loc, oracle, random,
                netvlad-densevlad-rrf, netvlad-diverse, netvlad-rerank]
