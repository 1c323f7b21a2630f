"""Fast unit tests of the scale benchmark's fits and per-job model (tools/perf/scale*.py):
arithmetic on made-up measurements, nothing measured."""
import math

import pytest

from tools.perf.scale import Fit, fit_power
from tools.perf import scale_model
from tools.perf.projection import retrieval_shard_pairs


def test_fit_is_exact_on_a_line_and_reports_residuals():
    fit = Fit.of([1, 2, 4], [3.0, 5.0, 9.0])
    assert fit.a == pytest.approx(1.0) and fit.b == pytest.approx(2.0)
    assert fit(100) == pytest.approx(201.0)
    assert fit.max_residual == pytest.approx(0.0, abs=1e-9)
    bent = Fit.of([1, 2, 4], [3.0, 6.0, 9.0])
    assert bent.max_residual > 0.05
    assert "residuals" in bent.text("s", "pair")


def test_fit_of_one_size_is_flat():
    fit = Fit.of([3, 3], [1.0, 3.0])
    assert fit.b == 0.0 and fit(1e6) == pytest.approx(2.0)


def test_power_fit_recovers_the_exponent():
    c, p = fit_power([1000, 2000, 4000], [2e-6 * n ** 2 for n in (1000, 2000, 4000)])
    assert p == pytest.approx(2.0) and c == pytest.approx(2e-6)


def test_retrieval_pairs_are_capped_by_database_pairs():
    # Baidu: 689 database images allow 237,016 pairs, 2,292 queries at k = 50 ask 2.8M.
    assert retrieval_shard_pairs(689, 2292, 50, 50, 1.0) == pytest.approx(
        2292 * 50 + 689 * 688 / 2)
    assert retrieval_shard_pairs(20862, 10, 50, 50, 0.5) == pytest.approx(
        10 * 50 + 10 * 1225 * 0.5)


def test_oracle_unique_fraction_falls_with_query_density():
    sparse = scale_model.oracle_unique_fraction(20000, 200, 10)
    dense = scale_model.oracle_unique_fraction(2000, 2000, 10)
    assert 0 < dense < sparse <= 1.0


def test_task2a_k50_carries_most_retrieval_pairs():
    total = 50 + 1225
    assert 1225 / total == pytest.approx(0.961, abs=1e-3)


def _result():
    """Measured points of every stage, made up: linear in their sizes."""
    pts = []

    def add(stage, variant, size_name, sizes, seconds, peak, note=""):
        for x in sizes:
            pts.append({"stage": stage, "variant": variant, "size_name": size_name, "size": x,
                        "seconds": seconds(x), "peak_gb": peak(x), "increment_gb": 0.0,
                        "note": note})

    add("extract_local_features", "r2d2-f32", "images", (1, 2, 3), lambda x: 1 + 30 * x,
        lambda x: 2.0, "8000 keypoints/image")
    add("match_features", "pairs", "pairs", (4, 8, 16), lambda x: 1 + 0.1 * x,
        lambda x: 0.3 + 0.004 * x)
    add("match_features", "keypoints", "keypoints", (2000, 4000, 8000),
        lambda n: 1 + 4 * 0.1 * (n / 4000) ** 2, lambda n: 0.3)
    add("query_ransac", "pairs", "query pairs", (50, 100, 200), lambda x: 1 + 0.03 * x,
        lambda x: 0.5)
    add("localize_local_sfm", "k=50", "queries", (1, 2, 4), lambda x: 1 + 5 * x,
        lambda x: 0.4)
    add("localize_local_sfm", "per k", "k", (5, 10, 20), lambda k: 1 + 0.002 * k * (k - 1),
        lambda k: 0.4)
    add("localize_global_map", "every k", "queries", (2, 4, 8), lambda x: 1 + x,
        lambda x: 0.3)
    add("map_index", "read", "map images", (1000, 2000, 4000), lambda x: 1.0,
        lambda x: 0.2 + 4e-4 * x)
    add("build_global_map", "images", "database images", (20, 40, 80), lambda x: 2 * x,
        lambda x: 0.3 + 0.02 * x)
    add("build_global_map", "part", "part images", (125, 250, 500), lambda x: 0.5 * x,
        lambda x: 0.3 + 0.002 * x)
    add("build_global_map", "part, matched share high", "part images", (125,),
        lambda x: 1.5 * x, lambda x: 0.3 + 0.005 * x)
    add("retrieval_pairs", "4th descriptor", "queries", (1000, 2000, 4000),
        lambda x: 1e-3 * x, lambda x: 0.2 + 1e-4 * x)
    from tools.perf.scale import FULL
    from dataclasses import asdict

    return {"points": pts, "baseline_gb": 0.2, "plan": asdict(FULL)}


def test_paper_jobs_cover_every_stage_and_dataset():
    from tools.perf import REPO
    from tools.perf.projection import load_paper_config
    from tools.perf.timings import load_config

    paper = load_paper_config(REPO, load_config(REPO))
    jobs = scale_model.paper_jobs(_result(), paper, unique_fraction=lambda n, q, k: 0.3)
    stages = {j.stage for j in jobs}
    assert {"extract_local_features", "match_features (map)", "match_features (ground truth)",
            "retrieval_pairs", "match_retrieval_pairs", "build_global_map",
            "localize_local_sfm", "localize_global_map"} <= stages
    assert {j.dataset for j in jobs} == {"aachen", "robotcar", "baidu"}
    for j in jobs:
        assert j.peak_gb[0] <= j.peak_gb[1] + 1e-9 and j.cpu_hours[0] <= j.cpu_hours[1] + 1e-9
        assert all(math.isfinite(v) for v in (*j.peak_gb, *j.hours, *j.cpu_hours))
    lo, hi = scale_model.grid_totals(jobs)
    assert 0 < lo < hi
    shares = scale_model.task2a_k_shares(_result(), paper)
    assert shares[-1]["k"] == 50 and shares[-1]["cumulative_share"] == pytest.approx(0.961,
                                                                                     abs=1e-3)
    md = scale_model.jobs_markdown(jobs, shares, _result())
    assert "| match_retrieval_pairs | robotcar |" in md and "Grid total" in md


def test_a_map_in_parts_is_one_job_per_part_sized_by_the_part():
    """paper.yaml's parts: the map's row counts a job per part and feature, its memory is a
    part's (the fit at the part's images, the high bound at the high matched share), and
    Task 2b holds one part's index."""
    from tools.perf import REPO
    from tools.perf.projection import load_paper_config
    from tools.perf.timings import load_config

    paper = load_paper_config(REPO, load_config(REPO))
    parts = paper["datasets"]["robotcar"]["maps"]["parts"]
    jobs = {(j.stage, j.dataset): j for j in scale_model.paper_jobs(
        _result(), paper, unique_fraction=lambda n, q, k: 0.3)}
    robotcar = jobs["build_global_map", "robotcar"]
    assert robotcar.jobs == 3 * parts and f"1 of {parts} parts" in robotcar.size
    a = scale_model.GridAssumptions()
    n_part = math.ceil(20862 / parts) * (1 + a.map_margin_share[1])
    # High: the larger of 100 pairs per image at the fit's slope and the high share's slope
    # (2.5 times the fit's at 125 images) at 50 pairs per image.
    assert robotcar.peak_gb[1] == pytest.approx(0.3 + 0.002 * n_part * max(2.0, 2.5))
    assert jobs["build_global_map", "baidu"].jobs == 3  # one map
    assert jobs["build_global_map", "baidu"].size.startswith("689 images")
