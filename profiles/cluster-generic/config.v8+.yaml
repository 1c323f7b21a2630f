# Generic batch-scheduler profile (snakemake-executor-plugin-cluster-generic): PBS Pro /
# OpenPBS, Grid Engine or LSF through the scripts beside this file. From the repository root:
#
#   export LOCBENCH_SCHEDULER=pbs        # or sge, lsf (see submit.sh for the other settings)
#   snakemake --workflow-profile profiles/cluster-generic --configfile config/paper.yaml all
#
# --workflow-profile replaces profiles/default (see profiles/slurm for why not --profile).
# The submit command is a path relative to the directory snakemake runs in (the repository
# root). Run from elsewhere or with --directory: give the profile as an absolute path and
# `--cluster-generic-submit-cmd` with an absolute submit.sh (as tests/test_cluster.py does).
# Any other scheduler: keep the command line below and rewrite the three scripts (submit prints
# the job id as its first line; status prints running, success or failed; cancel takes ids).
# set-threads, set-resources and groups are the same as in profiles/slurm (tests check it).

executor: cluster-generic
cluster-generic-submit-cmd: "profiles/cluster-generic/submit.sh --name {rule} --cpus {threads} --mem {resources.mem_mb} --time {resources.runtime}"
# Plain names of files beside this one: Snakemake prefixes them with this profile's folder as
# given on the command line.
cluster-generic-status-cmd: status.sh
cluster-generic-cancel-cmd: cancel.sh
cluster-generic-cancel-nargs: 50
jobs: 100                   # jobs queued or running at once
retries: 2                  # a failed job is resubmitted twice (attempt 2, 3; see mem_mb below)
latency-wait: 60            # seconds to wait for outputs to appear on a network filesystem
rerun-incomplete: true
scheduler: greedy           # the ILP scheduler is several times slower with thousands of jobs
keep-going: true            # independent jobs go on when one fails
show-failed-logs: true
printshellcmds: false
seconds-between-status-checks: 30   # one status.sh call per job and check: spare the scheduler
max-status-checks-per-second: 5
# The largest thread count a job can get (set-threads values above it are lowered to it) and
# the widest layer of a group job (see groups below).
cores: 8

# Resources of rules that do not set their own (every rule of this workflow does). Runtime is
# in minutes, memory in MB; they reach submit.sh as --time and --mem, threads as --cpus.
default-resources:
  mem_mb: 2000
  runtime: 30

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
# they are bundled, up to 40 at a time, into one scheduler job each, so that the queue sees about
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
