# Applied automatically to every run from this folder (Snakemake's workflow profile). Keep it
# minimal: it replaces whole top-level keys of any --profile. Clusters: --workflow-profile.
cores: 2
scheduler: greedy
rerun-incomplete: true
printshellcmds: false
# One thread per job on a small machine: the default grid has dozens of independent heavy jobs
# at each stage, and two one-thread jobs keep two cores busy where one two-thread job of these
# sizes keeps 1.2-1.6 busy (R2D2 1.2, matching 1.5: measured by the jobs' benchmark files).
# Rules declare what they can use on a larger machine; --set-threads overrides this.
set-threads:
  extract_local_features: 1
  fit_global_descriptor: 1
  encode_global_descriptors: 1
  match_features: 1
  match_retrieval_pairs: 1
  build_global_map: 1
  build_global_map_part: 1
  ground_truth_model: 1
