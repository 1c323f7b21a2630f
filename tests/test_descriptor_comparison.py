"""Accuracies with bootstrap intervals, and paired differences of descriptors (the findings).

The scene (tests/helpers/analysis.py): 20 queries on a line, day and night halves. Outcomes
are chosen per query, so that accuracies and differences are checkable by hand.
"""
from __future__ import annotations

import numpy as np
import pytest
from helpers.analysis import HIGH, LOW, cell_of, errors_frame, line_scene, query_set

from locbench.analysis.descriptor_comparison import comparison_tables

GOOD = (0.1, 0.5, "")            # within both thresholds
COARSE = (3.0, 5.0, "")          # within 5 m, 10 deg only
FAILED = (None, None, "too few inliers")
N = 20
SUBSETS = [("day",)] * 10 + [("night",)] * 10


def scene_and_cells(outcomes: dict, k=3):
    scene = line_scene(n_queries=N, n_db=N + 1, subsets=SUBSETS)
    cells = [cell_of("line", "task1", d, "ewb", k,
                     errors_frame(scene["query_names"], scene["query_centers"], o,
                                  scene["query_subsets"]))
             for d, o in outcomes.items()]
    return {"line": query_set(scene, {})}, cells


def one(rows, **match):
    found = [r for r in rows if all(r[key] == value for key, value in match.items())]
    assert len(found) == 1, (match, len(found))
    return found[0]


OUTCOMES = {
    "loc": [GOOD] * 16 + [FAILED] * 4,                  # 16 / 20 within both
    "pr": [COARSE] * 10 + [FAILED] * 10,                # 10 / 20 within 5 m only
    "same": [GOOD] * 16 + [FAILED] * 4,                 # identical to loc
    "oracle": [GOOD] * 20,
}


def test_accuracies_differences_and_their_intervals():
    sets, cells = scene_and_cells(OUTCOMES)
    accuracy, pairs = comparison_tables(cells, sets, [LOW, HIGH], bounds=["oracle"],
                                        order=["loc", "pr", "same", "oracle"], n_boot=500)
    row = one(accuracy, descriptor="loc", subset="all", threshold=LOW)
    assert row["accuracy"] == 0.8 and row["n_queries"] == N and not row["is_bound"]
    assert row["ci_low"] < 0.8 < row["ci_high"] and 0.5 < row["ci_low"]
    assert one(accuracy, descriptor="oracle", subset="all", threshold=LOW)["is_bound"]
    # Day: loc 10/10, pr 10/10 within 5 m; night: loc 6/10, pr 0/10.
    assert one(accuracy, descriptor="pr", subset="night", threshold=LOW)["accuracy"] == 0.0
    diff = one(pairs, first="loc", second="pr", subset="all", threshold=LOW)
    assert diff["difference"] == pytest.approx(0.3)
    assert diff["ci_low"] > 0 and diff["decided"]
    # Within 0.25 m, 2 deg pr localizes nothing: loc's lead is 0.8.
    assert one(pairs, first="loc", second="pr", subset="all", threshold=HIGH)["difference"] \
        == pytest.approx(0.8)
    # Identical outcomes: a difference of exactly 0 with a zero-width paired interval (two
    # independent intervals would overlap widely instead), undecided.
    same = one(pairs, first="loc", second="same", subset="all", threshold=LOW)
    assert (same["difference"], same["ci_low"], same["ci_high"], same["decided"]) == \
        (0.0, 0.0, 0.0, False)
    # Day: both localize every query within 5 m: undecided.
    assert not one(pairs, first="loc", second="pr", subset="day", threshold=LOW)["decided"]
    # The bound is never one side of a comparison; pairs follow the given order.
    assert all("oracle" not in (p["first"], p["second"]) for p in pairs)
    assert {(p["first"], p["second"]) for p in pairs} == {("loc", "pr"), ("loc", "same"),
                                                          ("pr", "same")}


def test_rows_do_not_depend_on_the_order_of_cells_and_are_seeded():
    sets, cells = scene_and_cells(OUTCOMES)
    first = comparison_tables(cells, sets, [LOW], bounds=["oracle"], order=list(OUTCOMES),
                              n_boot=200, seed=3)
    shuffled = comparison_tables(cells[::-1], sets, [LOW], bounds=["oracle"],
                                 order=list(OUTCOMES), n_boot=200, seed=3)
    assert first == shuffled
    other = comparison_tables(cells, sets, [LOW], bounds=["oracle"], order=list(OUTCOMES),
                              n_boot=200, seed=4)
    assert [r["ci_low"] for r in first[0]] != [r["ci_low"] for r in other[0]]


def test_queries_without_ground_truth_are_left_out_and_failures_count():
    outcomes = {"a": [None] * 5 + [GOOD] * 5 + [FAILED] * 10,
                "b": [None] * 5 + [FAILED] * 15}
    sets, cells = scene_and_cells(outcomes)
    accuracy, pairs = comparison_tables(cells, sets, [LOW], n_boot=100)
    row = one(accuracy, descriptor="a", subset="all")
    assert row["n_queries"] == 15 and row["accuracy"] == pytest.approx(5 / 15)
    assert one(accuracy, descriptor="b", subset="all")["accuracy"] == 0.0
    with pytest.raises(ValueError, match="n_boot"):
        comparison_tables(cells, sets, [LOW], n_boot=0)
    np.testing.assert_allclose(one(pairs, subset="all")["difference"], 5 / 15)


def test_retrieval_differences_are_paired_over_the_queries_with_a_relevant_image():
    from locbench.analysis.descriptor_comparison import retrieval_comparison_table

    scene = line_scene(n_queries=N, n_db=N + 1, subsets=SUBSETS)
    # "good" ranks a covisible image (i or i + 1) first; "bad" ranks it 3rd; "far" never in the
    # top 5.
    good = [[i, (i + 5) % (N + 1), (i + 6) % (N + 1)] for i in range(N)]
    bad = [[(i + 5) % (N + 1), (i + 6) % (N + 1), i] for i in range(N)]
    far = [[(i + 5) % (N + 1), (i + 6) % (N + 1), (i + 7) % (N + 1)] for i in range(N)]
    sets = {"line": query_set(scene, {"good": good, "bad": bad, "far": far, "oracle": good})}
    rows = retrieval_comparison_table(sets, [1, 3], bounds=["oracle"],
                                      order=["good", "bad", "far"], n_boot=200)
    r1 = one(rows, first="good", second="bad", subset="all", relevance="covisibility",
             metric="R@k", k=1)
    assert (r1["value_first"], r1["value_second"], r1["difference"]) == (1.0, 0.0, 1.0)
    assert r1["ci_low"] == 1.0 and r1["decided"] and r1["n_queries"] == N
    r3 = one(rows, first="good", second="bad", subset="all", relevance="covisibility",
             metric="R@k", k=3)
    assert r3["difference"] == 0.0 and not r3["decided"]
    p3 = one(rows, first="bad", second="far", subset="night", relevance="covisibility",
             metric="P@k", k=3)
    assert p3["difference"] == pytest.approx(1 / 3) and p3["n_queries"] == 10
    assert all("oracle" not in (r["first"], r["second"]) for r in rows)


def test_bound_check_flags_a_descriptor_that_beats_the_oracle():
    """Each descriptor at its best k against the oracle at its best k, paired over queries."""
    from locbench.analysis.descriptor_comparison import bound_check_table

    scene = line_scene(n_queries=N, n_db=N + 1, subsets=SUBSETS)

    def cell(descriptor, k, outcomes):
        return cell_of("line", "task1", descriptor, "ewb", k,
                       errors_frame(scene["query_names"], scene["query_centers"], outcomes,
                                    scene["query_subsets"]))

    cells = [cell("oracle", 1, [GOOD] * 12 + [FAILED] * 8),   # the oracle's best: 12 / 20 at k=1
             cell("oracle", 3, [GOOD] * 8 + [FAILED] * 12),
             cell("loc", 1, [GOOD] * 10 + [FAILED] * 10),     # below the bound at every k
             cell("loc", 3, [GOOD] * 11 + [FAILED] * 9),
             cell("cheat", 1, [GOOD] * 20),                   # above it: 20 / 20
             cell("cheat", 3, [FAILED] * 20)]
    rows = bound_check_table(cells, {"line": query_set(scene, {})}, "oracle", [LOW],
                             bounds=["oracle", "random"], n_boot=500)
    loc = one(rows, descriptor="loc", subset="all")
    assert (loc["k"], loc["accuracy"], loc["oracle_k"], loc["oracle_accuracy"]) == \
        (3, 0.55, 1, 0.6)
    assert loc["difference"] == pytest.approx(-0.05) and not loc["beats_oracle"]
    assert loc["ci_low"] < 0 <= loc["ci_high"] or loc["ci_high"] < 0
    cheat = one(rows, descriptor="cheat", subset="all")
    assert cheat["k"] == 1 and cheat["difference"] == pytest.approx(0.4)
    assert cheat["ci_low"] > 0 and cheat["beats_oracle"]
    # Day queries: the oracle localizes all 10 at k = 1, so nothing beats it there.
    assert not one(rows, descriptor="cheat", subset="day")["beats_oracle"]
    assert {r["descriptor"] for r in rows} == {"loc", "cheat"}  # never a bound
