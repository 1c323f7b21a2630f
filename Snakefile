# Benchmarking image retrieval for visual localization (Pion et al., 3DV 2020), as a workflow.
# The rules live in workflow/rules/, one file per stage; the library in workflow/scripts/locbench;
# what touches Snakemake's own objects (the run lock's hook) in workflow/lib.
import gc
import os
import sys
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

min_version("9.0")

# Snakemake's imports leave some 120,000 objects that live as long as the process. Frozen, they
# are no longer walked by the garbage collector: not by its full passes while the rules are
# read and the DAG is built, and not at the interpreter's teardown, which took 0.38-0.57 s of a
# 2.0 s no-op dry run here (0.05-0.09 s frozen). The rules are frozen too, below `rule all`.
gc.freeze()

# The default is found beside the Snakefile, so that --directory elsewhere (tests, clusters)
# still reads it; relative paths inside it are relative to the working directory.
DEFAULT_CONFIGFILE = os.path.join(workflow.basedir, "config", "config.yaml")
configfile: DEFAULT_CONFIGFILE

# HDF5's file locks fail on cluster file systems without flock (NFS without lockd, Lustre
# mounted noflock), and this workflow needs none: every .h5 is written once under a temporary
# name and renamed, and readers open only finished files. Set before any job imports h5py (job
# processes, local or on a cluster node, inherit it from this one); a user's own setting wins.
os.environ.setdefault("HDF5_USE_FILE_LOCKING", "FALSE")

sys.path.insert(0, str(Path(workflow.basedir) / "workflow" / "scripts"))
# Beside the library, not in it: locbench stays plain Python that job processes and tests import
# without Snakemake, while these modules patch the workflow object.
sys.path.insert(0, str(Path(workflow.basedir) / "workflow" / "lib"))
from locbench.infra import run_record  # noqa: E402
from locbench.wiring.layout import Layout  # noqa: E402

# A config without `run` gets a run folder named after its config files (`my` for
# --configfile my.yaml, `default` with none), not the schema's `default`: it would silently
# replace the default run's tables. Decided before validate() fills the schema's default in;
# job processes read this file again with the same config files and get the same name.
RUN_NAMED = "run" in config
if not RUN_NAMED:
    try:
        config["run"] = run_record.derived_name(workflow.configfiles, DEFAULT_CONFIGFILE)
    except ValueError as error:
        raise WorkflowError(f"Invalid configuration: {error}")

# Every file of the workflow, by the one layout the acceptance tests and the harness use too
# (locbench.wiring.layout). What summarises a run (its tables, figures and galleries) lands in
# a folder of its own, results/runs/<run>/; per-dataset results are shared. Run time and memory
# of each heavy job (Snakemake's benchmark: files) land in costs/, gathered into cost.csv.
LAYOUT = Layout(results="results", logs="logs", costs="costs", run=config["run"])
if not RUN_NAMED and workflow.is_main_process and run_record.extra_configfiles(
        workflow.configfiles, DEFAULT_CONFIGFILE):
    print(f"Run folder: {LAYOUT.run_summary}/ (named after the config files; "
          "set `run` in one to choose another name)", file=sys.stderr)

from locbench.infra.config import (ConfigError, check_renamed_keys, resolve_grid,  # noqa: E402
                             wildcard_pattern)

# A section's old name is refused with its new one, before the schema's validation would only
# call it an unexpected key.
try:
    check_renamed_keys(config)
except ConfigError as error:
    raise WorkflowError(f"Invalid configuration: {error}")

validate(config, os.path.join(workflow.basedir, "config", "schema.yaml"))

from locbench.sweeps.levels import expand_sweeps  # noqa: E402

# A difficulty sweep (a dataset of format sweep) becomes one dataset per level, <base>@<label>,
# and grid.datasets lists its levels where it names the sweep (locbench.sweeps.levels).
try:
    config.update(expand_sweeps(config))
except ConfigError as error:
    raise WorkflowError(f"Invalid configuration: {error}")

from locks import guard_runs  # noqa: E402


def record_the_run(dryrun):
    """When a run starts: refuse it if its run folder records other config files (it would
    replace another configuration's tables); record this run's there unless it is a dry run."""
    try:
        run_record.claim(LAYOUT.results, config, RUN_NAMED, workflow.configfiles, DEFAULT_CONFIGFILE,
                         workflow.config_settings.config, write_record=not dryrun)
    except run_record.RunFolderTaken as taken:
        raise WorkflowError(str(taken)) from None


# One real run at a time per working folder: a second one is refused, naming the live run; a
# killed run's lock and temporary files are removed by the next run, which resumes. Acts when a
# run starts (not here: dry runs, --unlock, --rulegraph, --report and cluster jobs are exempt),
# which is also when the run folder is checked (dry runs too) and recorded (real runs).
guard_runs(workflow, results=LAYOUT.results, on_start=record_the_run)

# Snakemake's scheduler starts a new 1 s re-evaluation timer on every pass of its loop and
# never cancels one: after n finished jobs, n timers wake it every second (4,378 passes, 9 s of
# the main process's CPU on the 41 jobs of kapture-localization's tutorial sample). One
# pending timer, the earliest asked for, wakes it as often as it needs (workflow/lib).
if workflow.is_main_process:
    from scheduler_timers import coalesce_reevaluations  # noqa: E402

    coalesce_reevaluations()

try:
    GRID = resolve_grid(config)
except ConfigError as error:
    raise WorkflowError(f"Invalid configuration: {error}")
for _why in GRID.skipped_features.values():
    # A fresh machine without ../shared/ still runs the default: learned features whose weights
    # are absent are left out of `all`, said once here; a target naming one fails in its rule.
    print(f"WARNING: left out of 'all': {_why}", file=sys.stderr)


include: "workflow/rules/common.smk"
include: "workflow/rules/datasets.smk"
include: "workflow/rules/training.smk"
include: "workflow/rules/global_features.smk"
include: "workflow/rules/retrieval.smk"
include: "workflow/rules/ground_truth.smk"
include: "workflow/rules/local_features.smk"
include: "workflow/rules/matching.smk"
include: "workflow/rules/maps.smk"
include: "workflow/rules/localization.smk"
include: "workflow/rules/tables.smk"
include: "workflow/rules/analysis.smk"
include: "workflow/rules/figures.smk"


rule all:
    """Every run, table and figure of the grid."""
    input:
        [path for task in GRID.tasks for path in localization_targets(task)],
        table_targets(),
        figure_targets(),
    default_target: True


gc.freeze()  # every rule and target list above lives as long as the process, as the imports do
