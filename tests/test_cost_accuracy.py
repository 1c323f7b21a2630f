"""Cost per query beside accuracy (locbench.analysis.cost_accuracy) on a hand-computed
example, and the Pareto front."""
import numpy as np
import pandas as pd
import pytest

from locbench.analysis.cost_accuracy import (CostError, cost_per_query_rows, pairs_of,
                                             pareto_front, rerank_candidates)

DESCRIPTORS = {"netvlad": {"kind": "netvlad"},
               "ad": {"kind": "adaptive", "of": ["netvlad"]},
               "rr": {"kind": "rerank", "of": ["netvlad"], "feature": "sift", "candidates": 6},
               "ad-rr": {"kind": "adaptive", "of": ["rr"]},
               "random": {"kind": "random"}}


def test_pareto_front_by_hand():
    cost = np.array([1.0, 2.0, 2.0, 3.0, 0.5, 4.0, np.nan])
    accuracy = np.array([0.5, 0.4, 0.7, 0.7, 0.1, 0.9, 1.0])
    # 0.5 (0.1) < 1 (0.5) < 2 (0.7, not 0.4 at the same cost) < 4 (0.9); 3 is no better than
    # 2 at a higher cost; the NaN cost is not a point.
    assert pareto_front(cost, accuracy).tolist() == [4, 0, 2, 5]
    assert pareto_front(np.array([]), np.array([])).tolist() == []


def test_pairs_by_hand():
    n = np.array([3.0, 5.0])
    query, database = pairs_of("task2a", "sift", n, {})["sift"]
    assert query.tolist() == [3, 5] and database.tolist() == [3, 10]
    assert pairs_of("task2b", "sift", n, {})["sift"][1].tolist() == [0, 0]
    assert pairs_of("task1", "none", n, {}) == {}
    # A rerank's K' = 6 with SIFT: the union with the task's SIFT pairs, or pairs of their own
    # beside R2D2's; Task 1 needs them too.
    assert pairs_of("task2b", "sift", n, {"sift": 6})["sift"][0].tolist() == [6, 6]
    both = pairs_of("task2a", "r2d2", n, {"sift": 6})
    assert both["r2d2"][0].tolist() == [3, 5] and both["sift"][0].tolist() == [6, 6]
    assert both["sift"][1].tolist() == [0, 0]
    assert pairs_of("task1", "none", n, {"sift": 6})["sift"][0].tolist() == [6, 6]
    assert rerank_candidates("ad-rr", DESCRIPTORS) == {"sift": 6}
    assert rerank_candidates("ad", DESCRIPTORS) == {}


def _poses(rows):
    return pd.DataFrame(rows, columns=["method", "k", "name", "retrieved"])


def test_cost_per_query_by_hand():
    """Two queries, eight database images. NetVLAD's Task 2b at k = 2 and 4 uses 2 and 4
    images per query; the adaptive entry at k = 4 uses 3 and 2."""
    def used(*counts):
        return [";".join(f"db{i}" for i in range(c)) for c in counts]

    base_poses = _poses([("global-sfm", k, q, r) for k, names in ((2, used(2, 2)),
                                                                  (4, used(4, 4)))
                         for q, r in zip(["q0", "q1"], names)])
    ad_poses = _poses([("global-sfm", k, q, r) for k, names in ((2, used(2, 2)),
                                                                (4, used(3, 2)))
                       for q, r in zip(["q0", "q1"], names)])
    poses = {"base.csv": base_poses, "ad.csv": ad_poses}
    cells = [{"dataset": "s", "task": "task2b", "descriptor": d, "method": "global-sfm",
              "feature": "sift", "k": k, "poses": f"{file}.csv"}
             for d, file in (("netvlad", "base"), ("ad", "ad")) for k in (2, 4)]
    cost = pd.DataFrame([
        ("s", "encode_global_descriptors_netvlad", 10.0),  # 10 x 2 / (2 + 8) = 2 s for queries
        ("s", "retrieve_netvlad", 1.0),
        ("s", "retrieve_ad", 0.5),
        ("s", "match_retrieval_pairs_sift_netvlad_1of1", 5.0),
        ("s", "match_retrieval_pairs_sift_ad_1of1", 1.0),    # no pair: not matching's cost
        ("s", "task2b/netvlad_sift_1of1", 3.0),
        ("s", "task2b/ad_sift_1of1", 1.4),
        ("s", "(total)", 99.0)], columns=["dataset", "job", "cpu_seconds"])
    jobs = [{"dataset": "s", "role": role, "descriptor": d, "feature": f, "task": t, "job": j}
            for role, d, f, t, j in (
                ("encode", "netvlad", None, None, "encode_global_descriptors_netvlad"),
                ("retrieve", "netvlad", None, None, "retrieve_netvlad"),
                ("retrieve", "ad", None, None, "retrieve_ad"),
                ("match", "netvlad", "sift", None, "match_retrieval_pairs_sift_netvlad_1of1"),
                ("match", "ad", "sift", None, "match_retrieval_pairs_sift_ad_1of1"),
                ("localize", "netvlad", "sift", "task2b", "task2b/netvlad_sift_1of1"),
                ("localize", "ad", "sift", "task2b", "task2b/ad_sift_1of1"))]
    localization = pd.DataFrame([
        ("s", "all", "task2b", "global-sfm", "sift", d, k, "5m,10deg", acc)
        for d, k, acc in (("netvlad", 2, 0.5), ("netvlad", 4, 1.0), ("ad", 2, 0.5),
                          ("ad", 4, 1.0))] + [
        ("s", "day", "task2b", "global-sfm", "sift", "ad", 4, "5m,10deg", 0.0)],
        columns=["dataset", "subset", "task", "method", "feature", "descriptor", "k",
                 "threshold", "accuracy"])
    rows = cost_per_query_rows(cells, poses, cost, localization, jobs,
                               {("s", "netvlad"): 12, ("s", "ad"): 0},
                               {"s": (2, 8)}, DESCRIPTORS, ["random"], "5m,10deg")
    got = {(r["descriptor"], r["k"]): r for r in rows}
    base, ad = got["netvlad", 4], got["ad", 4]
    assert base["pairs_per_query"] == 4 and ad["pairs_per_query"] == 2.5
    assert ad["images_per_query"] == 2.5 and ad["pairs_vs_base"] == pytest.approx(2.5 / 4)
    assert ad["base"] == "netvlad" and ad["kind"] == "adaptive" and not ad["bound"]
    # Retrieval: (2 + 1) / 2 queries; the adaptive's own retrieve job is its post-processing.
    assert base["retrieval_s"] == ad["retrieval_s"] == pytest.approx(1.5)
    assert base["postprocess_s"] == 0 and ad["postprocess_s"] == pytest.approx(0.25)
    # Matching: NetVLAD's 5 s over its 12 pairs, the adaptive's empty job left out.
    assert base["matching_s"] == pytest.approx(8 * 5 / 12 / 2)
    assert ad["matching_s"] == pytest.approx(5 * 5 / 12 / 2)
    # Localization: the job's seconds shared by each k's pairs (base 4 and 8 of 12; the
    # adaptive 4 and 5 of 9), per query.
    assert base["localization_s"] == pytest.approx(3.0 * 8 / 12 / 2)
    assert ad["localization_s"] == pytest.approx(1.4 * 5 / 9 / 2)
    assert ad["seconds_per_query"] == pytest.approx(1.5 + 0.25 + 25 / 24 + 1.4 * 5 / 18)
    # Accuracy over all the queries, not the day subset's.
    assert ad["accuracy"] == 1.0 and got["ad", 2]["accuracy"] == 0.5


def test_cost_per_query_names_a_bad_cell():
    poses = {"p.csv": _poses([("global-sfm", 2, "q0", "db0;db1")])}
    cell = {"dataset": "s", "task": "task2b", "descriptor": "netvlad", "method": "global-sfm",
            "feature": "sift", "k": 4, "poses": "p.csv"}
    empty = pd.DataFrame(columns=["dataset", "job", "cpu_seconds"])
    table = pd.DataFrame(columns=["dataset", "subset", "task", "method", "feature",
                                  "descriptor", "k", "threshold", "accuracy"])
    with pytest.raises(CostError, match=r"s/task2b/netvlad/sift/k4 \(p.csv\): no rows of "
                                        r"method 'global-sfm' at k = 4"):
        cost_per_query_rows([cell], poses, empty, table, [], {}, {"s": (1, 2)}, DESCRIPTORS,
                            [], "5m,10deg")
    with pytest.raises(CostError, match="1 queries in p.csv, the dataset has 3"):
        cost_per_query_rows([{**cell, "k": 2}], poses, empty, table, [], {}, {"s": (3, 2)},
                            DESCRIPTORS, [], "5m,10deg")
