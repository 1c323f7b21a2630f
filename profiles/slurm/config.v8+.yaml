# SLURM profile (snakemake-executor-plugin-slurm >= 2.8). Use it as the WORKFLOW profile, from
# the repository root:
#
#   snakemake --workflow-profile profiles/slurm --configfile config/paper.yaml all
#
# --workflow-profile replaces profiles/default (which is applied automatically otherwise and
# would override this file's `cores`, `scheduler` and `rerun-incomplete` key by key if this
# profile were given with --profile). `--profile profiles/slurm --workflow-profile none` is
# equivalent. Any option given on the command line replaces the whole key of the same name
# here (e.g. `--set-resources` replaces every entry of `set-resources` below).
#
# Adapting to a site: set the partition and account (default-resources below, or per rule in
# set-resources), and raise `runtime` where the partition's time limit allows less queueing.

executor: slurm
jobs: 100                   # jobs queued or running at once
retries: 2                  # a failed job is resubmitted twice (attempt 2, 3; see mem_mb below)
latency-wait: 60            # seconds to wait for outputs to appear on a network filesystem
rerun-incomplete: true
scheduler: greedy           # the ILP scheduler is several times slower with thousands of jobs
keep-going: true            # independent jobs go on when one fails
show-failed-logs: true
printshellcmds: false
# The largest thread count a job can get (set-threads values above it are lowered to it) and
# the widest layer of a group job (see groups below).
cores: 8

# Resources of rules that do not set their own (every rule of this workflow does: these apply
# to the SLURM-only keys). Runtime is in minutes, memory in MB; cpus-per-task follows `threads`
# (the plugin passes --cpus-per-task=<threads>; set `cpus_per_task` to override).
default-resources:
  mem_mb: 2000
  runtime: 30
  # slurm_partition: "'cpu'"        # your partition (quoted twice: it is a Python string);
  #                                 # without it sbatch uses the cluster's default partition
  # slurm_account: "'my_account'"   # without it the plugin asks sacctmgr for your default
  #                                 # account; `slurm-no-account: true` submits without one

# Threads of the heavy rules that use them. Localization is single-threaded by design (a fixed
# RANSAC seed reproduces only on one thread): its parallelism is the query shards (a dataset's
# `shards.localization`), so its jobs ask for one thread.
set-threads:
  extract_local_features: 8
  fit_global_descriptor: 8
  encode_global_descriptors: 8
  match_features: 8
  match_retrieval_pairs: 8
  build_global_map: 8
  build_global_map_part: 2
  ground_truth_model: 8
  localize_local_sfm: 1
  localize_global_map: 1

# Resources at the paper's scale (RobotCar Seasons: ~33k images, ~12k queries; Aachen: ~7.7k
# images). mem_mb grows with the attempt, so a job killed for memory gets twice as much on its
# first retry. Runtimes are CPU-only figures; a GPU shortens feature extraction and encoding
# (add e.g. `slurm_extra: "'--gres=gpu:1'"` and a GPU partition to those two rules).
set-resources:
  import_dataset:
    mem_mb: "8000 * attempt"
    runtime: 120              # every image is opened and checked
  # Measured by `python -m tools.perf.scale` at the paper's per-job sizes (README, "What the
  # paper grid costs"): peak GB and hours of one job at the threads above, high bound.
  extract_local_features:     # 1.2 GB (streaming), <= 4.4 h (R2D2 float32, 1,930 images)
    mem_mb: "3000 * attempt"
    runtime: 480
  fit_global_descriptor:
    mem_mb: "32000 * attempt"
    runtime: 480
  encode_global_descriptors:
    mem_mb: "16000 * attempt"
    runtime: 1440
  import_precomputed_descriptors:
    mem_mb: "16000 * attempt"
    runtime: 60
  retrieve:
    mem_mb: "16000 * attempt"
    runtime: 60
  pose_relevance:
    mem_mb: "16000 * attempt"
    runtime: 60
  covisibility_relevance:
    mem_mb: "16000 * attempt"
    runtime: 60
  map_pairs:
    mem_mb: "32000 * attempt"
    runtime: 240
  ground_truth_pairs:
    mem_mb: "32000 * attempt"
    runtime: 240
  match_features:             # <= 8.7 GB map parts, 12.4 GB Baidu ground truth; <= 4 h
    mem_mb: "14000 * attempt"
    runtime: 480
  build_global_map:           # one map (a dataset without `maps.parts`): Baidu <= 6.3 GB
    mem_mb: "8000 * attempt"
    runtime: 480
  build_global_map_part:      # one of Aachen's 6 / RobotCar's 18 parts: <= 12.4 GB, <= 0.6 h
    mem_mb: "14000 * attempt"
    runtime: 120
  ground_truth_model:
    mem_mb: "64000 * attempt"
    runtime: 2880
  localize_local_sfm:         # <= 5.2 GB, <= 1.7 h
    mem_mb: "6000 * attempt"
    runtime: 180
  localize_global_map:        # <= 4 GB (one map part's index at a time), <= 0.1 h
    mem_mb: "6000 * attempt"
    runtime: 60
  retrieval_pairs:            # <= 1.5 GB (four rankings' pairs as name tuples), < 1 min
    mem_mb: "3000 * attempt"
    runtime: 30
  match_retrieval_pairs:      # <= 15.1 GB (the part's matches held until written), <= 5.8 h
    mem_mb: "17000 * attempt"
    runtime: 480
  gather_localization:        # a shard's poses files joined: small
    mem_mb: "2000 * attempt"
    runtime: 30
  link_local_feature_shards:  # HDF5 links only
    mem_mb: "1000 * attempt"
    runtime: 10
  correlation_table:
    mem_mb: "16000 * attempt"
    runtime: 120

# Thousands of jobs last seconds each (Task 1: one per dataset x descriptor x k):
# they are bundled, up to 40 at a time, into one SLURM job each, so that the queue sees about
# 40 times fewer of them. Within a bundle Snakemake runs at most `cores` of them side by side
# and requests the memory of that many. Only leaves of the DAG are grouped (their outputs feed
# the tables alone): a bundle starts when the inputs of all its members exist, so grouping a
# job on the way to the heavy rules (retrieval_pairs -> match_features) would hold those back
# until unrelated descriptors are encoded, and grouping a table with its inputs is a cycle.
groups:
  approximate_poses: small
  approximate_poses_of_bound: small
  retrieval_metrics: small
group-components:
  small: 40

# Options of the SLURM executor plugin (`snakemake --help`, "slurm executor plugin settings").
slurm-jobname-prefix: locbench
slurm-keep-successful-logs: false   # SLURM's own logs; every rule also writes logs/...
# slurm-logdir: /scratch/me/slurm_logs
# slurm-partition-config: profiles/slurm/partitions.yaml   # automatic partition choice
# slurm-qos: normal
# slurm-requeue: true
# slurm-efficiency-report: true
