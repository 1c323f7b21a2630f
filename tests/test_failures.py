"""Failure attribution (one cause per lost query) and the oracle-gap decomposition.

The scene (tests/helpers/analysis.py): database cameras every 10 m on a line, query i 1 m
beside database image i, covisible with database images i and i + 1. At k = 2 descriptor "a"
retrieves a covisible image for q0, q2, q4 only; the oracle for every query.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from helpers.analysis import HIGH, LOW, cell_of, errors_frame, line_scene, query_set
from matplotlib.colors import to_hex, to_rgb

from locbench.analysis import figures_analysis
from locbench.analysis.failures import (CAUSES, FAILURE_COLUMNS, GAP_COLUMNS, REASON_CAUSE,
                                        attribute_causes, failure_table, oracle_gap_table)
from locbench.analysis.figures import descriptor_style
from locbench.localization.pose_estimation import FAILURE_REASONS
from locbench.analysis.predictiveness import PredictivenessError, write_table

RANKINGS = {
    "a": [[0, 5, 6], [7, 6, 5], [2, 7, 6], [7, 0, 6], [4, 5, 0], [0, 1, 2]],
    "b": [[6, 7, 0], [1, 2, 3], [0, 1, 2], [3, 4, 5], [7, 6, 0], [5, 6, 7]],
    "oracle": [[0, 1, 2], [1, 2, 0], [2, 3, 1], [3, 4, 2], [4, 5, 3], [5, 6, 4]],
}
GOOD = (0.1, 0.5, "")
A_OUT = [GOOD, (None, None, "too few inliers"), (None, None, "too few correspondences"),
         (3.0, 1.0, ""), (3.0, 1.0, ""), (None, None, "model too small")]
ORACLE_OUT = [GOOD, (None, None, "no retrieved image in the model"), (None, None, "pnp failed"),
              (20.0, 1.0, ""), GOOD, GOOD]
# Causes by hand. a at (5 m, 10 deg): q1 and q5 retrieved nothing covisible (retrieval first,
# whatever their reasons), q2 too few correspondences, q3 / q4 within. At (0.25 m, 2 deg) q3
# (nothing covisible) is a retrieval failure and q4 (covisible retrieved) a wrong pose.
A_LOW = ["", "retrieval", "matching", "", "", "retrieval"]
A_HIGH = ["", "retrieval", "matching", "retrieval", "wrong pose", "retrieval"]
ORACLE_CAUSES = ["", "model", "registration", "wrong pose", "", ""]


def make_cells(scene, outcomes, task="task2b", variant="sift", k=2, root=None):
    return [cell_of("line", task, d, variant, k,
                    errors_frame(scene["query_names"], scene["query_centers"], outs,
                                 scene["query_subsets"]), root)
            for d, outs in outcomes.items()]


@pytest.fixture
def scene():
    return line_scene()


@pytest.fixture
def qs(scene):
    return query_set(scene, RANKINGS)


def test_causes_by_hand(scene, qs, tmp_path):
    a, oracle = make_cells(scene, {"a": A_OUT, "oracle": ORACLE_OUT}, root=tmp_path)
    assert list(attribute_causes(a, qs, LOW)) == A_LOW
    assert list(attribute_causes(a, qs, HIGH)) == A_HIGH
    assert list(attribute_causes(oracle, qs, LOW)) == ORACLE_CAUSES
    assert list(attribute_causes(oracle, qs, HIGH)) == ORACLE_CAUSES


def test_retrieval_precedence_follows_the_relevance_definition(scene, qs):
    # b's top 2 for q2 are db0, db1: db1 is within 12 m (pose-relevant) but not covisible.
    outs = [GOOD] * 6
    outs[2] = (None, None, "too few inliers")
    (b,) = make_cells(scene, {"b": outs})
    assert attribute_causes(b, qs, LOW)[2] == "retrieval"
    assert attribute_causes(b, qs, LOW, relevance="pose")[2] == "registration"


def test_every_reason_has_its_cause(scene, qs):
    assert set(REASON_CAUSE) == set(FAILURE_REASONS)
    expected = {"too few correspondences": "matching", "model too small": "model",
                "no retrieved image in the model": "model", "pnp failed": "registration",
                "too few inliers": "registration"}
    for reason, cause in expected.items():
        outs = [(None, None, reason)] * 6
        (oracle,) = make_cells(scene, {"oracle": outs})
        assert set(attribute_causes(oracle, qs, LOW)) == {cause}


def test_every_failed_query_gets_exactly_one_cause():
    rng = np.random.default_rng(0)
    n_q, n_db = 60, 30
    scene = line_scene(n_q, n_db + n_q)
    rankings = {d: np.stack([rng.permutation(n_db + n_q)[:5] for _ in range(n_q)])
                for d in ("x", "y")}
    qs = query_set(scene, rankings)
    cells = []
    for d in rankings:
        outs = []
        for _ in range(n_q):
            u = rng.random()
            if u < 0.1:
                outs.append(None)  # no ground truth
            elif u < 0.5:
                outs.append((None, None, str(rng.choice(FAILURE_REASONS))))
            else:
                outs.append((float(rng.choice([0.1, 1.0, 10.0])), float(rng.choice([1, 5, 20])), ""))
        cells += make_cells(scene, {d: outs}, task="task2a", k=5)
    rows = failure_table(cells, {"line": qs})
    for cell in cells:
        for threshold in (LOW, HIGH):
            causes = attribute_causes(cell, qs, threshold)
            within = cell.within(qs.query_names, threshold)
            lost = np.isfinite(within) & (within == 0)
            assert all(c in CAUSES for c in causes[lost])
            assert all(c == "" for c in causes[~lost])
            mine = [r for r in rows if r["descriptor"] == cell.descriptor
                    and r["threshold"] == threshold]
            assert [r["cause"] for r in mine] == list(CAUSES)
            assert sum(r["count"] for r in mine) == mine[0]["n_failed"] == int(lost.sum())
            assert mine[0]["n_queries"] == int(np.isfinite(within).sum())
            assert sum(r["share"] for r in mine) + mine[0]["accuracy"] == pytest.approx(1.0)


def test_unknown_reason_is_an_error(scene, qs):
    outs = list(A_OUT)
    outs[1] = (None, None, "exploded")  # q1 is a retrieval failure, still checked
    (a,) = make_cells(scene, {"a": outs})
    with pytest.raises(PredictivenessError, match=r"query 'q1' failed with reason 'exploded'"):
        attribute_causes(a, qs, LOW)


def test_failure_table_by_hand(scene, qs, tmp_path):
    cells = make_cells(scene, {"a": A_OUT, "oracle": ORACLE_OUT}, root=tmp_path)
    rows = failure_table(cells, {"line": qs}, thresholds=[LOW])
    assert set(rows[0]) == set(FAILURE_COLUMNS)
    a = {r["cause"]: r for r in rows if r["descriptor"] == "a"}
    assert {c: a[c]["count"] for c in CAUSES} == {"retrieval": 2, "matching": 1, "model": 0,
                                                 "registration": 0, "wrong pose": 0}
    assert a["retrieval"]["share"] == pytest.approx(2 / 6)
    assert a["retrieval"]["share_of_failures"] == pytest.approx(2 / 3)
    assert (a["matching"]["n_failed"], a["matching"]["accuracy"]) == (3, 0.5)
    assert {r["task"] for r in rows} == {"task2b"} and {r["relevance"] for r in rows} == {"covisibility"}
    # Task 1 cells are left out by default, attributed on request (retrieval / wrong pose only).
    off = (3.0, 1.0, "")  # outside (0.25 m, 2 deg): q1, q3 retrieved nothing covisible, q4 did
    task1 = make_cells(scene, {"a": [GOOD, off, GOOD, off, off, GOOD]}, task="task1", variant="ewb")
    assert failure_table(task1, {"line": qs}) == []
    rows = failure_table(task1, {"line": qs}, thresholds=[HIGH], tasks=None)
    counts = {r["cause"]: r["count"] for r in rows}
    assert counts == {"retrieval": 2, "matching": 0, "model": 0, "registration": 0, "wrong pose": 1}


def test_oracle_gap_splits_exactly(scene, qs, tmp_path):
    cells = make_cells(scene, {"a": A_OUT, "oracle": ORACLE_OUT}, root=tmp_path)
    rows = oracle_gap_table(cells, {"line": qs}, n_boot=300, seed=1)
    assert set(rows[0]) == set(GAP_COLUMNS)
    by = {r["threshold"]: r for r in rows}
    assert {r["descriptor"] for r in rows} == {"a"}  # the oracle is not compared with itself
    low, high = by[LOW], by[HIGH]
    # (5 m, 10 deg): both lose 3 of 6 -> no gap, but a's 2 retrieval failures (the oracle has
    # none) are offset by the oracle's 3 downstream losses against a's 1.
    assert (low["gap_queries"], low["retrieval_queries"], low["downstream_queries"]) == (0, 2, -2)
    assert (low["accuracy"], low["oracle_accuracy"]) == (0.5, 0.5)
    assert low["retrieval_part"] == pytest.approx(1 / 3) and low["downstream_part"] == pytest.approx(-1 / 3)
    assert (low["downstream_matching"], low["downstream_model"], low["downstream_registration"],
            low["downstream_wrong_pose"]) == pytest.approx((1 / 6, -1 / 6, -1 / 6, -1 / 6))
    # (0.25 m, 2 deg): a loses 5, the oracle 3 -> gap 2 = 3 retrieval - 1 downstream
    assert (high["gap_queries"], high["retrieval_queries"], high["downstream_queries"]) == (2, 3, -1)
    assert high["gap"] == pytest.approx(1 / 3) and high["oracle_accuracy"] - high["accuracy"] == \
        pytest.approx(high["gap"])
    for r in rows:
        assert r["gap_queries"] == r["retrieval_queries"] + r["downstream_queries"]
        assert r["retrieval_part"] + r["downstream_part"] == pytest.approx(r["gap"], abs=1e-15)
        per_cause = sum(r[f"downstream_{c}"] for c in ("matching", "model", "registration",
                                                       "wrong_pose"))
        assert per_cause == pytest.approx(r["downstream_part"], abs=1e-15)
        for part in ("gap", "retrieval", "downstream"):
            assert r[f"{part}_ci_low"] <= r[f"{part}_ci_high"]
        assert r["n_boot"] == 300 and r["n_queries"] == 6
    # Seeded: the same table again, another seed other intervals.
    assert oracle_gap_table(cells, {"line": qs}, n_boot=300, seed=1) == rows
    other = oracle_gap_table(cells, {"line": qs}, n_boot=300, seed=2)
    assert [r["gap"] for r in other] == [r["gap"] for r in rows]
    assert [r["gap_ci_low"] for r in other] != [r["gap_ci_low"] for r in rows] or \
        [r["gap_ci_high"] for r in other] != [r["gap_ci_high"] for r in rows]


def test_oracle_gap_of_an_oracle_copy_is_zero(scene, qs):
    rankings = dict(RANKINGS, copy=RANKINGS["oracle"])
    qs = query_set(scene, rankings)
    cells = make_cells(scene, {"copy": ORACLE_OUT, "oracle": ORACLE_OUT})
    for r in oracle_gap_table(cells, {"line": qs}, n_boot=100):
        for part in ("gap", "retrieval", "downstream"):
            assert r[part if part == "gap" else f"{part}_part"] == 0.0
            assert (r[f"{part}_ci_low"], r[f"{part}_ci_high"]) == (0.0, 0.0)


def test_oracle_gap_without_oracle_or_ground_truth(scene, qs):
    assert oracle_gap_table(make_cells(scene, {"a": A_OUT}), {"line": qs}) == []
    outs = [None] * 6
    cells = make_cells(scene, {"a": outs, "oracle": outs})
    rows = oracle_gap_table(cells, {"line": qs}, n_boot=10)
    assert rows and all(r["n_queries"] == 0 and math.isnan(r["gap"]) for r in rows)


def test_subsets(qs):
    scene = line_scene(subsets=[("day",)] * 3 + [("night",)] * 3)
    qs = query_set(scene, RANKINGS)
    cells = make_cells(scene, {"a": A_OUT, "oracle": ORACLE_OUT})
    rows = [r for r in oracle_gap_table(cells, {"line": qs}, n_boot=10) if r["threshold"] == HIGH]
    by = {r["subset"]: r for r in rows}
    assert list(by) == ["day", "night", "all"]
    # day q0-q2: a loses q1, q2; oracle q1, q2 -> gap 0, retrieval 1 (q1)
    assert (by["day"]["gap_queries"], by["day"]["retrieval_queries"]) == (0, 1)
    # night q3-q5: a loses all 3 (q3, q5 retrieval, q4 wrong pose); oracle q3
    assert (by["night"]["gap_queries"], by["night"]["retrieval_queries"]) == (2, 2)
    assert by["all"]["gap_queries"] == by["day"]["gap_queries"] + by["night"]["gap_queries"]


# ----------------------------------------------------------------------------- figures

def _gap_and_failure_tables():
    scene = line_scene(subsets=[("day",)] * 3 + [("night",)] * 3)
    qs = query_set(scene, RANKINGS)
    b_out = [GOOD, GOOD, (None, None, "too few inliers"), (7.0, 1.0, ""), GOOD, GOOD]
    cells = []
    for task in ("task2a", "task2b"):
        for k in (2, 3):
            cells += make_cells(scene, {"a": A_OUT, "b": b_out, "oracle": ORACLE_OUT},
                                task=task, k=k)
    return (pd.DataFrame(failure_table(cells, {"line": qs})),
            pd.DataFrame(oracle_gap_table(cells, {"line": qs}, n_boot=50)))


def _cells(fig):
    return {(ax.get_subplotspec().rowspan.start, ax.get_subplotspec().colspan.start): ax
            for ax in fig.axes if getattr(ax, "get_subplotspec", lambda: None)()}


@pytest.mark.slow
def test_failure_figure(tmp_path):
    failures, _ = _gap_and_failure_tables()
    pdf, png = tmp_path / "f.pdf", tmp_path / "f.png"
    fig = figures_analysis.plot_failures(failures, pdf, png, threshold=LOW)
    cells = _cells(fig)
    assert max(cells) == (1, 1)
    assert [cells[(0, c)].get_title() for c in (0, 1)] == ["line / day", "line / night"]
    # the row label left of the descriptor names: on their (secondary) axis
    assert "Task 2a" in cells[(0, 0)].child_axes[0].get_ylabel()
    assert "Task 2b" in cells[(1, 0)].child_axes[0].get_ylabel()
    for (r, c), ax in cells.items():
        task, subset = ("task2a", "task2b")[r], ("day", "night")[c]
        here = failures[(failures["task"] == task) & (failures["subset"] == subset)
                        & (failures["threshold"] == LOW)]
        patches = {p.get_gid(): p for p in ax.patches if p.get_gid()}
        assert len(patches) == len(here) == 3 * 2 * len(CAUSES)  # descriptors x k x causes
        for row in here.itertuples():
            patch = patches[f"{row.descriptor}|{row.k}|{row.cause}"]
            assert patch.get_width() == pytest.approx(row.share * 100)  # horizontal bars
            assert to_hex(patch.get_facecolor()) == figures_analysis.CAUSE_COLOURS[row.cause]
            below = here[(here["descriptor"] == row.descriptor) & (here["k"] == row.k)
                         & (here["cause"].map(CAUSES.index) < CAUSES.index(row.cause))]
            assert patch.get_x() == pytest.approx(below["share"].sum() * 100)  # stacked
        # Every panel puts a bar at the same height, the first descriptor on top ...
        heights = {gid: p.get_y() for gid, p in patches.items()}
        assert heights == {gid: p.get_y() for gid, p in
                           ((p.get_gid(), p) for p in cells[(0, 0)].patches if p.get_gid())}
        assert heights["a|2|retrieval"] < heights["b|2|retrieval"] and ax.yaxis_inverted()
        # ... so the descriptor names are beside a row's first panel only, in the descriptors'
        # colours made legible (on the secondary axis, left of the k labels).
        names = [t for child in ax.child_axes for t in child.get_yticklabels()]
        if c == 0:
            assert [t.get_text() for t in names] == ["a", "b", "oracle"]
            assert [t.get_color() for t in names] == \
                [figures_analysis.name_colour(d, ["a", "b"]) for d in ("a", "b", "oracle")]
            assert [t.get_text() for t in ax.get_yticklabels()] == ["k=2", "k=3"] * 3
        else:
            assert names == [] and ax.yaxis.get_tick_params()["labelleft"] is False
    assert [t.get_text() for t in fig.legends[0].get_texts()] == list(CAUSES)
    again = tmp_path / "g.pdf", tmp_path / "g.png"
    figures_analysis.plot_failures(failures, *again, threshold=LOW)
    assert pdf.read_bytes() == again[0].read_bytes() and png.read_bytes() == again[1].read_bytes()
    one_k = figures_analysis.plot_failures(failures, None, None, threshold=LOW, ks=[2])
    assert [t.get_text() for t in _cells(one_k)[(0, 0)].get_yticklabels()] == ["a", "b", "oracle"]
    # A row's first panel without data still names the descriptors for the rest of the row.
    cut = failures[~((failures["task"] == "task2a") & (failures["subset"] == "day"))]
    cut = pd.concat([cut[cut["subset"] == "day"], cut[cut["subset"] != "day"]])  # day first
    first = _cells(figures_analysis.plot_failures(cut, None, None, threshold=LOW))[(0, 0)]
    assert first.get_title() == "line / day" and [t.get_text() for t in first.texts] == ["no data"]
    assert not [p for p in first.patches if p.get_gid()]
    assert [t.get_text() for t in first.child_axes[0].get_yticklabels()] == ["a", "b", "oracle"]


def test_name_colour_is_the_descriptor_colour_made_legible():
    universe = ["a", "rerank-sift-20"]
    for name in ("densevlad", "netvlad", "oracle", "random", "a", "rerank-sift-20"):
        line = np.array(to_rgb(descriptor_style(name, universe)["color"]))
        text = np.array(to_rgb(figures_analysis.name_colour(name, universe)))
        # the same hue: a multiple of the line colour, no lighter
        scale = text.max() / line.max() if line.max() else 1.0
        np.testing.assert_allclose(text, line * scale, atol=1 / 255 + 1e-9)
        assert scale <= 1.0
        luminance = np.where(text <= 0.04045, text / 12.92, ((text + 0.055) / 1.055) ** 2.4)
        contrast = 1.05 / (luminance @ [0.2126, 0.7152, 0.0722] + 0.05)
        assert contrast >= 4.45  # 4.5:1 but for the hex rounding
    assert figures_analysis.name_colour("densevlad") == descriptor_style("densevlad")["color"]
    assert figures_analysis.name_colour("oracle") == "#000000"


def test_oracle_gap_figure(tmp_path):
    _, gap = _gap_and_failure_tables()
    write_table(gap.to_dict("records"), tmp_path / "oracle_gap.csv", GAP_COLUMNS)
    pdf, png = tmp_path / "g.pdf", tmp_path / "g.png"
    fig = figures_analysis.plot_oracle_gap(tmp_path / "oracle_gap.csv", pdf, png, threshold=HIGH)
    cells = _cells(fig)
    assert max(cells) == (1, 1)
    for (r, c), ax in cells.items():
        task, subset = ("task2a", "task2b")[r], ("day", "night")[c]
        here = gap[(gap["task"] == task) & (gap["subset"] == subset) & (gap["threshold"] == HIGH)]
        patches = {p.get_gid(): p for p in ax.patches if p.get_gid()}
        for row in here.itertuples():
            ret = patches[f"{row.descriptor}|{row.k}|retrieval"]
            down = patches[f"{row.descriptor}|{row.k}|downstream"]
            assert ret.get_width() == pytest.approx(row.retrieval_part * 100, abs=1e-4)
            assert down.get_width() == pytest.approx(row.downstream_part * 100, abs=1e-4)
            # horizontal bars: positive parts stack rightwards from 0, negative ones leftwards
            if row.retrieval_part >= 0 and row.downstream_part >= 0:
                assert down.get_x() == pytest.approx(ret.get_width())
            elif row.downstream_part < 0:
                assert down.get_x() == pytest.approx(min(0.0, ret.get_width()))
            assert down.get_y() == ret.get_y()
        totals = [line for line in ax.get_lines() if line.get_marker() == "D"]
        assert len(totals) == 1
        np.testing.assert_allclose(sorted(totals[0].get_xdata()),
                                   sorted(here["gap"].to_numpy() * 100), atol=1e-4)
    empty = figures_analysis.plot_oracle_gap(pd.DataFrame(), None, None, threshold=HIGH)
    assert empty.axes[0].texts[0].get_text() == "no data"
