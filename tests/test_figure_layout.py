"""Every figure the workflow makes is readable: no two texts overlap, none leaves the figure.

The figures are drawn by the stage functions the rules call (locbench.stages.figures), with
the parameters workflow/rules/figures.smk passes, from CSV tables shaped like the embedded
default's grid (config/config.yaml: its datasets with their subsets, descriptors, features,
Task 1 methods, k and thresholds) and like a grid with twice the descriptors (the
post-processed rankings and sweeps to come), built by the workflow's own table code
(tests/helpers/figure_tables.py). The loss curves are drawn as stages.training labels them.

The texts are collected while the PNG is written, so their boxes are those of the file the
rule writes (Agg, at the PNG's dpi): every Text artist the renderer draws -- tick labels of
every axis (secondary ones included), axis labels, titles, the suptitle, legend entries and
texts over the plotting areas ("no data", coefficients, annotations) -- with a non-blank
string. Two of them overlap when their boxes intersect by more than ``TOLERANCE_PX`` in both
directions; tick labels of one axis are no exception (crowded labels are unreadable labels),
nor are texts inside a panel. No pair is exempt: matplotlib stacks the lines of a legend or a
multi-line label inside one Text or apart from each other, never on top.
"""
from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
from tools.harness.defaults import config
from helpers.figure_tables import difficulty_curves_table, grid_tables, write_tables
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text

from locbench.stages import figures as stages
from locbench.synthetic.scene import SUBSETS
from locbench.global_descriptors.training import plot_loss_curves

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

TOLERANCE_PX = 1.0
# The figures' own parameters, as workflow/rules/figures.smk passes them.
THRESHOLD = "5m,10deg"
TASK2_THRESHOLDS = ["0.25m,2deg", "5m,10deg"]
RELEVANCE = "covisibility"
# Names of the rankings and sweeps to come, for the grid with twice the descriptors.
MORE_DESCRIPTORS = ["densevlad-64", "netvlad-init", "fusion-mean", "fusion-rrf",
                    "rerank-sift-20", "diverse-mmr", "adaptive-gap", "gem-gldv2"]


# ----------------------------------------------------------------------------- the check

@contextlib.contextmanager
def drawn_texts():
    """Record every Text drawn in the block: (text, its window extent when drawn, the
    canvas's (width, height) in pixels). Annotations, tick labels and legend entries all
    draw through Text.draw."""
    records = {}
    original = Text.draw

    def draw(self, renderer):
        result = original(self, renderer)
        if renderer is not None and self.get_visible() and self.get_text().strip():
            records[id(self)] = (self, self.get_window_extent(renderer),
                                 renderer.get_canvas_width_height())
        return result

    Text.draw = draw
    try:
        yield records
    finally:
        Text.draw = original


def _all_axes(fig):
    out = []
    for ax in fig.axes:
        out.append((ax, f"panel {ax.get_title()!r}"))
        out += [(child, f"secondary axis of panel {ax.get_title()!r}") for child in ax.child_axes]
    return out


def roles(fig) -> dict[int, str]:
    """id(text) -> what it is, for the failure messages."""
    found = {}
    for ax, where in _all_axes(fig):
        found[id(ax.title)] = f"title of {where}"
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            found[id(axis.label)] = f"{name} label of {where}"
            found[id(axis.get_offset_text())] = f"{name} offset text of {where}"
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                found[id(tick.label1)] = found[id(tick.label2)] = f"{name} tick label of {where}"
        for text in ax.texts:
            found[id(text)] = f"text in {where}"
    for legend in fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]:
        found[id(legend.get_title())] = "legend title"
        for text in legend.get_texts():
            found[id(text)] = "legend entry"
    for text in fig.texts:
        found[id(text)] = "figure text"
    return found


def _box(b) -> str:
    return f"({b.x0:.1f}, {b.y0:.1f}, {b.x1:.1f}, {b.y1:.1f})"


def layout_problems(name: str, fig: Figure, records: dict) -> list[str]:
    """Every pair of overlapping texts and every text outside the figure, one line each."""
    role = roles(fig)
    suptitle = fig.get_suptitle()
    items = []
    for text, box, (width, height) in records.values():
        what = role.get(id(text)) or ("suptitle" if text.axes is None and text.get_text() ==
                                      suptitle else type(text).__name__)
        if text.get_rotation() % 90:
            # The check compares axis-aligned boxes, which only bound a text turned by a
            # multiple of 90 degrees tightly.
            raise AssertionError(f"{name}: {what} {text.get_text()!r} is turned by "
                                 f"{text.get_rotation()} degrees; the layout check needs "
                                 "multiples of 90")
        items.append((what, text.get_text(), box, width, height))
    problems = []
    for what, string, box, width, height in items:
        if (box.x0 < -TOLERANCE_PX or box.y0 < -TOLERANCE_PX or box.x1 > width + TOLERANCE_PX
                or box.y1 > height + TOLERANCE_PX):
            problems.append(f"{name}: {what} {string!r} {_box(box)} leaves the figure "
                            f"(0, 0, {width}, {height})")
    for i, (what_a, a, box_a, *_) in enumerate(items):
        for what_b, b, box_b, *_ in items[i + 1:]:
            dx = min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0)
            dy = min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0)
            if dx > TOLERANCE_PX and dy > TOLERANCE_PX:
                problems.append(f"{name}: {what_a} {a!r} {_box(box_a)} overlaps {what_b} {b!r} "
                                f"{_box(box_b)} by {dx:.1f} x {dy:.1f} px")
    return problems


def check_layout(name: str, fig: Figure, records: dict, limit: int = 30) -> None:
    problems = layout_problems(name, fig, records)
    shown = problems[:limit] + ([f"... and {len(problems) - limit} more"]
                                if len(problems) > limit else [])
    assert not problems, f"{len(problems)} layout problem(s):\n" + "\n".join(shown)


# ----------------------------------------------------------------------------- the check, checked

def test_the_check_finds_overlaps_and_texts_off_the_figure(tmp_path):
    fig = Figure(figsize=(3, 2), layout="constrained")
    ax = fig.subplots()
    ax.set_title("panel")
    ax.text(0.5, 0.5, "first", transform=ax.transAxes)
    ax.text(0.52, 0.5, "second", transform=ax.transAxes)
    ax.set_xticks([0.5, 0.51], ["a long tick label", "another long one"])
    fig.text(0.98, 0.5, "far too long to fit")
    FigureCanvasAgg(fig)
    with drawn_texts() as records:
        fig.savefig(tmp_path / "bad.png", dpi=100)
    problems = layout_problems("bad", fig, records)
    assert any("text in panel 'panel' 'first'" in p and "'second'" in p for p in problems)
    assert any("x tick label of panel 'panel' 'a long tick label'" in p
               and "'another long one'" in p for p in problems)
    assert any("figure text 'far too long to fit'" in p and "leaves the figure (0, 0, 300, 200)"
               in p for p in problems)
    assert len(problems) == 3
    # Apart, inside: nothing to report (the title and the tick labels are drawn too).
    ax.texts[1].set_position((0.52, 0.2))
    ax.set_xticks([0.2, 0.8], ["a", "b"])
    fig.texts[0].set_x(0.1)
    with drawn_texts() as records:
        fig.savefig(tmp_path / "good.png", dpi=100)
    assert layout_problems("good", fig, records) == []
    assert {t.get_text() for t, *_ in records.values()} >= {"panel", "first", "second", "a",
                                                            "b", "far too long to fit"}


# ----------------------------------------------------------------------------- the grids

def _default_grid():
    cfg = config()
    grid = cfg["grid"]
    datasets = {d: SUBSETS[cfg["datasets"][d]["scene"]] for d in grid["datasets"]}
    ks = {"retrieval": grid["k"]["retrieval"], **{t: grid["k"][t] for t in grid["tasks"]}}
    return {"datasets": datasets, "descriptors": list(grid["descriptors"]),
            "features": list(grid["features"]), "task1_methods": list(grid["task1_methods"]),
            "ks": ks, "thresholds": [tuple(t) for t in cfg["evaluation"]["thresholds"]]}


GRIDS = {"default": [], "twice-the-descriptors": MORE_DESCRIPTORS}


@pytest.fixture(scope="module", params=list(GRIDS))
def grid(request, tmp_path_factory):
    shape = _default_grid()
    shape["descriptors"] += GRIDS[request.param]
    assert len(shape["descriptors"]) == 8 * (2 if GRIDS[request.param] else 1)
    tables = grid_tables(**shape, analysed=[THRESHOLD])
    folder = tmp_path_factory.mktemp(request.param)
    paths = write_tables(tables, folder)
    # The difficulty curves of a sweep of each kind (config/sweeps.yaml), at the loosest
    # threshold, over the same descriptors.
    paths["difficulty_curves"] = str(folder / "difficulty_curves.csv")
    difficulty_curves_table(shape["descriptors"], shape["features"], shape["ks"],
                            THRESHOLD).to_csv(paths["difficulty_curves"], index=False)
    return {"name": request.param, "shape": shape, "paths": paths, "folder": folder}


def _figure_calls(shape, paths):
    """name -> (stage function, its arguments but the files), as the rules call them."""
    # FIGURE_DESCRIPTORS of figures.smk: the grid's descriptors, sorted.
    descriptors = sorted(shape["descriptors"])
    bounds = [d for d in ("oracle", "random") if d in descriptors]
    calls = {
        "retrieval": (stages.figure_retrieval, {"retrieval": paths["retrieval"],
                                                "descriptors": descriptors,
                                                "relevance": RELEVANCE}),
        "relevance": (stages.figure_relevance, {"retrieval": paths["retrieval"],
                                                "descriptors": descriptors}),
        "task1_pose_approximation": (stages.figure_task1, {
            "localization": paths["localization"], "descriptors": descriptors,
            "methods": shape["task1_methods"], "threshold": THRESHOLD}),
        "correlation": (stages.figure_correlation, {
            "localization": paths["localization"], "retrieval": paths["retrieval"],
            "correlation": paths["correlation"], "descriptors": descriptors, "bounds": bounds,
            "relevance": RELEVANCE, "threshold": THRESHOLD, "feature": shape["features"][0]}),
        "predictiveness": (stages.figure_predictiveness, {
            "predictiveness": paths["predictiveness"], "threshold": THRESHOLD}),
        "failures": (stages.figure_failures, {"failures": paths["failures"],
                                              "threshold": THRESHOLD, "relevance": RELEVANCE}),
        "oracle_gap": (stages.figure_oracle_gap, {"oracle_gap": paths["oracle_gap"],
                                                  "threshold": THRESHOLD,
                                                  "relevance": RELEVANCE}),
        "cost_accuracy": (stages.figure_cost_accuracy, {
            "cost_per_query": paths["cost_per_query"], "threshold": THRESHOLD,
            "bounds": bounds}),
        "difficulty": (stages.figure_difficulty, {"curves": paths["difficulty_curves"],
                                                  "descriptors": descriptors}),
    }
    for task, stem in (("task2a", "task2a_local_sfm"), ("task2b", "task2b_global_map")):
        for feature in shape["features"]:
            calls[f"{stem}_{feature}"] = (stages.figure_task2, {
                "localization": paths["localization"], "descriptors": descriptors,
                "task": task, "feature": feature, "thresholds": TASK2_THRESHOLDS})
    return calls


FIGURES = list(_figure_calls(_default_grid(), {name: "" for name in (
    "retrieval", "localization", "correlation", "failures", "oracle_gap", "predictiveness",
    "cost_per_query", "difficulty_curves")}))


def draw_figure(call, arguments, png, monkeypatch):
    """Run the stage as the rule does and return (its Figure, the texts drawn into its PNG).
    No PDF: it is drawn from the same layout, and the check needs one drawing."""
    drawn = []
    monkeypatch.setattr(stages, "_done", lambda pdf, figure: drawn.append(figure))
    with drawn_texts() as records:
        call(**arguments, pdf=None, png=str(png))
    assert len(drawn) == 1 and png.read_bytes().startswith(b"\x89PNG")
    return drawn[0], records


@pytest.mark.parametrize("figure", FIGURES)
def test_no_text_overlaps_or_leaves_the_figure(grid, figure, monkeypatch):
    call, arguments = _figure_calls(grid["shape"], grid["paths"])[figure]
    png = grid["folder"] / f"{figure}.png"
    fig, records = draw_figure(call, arguments, png, monkeypatch)
    texts = {t.get_text() for t, *_ in records.values()}
    # The check saw the figure's texts: its suptitle and every panel title.
    assert fig.get_suptitle() in texts
    assert {ax.get_title() for ax in fig.axes} <= texts
    check_layout(f"{figure} ({grid['name']})", fig, records)


def _history(objective: str, epochs: int = 12) -> list[dict]:
    """A loss history with the columns train.py writes for ``objective``."""
    parts = ({"triplet": 0.2, "violating": 0.3} if objective == "place-recognition"
             else {"listwise": 0.3, "task1": 0.5, "task1_position_m": 4.0})
    history = []
    for epoch in range(epochs + 1):
        decay = math.exp(-epoch / 4)
        entry = {"epoch": epoch, "loss": float(np.sum(list(parts.values())[:2])) * decay,
                 "queries": 60, **{k: v * decay for k, v in parts.items()}}
        if epoch:
            entry["running_loss"] = entry["loss"] * 1.1
        history.append(entry)
    return history


# The labels of stages.training: "<descriptor> (<objective>)" for the default's two trained
# descriptors, "<descriptor> fine-tuned on <dataset>" for a fine-tuning.
LOSS_FIGURES = {"netvlad-pr (place-recognition)": "place-recognition",
                "netvlad-loc (localization)": "localization",
                "netvlad-loc fine-tuned on synthetic-handheld": "localization"}


@pytest.mark.parametrize("label", list(LOSS_FIGURES))
def test_loss_curves_have_no_text_overlaps(label, tmp_path):
    png = tmp_path / "loss.png"
    with drawn_texts() as records:
        fig = plot_loss_curves({label: _history(LOSS_FIGURES[label])}, None, png)
    assert label in {t.get_text() for t, *_ in records.values()}
    check_layout(f"loss curves {label!r}", fig, records)
