"""The paper's figures: read back what was drawn (layout, lines, colours, values, text, files).

The tables are built the way the workflow builds them: per-query retrieval hits and
localization successes are drawn for two datasets (one with day / night subsets), three
descriptors (netvlad, oracle, random) and k = 1, 2, 5, 10; P@k, R@k and accuracies are their
means per subset (the localization table also has the subset "all", as the evaluation adds it),
and the correlation table comes from the real ``locbench.analysis.correlation.correlation_table``.
"""
from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PathCollection
from matplotlib.colors import to_hex

from locbench.analysis import correlation, figures, figures_correlation
from locbench.analysis.figures import descriptor_style

DESCRIPTORS = ["netvlad", "oracle", "random"]
QUALITY = {"netvlad": 0.45, "oracle": 0.9, "random": 0.08}
KS = [1, 2, 5, 10]
THRESHOLDS = ["0.25m,2deg", "0.5m,5deg", "5m,10deg"]
# What the workflow shows (config section figures' defaults); the library has no default.
LOW = "5m,10deg"
TASK2_ROWS = ("0.25m,2deg", "5m,10deg")
# dataset -> (subset of each query); "indoor" has only the implicit "all"
DATASETS = {"handheld": ["day"] * 14 + ["night"] * 10, "indoor": ["all"] * 16}
TASKS = [("task1", "ewb", "none"), ("task1", "bdi", "none"), ("task1", "csi", "none"),
         ("task2b", "global-sfm", "r2d2"), ("task2b", "global-sfm", "sift")]
COLUMNS = [("handheld", "day"), ("handheld", "night"), ("indoor", "all")]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _subsets_of(dataset):
    names = list(dict.fromkeys(DATASETS[dataset]))
    return names


@pytest.fixture(scope="module")
def tables():
    rng = np.random.default_rng(7)
    ret_rows, loc_rows, records = [], [], []
    for dataset, query_subsets in DATASETS.items():
        q = len(query_subsets)
        query_subsets = np.array(query_subsets)
        for descriptor in DESCRIPTORS:
            ranked_relevant = rng.random((q, max(KS))) < QUALITY[descriptor]
            noise = rng.random((q, len(TASKS), len(THRESHOLDS)))
            for k in KS:
                hits = ranked_relevant[:, :k].sum(axis=1)
                per_query = {"P@k": hits / k, "R@k": (hits > 0).astype(float)}
                first = np.argmax(ranked_relevant, axis=1)
                for t, (task, method, feature) in enumerate(TASKS):
                    if task == "task1" and descriptor in ("oracle", "random") and method != "ewb":
                        continue  # the bounds have no vectors for BDI / CSI
                    for h, threshold in enumerate(THRESHOLDS):
                        # looser threshold -> more localized; more likely when a relevant
                        # image is retrieved early
                        p = (0.15 + 0.25 * h) * (hits > 0) * (1.0 - 0.05 * first) + 0.03
                        localized = (noise[:, t, h] < p).astype(float)
                        subsets = _subsets_of(dataset)
                        for subset in subsets + ([] if subsets == ["all"] else ["all"]):
                            mask = (query_subsets == subset) if subset != "all" else np.ones(q, bool)
                            loc_rows.append({
                                "dataset": dataset, "subset": subset, "descriptor": descriptor,
                                "feature": feature, "task": task, "method": method, "k": k,
                                "threshold": threshold, "accuracy": localized[mask].mean(),
                                "median_position_error_m": 1.0,
                                "median_rotation_error_deg": 1.0, "n_queries": int(mask.sum())})
                        for subset in _subsets_of(dataset):
                            mask = query_subsets == subset
                            for metric, values in per_query.items():
                                records.append({
                                    "dataset": dataset, "subset": subset, "task": task,
                                    "method": method, "feature": feature,
                                    "threshold": threshold, "relevance": "covisibility",
                                    "metric": metric, "descriptor": descriptor, "k": k,
                                    "retrieval": values[mask], "localized": localized[mask]})
                for relevance, shift in (("covisibility", 0.0), ("pose", 0.1)):
                    # the evaluation's "all" rows are in this table too: the figures drop them
                    for subset in _subsets_of(dataset) + (["all"] if dataset == "handheld" else []):
                        mask = (query_subsets == subset) if subset != "all" else np.ones(q, bool)
                        for metric, values in per_query.items():
                            value = min(1.0, values[mask].mean() + (shift if relevance == "pose" else 0))
                            ret_rows.append({
                                "dataset": dataset, "subset": subset, "descriptor": descriptor,
                                "relevance": relevance, "k": k, "metric": metric,
                                "value": value, "n_queries": int(mask.sum()),
                                "n_without_relevant": 0})
    corr = pd.DataFrame(correlation.correlation_table(records, n_boot=40, seed=0))
    return pd.DataFrame(ret_rows), pd.DataFrame(loc_rows), corr


def grid(fig):
    """{(row, col): axes} from the subplot specs, and the (rows, cols) shape."""
    cells = {}
    for ax in fig.axes:
        spec = ax.get_subplotspec()
        cells[(spec.rowspan.start, spec.colspan.start)] = ax
    shape = (max(r for r, _ in cells) + 1, max(c for _, c in cells) + 1)
    assert len(cells) == shape[0] * shape[1] == len(fig.axes)
    return cells, shape


def check_common(fig, shape, titles, drawn_descriptors):
    cells, got = grid(fig)
    assert got == shape
    for (r, c), ax in cells.items():
        assert ax.get_title() == titles[c]
        assert ax.get_legend() is None  # one legend, at figure level
    assert len(fig.legends) == 1
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:len(drawn_descriptors)] == [descriptor_style(d)["label"] for d in drawn_descriptors]
    return cells


def check_files(pdf, png):
    pdf_bytes, png_bytes = pdf.read_bytes(), png.read_bytes()
    assert pdf_bytes.startswith(b"%PDF-") and b"%%EOF" in pdf_bytes[-64:]
    assert png_bytes.startswith(PNG_MAGIC)
    assert len(pdf_bytes) > 8000 and len(png_bytes) > 20000
    assert not list(pdf.parent.glob(".*.part"))  # the temp files were renamed, none left over


def line_of(ax, descriptor):
    label = descriptor_style(descriptor)["label"]
    found = [line for line in ax.get_lines() if line.get_label() == label]
    assert len(found) == 1, f"{descriptor} in {ax.get_title()}"
    return found[0]


def check_line(line, descriptor, ks, values):
    style = descriptor_style(descriptor)
    assert to_hex(line.get_color()) == to_hex(style["color"])
    assert line.get_linestyle() == {"-": "-", "--": "--", ":": ":"}[style["linestyle"]]
    np.testing.assert_array_equal(line.get_xdata(), ks)
    np.testing.assert_allclose(line.get_ydata(), values, rtol=0, atol=1e-12)


TITLES = [f"{d} / {s}" for d, s in COLUMNS]


def test_descriptor_style_is_fixed_and_stable():
    assert to_hex(descriptor_style("oracle")["color"]) == "#000000"
    assert descriptor_style("oracle")["linestyle"] == "--"
    assert to_hex(descriptor_style("random")["color"]) == "#7f7f7f"
    assert descriptor_style("random")["linestyle"] == ":"
    usual = ["densevlad", "densevlad-mono", "gem", "netvlad", "apgem", "netvlad-vgg16", "delg",
             "oracle", "random"]
    colours = [to_hex(descriptor_style(n)["color"]) for n in usual]
    assert len(set(colours)) == len(usual)
    # other names: by sorted rank among the other names, whatever the order they are given in
    universe = ["zeta", "netvlad", "alpha", "mid"]
    a = [descriptor_style(n, universe)["color"] for n in ("alpha", "mid", "zeta")]
    b = [descriptor_style(n, list(reversed(universe)))["color"] for n in ("alpha", "mid", "zeta")]
    assert a == b and len(set(a)) == 3 and not set(map(to_hex, a)) & set(colours)
    assert descriptor_style("netvlad", universe) == descriptor_style("netvlad")
    assert figures.descriptor_order(["random", "zz", "oracle", "netvlad", "densevlad"]) == [
        "densevlad", "netvlad", "zz", "oracle", "random"]


def test_retrieval_figure(tables, tmp_path):
    ret, _, _ = tables
    pdf, png = tmp_path / "retrieval.pdf", tmp_path / "retrieval.png"
    fig = figures.plot_retrieval(ret, pdf, png)
    cells = check_common(fig, (2, 3), TITLES, DESCRIPTORS)
    for r, metric in enumerate(["P@k", "R@k"]):
        assert cells[(r, 0)].get_ylabel() == metric
        for c, (dataset, subset) in enumerate(COLUMNS):
            ax = cells[(r, c)]
            assert len(ax.get_lines()) == len(DESCRIPTORS)
            for descriptor in DESCRIPTORS:
                rows = ret[(ret.dataset == dataset) & (ret.subset == subset)
                           & (ret.descriptor == descriptor) & (ret.relevance == "covisibility")
                           & (ret.metric == metric)].sort_values("k")
                check_line(line_of(ax, descriptor), descriptor, KS, rows.value.to_numpy())
    for c in range(3):
        assert cells[(1, c)].get_xlabel() == "k (retrieved images)"
    check_files(pdf, png)


def test_relevance_figure(tables, tmp_path):
    ret, _, _ = tables
    fig = figures.plot_relevance(ret, tmp_path / "rel.pdf", tmp_path / "rel.png")
    cells = check_common(fig, (4, 3), TITLES, DESCRIPTORS)
    rows = [("P@k", "covisibility"), ("P@k", "pose"), ("R@k", "covisibility"), ("R@k", "pose")]
    for r, (metric, relevance) in enumerate(rows):
        assert cells[(r, 0)].get_ylabel() == f"{metric} ({relevance})"
        for c, (dataset, subset) in enumerate(COLUMNS):
            sel = ret[(ret.dataset == dataset) & (ret.subset == subset) & (ret.metric == metric)
                      & (ret.relevance == relevance) & (ret.descriptor == "netvlad")]
            check_line(line_of(cells[(r, c)], "netvlad"), "netvlad", KS,
                       sel.sort_values("k").value.to_numpy())
    check_files(tmp_path / "rel.pdf", tmp_path / "rel.png")


def test_task1_figure(tables, tmp_path):
    _, loc, _ = tables
    pdf, png = tmp_path / "task1.pdf", tmp_path / "task1.png"
    fig = figures.plot_task1(loc, pdf, png, threshold=LOW)
    cells = check_common(fig, (3, 3), TITLES, DESCRIPTORS)
    for r, method in enumerate(["ewb", "bdi", "csi"]):
        assert cells[(r, 0)].get_ylabel() == f"{method.upper()}\naccuracy (%)"
        expected = DESCRIPTORS if method == "ewb" else ["netvlad"]  # bounds: EWB only
        for c, (dataset, subset) in enumerate(COLUMNS):
            ax = cells[(r, c)]
            assert len(ax.get_lines()) == len(expected)
            for descriptor in expected:
                rows = loc[(loc.dataset == dataset) & (loc.subset == subset)
                           & (loc.descriptor == descriptor) & (loc.task == "task1")
                           & (loc.method == method) & (loc.threshold == "5m,10deg")]
                check_line(line_of(ax, descriptor), descriptor, KS,
                           100 * rows.sort_values("k").accuracy.to_numpy())
    assert cells[(2, 1)].get_xlabel() == "k (retrieved images)"
    assert "(5 m, 10\u00b0)" in fig.get_suptitle()
    check_files(pdf, png)
    # another threshold draws other values
    fig = figures.plot_task1(loc, None, None, threshold=(0.5, 5))  # layout only: no files
    rows = loc[(loc.dataset == "indoor") & (loc.descriptor == "oracle") & (loc.method == "ewb")
               & (loc.threshold == "0.5m,5deg")].sort_values("k")
    np.testing.assert_allclose(line_of(grid(fig)[0][(0, 2)], "oracle").get_ydata(),
                               100 * rows.accuracy.to_numpy())


def test_task2_figure_per_feature(tables, tmp_path):
    _, loc, _ = tables
    thresholds = ("0.25m,2deg", "5m,10deg")
    for feature in ("r2d2", "sift"):
        pdf, png = tmp_path / f"task2b_{feature}.pdf", tmp_path / f"task2b_{feature}.png"
        fig = figures.plot_task2(loc, "task2b", feature, pdf, png, thresholds=thresholds)
        cells = check_common(fig, (2, 3), TITLES, DESCRIPTORS)
        assert cells[(0, 0)].get_ylabel() == "accuracy (%)\n(0.25 m, 2\u00b0)"
        assert cells[(1, 0)].get_ylabel() == "accuracy (%)\n(5 m, 10\u00b0)"
        assert feature in fig.get_suptitle()
        for r, threshold in enumerate(thresholds):
            for c, (dataset, subset) in enumerate(COLUMNS):
                ax = cells[(r, c)]
                assert len(ax.get_lines()) == 3
                for descriptor in DESCRIPTORS:
                    rows = loc[(loc.dataset == dataset) & (loc.subset == subset)
                               & (loc.descriptor == descriptor) & (loc.task == "task2b")
                               & (loc.feature == feature) & (loc.threshold == threshold)]
                    check_line(line_of(ax, descriptor), descriptor, KS,
                               100 * rows.sort_values("k").accuracy.to_numpy())
        check_files(pdf, png)
    with pytest.raises(ValueError, match="several local features"):
        figures.plot_task2(loc, "task2b", None, tmp_path / "x.pdf", tmp_path / "x.png",
                           thresholds=TASK2_ROWS)
    with pytest.raises(ValueError, match="task must be"):
        figures.plot_task2(loc, "task3", "r2d2", tmp_path / "x.pdf", tmp_path / "x.png",
                           thresholds=TASK2_ROWS)


def test_correlation_points_join(tables):
    ret, loc, corr = tables
    points = figures_correlation.correlation_points(loc, ret, "task2b", "global-sfm", "r2d2", "5m,10deg",
                                        "covisibility", "R@k")
    # (dataset, subset) x 3 descriptors x 4 k, joined: handheld day / night / all (this
    # retrieval table has "all" rows too; only the figure drops that column) and indoor all
    assert len(points) == 4 * 3 * 4
    row = points[(points.dataset == "handheld") & (points.subset == "night")
                 & (points.descriptor == "oracle") & (points.k == 5)].iloc[0]
    r = ret[(ret.dataset == "handheld") & (ret.subset == "night") & (ret.descriptor == "oracle")
            & (ret.k == 5) & (ret.metric == "R@k") & (ret.relevance == "covisibility")]
    a = loc[(loc.dataset == "handheld") & (loc.subset == "night") & (loc.descriptor == "oracle")
            & (loc.k == 5) & (loc.task == "task2b") & (loc.feature == "r2d2")
            & (loc.threshold == "5m,10deg")]
    assert row.retrieval == pytest.approx(r.value.item())
    assert row.accuracy == pytest.approx(a.accuracy.item())


def test_correlation_figure(tables, tmp_path):
    ret, loc, corr = tables
    pdf, png = tmp_path / "corr.pdf", tmp_path / "corr.png"
    tasks = [("task1", "ewb"), ("task2b", "global-sfm")]
    fig = figures_correlation.plot_correlation(loc, ret, corr, pdf, png, threshold=LOW,
                                               tasks=tasks, feature="r2d2")
    cells = check_common(fig, (4, 3), TITLES, DESCRIPTORS)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[3:] == [f"k={k}" for k in KS]
    rows = [(t, m, f, metric) for (t, m), f in zip(tasks, ["none", "r2d2"]) for metric in ("P@k", "R@k")]
    for r, (task, method, feature, metric) in enumerate(rows):
        points = figures_correlation.correlation_points(loc, ret, task, method, feature, "5m,10deg",
                                            "covisibility", metric)
        assert cells[(r, 0)].get_ylabel().endswith("accuracy (%)")
        for c, (dataset, subset) in enumerate(COLUMNS):
            ax = cells[(r, c)]
            assert ax.get_xlabel() == metric
            scatters = [a for a in ax.collections if isinstance(a, PathCollection)]
            assert len(scatters) == 3
            for sc in scatters:
                descriptor = {descriptor_style(d)["label"]: d for d in DESCRIPTORS}[sc.get_label()]
                colour = to_hex(descriptor_style(descriptor)["color"])
                if descriptor in ("oracle", "random"):  # references: hollow, outside the stats
                    assert len(sc.get_facecolor()) == 0 or sc.get_facecolor()[0][3] == 0
                    assert to_hex(sc.get_edgecolor()[0]) == colour
                else:
                    assert to_hex(sc.get_facecolor()[0]) == colour
                expected = points[(points.dataset == dataset) & (points.subset == subset)
                                  & (points.descriptor == descriptor)].sort_values("k")
                np.testing.assert_allclose(sc.get_offsets()[:, 0], expected.retrieval)
                np.testing.assert_allclose(sc.get_offsets()[:, 1], 100 * expected.accuracy)
                sizes = sc.get_sizes()
                assert len(sizes) == len(KS) and np.all(np.diff(sizes) > 0)  # grows with k
            text = "\n".join(t.get_text() for t in ax.texts)
            group = corr[(corr.dataset == dataset) & (corr.subset == subset) & (corr.task == task)
                         & (corr.method == method) & (corr.feature == feature)
                         & (corr.threshold == "5m,10deg") & (corr.metric == metric)]
            assert len(group) == 3
            for _, g in group.iterrows():
                label = dict(figures.COEFFICIENT_LABELS)[g.coefficient]
                assert f"{label} {g.value:+.2f} [{g.ci_low:+.2f}, {g.ci_high:+.2f}]" in text
            assert f"{int(group.n_points.iloc[0])} points" in text
    # the coefficients on a panel are the correlation module's own, over the plotted points
    pts = figures_correlation.correlation_points(loc, ret, "task2b", "global-sfm", "r2d2", "5m,10deg",
                                     "covisibility", "R@k")
    here = pts[(pts.dataset == "handheld") & (pts.subset == "day")]
    pearson = corr[(corr.dataset == "handheld") & (corr.subset == "day") & (corr.task == "task2b")
                   & (corr.feature == "r2d2") & (corr.threshold == "5m,10deg")
                   & (corr.metric == "R@k") & (corr.coefficient == "pearson")]
    assert pearson.value.item() == pytest.approx(np.corrcoef(here.retrieval, here.accuracy)[0, 1])
    check_files(pdf, png)


def test_correlation_defaults_pick_present_tasks(tables, tmp_path):
    ret, loc, corr = tables
    fig = figures_correlation.plot_correlation(loc, ret, corr, None, None, threshold=LOW,
                                               feature="r2d2")
    cells, shape = grid(fig)
    # task1 CSI and task2b global-sfm are in the table, task2a is not
    assert shape == (4, 3)
    assert cells[(0, 0)].get_ylabel().startswith("Task 1 CSI")
    assert cells[(2, 0)].get_ylabel().startswith("Task 2b")
    # Task 1 CSI ran for netvlad only
    assert len([a for a in cells[(0, 0)].collections if isinstance(a, PathCollection)]) == 1


def test_empty_tables_give_no_data_panels(tmp_path):
    empty = pd.DataFrame()
    calls = {
        "retrieval": lambda a, b: figures.plot_retrieval(empty, a, b),
        "relevance": lambda a, b: figures.plot_relevance(empty, a, b),
        "task1": lambda a, b: figures.plot_task1(empty, a, b, threshold=LOW),
        "task2": lambda a, b: figures.plot_task2(empty, "task2a", "r2d2", a, b,
                                                 thresholds=TASK2_ROWS),
        "correlation": lambda a, b: figures_correlation.plot_correlation(empty, empty, empty, a, b,
                                                                         threshold=LOW),
    }
    for name, call in calls.items():
        pdf, png = tmp_path / f"{name}.pdf", tmp_path / f"{name}.png"
        fig = call(pdf, png)
        for ax in fig.axes:
            assert not ax.get_lines() and not ax.collections
            assert "no data" in [t.get_text() for t in ax.texts]
        assert pdf.read_bytes().startswith(b"%PDF-") and png.read_bytes().startswith(PNG_MAGIC)


def test_partial_data_marks_only_the_empty_panel(tables, tmp_path):
    _, loc, _ = tables
    # no Task 1 result for indoor with CSI: that panel says so, the others are drawn
    cut = loc[~((loc.dataset == "indoor") & (loc.method == "csi"))]
    fig = figures.plot_task1(cut, None, None, threshold=LOW)
    cells, _ = grid(fig)
    assert [t.get_text() for t in cells[(2, 2)].texts] == ["no data"]
    assert not cells[(2, 2)].get_lines() and len(cells[(2, 1)].get_lines()) == 1


def test_csv_paths_and_empty_csv(tables, tmp_path):
    ret, _, _ = tables
    path = tmp_path / "retrieval_metrics.csv"
    ret.to_csv(path, index=False)
    fig = figures.plot_retrieval(path, None, None)
    assert len(grid(fig)[0][(0, 0)].get_lines()) == 3
    empty = tmp_path / "empty.csv"
    empty.write_text("")  # what concatenating zero job tables writes
    fig = figures.plot_retrieval(empty, None, None)
    assert len(fig.axes) == 2
    with pytest.raises(FileNotFoundError, match="missing.csv"):
        figures.plot_retrieval(tmp_path / "missing.csv", tmp_path / "c.pdf", tmp_path / "c.png")


def test_bad_tables_are_named(tables, tmp_path):
    ret, loc, _ = tables
    with pytest.raises(ValueError, match=r"retrieval table: missing column\(s\) \['metric'\]"):
        figures.plot_retrieval(ret.drop(columns="metric"), tmp_path / "a.pdf", tmp_path / "a.png")
    doubled = pd.concat([loc, loc[(loc.task == "task1") & (loc.threshold == "5m,10deg")].iloc[:1]])
    with pytest.raises(ValueError, match="several rows for"):
        figures.plot_task1(doubled, tmp_path / "a.pdf", tmp_path / "a.png", threshold=LOW)
    with pytest.raises(ValueError, match="threshold '5m' is not"):
        figures.plot_task1(loc, tmp_path / "a.pdf", tmp_path / "a.png", threshold="5m")
    assert not (tmp_path / "a.pdf").exists()


@pytest.mark.slow
def test_same_tables_same_bytes(tables, tmp_path):
    ret, loc, corr = tables
    outputs = []
    for run in ("one", "two"):
        pdf, png = tmp_path / f"{run}.pdf", tmp_path / f"{run}.png"
        figures.plot_task2(loc, "task2b", "r2d2", pdf, png, thresholds=TASK2_ROWS)
        outputs.append((pdf.read_bytes(), png.read_bytes()))
    assert outputs[0][0] == outputs[1][0]
    assert outputs[0][1] == outputs[1][1]
    assert not re.search(rb"/CreationDate|/ModDate", outputs[0][0])
    assert b"tEXt" not in outputs[0][1]  # no Software / timestamp chunk
