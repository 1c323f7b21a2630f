"""The performance harness (python -m tools.perf) in --quick mode: its CSV, summary, figure, the
paper grid's projection and --dry-run (no timing assertions)."""
import csv
import math
import os
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from tools.perf.measure import measure  # noqa: E402
from tools.perf.plan import (CSV_COLUMNS, DESCRIPTOR_KINDS, OUTPUT_FILES, PANELS,  # noqa: E402
                             PAPER_DATASETS, QUICK_PLAN, PerfError, Plan)
from tools.perf.projection import PROJECTION_COLUMNS, stage_group  # noqa: E402
from tools.perf.report import panel_titles, plot_performance  # noqa: E402
from tools.perf.timings import load_config  # noqa: E402

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

TIMED_STAGES = ("descriptors", "local_features", "matching", "retrieval", "map_building",
                "task2a", "task2b")
# The real dataset and R2D2's weights: measured where ../shared is checked out, else skipped.
STRECHA = REPO.parent / "shared" / "data" / "strecha"
R2D2_WEIGHTS = REPO.parent / "shared" / "weights" / "r2d2_WASF_N16.pt"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("performance")
    done = subprocess.run([sys.executable, "-m", "tools.perf", "--out", str(out), "--quick"],
                          cwd=REPO, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    with open(out / "performance.csv", newline="") as f:
        reader = csv.DictReader(f)
        columns, rows = reader.fieldnames, list(reader)
    return out, done.stdout, columns, rows


def _rows(rows, stage, metric, variant=None):
    return [r for r in rows if r["stage"] == stage and r["metric"] == metric
            and (variant is None or r["variant"] == variant)]


def _png_text(path):
    """tEXt chunks of a PNG, and its size from IHDR; fails on anything that is not a PNG."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    pos, text, size = 8, {}, None
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        crc = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])[0]
        assert zlib.crc32(kind + body) == crc, f"{path}: bad CRC in chunk {kind}"
        if kind == b"IHDR":
            size = struct.unpack(">II", body[:8])
        elif kind == b"tEXt":
            key, _, value = body.partition(b"\0")
            text[key.decode("latin-1")] = value.decode("latin-1")
        pos += 12 + length
        if kind == b"IEND":
            break
    return size, text


def test_csv_has_the_columns_and_a_row_for_every_stage_and_size(quick_run):
    _, _, columns, rows = quick_run
    assert tuple(columns) == CSV_COLUMNS
    plan = QUICK_PLAN
    for kind in DESCRIPTOR_KINDS:
        sizes = [int(r["size"]) for r in _rows(rows, "descriptors", "images_per_s", kind)]
        assert sizes == list(plan.descriptor_images)
        assert len(_rows(rows, "descriptors", "fit_seconds", kind)) == 1
    sift = _rows(rows, "local_features", "images_per_s", "sift")
    assert [int(r["size"]) for r in sift] == list(plan.feature_images["sift"])
    # Measured when the weights exist, else a skip row says why.
    for name in ("r2d2", "r2d2-float32", "aliked"):
        measured = _rows(rows, "local_features", "images_per_s", name)
        assert measured and (all(r["value"] for r in measured)
                             or measured[0]["note"].startswith("skipped"))
    # Both precisions on the same images: the same sizes.
    assert [r["size"] for r in _rows(rows, "local_features", "images_per_s", "r2d2")] == \
        [r["size"] for r in _rows(rows, "local_features", "images_per_s", "r2d2-float32")]
    pairs = _rows(rows, "matching", "pairs_per_s", "match_pairs")
    assert [int(r["size"]) for r in pairs] == list(plan.match_pairs)
    for variant in ("match_pairs", "numpy-f32 pair", "torch-f32 pair"):
        assert _rows(rows, "matching", "gflops", variant)
    retrieval = _rows(rows, "retrieval", "queries_per_s")
    assert [int(r["size"]) for r in retrieval] == list(plan.retrieval_db_sizes)
    maps = _rows(rows, "map_building", "s_per_100_images", "total")
    assert [int(r["size"]) for r in maps] == list(plan.map_sizes)
    for part in ("pairs", "matching and verification", "triangulation"):
        assert len(_rows(rows, "map_building", "seconds", part)) == len(plan.map_sizes)
    for task in ("task2a", "task2b"):
        per_query = [r for r in _rows(rows, task, "s_per_query") if r["variant"] != "with matching"]
        assert [int(r["size"]) for r in per_query if r["size_name"] == "k"] == list(plan.loc_ks)
        assert [int(r["size"]) for r in per_query if r["size_name"] == "queries"] == \
            list(plan.loc_queries)
        assert len([r for r in _rows(rows, task, "s_per_query", "with matching")]) == \
            len(plan.loc_ks)
    snake = _rows(rows, "snakemake", "seconds")
    assert len(snake) == 1 and (snake[0]["value"] or snake[0]["note"].startswith(("skipped",
                                                                                  "failed")))
    targets = {r["metric"] for r in rows if r["stage"] == "target"}
    assert targets == {"a_matching_over_numpy", "a_matching_over_torch", "b_task2a_over_task2b",
                       "c_snakemake_dry_run", "d_r2d2_bf16_over_f32", "d_r2d2_precision_delta",
                       "e_retrieval_over_numpy", "f_job_fixed_cost"}
    assert len(_rows(rows, "target", "b_task2a_over_task2b", "localization only")) == \
        len(plan.loc_ks)
    assert {r["variant"] for r in rows if r["stage"] == "machine"} >= {"load_1min", "threads"}


def test_values_are_finite_and_consistent(quick_run):
    _, _, _, rows = quick_run
    for r in rows:
        if r["stage"] in TIMED_STAGES and r["value"]:
            value = float(r["value"])
            assert math.isfinite(value) and value >= 0, r
            if r["metric"] in ("seconds", "s_per_query") and not r["variant"].startswith("setup"):
                assert int(r["repeats"]) >= 3, r  # median of at least three timed calls
        assert r["load"] and float(r["load"]) >= 0
    # Throughput rows are the work divided by the median seconds of the same measurement.
    for stage, unit_metric, work in (("matching", "pairs_per_s", None),
                                     ("retrieval", "queries_per_s", QUICK_PLAN.retrieval_queries),
                                     ("descriptors", "images_per_s", None)):
        for r in _rows(rows, stage, unit_metric):
            seconds = [s for s in _rows(rows, stage, "seconds", r["variant"])
                       if s["size"] == r["size"]][0]
            n = work if work is not None else int(r["size"])
            assert float(r["value"]) == pytest.approx(n / float(seconds["value"]), rel=1e-4)
    # The ratio of target (a) is the two FLOP rates it names.
    matching = _rows(rows, "matching", "gflops", "match_pairs")[-1]
    numpy_rate = _rows(rows, "matching", "gflops", "numpy-f32 pair")[0]
    target = _rows(rows, "target", "a_matching_over_numpy")[0]
    assert float(target["value"]) == pytest.approx(
        float(matching["value"]) / float(numpy_rate["value"]), rel=1e-3)
    assert target["note"].startswith(("MET", "NOT MET"))
    # Every localization cell localized something: the pose-oracle ranking on a clean scene.
    for task in ("task2a", "task2b"):
        assert max(float(r["value"]) for r in _rows(rows, task, "localized_fraction")) > 0


def test_summary_and_machine_record(quick_run):
    out, stdout, _, _ = quick_run
    assert "Targets" in stdout and "a_matching_over_numpy" in stdout
    assert "c_snakemake_dry_run" in stdout
    import json
    machine = json.loads((out / "machine.json").read_text())
    assert machine["cpu_model"] and machine["numpy"] and machine["torch"]
    assert machine["harness_threads"] == 1 and machine["torch_threads"] == 1
    assert len(machine["load_average"]) == 3


def test_plot_files_are_real_and_hold_the_expected_panels(quick_run, tmp_path):
    out, _, _, _ = quick_run
    (width, height), text = _png_text(out / "performance.png")
    assert width > 800 and height > 400
    for title in panel_titles():
        assert title in text["Description"]
    pdf = (out / "performance.pdf").read_bytes()
    assert pdf.startswith(b"%PDF-") and pdf.rstrip().endswith(b"%%EOF")
    assert b"Task 2a / 2b vs k" in pdf  # the panel list in the document's Subject
    # The figure itself: one log-log panel per entry of PANELS, each with its curves.
    fig = plot_performance(out / "performance.csv", tmp_path / "b.png", tmp_path / "b.pdf")
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == [p[3] for p in PANELS]
    for ax in panels:
        assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
        assert ax.get_xlabel().startswith(("number of", "k ")) and "median" in ax.get_ylabel()
        curves = [line for line in ax.get_lines() if line.get_label() != "linear"]
        assert curves, ax.get_title()
        assert all(len(line.get_xdata()) >= 1 for line in curves)
    matching = [ax for ax in panels if ax.get_title().startswith("Matching")][0]
    assert len(matching.get_lines()[0].get_xdata()) == len(QUICK_PLAN.match_pairs)


def test_the_harness_reads_the_validated_default_config():
    config = load_config(REPO)
    assert config["matching"]["batch_size"] == 32 and config["task2a"]["min_inliers"] == 30
    assert config["map_pairs"]["top_n_per_image"] == 20


def test_measure_and_plan_errors():
    calls = []
    m = measure(lambda: calls.append(1) or len(calls), repeats=3, warmup=2)
    assert len(calls) == 5 and m.repeats == 3 and m.result == 5
    with pytest.raises(PerfError, match="largest map size"):
        Plan("bad", n_mapping=10, map_sizes=(4, 8)).check()
    with pytest.raises(PerfError, match="n_query"):
        Plan("bad", n_query=4).check()


def _value(row):
    value = float(row["value"])
    assert math.isfinite(value), row
    return value


def _target(rows, metric, variant=None):
    found = _rows(rows, "target", metric, variant)
    assert found, metric
    return found


def test_r2d2_precision_targets(quick_run):
    _, _, _, rows = quick_run
    bf16 = _rows(rows, "local_features", "images_per_s", "r2d2")
    f32 = _rows(rows, "local_features", "images_per_s", "r2d2-float32")
    speed = _target(rows, "d_r2d2_bf16_over_f32")[0]
    if bf16[0]["value"] and f32[0]["value"]:
        ratio = _value(bf16[-1]) / _value(f32[-1])
        assert _value(speed) == pytest.approx(ratio, rel=1e-3) and ratio > 0
        assert speed["note"].startswith(("MET", "NOT MET")) and "images/s" in speed["note"]
    else:
        assert speed["note"].startswith("skipped")
    delta = _target(rows, "d_r2d2_precision_delta")[0]
    precision = {r["variant"]: r for r in _rows(rows, "r2d2_precision", "precision")}
    assert set(precision) == {"r2d2", "r2d2-float32"}
    if not (STRECHA.is_dir() and R2D2_WEIGHTS.is_file()):
        # Outside CI the harness may run without ../shared; in CI it must measure.
        assert not os.environ.get("CI"), f"{STRECHA} or {R2D2_WEIGHTS} is missing"
        assert delta["note"].startswith("skipped")
        assert all(r["note"].startswith("skipped") for r in precision.values())
        return
    a, b = (_value(precision[v]) for v in ("r2d2", "r2d2-float32"))
    assert 0 < a <= 1 and 0 < b <= 1
    assert _value(delta) == pytest.approx(abs(a - b), abs=1e-6)
    assert delta["note"].startswith(("MET", "NOT MET"))
    assert "Sampson error < 2.0 px" in delta["note"]  # the config's max_sampson_error_px
    pairs = int(precision["r2d2"]["size"])
    assert pairs >= 1 and f"{pairs} frustum pairs of {QUICK_PLAN.strecha_images}" in delta["note"]
    for variant in precision:
        matches = _rows(rows, "r2d2_precision", "matches_per_pair", variant)
        assert _value(matches[0]) > 0


def test_retrieval_and_matcher_targets_state_their_shapes(quick_run):
    _, _, _, rows = quick_run
    plan = QUICK_PLAN
    shape = f"{plan.retrieval_queries}x{plan.retrieval_dim}x{plan.retrieval_db_sizes[-1]}"
    ours = [r for r in _rows(rows, "retrieval", "gflops", "rank_database") if r["size"] == shape]
    numpy_rate = [r for r in _rows(rows, "retrieval", "gflops", "numpy-f32 product")
                  if r["size"] == shape]
    assert len(ours) == 1 and len(numpy_rate) == 1
    assert _value(ours[0]) > 0 and _value(numpy_rate[0]) > 0
    target = _target(rows, "e_retrieval_over_numpy")[0]
    assert _value(target) == pytest.approx(_value(ours[0]) / _value(numpy_rate[0]), rel=1e-3)
    assert target["note"].startswith(("MET", "NOT MET"))
    assert (f"({plan.retrieval_queries} x {plan.retrieval_dim}) x ({plan.retrieval_dim} x "
            f"{plan.retrieval_db_sizes[-1]})") in target["note"]
    matcher = _target(rows, "a_matching_over_numpy")[0]
    assert f"on {plan.match_pairs[-1]} pairs of" in matcher["note"]
    assert "D = 128" in matcher["note"] and "(128 x" in matcher["note"]


def test_job_fixed_cost(quick_run):
    _, _, _, rows = quick_run
    ks = load_config(REPO)["grid"]["k"]
    for task in ("task2a", "task2b"):
        imports = _value(_rows(rows, "job_fixed_cost", "import_seconds", task)[0])
        start = _value(_rows(rows, "job_fixed_cost", "python_start_seconds", task)[0])
        read = _value(_rows(rows, "job_fixed_cost", "read_seconds", task)[0])
        fixed = _value(_rows(rows, "job_fixed_cost", "fixed_seconds", task)[0])
        per_k = _value(_rows(rows, "job_fixed_cost", "fixed_seconds_per_k", task)[0])
        assert 0 < start < imports and read > 0
        assert fixed == pytest.approx(imports + read, rel=1e-3)
        assert per_k == pytest.approx(fixed / len(ks[task]), rel=1e-3)
        target = _target(rows, "f_job_fixed_cost", task)[0]
        assert _value(target) == pytest.approx(fixed, rel=1e-3)
        assert target["note"].startswith(("MET", "NOT MET")) and "dominate" in target["note"]
        assert int(_rows(rows, "job_fixed_cost", "import_seconds", task)[0]["repeats"]) == \
            QUICK_PLAN.job_repeats


def test_peak_memory_of_each_stage(quick_run):
    _, _, _, rows = quick_run
    baseline = _value(_rows(rows, "memory", "peak_rss_mb", "baseline")[0])
    assert baseline > 10  # numpy, torch, pycolmap, ... were imported
    peaks = {r["variant"]: _value(r) for r in _rows(rows, "memory", "peak_rss_mb")}
    assert set(peaks) >= {"baseline", "matching", "retrieval", "map_building", "task2a",
                          "task2b", "local_features:sift"}
    increments = {r["variant"]: _value(r) for r in _rows(rows, "memory", "increment_mb")}
    for stage, increment in increments.items():
        assert increment >= 0 and peaks[stage] >= baseline
        assert increment == pytest.approx(peaks[stage] - baseline, abs=0.01)
    assert max(increments.values()) > 0  # the stages hold data beyond their imports


def _projection(out):
    with open(out / "paper_grid_cost.csv", newline="") as f:
        reader = csv.DictReader(f)
        return reader.fieldnames, list(reader)


def test_paper_grid_projection_has_a_row_per_stage_and_dataset(quick_run):
    out, stdout, _, _ = quick_run
    columns, rows = _projection(out)
    assert tuple(columns) == PROJECTION_COLUMNS
    paper = yaml.safe_load((REPO / "config" / "paper.yaml").read_text())["grid"]
    stages = ["descriptors", "local_features", "matching (map pairs)",
              "matching (retrieval pairs)", "retrieval", "global_map", "task1"]
    for task in ("task2a", "task2b"):
        stages += [f"{task} k={k}" for k in paper["k"][task]] + [f"{task} fixed cost"]
    expected = {(stage, dataset) for stage in stages for dataset in paper["datasets"]}
    assert {(r["stage"], r["dataset"]) for r in rows} == expected
    assert len(rows) == len(expected)
    for r in rows:
        hours, peak = float(r["cpu_hours"]), float(r["peak_memory_gb"])
        assert math.isfinite(hours) and hours >= 0, r
        assert math.isfinite(peak) and peak > 0, r
        assert int(r["jobs"]) >= 1 and r["assumption"], r
    # The work that takes time takes time: matching, Task 2 at every k, the features.
    for r in rows:
        if r["stage"].startswith(("matching", "task2a k=", "task2b k=", "local_features")):
            assert float(r["cpu_hours"]) > 0, r
    # A larger k never costs less (the fit's coefficients are >= 0).
    for task in ("task2a", "task2b"):
        ks = sorted(paper["k"][task])
        hours = [float(r["cpu_hours"]) for k in ks for r in rows
                 if r["stage"] == f"{task} k={k}" and r["dataset"] == "robotcar"]
        assert len(hours) == len(ks) and hours == sorted(hours)
    assert "Paper grid" in stdout and "total" in stdout


def test_paper_grid_markdown_table(quick_run):
    out, _, _, _ = quick_run
    text = (out / "paper_grid_cost.md").read_text()
    table = [line for line in text.splitlines() if line.startswith("|")]
    paper = yaml.safe_load((REPO / "config" / "paper.yaml").read_text())["grid"]
    assert table[0] == ("| stage | jobs | " + " | ".join(paper["datasets"])
                        + " | CPU-hours | peak memory (GB) |")
    assert set(table[1]) <= set("|-:")
    _, rows = _projection(out)
    groups = list(dict.fromkeys(stage_group(r["stage"]) for r in rows))
    assert [line.split("|")[1].strip() for line in table[2:-1]] == groups
    assert table[-1].startswith("| **total** |")
    total = float(table[-1].split("|")[-3].strip(" *").replace(",", ""))
    assert total == pytest.approx(sum(float(r["cpu_hours"]) for r in rows), rel=0.01, abs=0.01)


@pytest.mark.parametrize("extra", [[], ["--quick"]])
def test_dry_run_writes_nothing_and_exits_0(tmp_path, extra):
    out = tmp_path / "results" / "performance"
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "tools.perf", "--out", str(out), *extra,
                           "--dry-run"], cwd=REPO, capture_output=True, text=True, timeout=60,
                          check=False)
    seconds = time.perf_counter() - t0
    assert done.returncode == 0, done.stderr[-3000:]
    assert not out.exists() and not (tmp_path / "results").exists()
    assert seconds < 10, f"--dry-run took {seconds:.1f} s"
    plan = QUICK_PLAN if extra else Plan("full")
    assert f"plan {plan.name}: valid" in done.stdout
    for name in OUTPUT_FILES:
        assert name in done.stdout
    for target in ("a_matching_over_numpy", "d_r2d2_precision_delta", "e_retrieval_over_numpy",
                   "f_job_fixed_cost"):
        assert target in done.stdout
    assert str(plan.retrieval_db_sizes) in done.stdout and str(plan.map_sizes) in done.stdout
    assert "nothing measured, nothing written" in done.stdout


def test_dry_run_names_a_bad_plan():
    from tools.perf.dryrun import dry_run

    with pytest.raises(PerfError, match="strecha_images"):
        dry_run("/nonexistent/out", plan=Plan("bad", strecha_images=1))


def test_paper_sizes_agree_with_the_placeholders():
    from helpers.placeholder import PAPER_DATASETS as PLACEHOLDERS

    assert set(PAPER_DATASETS) == set(PLACEHOLDERS)
    for name, spec in PLACEHOLDERS.items():
        assert (PAPER_DATASETS[name].n_mapping, PAPER_DATASETS[name].n_query) == \
            (spec.n_mapping, spec.n_query), name
