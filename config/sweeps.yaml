# The difficulty sweeps (issue 28): each a family of datasets derived from one base dataset, one
# dataset per level (named <base>@<label>, e.g. synthetic-handheld@gap2), with every task,
# metric, table and analysis, and the difficulty curves (fig_difficulty, tables/difficulty.csv):
#   snakemake all --cores 2 --configfile config/sweeps.yaml
# Levels run from the easiest to the hardest (the schema's `levels`); the first level of each
# sweep is its base unchanged (gap 0, every image, day, no degradation) but for the JPEG
# sweep (quality 90) and the illumination sweep (every query rendered at day, the night
# subset's too). Learned parts stay fitted on the default's training split.
run: sweeps   # its tables and figures: results/runs/sweeps/

datasets:
  # Viewpoint gap: database images within d metres of any query withheld (0, 21 and 61 of
  # the handheld scene's 120 at 0, 2, 4 m; see the README for the other scenes).
  handheld-gap: {format: sweep, of: synthetic-handheld, sweep: viewpoint_gap, levels: [0, 2, 4]}
  driving-gap: {format: sweep, of: synthetic-driving, sweep: viewpoint_gap, levels: [0, 2, 4]}
  indoor-gap: {format: sweep, of: synthetic-indoor, sweep: viewpoint_gap, levels: [0, 1, 2]}
  strecha-gap: {format: sweep, of: strecha, sweep: viewpoint_gap, levels: [0, 2, 3]}
  # Density: every n-th database image in capture order (Strecha: 35, 18 and 12 images, at
  # least the grid's largest k).
  handheld-density: {format: sweep, of: synthetic-handheld, sweep: density, levels: [1, 2, 4]}
  driving-density: {format: sweep, of: synthetic-driving, sweep: density, levels: [1, 2, 4]}
  indoor-density: {format: sweep, of: synthetic-indoor, sweep: density, levels: [1, 2, 4]}
  strecha-density: {format: sweep, of: strecha, sweep: density, levels: [1, 2, 3]}
  # Illumination: every query rendered again from darkness 0 (day) to 1 (night); the indoor
  # corridor has one lighting, Strecha's photographs none to change.
  handheld-light: {format: sweep, of: synthetic-handheld, sweep: illumination,
                   levels: [0, 0.25, 0.5, 1]}
  driving-light: {format: sweep, of: synthetic-driving, sweep: illumination,
                  levels: [0, 0.25, 0.5, 1]}
  # Query quality: blur on every scene, and all four degradations on handheld and Strecha.
  handheld-blur: {format: sweep, of: synthetic-handheld, sweep: quality, degradation: blur,
                  levels: [0, 2, 4]}
  handheld-noise: {format: sweep, of: synthetic-handheld, sweep: quality, degradation: noise,
                   levels: [0, 10, 30]}
  handheld-jpeg: {format: sweep, of: synthetic-handheld, sweep: quality, degradation: jpeg,
                  levels: [90, 20, 5]}
  handheld-resolution: {format: sweep, of: synthetic-handheld, sweep: quality,
                        degradation: resolution, levels: [1, 0.5, 0.25]}
  driving-blur: {format: sweep, of: synthetic-driving, sweep: quality, degradation: blur,
                 levels: [0, 2, 4]}
  indoor-blur: {format: sweep, of: synthetic-indoor, sweep: quality, degradation: blur,
                levels: [0, 2, 4]}
  strecha-blur: {format: sweep, of: strecha, sweep: quality, degradation: blur,
                 levels: [0, 3, 6]}
  strecha-noise: {format: sweep, of: strecha, sweep: quality, degradation: noise,
                  levels: [0, 10, 30]}
  strecha-jpeg: {format: sweep, of: strecha, sweep: quality, degradation: jpeg,
                 levels: [90, 20, 5]}
  strecha-resolution: {format: sweep, of: strecha, sweep: quality, degradation: resolution,
                       levels: [1, 0.5, 0.25]}

grid:
  datasets: [handheld-gap, driving-gap, indoor-gap, strecha-gap,
             handheld-density, driving-density, indoor-density, strecha-density,
             handheld-light, driving-light,
             handheld-blur, handheld-noise, handheld-jpeg, handheld-resolution,
             driving-blur, indoor-blur,
             strecha-blur, strecha-noise, strecha-jpeg, strecha-resolution]
  # The default's descriptors without its post-processed rankings: Task 2 at k = 5 matches
  # each query with its top 5 only, fewer than the rerank's 20 candidates.
  descriptors: [densevlad, netvlad, netvlad-loc, oracle, random]
  # Strecha's k (config/strecha.yaml): a density level keeps 12 of its 35 database images.
  k:
    retrieval: [1, 2, 3, 5, 10]
    task1: [1, 2, 3, 5, 10]
    task2a: [5]
    task2b: [5]
