"""The performance harness (python -m tools.perf) in --quick mode: its CSV, summary and figure
(no timing assertions)."""
import csv
import math
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from tools.perf.measure import measure  # noqa: E402
from tools.perf.plan import (CSV_COLUMNS, DESCRIPTOR_KINDS, PANELS, QUICK_PLAN, PerfError,  # noqa: E402
                             Plan)
from tools.perf.report import panel_titles, plot_performance  # noqa: E402
from tools.perf.timings import load_config  # noqa: E402
TIMED_STAGES = ("descriptors", "local_features", "matching", "retrieval", "map_building",
                "task2a", "task2b")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("performance")
    done = subprocess.run([sys.executable, "-m", "tools.perf", "--out", str(out), "--quick"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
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
    for name in ("r2d2", "aliked"):  # measured when the weights exist, else a skip row says why
        measured = _rows(rows, "local_features", "images_per_s", name)
        assert measured and (all(r["value"] for r in measured)
                             or measured[0]["note"].startswith("skipped"))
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
                       "c_snakemake_dry_run"}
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
    # Every localization run localized something: the pose-oracle ranking on a clean scene.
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
    assert config["global_map"]["top_n_per_image"] == 20


def test_measure_and_plan_errors():
    calls = []
    m = measure(lambda: calls.append(1) or len(calls), repeats=3, warmup=2)
    assert len(calls) == 5 and m.repeats == 3 and m.result == 5
    with pytest.raises(PerfError, match="largest map size"):
        Plan("bad", n_mapping=10, map_sizes=(4, 8)).check()
    with pytest.raises(PerfError, match="n_query"):
        Plan("bad", n_query=4).check()
