"""Retrieval-vs-localization correlation with a bootstrap over queries."""
import warnings

import numpy as np
import pytest
from scipy import stats

from locbench.analysis.correlation import (_coefficients_rows, coefficient, correlation_points,
                                           correlation_table)

KEYS = {"task": "task1", "method": "csi", "threshold": "5m,10deg", "relevance": "covisibility",
        "metric": "R@k"}


def monotone_points(n_queries=60, ks=(1, 5, 10), descriptors=("a", "b")):
    """Point p has its first m_p queries hit and localized: x = y = m_p / Q on every resample."""
    points, m = [], 5
    for d in descriptors:
        for k in ks:
            hit = np.arange(n_queries) < m
            points.append({**KEYS, "descriptor": d, "k": k, "retrieval": hit.astype(float),
                           "localized": hit.copy()})
            m += 7
    return points


def noisy_points(seed=0, n_queries=80):
    rng = np.random.default_rng(seed)
    points = []
    for j, (d, k) in enumerate([(d, k) for d in "abcd" for k in (1, 5, 10)]):
        p = 0.2 + 0.05 * j
        hit = rng.random(n_queries) < p
        loc = np.where(rng.random(n_queries) < 0.7, hit, rng.random(n_queries) < 0.5)
        retrieval = hit.astype(float)
        retrieval[:4] = np.nan  # four queries have no relevant image: left out of R@k
        points.append({**KEYS, "descriptor": d, "k": k, "retrieval": retrieval, "localized": loc})
    return points


def by_coefficient(rows):
    return {r["coefficient"]: r for r in rows}


def test_perfectly_monotone_gives_one():
    rows = by_coefficient(correlation_table(monotone_points(), n_boot=200, seed=1))
    for name in ("pearson", "spearman", "kendall"):
        r = rows[name]
        assert r["value"] == pytest.approx(1.0)
        assert r["ci_low"] == pytest.approx(1.0) and r["ci_high"] == pytest.approx(1.0)
        assert r["n_points"] == 6 and r["n_queries"] == 60 and r["n_boot_valid"] == 200
        assert r["task"] == "task1" and r["metric"] == "R@k"
    # Reversed order: -1.
    points = monotone_points()
    for p in points:
        p["localized"] = ~p["localized"]
    rows = by_coefficient(correlation_table(points, n_boot=50))
    assert all(rows[n]["value"] == pytest.approx(-1.0) for n in rows)


def test_points_are_the_reported_metrics():
    points = noisy_points()
    scatter = correlation_points(points)
    assert len(scatter) == 12
    first = points[0]
    assert scatter[0]["retrieval"] == pytest.approx(np.nanmean(first["retrieval"]))
    assert scatter[0]["accuracy"] == pytest.approx(np.mean(first["localized"]))
    assert scatter[0]["n_queries_retrieval"] == 76 and scatter[0]["n_queries"] == 80
    rows = by_coefficient(correlation_table(points, n_boot=0))
    x = [s["retrieval"] for s in scatter]
    y = [s["accuracy"] for s in scatter]
    assert rows["pearson"]["value"] == pytest.approx(stats.pearsonr(x, y)[0])
    assert rows["spearman"]["value"] == pytest.approx(stats.spearmanr(x, y)[0])
    assert rows["kendall"]["value"] == pytest.approx(stats.kendalltau(x, y)[0])
    assert np.isnan(rows["pearson"]["ci_low"]) and rows["pearson"]["n_boot_valid"] == 0


def test_bootstrap_ci_contains_estimate_and_is_deterministic():
    points = noisy_points()
    a = correlation_table(points, n_boot=300, seed=7)
    b = correlation_table(points, n_boot=300, seed=7)
    c = correlation_table(points, n_boot=300, seed=8)
    assert a == b
    assert [r["ci_low"] for r in a] != [r["ci_low"] for r in c]
    for r in a:
        assert r["ci_low"] <= r["value"] <= r["ci_high"]
        assert r["ci_low"] < r["ci_high"] and r["n_boot_valid"] == 300
    # A group's result does not depend on the other groups in the table.
    other = [{**p, "task": "task2b"} for p in noisy_points(seed=3)]
    mixed = correlation_table(points + other, n_boot=300, seed=7)
    assert [r for r in mixed if r["task"] == "task1"] == a
    assert len(mixed) == 6


def test_vectorised_coefficients_match_scipy():
    rng = np.random.default_rng(4)
    x = rng.random((50, 9))
    y = x + 0.3 * rng.random((50, 9))
    x[3, 2] = x[3, 5]  # ties
    y[7, :3] = y[7, 0]
    x[11, 4] = np.nan  # a point missing in one resample: dropped from that row only
    out = _coefficients_rows(x, y)
    for row in (0, 3, 7, 11, 20):
        keep = np.isfinite(x[row])
        assert out["pearson"][row] == pytest.approx(stats.pearsonr(x[row, keep], y[row, keep])[0])
        assert out["spearman"][row] == pytest.approx(stats.spearmanr(x[row, keep], y[row, keep])[0])
        assert out["kendall"][row] == pytest.approx(stats.kendalltau(x[row, keep], y[row, keep])[0])


def test_degenerate_inputs_give_nan_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        two = monotone_points(ks=(1,), descriptors=("a", "b"))
        for r in correlation_table(two, n_boot=20):
            assert np.isnan(r["value"]) and np.isnan(r["ci_low"]) and r["n_points"] == 2
        constant = monotone_points()
        for p in constant:
            p["localized"] = np.ones(60, bool)
        for r in correlation_table(constant, n_boot=20):
            assert np.isnan(r["value"]) and r["n_boot_valid"] == 0
        # A descriptor whose queries all lack relevant images has no retrieval value.
        missing = monotone_points()
        missing[0]["retrieval"] = np.full(60, np.nan)
        rows = by_coefficient(correlation_table(missing, n_boot=20))
        assert rows["spearman"]["n_points"] == 5 and rows["spearman"]["value"] == pytest.approx(1.0)
        assert np.isnan(coefficient([1, 2], [3, 4], "kendall")[0])


def test_bad_input_is_named():
    points = monotone_points()
    points[1]["localized"] = points[1]["localized"][:10]
    with pytest.raises(ValueError, match="same \\(Q,\\)"):
        correlation_table(points)
    points = monotone_points()
    points[1]["k"] = points[0]["k"]
    with pytest.raises(ValueError, match="appears twice"):
        correlation_table(points)
