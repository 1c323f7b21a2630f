# The embedded default: three synthetic scenes generated on the fly (no download), every task.
# Every key is documented in config/schema.yaml; values left out here take the schema's default.
# Definitions (datasets, descriptors, features) are separate from what `all` builds (grid), so
# that `--configfile my.yaml` can add a dataset and select a grid without editing this file.

seed: 0

datasets:
  synthetic-handheld:
    format: synthetic
    scene: handheld
    seed: 1
    n_mapping: 120   # 40 per square: the pose oracle's top 5 then cover a query's view
  synthetic-driving:
    format: synthetic
    scene: driving
    seed: 2
  synthetic-indoor:
    format: synthetic
    scene: indoor
    seed: 3
  # The training split: what the vocabularies, clusters, PCA-whitening and the trained
  # descriptors learn from, never evaluated. Other seeds and other places than the evaluated
  # scenes: four squares, a shorter street of other bends, a longer mall of other shops.
  train-handheld:
    format: synthetic
    role: training
    scene: handheld
    seed: 101
    layout: {squares: 4}
    n_mapping: 80
    n_query: 20
  train-driving:
    format: synthetic
    role: training
    scene: driving
    seed: 102
    layout: {street_length: 250}
    n_mapping: 80
    n_query: 20
  train-indoor:
    format: synthetic
    role: training
    scene: indoor
    seed: 103
    layout: {corridor_length: 80, storefronts: 4}
    n_mapping: 80
    n_query: 20
  # Four more places (issue 26: more training places help most per CPU second), smaller:
  # other seeds and layouts again. train-handheld-b is the held-out scene (grid.heldout).
  train-handheld-b:
    format: synthetic
    role: training
    scene: handheld
    seed: 104
    layout: {squares: 2}
    n_mapping: 60
    n_query: 15
  train-handheld-c:
    format: synthetic
    role: training
    scene: handheld
    seed: 107
    layout: {squares: 5}
    n_mapping: 60
    n_query: 15
  train-driving-b:
    format: synthetic
    role: training
    scene: driving
    seed: 105
    layout: {street_length: 350}
    n_mapping: 60
    n_query: 15
  train-indoor-b:
    format: synthetic
    role: training
    scene: indoor
    seed: 106
    layout: {corridor_length: 50, storefronts: 5}
    n_mapping: 60
    n_query: 15
  # A small real dataset with metric ground truth (see ../shared/data/strecha/README.md);
  # defined here, built when a grid names it (config/strecha.yaml).
  strecha:
    format: kapture
    path: ../shared/data/strecha

descriptors:
  densevlad: {kind: densevlad}
  densevlad-mono: {kind: densevlad-mono}
  gem: {kind: gem}
  # 256 whitened dimensions, the trained heads' start (see below): their untrained head IS
  # this descriptor, so that what training did is netvlad-pr / netvlad-loc minus netvlad.
  netvlad: {kind: netvlad, pca_dim: 256}
  # Trained by the workflow on the training split (README, "The trained descriptors"): the same
  # head, the place-recognition objective of NetVLAD and one made for localization.
  # Epochs chosen on the held-out training scene (grid.heldout), as the kept epoch is.
  netvlad-pr: {kind: trained, objective: place-recognition, epochs: 6}
  netvlad-loc: {kind: trained, objective: localization}
  oracle: {kind: oracle}
  random: {kind: random}
  # Post-processed rankings (README, "Post-processed rankings"): made from their bases'
  # ranking files, so every task, metric and figure takes them as any descriptor. Reciprocal
  # rank fusion (k = 60) of NetVLAD's and DenseVLAD's top-K lists:
  netvlad-densevlad-rrf: {kind: fusion, of: [netvlad, densevlad], operator: rrf}
  # NetVLAD's top 50 re-ranked by maximal marginal relevance against the poses of the database
  # images already chosen (lambda 0.5; 10 m, 45 degrees: the schema's defaults).
  netvlad-diverse: {kind: diverse, of: [netvlad], lambda: 0.5, candidates: 50}
  # NetVLAD's top 20 (the grid's largest Task 2 k) re-ordered by the two-view RANSAC inliers
  # of the query with each, with SIFT: it reads NetVLAD's Task 2 query matches, so no pair is
  # matched twice (NetVLAD comes before it in the grid).
  netvlad-rerank: {kind: rerank, of: [netvlad], feature: sift, candidates: 20,
                   verification: ransac}

# Keypoint budgets and R2D2's pyramid are set for a 2-core machine: the embedded default runs
# every task in minutes. The paper's settings are in config/paper.yaml.
features:
  sift: {kind: sift, max_keypoints: 1024}
  r2d2:
    kind: r2d2
    weights: ../shared/weights/r2d2_WASF_N16.pt
    max_keypoints: 1024
    min_size: 320   # one scale: the second pyramid level cost 40% of R2D2's time
    max_size: 320
    # The convolutions in bfloat16 (descriptors and scores in float32): 3-4x the images per
    # second of float32 on CPUs with AVX512-BF16 / AMX, the same match precision on Strecha
    # (tools/perf measures both).
    precision: bfloat16
  aliked:
    kind: aliked
    weights: ../shared/weights/aliked-n16.pth

grid:
  datasets: [synthetic-handheld, synthetic-driving, synthetic-indoor]
  # densevlad-mono, gem and netvlad-pr are defined above and run in config/more_descriptors.yaml
  # (and config/strecha.yaml): the default leaves them out to pay for the post-processed three
  # and the seven training scenes within its 15 minutes. netvlad-pr keeps its untrained start
  # (netvlad, vector for vector) when its held-out loss never falls, as on the default's split.
  descriptors: [densevlad, netvlad, netvlad-loc, oracle, random,
                netvlad-densevlad-rrf, netvlad-diverse, netvlad-rerank]
  training: [train-handheld, train-driving, train-indoor, train-handheld-b, train-handheld-c,
             train-driving-b, train-indoor-b]
  # Takes no gradient step of the trained heads: its loss chooses their epoch and decay.
  heldout: [train-handheld-b]
  features: [sift, r2d2]
  task1_methods: [ewb, bdi, csi]
  k:
    retrieval: [1, 2, 3, 5, 10, 20]
    task1: [1, 2, 3, 5, 10, 20]
    # Task 2a at k = 20 (the paper's largest) is left to config/paper.yaml: its 190 database
    # pairs per query were most of the default's matching and local-SfM time. Task 2b keeps
    # k = 20, whose 20 query pairs are cheap and are what the rerank re-orders.
    task2a: [5, 10]
    task2b: [5, 10, 20]
