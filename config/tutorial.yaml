# kapture-localization's tutorial sample (samples/virtual_gallery_tutorial: 12 mapping and 4
# query images of the Virtual Gallery, with precomputed AP-GeM-LM18 global features and R2D2
# local features, 500 keypoints per image), as the authors' tutorial runs it: one descriptor,
# one local feature, top 5, Tasks 1, 2a and 2b.
#
#   snakemake all --cores 2 --configfile config/tutorial.yaml
#
# The sample is not in this repository: put it (or a symbolic link to it) at
# datasets/virtual_gallery_tutorial, or give its folder with
#   --config 'datasets={tutorial: {format: kapture, path: /path/to/virtual_gallery_tutorial}}'
# (tools/perf/kapture_side_by_side.py does so, timing this run beside kapture-localization's).
run: tutorial   # its tables and figures: results/runs/tutorial/

datasets:
  tutorial:
    format: kapture
    path: datasets/virtual_gallery_tutorial   # holds mapping/ and query/
    query_ground_truth: true

descriptors:
  apgem-lm18:
    kind: precomputed
    path: "{dataset_path}/global_features/AP-GeM-LM18/global_features"

features:
  r2d2-500:
    kind: precomputed
    kapture_roots: ["{dataset_path}"]
    keypoints_type: r2d2_500

grid:
  datasets: [tutorial]
  training: []
  descriptors: [apgem-lm18]
  features: [r2d2-500]
  task1_methods: [ewb, bdi, csi]
  tasks: [task1, task2a, task2b]
  k:
    retrieval: [1, 5]
    task1: [5]
    task2a: [5]
    task2b: [5]
