"""Per-query predictiveness: ROC AUC of a query's retrieval outcome for its localization.

The scene (tests/helpers/analysis.py): database cameras every 10 m on a line, query i 1 m
beside database image i; covisibility relevance {i, i + 1}, pose relevance within 12 m
({i - 1, i, i + 1}). Rankings and outcomes are chosen so that every AUC is checkable by hand.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from helpers.analysis import HIGH, LOW, cell_of, errors_frame, line_scene, query_set
from matplotlib.colors import to_hex
from scipy import stats

from locbench.analysis import figures_analysis
from locbench.analysis.predictiveness import (BEST_COLUMNS, TABLE_COLUMNS, PredictivenessError, auc,
                                              best_measures, predictiveness_table, query_auc,
                                              retrieval_measures, weighted_auc, write_table)

# Top 3 of every query. At k = 2, "a" retrieves a covisible image for q0, q2, q4 (q4: two),
# "b" for q1, q3, q5 (two each); "b" also retrieves db1 for q2, pose-relevant but not covisible.
RANKINGS = {
    "a": [[0, 5, 6], [7, 6, 5], [2, 7, 6], [7, 0, 6], [4, 5, 0], [0, 1, 2]],
    "b": [[6, 7, 0], [1, 2, 3], [0, 1, 2], [3, 4, 5], [7, 6, 0], [5, 6, 7]],
    "oracle": [[0, 1, 2], [1, 2, 0], [2, 3, 1], [3, 4, 2], [4, 5, 3], [5, 6, 4]],
    "random": [[3, 1, 7], [5, 0, 2], [6, 4, 1], [2, 7, 0], [1, 3, 6], [4, 2, 5]],
}
GOOD = (0.1, 0.5, "")  # within both thresholds
FAILED = (None, None, "too few inliers")


def outcomes_for(localized):
    return [GOOD if ok else FAILED for ok in localized]


def scene_cells(scene, localized: dict, task="task2b", variant="sift", k=2, root=None):
    return [cell_of("line", task, d, variant, k,
                    errors_frame(scene["query_names"], scene["query_centers"],
                                 outcomes_for(localized[d]), scene["query_subsets"]), root)
            for d in localized]


A_LOC = [True, False, True, False, True, False]
B_LOC = [False, True, False, True, False, True]


def base_cells(scene, oracle=(True,) * 6, random=(False, True) * 3, root=None):
    return scene_cells(scene, {"a": A_LOC, "b": B_LOC, "oracle": list(oracle),
                               "random": list(random)}, root=root)


def rows_by(rows, **match):
    out = [r for r in rows if all(r[key] == value for key, value in match.items())]
    return out


def one(rows, **match):
    found = rows_by(rows, **match)
    assert len(found) == 1, (match, len(found))
    return found[0]


# ----------------------------------------------------------------------------- the statistic

def test_auc_hand_cases():
    assert auc([1, 2, 3, 4], [0, 0, 1, 1]) == 1.0  # perfect predictor
    assert auc([4, 3, 2, 1], [0, 0, 1, 1]) == 0.0  # inverted
    assert auc([7, 7, 7, 7], [0, 1, 0, 1]) == 0.5  # all tied
    # pos {2, 3} vs neg {1, 2}: 2>1, 2=2 (1/2), 3>1, 3>2 -> 3.5 / 4
    assert auc([1, 2, 2, 3], [0, 0, 1, 1]) == 0.875
    assert math.isnan(auc([1, 2, 3], [1, 1, 1]))  # no negative: NaN, not an error
    assert math.isnan(auc([1, 2, 3], [0, 0, 0]))
    assert math.isnan(auc([], []))


def test_auc_is_mann_whitney_with_ties():
    rng = np.random.default_rng(3)
    scores = rng.integers(0, 6, 300).astype(float)  # many ties
    labels = rng.random(300) < 0.35
    u = stats.mannwhitneyu(scores[labels], scores[~labels]).statistic
    assert auc(scores, labels) == pytest.approx(u / (labels.sum() * (~labels).sum()), abs=1e-12)


def test_weighted_auc_counts_copies():
    rng = np.random.default_rng(4)
    scores, labels = rng.random(50).round(1), rng.random(50) < 0.5
    weights = rng.integers(0, 4, (3, 50))
    got = weighted_auc(scores, labels, weights)
    for row, w in zip(got, weights):
        copies = np.repeat(np.arange(50), w)
        assert row == pytest.approx(auc(scores[copies], labels[copies]), abs=1e-12)


def test_bootstrap_is_seeded_and_reproducible():
    rng = np.random.default_rng(5)
    scores, labels = rng.random((40, 3)), (rng.random((40, 3)) < 0.5).astype(float)
    first = query_auc(scores, labels, n_boot=300, seed=11)
    assert query_auc(scores, labels, n_boot=300, seed=11) == first
    other = query_auc(scores, labels, n_boot=300, seed=12)
    assert other["auc"] == first["auc"] and other["ci_low"] != first["ci_low"]
    assert first["ci_low"] <= first["auc"] <= first["ci_high"]
    assert (first["n_points"], first["n_queries"], first["n_boot_valid"]) == (120, 40, 300)
    none = query_auc(scores, labels, n_boot=0)
    assert none["auc"] == first["auc"] and math.isnan(none["ci_low"]) and none["n_boot"] == 0


def test_bootstrap_moves_a_querys_points_together():
    """D identical descriptors: each query's D points are copies. Resampling queries gives
    exactly the single descriptor's bootstrap; resampling points would not."""
    rng = np.random.default_rng(6)
    scores, labels = rng.random(60), (rng.random(60) < 0.4).astype(float)
    single = query_auc(scores, labels, n_boot=400, seed=2)
    copies = query_auc(np.column_stack([scores] * 4), np.column_stack([labels] * 4),
                       n_boot=400, seed=2)
    assert copies["auc"] == pytest.approx(single["auc"], abs=1e-12)
    assert (copies["ci_low"], copies["ci_high"]) == pytest.approx((single["ci_low"],
                                                                   single["ci_high"]), abs=1e-12)
    assert copies["n_points"] == 240 and copies["n_queries"] == 60
    # Resampling the 240 points independently would treat copies as independent evidence and
    # shrink the interval by about a factor 2 (sqrt 4).
    independent = query_auc(np.repeat(scores, 4), np.repeat(labels, 4), n_boot=400, seed=2)
    assert (independent["ci_high"] - independent["ci_low"]) < 0.7 * (single["ci_high"]
                                                                      - single["ci_low"])


# ----------------------------------------------------------------------------- measures

def test_retrieval_measures_by_hand():
    scene = line_scene()
    got = retrieval_measures(np.array(RANKINGS["b"]), scene["relevance"], 2,
                             scene["query_centers"], scene["db_centers"])
    np.testing.assert_array_equal(got[("relevant_in_top_k", "covisibility")], [0, 1, 0, 1, 0, 1])
    np.testing.assert_array_equal(got[("precision_at_k", "covisibility")], [0, 1, 0, 1, 0, 1])
    np.testing.assert_array_equal(got[("relevant_in_top_k", "pose")], [0, 1, 1, 1, 0, 1])
    np.testing.assert_array_equal(got[("precision_at_k", "pose")], [0, 1, 0.5, 1, 0, 1])
    # top-1: db6 for q0 at x=1 (59 m), db1 for q1 (1 m), db0 for q2 at 21 m, ...
    np.testing.assert_allclose(got[("top1_pose_distance_m", "none")], [59, 1, 21, 1, 29, 1])


# ----------------------------------------------------------------------------- the table

def test_table_by_hand(tmp_path):
    scene = line_scene()
    qs = query_set(scene, RANKINGS)
    cells = base_cells(scene, root=tmp_path)  # through errors.csv and read_cell
    rows = predictiveness_table(cells, {"line": qs}, n_boot=200, seed=0)
    assert set(rows[0]) == set(TABLE_COLUMNS)
    tested = rows_by(rows, points="descriptors", threshold=LOW, subset="all")
    assert len(tested) == 5  # 2 measures x 2 relevance kinds + the distance
    for r in tested:
        assert (r["dataset"], r["task"], r["method"], r["feature"], r["k"]) == \
            ("line", "task2b", "global-sfm", "sift", 2)
        assert r["descriptors"] == "a;b"
        assert (r["n_points"], r["n_positive"], r["n_negative"], r["n_queries"]) == (12, 6, 6, 6)
    # Localized exactly where a covisible image was retrieved: perfect predictors.
    for measure in ("relevant_in_top_k", "precision_at_k"):
        r = one(tested, measure=measure, relevance="covisibility")
        assert r["auc"] == 1.0 and r["ci_low"] == 1.0 and r["ci_high"] == 1.0
        assert r["n_without_relevant"] == 0
    r = one(tested, measure="top1_pose_distance_m")
    assert r["auc"] == 1.0 and r["orientation"] == "lower" and r["relevance"] == "none"
    assert math.isnan(r["n_without_relevant"])
    # Pose relevance: b's q2 (not localized) retrieves a pose-relevant db1.
    # any relevant: positives all 1, negatives five 0 and one 1 -> (30 + 6 * 0.5) / 36
    assert one(tested, measure="relevant_in_top_k", relevance="pose")["auc"] == \
        pytest.approx(33 / 36, abs=1e-12)
    # P@2: positives [.5, .5, 1, 1, 1, 1], negatives [0, 0, 0, 0, .5, 0] -> 35 / 36
    assert one(tested, measure="precision_at_k", relevance="pose")["auc"] == \
        pytest.approx(35 / 36, abs=1e-12)
    for r in tested:
        assert r["ci_low"] <= r["auc"] <= r["ci_high"] and r["n_boot_valid"] > 190


def test_inverted_outcomes_give_zero():
    scene = line_scene()
    qs = query_set(scene, RANKINGS)
    cells = scene_cells(scene, {"a": [not x for x in A_LOC], "b": [not x for x in B_LOC]})
    rows = predictiveness_table(cells, {"line": qs}, n_boot=50)
    r = one(rows, points="descriptors", threshold=LOW, subset="all",
            measure="relevant_in_top_k", relevance="covisibility")
    assert r["auc"] == 0.0


def test_bounds_are_references_never_points():
    scene = line_scene()
    qs = query_set(scene, RANKINGS)
    one_way = predictiveness_table(base_cells(scene), {"line": qs}, n_boot=100, seed=3)
    other_way = predictiveness_table(base_cells(scene, oracle=(False, True) * 3,
                                                random=(True,) * 6), {"line": qs},
                                     n_boot=100, seed=3)
    tested = [r for r in one_way if r["points"] == "descriptors"]
    assert tested == [r for r in other_way if r["points"] == "descriptors"]
    assert {r["points"] for r in one_way} == {"descriptors", "oracle", "random"}
    oracle = one(one_way, points="oracle", threshold=LOW, subset="all",
                 measure="relevant_in_top_k", relevance="covisibility")
    # Every oracle query localized: no negative class, NaN and no error.
    assert math.isnan(oracle["auc"]) and oracle["n_negative"] == 0 and oracle["n_points"] == 6
    assert oracle["descriptors"] == "oracle" and oracle["n_boot_valid"] == 0
    # The random bound's localized queries (q1, q3, q5) retrieved db5, db2, db4 first: top-1
    # distances 39, 11, 11 m against q0's 29, q2's 39 (a tie), q4's 31 m -> (0.5 + 3 + 3) / 9.
    rand = one(one_way, points="random", threshold=LOW, subset="all",
               measure="top1_pose_distance_m")
    assert rand["auc"] == pytest.approx(6.5 / 9, abs=1e-12)


def test_queries_without_ground_truth_are_not_points():
    scene = line_scene()
    qs = query_set(scene, RANKINGS)
    outcomes = {d: outcomes_for(loc) for d, loc in (("a", A_LOC), ("b", B_LOC))}
    cells = []
    for d, outs in outcomes.items():
        outs = list(outs)
        outs[0] = None  # q0 has no ground truth
        cells.append(cell_of("line", "task2a", d, "sift", 2,
                             errors_frame(scene["query_names"], scene["query_centers"], outs)))
    rows = predictiveness_table(cells, {"line": qs}, thresholds=[HIGH], n_boot=20)
    for r in rows:
        assert (r["n_points"], r["n_queries"], r["threshold"]) == (10, 5, HIGH)
        assert r["method"] == "local-sfm"


def test_subsets_and_groups():
    subsets = [("day",)] * 3 + [("night",)] * 3
    scene = line_scene(subsets=subsets)
    qs = query_set(scene, RANKINGS)
    cells = (scene_cells(scene, {"a": A_LOC, "b": B_LOC}, task="task1", variant="csi", k=1)
             + scene_cells(scene, {"a": A_LOC, "b": B_LOC}, task="task2b", variant="sift", k=2))
    rows = predictiveness_table(cells, {"line": qs}, n_boot=10)
    assert {(r["task"], r["method"], r["feature"], r["k"]) for r in rows} == \
        {("task1", "csi", "none", 1), ("task2b", "global-sfm", "sift", 2)}
    assert [s for s in dict.fromkeys(r["subset"] for r in rows)] == ["day", "night", "all"]
    for subset, n in (("day", 3), ("night", 3), ("all", 6)):
        assert {r["n_queries"] for r in rows if r["subset"] == subset} == {n}
    # A group's result does not depend on the other groups in the table.
    alone = predictiveness_table(cells[2:], {"line": qs}, n_boot=10)
    assert alone == [r for r in rows if r["task"] == "task2b"]


def test_errors_name_the_problem(tmp_path):
    scene = line_scene()
    qs = query_set(scene, {"a": RANKINGS["a"]})
    cells = scene_cells(scene, {"a": A_LOC, "b": B_LOC})
    with pytest.raises(PredictivenessError, match="no ranking of descriptor 'b'"):
        predictiveness_table(cells, {"line": qs})
    cells = scene_cells(scene, {"a": A_LOC}, k=5)
    with pytest.raises(PredictivenessError, match="k = 5 but the retrieval kept only the top 3"):
        predictiveness_table(cells, {"line": qs})
    with pytest.raises(PredictivenessError, match=r"no column\(s\) \['within_1m,1deg'\]"):
        predictiveness_table(scene_cells(scene, {"a": A_LOC}), {"line": qs}, thresholds=["1m,1deg"])
    with pytest.raises(PredictivenessError, match="no query set"):
        predictiveness_table(scene_cells(scene, {"a": A_LOC}), {})
    path = tmp_path / "line" / "task2b" / "a" / "sift" / "k2" / "errors.csv"
    path.parent.mkdir(parents=True)
    errors_frame(scene["query_names"], scene["query_centers"], outcomes_for(A_LOC)) \
        .drop(columns=["localized"]).to_csv(path, index=False)
    from locbench.analysis.query_outcomes import read_cell
    with pytest.raises(PredictivenessError, match=r"errors\.csv: missing column\(s\) \['localized'\]"):
        read_cell(path, "line", "task2b", "a", "sift", 2)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_cell(tmp_path / "errors.csv", "line", "task2b", "a", "sift", 2)
    short = scene_cells(scene, {"a": A_LOC})[0]
    short.errors = short.errors.iloc[1:]
    with pytest.raises(PredictivenessError, match=r"missing \['q0'\]"):
        predictiveness_table([short], {"line": qs})


def test_query_sets_from_the_workflow_files(strecha, tmp_path):
    """Real Strecha poses through dataset.json, ground_truth/pose.h5, retrieval/*.h5 and
    errors.csv, as the rules write them."""
    from locbench.formats.dataset import Dataset
    from locbench.analysis.query_outcomes import load_query_set
    from locbench.retrieval.relevance import dataset_pose_relevance, write_relevance
    from locbench.retrieval.ranking import random_scores, rank_scores, write_retrieval

    base = tmp_path / "results" / "strecha"
    Dataset(strecha.name, strecha.cameras, strecha.images, strecha.subsets).write(
        base / "dataset.json")
    relevant, extra = dataset_pose_relevance(strecha, 25.0, 45.0)
    queries, db = [q.name for q in strecha.queries], [m.name for m in strecha.mapping]
    write_relevance(base / "ground_truth" / "pose.h5", queries, db, relevant, extra)
    distance = extra["distance_m"].astype(np.float64)
    for name, scores in (("closest", -distance), ("random", random_scores(*distance.shape, 1))):
        write_retrieval(base / "retrieval" / f"{name}.h5", queries, db, *rank_scores(scores, 5))
    centers = strecha.centers(strecha.queries)
    # localized exactly when the top-1 image is closer than the median top-1 distance
    top1 = {name: np.take_along_axis(distance, rank_scores(s, 1)[0].astype(int), 1)[:, 0]
            for name, s in (("closest", -distance), ("random", random_scores(*distance.shape, 1)))}
    cells = [cell_of("strecha", "task2b", name, "sift", 3,
                     errors_frame(queries, centers, [GOOD if t < np.median(top1[name]) else FAILED
                                                     for t in top1[name]]),
                   root=tmp_path / "results") for name in top1]
    sets = {"strecha": load_query_set(base / "dataset.json",
                                      {"pose": base / "ground_truth" / "pose.h5"},
                                      {name: base / "retrieval" / f"{name}.h5" for name in top1})}
    assert list(sets) == ["strecha"] and sets["strecha"].query_names == queries
    rows = predictiveness_table(cells, sets, thresholds=[LOW], bounds=("random",), n_boot=50)
    r = one(rows, points="descriptors", subset="all", measure="top1_pose_distance_m")
    assert r["descriptors"] == "closest" and (r["n_points"], r["n_queries"]) == (11, 11)
    assert r["auc"] == 1.0 and r["n_positive"] == 5  # 11 queries: 5 below the median
    assert {r["relevance"] for r in rows} == {"pose", "none"}
    # a stale ranking (other queries) is named by its folder
    write_retrieval(base / "retrieval" / "closest.h5", queries[::-1], db,
                    *rank_scores(-distance[::-1], 5))
    with pytest.raises(PredictivenessError, match=r"retrieval/closest\.h5 is over other "
                                                  r"query_names than the dataset"):
        load_query_set(base / "dataset.json", {"pose": base / "ground_truth" / "pose.h5"},
                       {name: base / "retrieval" / f"{name}.h5" for name in top1})


# ----------------------------------------------------------------------------- best measure

def _row(measure, relevance, auc_value, low, high, **key):
    base = {"dataset": "d", "subset": "all", "task": "task2b", "method": "global-sfm",
            "feature": "sift", "k": 5, "threshold": LOW, "points": "descriptors"}
    return {**base, **key, "measure": measure, "relevance": relevance, "auc": auc_value,
            "ci_low": low, "ci_high": high}


def test_best_measure_and_overlap():
    rows = [_row("relevant_in_top_k", "covisibility", 0.70, 0.65, 0.75),
            _row("precision_at_k", "covisibility", 0.80, 0.76, 0.84),
            _row("top1_pose_distance_m", "none", 0.60, 0.50, 0.70),
            _row("relevant_in_top_k", "pose", math.nan, math.nan, math.nan),
            # another group: overlapping intervals
            _row("relevant_in_top_k", "covisibility", 0.70, 0.60, 0.80, k=10),
            _row("precision_at_k", "covisibility", 0.72, 0.62, 0.82, k=10),
            # the bounds never compete
            _row("top1_pose_distance_m", "none", 0.99, 0.98, 1.0, points="oracle")]
    best = {r["k"]: r for r in best_measures(pd.DataFrame(rows))}
    assert set(best[5]) == set(BEST_COLUMNS)
    assert (best[5]["best_measure"], best[5]["best_relevance"], best[5]["best_auc"]) == \
        ("precision_at_k", "covisibility", 0.80)
    assert (best[5]["runner_up_measure"], best[5]["runner_up_auc"]) == ("relevant_in_top_k", 0.70)
    assert best[5]["ci_overlap"] is False and best[5]["n_measures"] == 3  # NaN does not compete
    assert best[10]["best_measure"] == "precision_at_k" and best[10]["ci_overlap"] is True
    # Equal AUCs (at k = 1 the two relevance measures coincide): the fixed order decides.
    tie = best_measures([_row("precision_at_k", "pose", 0.7, 0.6, 0.8),
                         _row("relevant_in_top_k", "pose", 0.7, 0.6, 0.8)])[0]
    assert tie["best_measure"] == "relevant_in_top_k" and tie["ci_overlap"] is True
    alone = best_measures([_row("precision_at_k", "pose", 0.7, math.nan, math.nan)])[0]
    assert alone["runner_up_measure"] == "" and alone["ci_overlap"] is None


def test_table_round_trip_and_best(tmp_path):
    scene = line_scene()
    rows = predictiveness_table(base_cells(scene), {"line": query_set(scene, RANKINGS)}, n_boot=50)
    path = tmp_path / "predictiveness.csv"
    write_table(rows, path, TABLE_COLUMNS)
    assert list(pd.read_csv(path).columns) == TABLE_COLUMNS
    from_file = best_measures(path)
    assert from_file == best_measures(rows)
    row = next(r for r in from_file if r["threshold"] == LOW and r["subset"] == "all")
    # Three measures tie at AUC 1; the fixed order names the first.
    assert row["best_measure"] == "relevant_in_top_k" and row["best_auc"] == 1.0
    write_table([], tmp_path / "empty.csv", TABLE_COLUMNS)
    assert best_measures(tmp_path / "empty.csv") == []


# ----------------------------------------------------------------------------- figure

@pytest.mark.slow
def test_predictiveness_figure(tmp_path):
    subsets = [("day",)] * 3 + [("night",)] * 3
    scene = line_scene(subsets=subsets)
    qs = query_set(scene, RANKINGS)
    cells = []
    for k in (2, 3):
        cells += scene_cells(scene, {"a": A_LOC, "b": B_LOC, "oracle": [True] * 6,
                                     "random": [False, True] * 3},
                             task="task2b", variant="sift", k=k)
    cells += scene_cells(scene, {"a": A_LOC, "b": B_LOC}, task="task1", variant="csi", k=1)
    table = pd.DataFrame(predictiveness_table(cells, {"line": qs}, n_boot=50))
    pdf, png = tmp_path / "p.pdf", tmp_path / "p.png"
    fig = figures_analysis.plot_predictiveness(table, pdf, png, threshold=LOW)
    cells = {(ax.get_subplotspec().rowspan.start, ax.get_subplotspec().colspan.start): ax
             for ax in fig.axes if hasattr(ax, "get_subplotspec") and ax.get_subplotspec()}
    assert max(cells) == (1, 1)  # rows: task1 csi, task2b; columns: day, night ("all" dropped)
    assert [cells[(0, c)].get_title() for c in range(2)] == ["line / day", "line / night"]
    assert "Task 1 CSI" in cells[(0, 0)].get_ylabel() and "Task 2b" in cells[(1, 0)].get_ylabel()
    best = {(r["task"], r["subset"], r["k"]): r for r in best_measures(table)
            if r["threshold"] == LOW}
    for (r, c), ax in cells.items():
        subset = ("day", "night")[c]
        task = ("task1", "task2b")[r]
        ks = (1,) if task == "task1" else (2, 3)
        labels = [t.get_text() for t in ax.get_xticklabels()]
        assert labels[0] == "relevant\nin top k\n(covis.)" and labels[-1] == "top-1\ndistance"
        stars = {}
        for line in ax.get_lines():
            gid = line.get_gid() or ""
            if gid.endswith("|best"):
                measure, relevance, k, _ = gid.split("|")
                stars[int(k)] = (measure, relevance)
        # exactly one star per k, on the best measure of the best-measure table
        assert stars == {k: (best[(task, subset, k)]["best_measure"],
                             best[(task, subset, k)]["best_relevance"]) for k in ks}
        crosses = [line for line in ax.get_lines() if (line.get_gid() or "").endswith("|random")]
        if task == "task2b":
            assert crosses and all(to_hex(x.get_color()) == "#7f7f7f" for x in crosses)
        else:
            assert not crosses  # no bound cells for Task 1 CSI
    pdf2, png2 = tmp_path / "q.pdf", tmp_path / "q.png"
    figures_analysis.plot_predictiveness(table, pdf2, png2, threshold=LOW)
    assert pdf.read_bytes() == pdf2.read_bytes() and png.read_bytes() == png2.read_bytes()
    assert pdf.read_bytes().startswith(b"%PDF-") and len(png.read_bytes()) > 20000
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:3] == ["k=1", "k=2", "k=3"] and "random (reference)" in legend
    only = figures_analysis.plot_predictiveness(table, None, None, threshold=LOW,
                                                tasks=[("task2b", "global-sfm")])
    # the k legend covers the ks of the rows drawn, not Task 1's k = 1
    assert [t.get_text() for t in only.legends[0].get_texts()
            if t.get_text().startswith("k=")] == ["k=2", "k=3"]
    empty = figures_analysis.plot_predictiveness(pd.DataFrame(), None, None, threshold=LOW)
    assert empty.axes[0].texts[0].get_text() == "no data"
