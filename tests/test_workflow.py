"""The whole workflow on a tiny synthetic scene: every stage runs, outputs are complete, and
changes rerun exactly the jobs that depend on them (asserted on dry-run job lists)."""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from conftest import REPO

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

RUN = Path("runs") / "default"  # the run's tables, figures and galleries (config key `run`)
TINY = {
    # The tiny scene stands in for the default run: without `run`, this config's folder would
    # be named after its file (runs/tiny).
    "run": "default",
    "datasets": {"tiny": {"format": "synthetic", "scene": "handheld", "seed": 5,
                          "n_mapping": 16, "n_query": 6, "width": 320, "height": 240},
                 # The training split: another seed and another place (two squares).
                 "tiny-train": {"format": "synthetic", "role": "training", "scene": "handheld",
                                "seed": 6, "layout": {"squares": 2}, "n_mapping": 14,
                                "n_query": 2, "width": 320, "height": 240}},
    "descriptors": {"dvlad": {"kind": "densevlad-mono", "vocabulary_size": 16, "step": 8},
                    "tpr": {"kind": "trained", "objective": "place-recognition", "clusters": 8,
                            "dim": 16, "epochs": 2}},
    "features": {"sift512": {"kind": "sift", "max_keypoints": 512}},
    "grid": {"datasets": ["tiny"], "descriptors": ["dvlad", "tpr", "oracle", "random"],
             "training": ["tiny-train"],
             "features": ["sift512"], "task1_methods": ["ewb", "csi"],
             "k": {"retrieval": [1, 3], "task1": [1, 3], "task2a": [3], "task2b": [3]}},
    "task2a": {"min_inliers": 12, "min_model_points": 12},
    "task2b": {"min_inliers": 12},
    "map_pairs": {"min_radius_m": 1.0},
    "correlation": {"bootstrap": 50},
}


def snakemake(workdir, *args, config=None, timeout=900, cores=2, configname="tiny.yaml"):
    configfile = workdir / configname
    configfile.write_text(yaml.safe_dump(config or TINY))
    run = subprocess.run([sys.executable, "-m", "snakemake", *args, "--snakefile",
                          str(REPO / "Snakefile"), "--directory", str(workdir),
                          "--cores", str(cores), "--configfile", str(configfile)],
                         capture_output=True, text=True, timeout=timeout)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-4000:]
    return run.stdout + run.stderr


def planned_jobs(workdir, *targets, config=None):
    """(rule, wildcards) of every job a dry run would execute."""
    out = snakemake(workdir, *targets, "-n", config=config)
    jobs = []
    for block in re.split(r"\n(?=rule |localrule )", out):
        match = re.match(r"(?:local)?rule (\S+):", block)
        if not match:
            continue
        wildcards = re.search(r"wildcards: (.*)", block)
        jobs.append((match.group(1), wildcards.group(1) if wildcards else ""))
    return jobs


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("tiny")
    snakemake(workdir, "all")
    return workdir


def test_every_output_is_complete(finished):
    results = finished / "results"
    localization = pd.read_csv(results / RUN / "tables" / "localization.csv")
    cells = localization.groupby(["descriptor", "task", "method", "k"]).size()
    # Task 1: dvlad, tpr x (ewb, csi) x 2 k + the bounds with EWB only; Tasks 2a, 2b: 4
    # descriptors.
    assert len(cells) == 8 + 2 * 2 + 4 * 2
    assert localization["accuracy"].between(0, 1).all()
    assert set(localization["subset"]) == {"day", "night", "all"}
    jobs = [*results.glob("tiny/task1/*/poses.csv"), *results.glob("tiny/task2*/*/*/poses.csv")]
    assert len(jobs) == 4 + 2 * 4  # Task 1: one job per descriptor; Task 2: per feature too
    n_cells = 0
    for poses in jobs:
        table = pd.read_csv(poses)
        for (method, k), cell in table.groupby(["method", "k"]):  # one row per query and cell
            assert len(cell) == 6 and cell["name"].is_unique, (poses, method, k)
            n_cells += 1
        failed = table[table["status"] == "failed"]
        assert failed["reason"].notna().all() and (failed["reason"] != "").all()
    assert n_cells == len(cells)
    retrieval = pd.read_csv(results / RUN / "tables" / "retrieval_metrics.csv")
    oracle = retrieval[(retrieval.descriptor == "oracle") & (retrieval.metric == "R@k")
                       & (retrieval.relevance == "pose") & (retrieval.subset == "all")]
    assert (oracle["value"] == 1.0).all()
    correlation = pd.read_csv(results / RUN / "tables" / "correlation.csv")
    assert set(correlation["coefficient"]) == {"pearson", "spearman", "kendall"}
    # The bounds are references, never points: only dvlad's and tpr's (descriptor, k) points
    # remain, pooled over the two k and at each k.
    assert set(correlation["scope"]) == {"all k", "k=1", "k=3"}
    assert correlation.loc[correlation.scope == "all k", "n_points"].max() == 4
    assert correlation.loc[correlation.scope != "all k", "n_points"].max() == 2
    predictiveness = pd.read_csv(results / RUN / "tables" / "predictiveness.csv")
    under_test = predictiveness[predictiveness.points == "descriptors"]
    assert set(under_test["descriptors"].dropna()) == {"dvlad;tpr"}
    assert {"oracle", "random"} <= set(predictiveness["points"])
    failures = pd.read_csv(results / RUN / "tables" / "failures.csv")
    totals = failures.groupby(["task", "descriptor", "k", "subset", "threshold"]).agg(
        share=("share", "sum"), accuracy=("accuracy", "first"))
    assert np.allclose(totals["share"] + totals["accuracy"], 1.0)
    # Paired comparisons of the descriptors under test only (never a bound), every cell's
    # accuracy with its interval.
    pairs = pd.read_csv(results / RUN / "tables" / "comparisons.csv")
    assert set(zip(pairs["first"], pairs["second"])) == {("dvlad", "tpr")}
    assert (pairs["ci_low"] <= pairs["difference"] + 1e-12).all()
    assert (pairs["difference"] <= pairs["ci_high"] + 1e-12).all()
    retrieval_pairs = pd.read_csv(results / RUN / "tables" / "retrieval_comparisons.csv")
    assert set(zip(retrieval_pairs["first"], retrieval_pairs["second"])) == {("dvlad", "tpr")}
    assert set(retrieval_pairs["k"]) == {1, 3} and set(retrieval_pairs["metric"]) == {"P@k",
                                                                                       "R@k"}
    accuracy = pd.read_csv(results / RUN / "tables" / "accuracy_ci.csv")
    assert set(accuracy["descriptor"]) == {"dvlad", "tpr", "oracle", "random"}
    assert set(accuracy.loc[accuracy.is_bound, "descriptor"]) == {"oracle", "random"}
    # The oracle bounds every descriptor: none beats it beyond its paired interval.
    bounds = pd.read_csv(results / RUN / "tables" / "bounds.csv")
    assert set(bounds["descriptor"]) == {"dvlad", "tpr"}
    assert set(bounds["task"]) == {"task1", "task2a", "task2b"}
    assert not bounds["beats_oracle"].any(), bounds[bounds.beats_oracle].to_string()
    pages = sorted(p.name for p in (results / RUN / "gallery" / "tiny" / "k5").glob("*.html"))
    assert "index.html" in pages and len(pages) == 1 + 6 + 4 + 4
    # The trained descriptor: its model, its loss per epoch and its curves.
    training = results / "training" / "tpr"
    loss = pd.read_csv(training / "loss.csv")
    assert list(loss["epoch"]) == [0, 1, 2] and np.isfinite(loss["loss"]).all()
    assert (training / "loss.pdf").read_bytes()[:4] == b"%PDF"
    for figure in ("retrieval", "relevance", "task1_pose_approximation", "task2a_local_sfm",
                   "task2b_global_map", "correlation", "predictiveness", "failures",
                   "oracle_gap"):
        assert (results / RUN / "figures" / f"{figure}.pdf").read_bytes()[:4] == b"%PDF"
    maps = pd.read_csv(results / RUN / "tables" / "maps.csv")
    assert maps.loc[0, "num_points"] > 100
    assert (finished / "logs" / "tiny" / "import_dataset.log").is_file()


def test_findings_are_written_from_the_run_tables(finished):
    """python -m tools.findings: every task's accuracy with its interval, the winner and the
    focus descriptor against the others, taken from the run's own tables."""
    out = finished / "findings.md"
    done = subprocess.run([sys.executable, "-m", "tools.findings", "default", "--runs",
                           str(finished / "results" / "runs"), "--out", str(out),
                           "--focus", "tpr", "--place-recognition", "tpr", "--untrained",
                           "dvlad", "--task1-k", "3", "--task2-k", "3"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    text = out.read_text()
    accuracy = pd.read_csv(finished / "results" / RUN / "tables" / "accuracy_ci.csv")
    row = accuracy[(accuracy.task == "task1") & (accuracy.method == "ewb") & (accuracy.k == 3)
                   & (accuracy.subset == "all") & (accuracy.threshold == "5m,10deg")
                   & (accuracy.descriptor == "dvlad")].iloc[0]
    assert f"{row['accuracy']:.2f} [{row['ci_low']:.2f}, {row['ci_high']:.2f}]" in text
    for heading in ("## Task 1", "## Task 2a", "## Task 2b", "## Retrieval"):
        assert heading in text
    assert "tpr minus dvlad" in text and "(bound)" in text


def test_nothing_to_do_after_a_run(finished):
    assert planned_jobs(finished, "all") == []


def test_deleting_a_figure_rebuilds_only_that_figure(finished):
    (finished / "results" / RUN / "figures" / "task1_pose_approximation.pdf").unlink()
    jobs = planned_jobs(finished, "fig_task1")
    assert [rule for rule, _ in jobs] == ["figure_task1", "fig_task1"]
    snakemake(finished, "fig_task1")
    assert planned_jobs(finished, "all") == []


def test_adding_a_k_reruns_only_its_jobs(finished):
    config = yaml.safe_load(yaml.safe_dump(TINY))
    config["grid"]["k"]["task1"] = [1, 2, 3]
    jobs = planned_jobs(finished, "all", config=config)
    # Besides the new cells, only what summarises every cell: tables, figures, the gallery.
    compute = [(rule, w) for rule, w in jobs if not rule.startswith(("fig", "all", "gallery"))
               and not rule.endswith("_table")]
    # One Task 1 job per descriptor writes every k (a k costs it milliseconds): those jobs.
    assert compute and all(rule.startswith("approximate_poses") for rule, w in compute)
    assert sorted(w for _, w in compute) == sorted(
        f"dataset=tiny, descriptor={d}" for d in ("dvlad", "tpr", "oracle", "random"))


def test_appending_a_descriptor_reruns_no_job_of_the_others(finished):
    config = yaml.safe_load(yaml.safe_dump(TINY))
    config["descriptors"]["dvlad8"] = {"kind": "densevlad-mono", "vocabulary_size": 8, "step": 8}
    config["grid"]["descriptors"].append("dvlad8")
    jobs = planned_jobs(finished, "all", config=config)
    compute = [(rule, w) for rule, w in jobs if not rule.startswith(("fig", "all", "gallery"))
               and not rule.endswith("_table")]
    assert compute
    for rule, wildcards in compute:
        assert "dvlad8" in wildcards, (rule, wildcards)
    rules = {rule for rule, _ in compute}
    assert {"fit_global_descriptor", "encode_global_descriptors", "retrieve",
            "retrieval_pairs", "match_retrieval_pairs", "localize_local_sfm",
            "localize_global_map", "gather_localization"} <= rules


def test_postprocessed_rankings_are_ranked_from_their_bases_and_run_task1_with_ewb(tmp_path):
    """A fusion and a diverse entry (config/postprocessing.yaml) get a retrieve job each and
    nothing to encode; Task 1 runs them by EWB (approximate_poses_of_bound), as the bounds; a
    base the grid does not name is still encoded and ranked, and nothing else of it runs."""
    config = yaml.safe_load(yaml.safe_dump(TINY))
    config["descriptors"]["fused"] = {"kind": "fusion", "of": ["dvlad", "tpr"]}
    config["descriptors"]["spread"] = {"kind": "diverse", "of": ["dvlad"], "candidates": 10}
    config["grid"]["descriptors"] = ["tpr", "oracle", "random", "fused", "spread"]
    jobs = planned_jobs(tmp_path, "all", config=config)

    def of(name):
        return {rule for rule, w in jobs if re.search(rf"descriptor={re.escape(name)}\b", w)}

    for name in ("fused", "spread"):
        assert "retrieve" in of(name) and "approximate_poses_of_bound" in of(name)
        assert not of(name) & {"encode_global_descriptors", "approximate_poses"}
        assert {"localize_local_sfm", "localize_global_map", "retrieval_metrics"} <= of(name)
    # dvlad, outside the grid, is fitted, encoded and ranked for the two, and no more.
    assert of("dvlad") == {"fit_global_descriptor", "encode_global_descriptors", "retrieve"}
    out = snakemake(tmp_path, "all", "-n", config=config)
    fused = next(b for b in re.split(r"\n(?=rule )", out)
                 if "output: results/tiny/retrieval/fused.h5" in b)
    assert "results/tiny/retrieval/dvlad.h5, results/tiny/retrieval/tpr.h5" in fused


def test_a_rerank_reads_its_base_task2_query_matches_and_runs_task1_with_ewb(tmp_path):
    """A rerank entry (config/postprocessing.yaml) gets a retrieve job that reads its base's
    ranking, the feature's local features and the base's query matches of every query shard
    (match_retrieval_pairs of the base: no pair matched again); Task 1 runs it by EWB."""
    config = yaml.safe_load(yaml.safe_dump(TINY))
    config["descriptors"]["rr"] = {"kind": "rerank", "of": ["dvlad"], "feature": "sift512",
                                   "candidates": 3}
    config["grid"]["descriptors"].append("rr")
    jobs = planned_jobs(tmp_path, "all", config=config)
    mine = {rule for rule, w in jobs if re.search(r"descriptor=rr\b", w)}
    assert "retrieve" in mine and "approximate_poses_of_bound" in mine
    assert not mine & {"encode_global_descriptors", "fit_global_descriptor", "approximate_poses"}
    assert {"localize_local_sfm", "localize_global_map", "retrieval_metrics"} <= mine
    out = snakemake(tmp_path, "all", "-n", config=config)
    block = next(b for b in re.split(r"\n(?=rule )", out)
                 if "output: results/tiny/retrieval/rr.h5" in b)
    inputs = re.search(r"input: (.*)", block).group(1).split(", ")
    assert "results/tiny/retrieval/dvlad.h5" in inputs
    assert any(p.startswith("results/tiny/features/sift512") for p in inputs), inputs
    # dvlad is the grid's first descriptor: its chain is itself, one file per query shard.
    matches = [p for p in inputs if "/matches/" in p]
    assert matches and all("sift512/retrieval-dvlad/query-" in p for p in matches), inputs
    # The base's matches are made by the base's own job, which never waits on the rerank.
    base_match = next(b for b in re.split(r"\n(?=rule )", out)
                      if b.startswith("rule match_retrieval_pairs") and matches[0] in b)
    assert "rr" not in re.search(r"wildcards: (.*)", base_match).group(1)


def test_an_adaptive_entry_is_ranked_from_its_base_and_recorded_and_costed(tmp_path):
    """An adaptive entry (config/postprocessing.yaml) gets a retrieve job from its base's
    ranking and nothing to encode, the record of its per-query k (adaptive_k), Task 1 by EWB,
    the Task 2 jobs and metrics; the cost per query table reads every job's poses and the
    figure fig_cost_accuracy is drawn from it."""
    config = yaml.safe_load(yaml.safe_dump(TINY))
    config["descriptors"]["ad"] = {"kind": "adaptive", "of": ["tpr"]}
    config["grid"]["descriptors"] = ["tpr", "oracle", "random", "ad"]
    jobs = planned_jobs(tmp_path, "all", config=config)
    mine = {rule for rule, w in jobs if re.search(r"descriptor=ad\b", w)}
    assert {"retrieve", "adaptive_k", "approximate_poses_of_bound", "localize_local_sfm",
            "localize_global_map", "retrieval_metrics"} <= mine
    assert not mine & {"encode_global_descriptors", "approximate_poses"}
    rules = {rule for rule, _ in jobs}
    assert {"cost_per_query_table", "figure_cost_accuracy"} <= rules
    out = snakemake(tmp_path, "all", "-n", config=config)
    block = next(b for b in re.split(r"\n(?=rule )", out)
                 if "output: results/tiny/retrieval/ad.h5" in b)
    assert "input: results/tiny/dataset.json, results/tiny/retrieval/tpr.h5" in block
    costed = next(b for b in re.split(r"\n(?=rule )", out) if b.startswith("rule cost_per_query"))
    assert "results/tiny/task2a/ad/" in costed and "results/tiny/task1/ad/poses.csv" in costed


def test_a_fine_tuned_descriptor_learns_from_the_mapping_images_only(finished):
    """`fine_tune: true` (config/fine_tune.yaml) continues from the model its twin trained on
    the training split, on the evaluated dataset's mapping images and poses only, and its
    results stay apart under its own name."""
    config = yaml.safe_load(yaml.safe_dump(TINY))
    config["descriptors"]["tpr-ft"] = dict(TINY["descriptors"]["tpr"], fine_tune=True)
    config["grid"]["descriptors"].append("tpr-ft")
    target = "results/tiny/task1/tpr-ft/poses.csv"
    jobs = planned_jobs(finished, target, config=config)
    # Its twin `tpr` (the same entry without fine_tune) already trained the base model, and
    # the backbone maps of the evaluated dataset's images are there (tpr's encoding read them).
    assert {rule for rule, _ in jobs} == {"fine_tune_global_descriptor",
                                          "encode_global_descriptors", "retrieve",
                                          "approximate_poses"}
    snakemake(finished, target, config=config)
    results = finished / "results"
    assert not (results / "training" / "tpr-ft").exists()
    from locbench.global_descriptors.training import load_model

    tuned = load_model(results / "tiny" / "training" / "tpr-ft" / "model.npz")
    fine = tuned.meta["fine_tuned"]
    assert fine["from"]["digest"] == load_model(results / "training" / "tpr" / "model.npz")\
        .digest()
    # What it learned from: the evaluated dataset's 16 mapping images, none of its 6 queries.
    assert [(t["name"], t["n_images"]) for t in fine["training"]] == [("tiny", 16)]
    for folder in (results / "tiny" / "training" / "tpr-ft",
                   results / "tiny" / "global" / "tpr-ft", results / "tiny" / "task1" / "tpr-ft"):
        shutil.rmtree(folder, ignore_errors=True)
    for path in (results / "tiny" / "retrieval").glob("tpr-ft*"):
        path.unlink()


def test_results_do_not_depend_on_shards_cores_or_a_kill(finished, tmp_path):
    """The tiny scene split into 3 image shards, 3 matching parts and 3 query shards, on one
    core (the jobs one after the other, in another order than two cores run them), SIGKILLed
    in the middle of a job and resumed by a plain `snakemake all`: the same bytes as the run
    in one shard of each, on two cores, never interrupted. One run checks the three, since
    each costs a whole workflow run."""
    import os
    import signal
    import time

    config = yaml.safe_load(yaml.safe_dump(TINY))
    config["datasets"]["tiny"]["shards"] = {"features": 3, "matching": 3, "localization": 3}
    configfile = tmp_path / "tiny.yaml"
    configfile.write_text(yaml.safe_dump(config))
    command = [sys.executable, "-m", "snakemake", "all", "--snakefile", str(REPO / "Snakefile"),
               "--directory", str(tmp_path), "--cores", "1", "--configfile", str(configfile)]
    run = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           start_new_session=True)
    # Kill while a job is writing its output after the scene exists (features, matches, ...).
    deadline = time.time() + 300
    while time.time() < deadline and run.poll() is None:
        if (tmp_path / "results" / "tiny" / "dataset.json").exists() and \
                list((tmp_path / "results").rglob(".*.part")):
            break
        time.sleep(0.05)
    assert run.poll() is None, "the run ended before it could be killed"
    os.killpg(run.pid, signal.SIGKILL)
    run.wait()
    assert (tmp_path / ".snakemake" / "locks").is_dir()
    snakemake(tmp_path, "all", config=config, cores=1)
    assert planned_jobs(tmp_path, "all", config=config) == []
    results = tmp_path / "results"
    # The split is real: three shards of each, and every query pair in its query's shard.
    assert len(list(results.glob("tiny/features/sift512/*of3.h5"))) == 3
    assert len(list(results.glob("tiny/matches/sift512/map/*of3.h5"))) == 3
    assert len(list(results.glob("tiny/task2b/dvlad/sift512/shards/*of3.csv"))) == 3
    assert_same_results(finished / "results", results)
    assert not list(results.rglob("*.part")), "a temporary file was left behind"


def assert_same_results(reference: Path, other: Path) -> None:
    """Every table, per-query pose file, submission and per-cell evaluation of two runs are the
    same bytes (cost.csv and cost_per_query.csv hold run times: a measurement, different by
    nature; a query shard's poses exist only for the split that made it)."""
    compared = 0
    for path in sorted(reference.rglob("*")):
        if path.suffix not in (".csv", ".txt") or path.name in ("cost.csv", "cost_per_query.csv") \
                or path.parent.name == "shards":
            continue
        twin = other / path.relative_to(reference)
        assert twin.read_bytes() == path.read_bytes(), path.relative_to(reference)
        compared += 1
    assert compared > 40
    assert {p.relative_to(other) for p in other.rglob("poses.csv")} == \
        {p.relative_to(reference) for p in reference.rglob("poses.csv")}


def test_a_run_with_another_name_never_replaces_this_one(finished):
    """Another config (run `other`) plans its own tables, figures and galleries under
    results/runs/other/ and reuses every per-dataset result; this run's stay as they are."""
    config = yaml.safe_load(yaml.safe_dump(TINY))
    config["run"] = "other"
    config["correlation"]["bootstrap"] = 40
    before = {p: p.read_bytes() for p in (finished / "results" / RUN).rglob("*.csv")}
    jobs = planned_jobs(finished, "all", config=config)
    assert jobs and {rule for rule, _ in jobs} <= {
        "localization_table", "retrieval_metrics_table", "correlation_table", "maps_table",
        "cost_table", "cost_per_query_table", "predictiveness_table", "failures_table",
        "descriptor_comparison_table", "query_outcomes_table",
        "gallery", "all"} | {
        rule for rule, _ in jobs if rule.startswith(("figure_", "fig_"))}
    planned = snakemake(finished, "all", "-n", config=config)
    assert "results/runs/other/tables/correlation.csv" in planned
    assert "results/runs/other/gallery/tiny/k5" in planned
    assert "results/runs/default/" not in planned
    assert {p: p.read_bytes() for p in (finished / "results" / RUN).rglob("*.csv")} == before
    # Built, the other run's localization table has every row of this one with the same
    # values (only the bootstrap changed, which no accuracy depends on), as the README's
    # comparison command shows.
    snakemake(finished, "results/runs/other/tables/localization.csv", config=config)
    runs = finished / "results" / "runs"
    done = subprocess.run([sys.executable, "-m", "tools.compare_runs", "default", "other",
                           "--runs", str(runs)], cwd=REPO, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    n_rows = len(pd.read_csv(runs / "default" / "tables" / "localization.csv"))
    assert f"localization: {n_rows} rows in both runs, 0 only in 'default', 0 only in " \
           "'other'" in done.stdout
    assert "0 shared rows differ" in done.stdout
    shared = pd.read_csv(runs / "compare" / "default-vs-other" / "localization.csv")
    assert len(shared) == n_rows and not shared["differs"].any()
    for folder in ("other", "compare"):
        shutil.rmtree(runs / folder)


@pytest.mark.slow
def test_a_config_without_run_never_replaces_another_run(finished):
    """Issue 25: a config file without `run` gets a folder named after it and leaves the
    default run's tables as they were; a config that names a folder recorded by other config
    files is refused before any job runs."""
    import json

    runs = finished / "results" / "runs"

    def tables(run):
        return {p.relative_to(runs): p.read_bytes()
                for p in sorted((runs / run / "tables").rglob("*")) if p.is_file()}

    before = tables("default")
    assert len(before) >= 10
    record = json.loads((runs / "default" / "run.json").read_text())
    assert record["configfiles"] == [str(REPO / "config" / "config.yaml"), "tiny.yaml"]
    assert record["name"] == "set by the `run` key"

    fewer = yaml.safe_load(yaml.safe_dump(TINY))
    del fewer["run"]
    fewer["grid"]["descriptors"] = ["dvlad", "tpr", "oracle"]  # no random bound
    out = snakemake(finished, "all", config=fewer, configname="fewer.yaml")
    assert "Run folder: results/runs/fewer/ (named after the config files; set `run` in one " \
           "to choose another name)" in out
    assert tables("default") == before
    localization = pd.read_csv(runs / "fewer" / "tables" / "localization.csv")
    assert set(localization["descriptor"]) == {"dvlad", "tpr", "oracle"}
    assert json.loads((runs / "fewer" / "run.json").read_text())["configfiles"] == [
        str(REPO / "config" / "config.yaml"), "fewer.yaml"]
    assert (runs / "fewer" / "figures" / "task2b_global_map.pdf").is_file()

    # Another file that sets `run: default` explicitly: refused, even as a dry run, and
    # nothing changes.
    clash = finished / "clash.yaml"
    clash.write_text(yaml.safe_dump(dict(fewer, run="default")))
    done = subprocess.run([sys.executable, "-m", "snakemake", "all", "-n", "--snakefile",
                           str(REPO / "Snakefile"), "--directory", str(finished), "--cores", "1",
                           "--configfile", str(clash)], capture_output=True, text=True,
                          timeout=300)
    out = done.stdout + done.stderr
    assert done.returncode != 0, out[-3000:]
    assert "The run folder results/runs/default/ belongs to another configuration" in out
    assert f"recorded in results/runs/default/run.json: config files " \
           f"{REPO / 'config' / 'config.yaml'} tiny.yaml\n" in out
    assert f"this run (run `default`, set in clash.yaml): config files " \
           f"{REPO / 'config' / 'config.yaml'} clash.yaml\n" in out
    assert "set `run: clash` in clash.yaml or pass --config run=clash" in out
    assert "Building DAG of jobs" not in out
    assert tables("default") == before
    assert not (runs / "clash").exists()
    shutil.rmtree(runs / "fewer")
    for name in ("fewer.yaml", "clash.yaml"):
        (finished / name).unlink()


def test_bad_dataset_stops_with_the_file_named_and_no_output(tmp_path, strecha_root):
    """A query subset naming an unknown image: the import fails, names the list file and line,
    and writes no dataset.json."""
    (tmp_path / "night.txt").write_text("fountain-P11/0002.jpg\nnowhere/0000.jpg\n")
    config = {"datasets": {"bad": {"format": "kapture", "path": str(strecha_root),
                                   "subsets": {"night": str(tmp_path / "night.txt")}}},
              "grid": {"datasets": ["bad"], "descriptors": ["random"], "features": []}}
    configfile = tmp_path / "bad.yaml"
    configfile.write_text(yaml.safe_dump(config))
    run = subprocess.run([sys.executable, "-m", "snakemake", "results/bad/dataset.json",
                          "--snakefile", str(REPO / "Snakefile"), "--directory", str(tmp_path),
                          "--cores", "1", "--configfile", str(configfile)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode != 0
    log = (tmp_path / "logs" / "bad" / "import_dataset.log").read_text()
    assert "night.txt, line 2" in log and "nowhere/0000.jpg" in log
    assert not (tmp_path / "results" / "bad" / "dataset.json").exists()


def test_report_holds_every_figure_and_table(finished):
    report = finished / "report.html"
    snakemake(finished, "--report", str(report))
    html = report.read_text(errors="replace")
    for name in ("retrieval.pdf", "relevance.pdf", "task1_pose_approximation.pdf",
                 "task2a_local_sfm.pdf", "task2b_global_map.pdf", "correlation.pdf",
                 "localization.csv", "retrieval_metrics.csv", "correlation.csv", "maps.csv",
                 "cost.csv"):
        assert name in html, name
    assert "Task 1, pose approximation" in html  # a caption
