# The paper's grid (Pion et al., 3DV 2020) on the real datasets, as the authors ran it
# (kapture-localization's image-retrieval benchmark):
#
#   snakemake all --configfile config/paper.yaml                                  # locally
#   snakemake all --workflow-profile profiles/slurm --configfile config/paper.yaml   # SLURM
#
# Merged over config/config.yaml key by key (the synthetic scenes stay defined, the grid below
# replaces theirs). Every path is relative to the directory snakemake runs in (the repository
# root) and lies under two folders that are best symbolic links:
#   datasets/  the kapture downloader's folder (`kapture_download_dataset install ...` was
#              run in it), prepared as the README says: each dataset holds mapping/, query/
#              and the query subset lists;
#   models/    the checkpoints of the learned local features (README: where to get each file).
# A dataset elsewhere: change its `path` (or give `--config` / another --configfile).
#
# Sources: main paper Sec. 4 and supplementary Sec. 1 (datasets, thresholds, frustum pairs,
# features); the k values are those of the authors' benchmark scripts (kapture-localization,
# doc/benchmark.adoc: top 1, 2, 3, 4, 5, 10, 20 and 50), which include the paper's Task 2b
# values (Fig. 6: k = 1, 5, 10, 20, 50); Task 2a starts at 3 as in the authors' tables (a local
# model needs two retrieved images that see the query, k = 1 cannot make one).

run: paper   # its tables, figures and galleries: results/runs/paper/

datasets:
  # 6,697 database images, 824 day + 191 night queries; query poses are not public: poses are
  # computed and written as visuallocalization.net submission files (image basename).
  aachen:
    format: kapture
    path: datasets/Aachen-Day-Night-v1.1
    subsets: {day: query_day.txt, night: query_night.txt}
    query_ground_truth: false
    submission_basename: true
    # Jobs per stage (2,000 images per extraction job, 500 database images per matching
    # part); localization shards of ~57 queries, so that each match_retrieval_pairs job (its
    # part of the local models' new database pairs, held until written) fits 16 GB and 12 h
    # at the scale benchmark's high bound (python -m tools.perf.scale; README).
    shards: {features: 4, matching: 14, localization: 18}
    # The global map in 6 spatial parts (cores of ~1,117 images, ~1,230-1,450 with their 25 m
    # margins), so that each part's job fits 16 GB with a margin at the scale benchmark's high
    # bound: ~8 MB per part image (README, "Map parts"; the one map needed 6-59 GB).
    maps: {parts: 6}
  # Version 1 (used by the paper): 20,862 database images (3 cameras x 6,954 timestamps),
  # 11,934 queries; night = conditions night and night-rain. No public query poses. The
  # submission names an image `<camera>/<timestamp>.jpg` (the last two components of its
  # kapture name `<condition>/<camera>/<timestamp>.jpg`).
  robotcar:
    format: kapture
    path: datasets/RobotCar_Seasons-v1
    subsets: {day: query_day.txt, night: query_night.txt}
    query_ground_truth: false
    submission_components: 2
    # The paper's map of RobotCar: each image's 50 most overlapping pairs (a 10 m radius gives
    # too many pairs on a driving sequence). Overrides the `map_pairs` keys below.
    map_pairs:
      min_radius_m: null
      top_n_per_image: 50
    shards: {features: 17, matching: 42, localization: 210}   # ~57 queries per shard
    # The map in 18 parts along the route (cores of ~1,159 images, ~1,275-1,510 with their
    # margins; the one map needed 46-182 GB); the reference model itself is 49 submodels.
    maps: {parts: 18}
  # 689 database images, 2,292 queries with ground-truth poses (all metrics are computed).
  baidu:
    format: kapture
    path: datasets/baidu-mall
    query_ground_truth: true
    # 3 matching parts: the ground-truth model's pairs (queries included) fit 16 GB.
    shards: {features: 2, matching: 3, localization: 10}

descriptors:
  # The authors' own global features, as the kapture downloader ships them beside each
  # dataset's kaptures (kapture_download_dataset install "<dataset>_global_features_*");
  # {dataset_path} stands for the dataset's `path`. These are the descriptors of the paper.
  apgem:                                  # ResNet-101 AP-GeM trained on Google Landmarks 2018
    kind: precomputed
    path: "{dataset_path}/global_features/AP-GeM-LM18/global_features"
  delg:                                   # DELG (ResNet-50, GLD)
    kind: precomputed
    path: "{dataset_path}/global_features/DELG/global_features"
  densevlad:                              # DenseVLAD, region widths 16, 24, 32, 40
    kind: precomputed
    path: "{dataset_path}/global_features/densevlad_multi/global_features"
  netvlad:                                # VGG-16 NetVLAD trained on Pitts30k
    kind: precomputed
    path: "{dataset_path}/global_features/netvlad_vd16pitts/global_features"
  # This project's own implementations, for comparison with the authors' features (not in the
  # grid; the downloader ships no DenseVLAD-mono, the paper's single-scale variant): add them
  # to grid.descriptors to compute them (DenseVLAD's vocabulary and PCA then learn on
  # grid.training).
  densevlad-computed: {kind: densevlad}
  densevlad-mono-computed: {kind: densevlad-mono}
  netvlad-vgg16-computed:
    kind: netvlad-vgg16
    weights: models/netvlad_vgg16_pitts30k.pth
  apgem-computed:
    kind: apgem
    weights: models/Resnet101-AP-GeM-LM18.pt
    whiten: Landmarks_clean

features:
  # The paper's R2D2 (20k keypoints, full resolution); r2d2_WASF_N8_big.pt is the checkpoint of
  # the authors' scripts, r2d2_WASF_N16.pt the one this project's loader is tested on.
  r2d2:
    kind: r2d2
    weights: models/r2d2_WASF_N16.pt
    max_keypoints: 20000
  # D2-Net, extracted with the kapture D2-Net tools into each kapture's reconstruction/.
  d2net:
    kind: precomputed
    kapture_roots: ["{dataset_path}/mapping", "{dataset_path}/query"]
    keypoints_type: d2net
  # The paper's SIFT came from COLMAP (at most 8,192 per image by default).
  sift:
    kind: sift
    max_keypoints: 8192

grid:
  datasets: [aachen, robotcar, baidu]
  descriptors: [densevlad, netvlad, apgem, delg]
  features: [r2d2, d2net, sift]
  task1_methods: [ewb, bdi, csi]
  tasks: [task1, task2a, task2b]
  k:
    retrieval: [1, 2, 3, 4, 5, 10, 20, 50]
    task1: [1, 2, 3, 4, 5, 10, 20, 50]
    task2a: [3, 4, 5, 10, 20, 50]
    task2b: [1, 2, 3, 4, 5, 10, 20, 50]

retrieval:
  top_k: 50          # the largest k

relevance:
  max_distance_m: 25.0        # pose relevance: 25 m and 45 degrees (supplementary, Sec. 1.4)
  max_angle_deg: 45.0
  angle: rotation             # the full relative rotation, as the authors' pairing code has it
  covisibility_feature: r2d2  # the paper's ground-truth model of database and query images

# Frustum pairs of the global map and the ground-truth model (supplementary, Sec. 1.3): frusta
# cut at 50 m, pairs whose overlap holds a sphere of radius 10 m or more (Aachen, Baidu;
# RobotCar overrides it above).
map_pairs:
  far_m: 50.0
  min_radius_m: 10.0
  top_n_per_image: null

# COLMAP point_triangulator as the authors ran it (kapture-localization --config 2): tracks
# seen in two images only are dropped (its default), observations beyond 12 px filtered
# (config 2's Mapper.filter_max_reproj_error). The local models of Task 2a and the
# ground-truth model use the same.
triangulation:
  ignore_two_view_tracks: true
  max_reprojection_error_px: 12.0

# Registration as the authors' benchmark script runs COLMAP's image_registrator
# (kapture_localization/colmap/colmap_command.py, CONFIGS[2]): abs_pose_max_error 20,
# abs_pose_min_num_inliers 4, abs_pose_min_inlier_ratio 0.05.
task2a:
  ransac_threshold_px: 20.0
  min_inliers: 4
  min_inlier_ratio: 0.05
task2b:
  ransac_threshold_px: 20.0
  min_inliers: 4
  min_inlier_ratio: 0.05

# The query's matches are verified by two-view geometry before registration, as COLMAP's
# matches_importer does in the authors' pipeline.
matching:
  verify_query_pairs: true

evaluation:
  # (metres, degrees): high, medium and low accuracy.
  thresholds: [[0.25, 2.0], [0.5, 5.0], [5.0, 10.0]]

task1:
  alpha: 8.0        # CSI exponent
