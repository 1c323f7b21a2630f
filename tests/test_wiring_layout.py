"""The layout (locbench.wiring.layout) and the list of heavy jobs (locbench.wiring.jobs): one
call gives a rule's pattern and a job's file alike, every file the default plan names comes
from the layout, every benchmark file from the job list, and the cost table counts exactly the
heavy jobs the plan runs."""
from __future__ import annotations

import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

from locbench.wiring.jobs import HEAVY_JOBS, LOCALIZATION_RULES
from locbench.wiring.layout import JOB_FILES, LOSS_FILES, Layout

REPO = Path(__file__).resolve().parents[1]

# Arguments that are not wildcards but a choice among fixed values: every value is tried.
CHOICES = {"name": {"job_file": JOB_FILES}, "extension": {"loss_curve": LOSS_FILES},
           "for_task1": {"ranking": (False, True), "ranking_pairs": (False, True)}}


def path_methods():
    """(name, method of a default Layout) of every public method that returns a path (the
    static ones name lists, not files)."""
    layout = Layout()
    for name, member in inspect.getmembers(layout, inspect.ismethod):
        if not name.startswith("_"):
            yield name, member


def calls(name, method):
    """Each way of calling a method: (wildcard arguments by name, fixed arguments by name).
    An argument that may be left out (``dataset`` of a training on the training split) is
    once a wildcard, once left out."""
    parameters = inspect.signature(method).parameters
    wildcards = [p for p in parameters if p not in CHOICES or name not in CHOICES[p]]
    optional = [p for p in wildcards if parameters[p].default is None]
    ways = [wildcards] + [[w for w in wildcards if w != p] for p in optional]
    fixed = [p for p in parameters if p not in wildcards]
    if not fixed:
        return [(way, {}) for way in ways]
    (choice,) = fixed
    return [(way, {choice: value}) for way in ways for value in CHOICES[choice][name]]


def layout_patterns(layout: Layout) -> list[tuple[str, re.Pattern]]:
    """(method, regular expression) of every path the layout can give, each wildcard matching
    one path component (or more, where a wildcard spans folders as a log's name does)."""
    patterns = []
    for name, _ in path_methods():
        method = getattr(layout, name)
        for wildcards, fixed in calls(name, method):
            pattern = method(**{w: "{" + w + "}" for w in wildcards}, **fixed)
            for one in pattern.values() if isinstance(pattern, dict) else [pattern]:
                regex = re.escape(one)
                for w in wildcards:
                    regex = regex.replace(re.escape("{" + w + "}"),
                                          "(.+)" if w == "name" else "([^/]+)")
                patterns.append((name, re.compile(regex + "$")))
    return patterns


@pytest.mark.parametrize("root", ["results", "/tmp/session/acceptance"])
def test_a_pattern_filled_in_is_the_path_of_its_values(root):
    layout = Layout(results=root, logs=f"{root}-logs", costs=f"{root}-costs", run="paper")
    checked = 0
    for name, _ in path_methods():
        method = getattr(layout, name)
        for wildcards, fixed in calls(name, method):
            values = {w: f"value-{i}-of-{w}" for i, w in enumerate(wildcards)}
            pattern, path = (method(**{w: "{" + w + "}" for w in wildcards}, **fixed),
                             method(**values, **fixed))
            if isinstance(pattern, dict):  # job_files: one pattern per file
                assert {k: p.format(**values) for k, p in pattern.items()} == path, name
            else:
                assert pattern.format(**values) == path, (name, fixed)
            checked += 1
    assert checked >= 40  # every method, not a handful


def test_paths_sit_under_their_roots_and_the_run_folder():
    layout = Layout(results="/r", logs="/l", costs="/c", run="paper")
    assert layout.dataset_json("aachen") == "/r/aachen/dataset.json"
    assert layout.map_model("aachen", "r2d2") == "/r/aachen/maps/r2d2/model"
    assert layout.table("cost") == "/r/runs/paper/tables/cost.csv"
    assert layout.figure("retrieval", "png") == "/r/runs/paper/figures/retrieval.png"
    assert layout.gallery("aachen", 5) == "/r/runs/paper/gallery/aachen/k5"
    assert layout.log("tables", "cost") == "/l/tables/cost.log"
    assert layout.benchmark("aachen", "task2a/gem_sift_1of2") == \
        "/c/aachen/task2a/gem_sift_1of2.tsv"


def test_task1_jobs_have_one_folder_per_descriptor_task2_jobs_one_per_feature():
    layout = Layout()
    assert layout.job_folder("d", "task1", "gem", "ewb") == "results/d/task1/gem"
    assert layout.job_folder("d", "task2b", "gem", "sift") == "results/d/task2b/gem/sift"
    assert layout.job_files("d", "task2a", "gem", "sift")["errors"] == \
        "results/d/task2a/gem/sift/errors.csv"
    # A run's submission lies below its job, one folder per method or feature and k.
    assert layout.submission("d", "task1", "gem", "csi", 3) == \
        "results/d/task1/gem/csi/k3/submission.txt"


def test_names_that_are_no_layout_file_are_refused():
    layout = Layout()
    with pytest.raises(ValueError, match="poses, errors, accuracy"):
        layout.job_file("d", "task1", "gem", "ewb", "pose")
    with pytest.raises(ValueError, match="csv, pdf, png"):
        layout.loss_curve("netvlad-pr", "svg")


def test_a_retrieval_database_list_names_its_descriptor_back():
    listed = Layout.retrieval_database_list("netvlad-4096")
    assert Layout.descriptor_of_database_list(listed) == "netvlad-4096"
    assert Layout.descriptor_of_database_list("map") is None
    assert Layout.descriptor_of_database_list("groundtruth") is None
    # Its index sits beside the parts' folder, which holds the retrieval's matches.
    layout = Layout()
    part = layout.retrieval_matches("d", "sift", "netvlad-4096", "database", "1of2")
    assert Path(layout.match_index("d", "sift", listed)).with_suffix("") == \
        Path(part).parent / "database"


def test_a_heavy_job_keeps_the_wildcards_it_is_not_given():
    layout = Layout()
    job = HEAVY_JOBS["match_retrieval_pairs"]
    assert job.benchmark(layout) == \
        "costs/{dataset}/match_retrieval_pairs_{feature}_{descriptor}_{part}.tsv"
    assert job.log(layout, dataset="d", feature="sift") == \
        "logs/d/match_retrieval_pairs_sift_{descriptor}_{part}.log"
    assert job.cost_record(layout, dataset="d", feature="sift", descriptor="gem", part="1of1") == \
        {"file": "costs/d/match_retrieval_pairs_sift_gem_1of1.tsv", "dataset": "d",
         "stage": "match_features", "job": "match_retrieval_pairs_sift_gem_1of1"}
    # Jobs of no one dataset are scoped by what they serve, whatever dataset they are given.
    assert HEAVY_JOBS["fit_global_descriptor"].cost_record(layout, descriptor="gem")["dataset"] \
        == "training"
    assert set(LOCALIZATION_RULES.values()) <= set(HEAVY_JOBS)


def dry_run_jobs(workdir: Path) -> list[dict]:
    """Every job of the default config's `snakemake -n --forceall all`: its rule and the
    fields the dry run prints (input, output, log, benchmark, wildcards)."""
    run = subprocess.run([sys.executable, "-m", "snakemake", "all", "-n", "--forceall",
                          "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir)],
                         cwd=workdir, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, (run.stdout + run.stderr)[-3000:]
    jobs = []
    for line in run.stdout.splitlines():
        started = re.match(r"^(?:local)?rule (\w+):$", line)
        if started:
            jobs.append({"rule": started.group(1)})
        elif jobs and re.match(r"^    (input|output|log|benchmark|wildcards): ", line):
            key, value = line.strip().split(": ", 1)
            jobs[-1][key] = value.split(", ")
    return jobs


@pytest.mark.slow
def test_every_file_of_the_default_plan_is_a_layout_path(tmp_path):
    jobs = dry_run_jobs(tmp_path)
    assert len(jobs) > 100
    layout = Layout(run="default")
    patterns = layout_patterns(layout)
    planned_benchmarks = {}
    for job in jobs:
        wildcards = dict(w.split("=", 1) for w in job.get("wildcards", []))
        for path in job.get("output", []) + job.get("log", []):
            assert any(regex.match(path) for _, regex in patterns), (job["rule"], path)
        for path in job.get("input", []):
            # What a job reads in results/ is a layout path too (the benchmark files the cost
            # table reads are checked below).
            if path.startswith("results/"):
                assert any(regex.match(path) for _, regex in patterns), (job["rule"], path)
        if "benchmark" in job:
            # Each heavy job's benchmark file is its job list entry filled with its wildcards.
            assert job["rule"] in HEAVY_JOBS, job["rule"]
            (benchmark,) = job["benchmark"]
            assert benchmark == HEAVY_JOBS[job["rule"]].benchmark(layout, **wildcards)
            (log,) = job["log"]
            assert log == HEAVY_JOBS[job["rule"]].log(layout, **wildcards)
            planned_benchmarks[benchmark] = job["rule"]
        else:
            assert job["rule"] not in HEAVY_JOBS, f"{job['rule']} is listed heavy but unmeasured"
    (cost_table,) = [job for job in jobs if job["rule"] == "cost_table"]
    # The cost table counts every heavy job the plan runs but the tables' own (which run
    # beside it), and nothing the plan does not run.
    assert set(cost_table["input"]) == {path for path, rule in planned_benchmarks.items()
                                        if HEAVY_JOBS[rule].scope != "tables"}
