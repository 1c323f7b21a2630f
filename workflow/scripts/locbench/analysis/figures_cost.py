"""The cost-accuracy figure: per dataset (rows) and task (columns), every cell's accuracy at
the threshold against its seconds per query (log axis), from the cost_per_query table
(``cost_accuracy``).

Every descriptor and post-processing is a data point per (Task 1 method or local feature, k),
coloured as in the other figures (``figures.descriptor_style``); the Pareto front over the
data points (``cost_accuracy.pareto_front``: each point on it is more accurate than every
cheaper one) is a grey step line through ringed points. The oracle and random bounds are
references: drawn with markers of their own (a star, a cross), never part of the front.
Conventions of ``figures.py``: a Figure without pyplot, its fixed style, one figure-level
legend, "no data" on an empty panel.
"""
from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from . import figures
from .cost_accuracy import COST_COLUMNS, pareto_front

BOUND_MARKERS = {"oracle": "*", "random": "X"}
FRONT_COLOUR = "#404040"
COST_LABEL = "seconds per query (log)"
TASKS = ("task1", "task2a", "task2b")


def _legend_handles(descriptors, universe, bounds) -> list:
    handles = []
    for d in figures.descriptor_order(descriptors):
        style = figures.descriptor_style(d, universe)
        marker = BOUND_MARKERS.get(d, "o") if d in bounds else "o"
        label = f"{style['label']} (bound)" if d in bounds else style["label"]
        handles.append(Line2D([], [], color=style["color"], marker=marker, linestyle="none",
                              markersize=6 if d in bounds else 4, label=label))
    handles.append(Line2D([], [], color=FRONT_COLOUR, drawstyle="steps-post", marker="o",
                          markerfacecolor="none", markersize=6, label="Pareto front"))
    return handles


def _panel(ax, rows, universe, bounds) -> bool:
    cost = rows["seconds_per_query"].to_numpy(np.float64)
    accuracy = rows["accuracy"].to_numpy(np.float64) * 100
    drawn = np.isfinite(cost) & np.isfinite(accuracy) & (cost > 0)
    if not drawn.any():
        figures._no_data(ax)
        return False
    descriptor = rows["descriptor"].to_numpy()
    is_bound = np.array([d in bounds for d in descriptor])
    for d in figures.descriptor_order(set(descriptor[drawn])):
        mine = drawn & (descriptor == d)
        style = figures.descriptor_style(d, universe)
        if d in bounds:
            ax.scatter(cost[mine], accuracy[mine], marker=BOUND_MARKERS.get(d, "P"), s=40,
                       color=style["color"], zorder=4, linewidths=0.5)
        else:
            ax.scatter(cost[mine], accuracy[mine], marker="o", s=12, color=style["color"],
                       alpha=0.8, zorder=3, linewidths=0)
    points = np.flatnonzero(drawn & ~is_bound)
    if len(points):
        front = points[pareto_front(cost[points], accuracy[points])]
        # A step line: from each front point the best accuracy holds until the next, dearer.
        ax.step(cost[front], accuracy[front], where="post", color=FRONT_COLOUR, linewidth=1,
                zorder=2)
        ax.scatter(cost[front], accuracy[front], marker="o", s=36, facecolors="none",
                   edgecolors=FRONT_COLOUR, linewidths=0.8, zorder=5)
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(numticks=4))
    ax.set_ylim(-5, 105)
    return True


def plot_cost_accuracy(cost_table, out_pdf, out_png, threshold: str,
                       bounds=("oracle", "random")) -> Figure:
    """Accuracy at ``threshold`` against seconds per query, per dataset and task (module
    docstring); returns the Figure, written to ``out_pdf`` / ``out_png`` (either None)."""
    frame = figures.read_table(cost_table, "cost per query", COST_COLUMNS)
    bounds = [str(b) for b in bounds]
    threshold = figures.threshold_key(threshold)
    if len(frame):
        frame = frame[frame["threshold"].map(figures.threshold_key) == threshold]
    datasets = list(dict.fromkeys(frame["dataset"])) or ["no data"]
    tasks = [t for t in TASKS if t in set(frame["task"])] or list(TASKS[:1])
    universe = sorted(set(frame["descriptor"]))
    with figures._style_context():
        width = max(figures.PANEL_SIZE[0] * len(tasks) + 0.6, 6.0)
        fig = Figure(figsize=(width, figures.PANEL_SIZE[1] * len(datasets) + 1.6),
                     layout="constrained")
        axes = fig.subplots(len(datasets), len(tasks), squeeze=False)
        drawn = set()
        for r, dataset in enumerate(datasets):
            for c, task in enumerate(tasks):
                ax = axes[r][c]
                rows = frame[(frame["dataset"] == dataset) & (frame["task"] == task)]
                if _panel(ax, rows, universe, bounds):
                    drawn |= set(rows["descriptor"])
                ax.set_title(f"{dataset} / {figures.TASK_LABELS.get(task, task)}")
                if c == 0:
                    ax.set_ylabel(figures.ACCURACY_LABEL)
                if r == len(datasets) - 1:
                    ax.set_xlabel(COST_LABEL)
        fig.suptitle(f"Accuracy within {figures.threshold_label(threshold)} against cost per "
                     "query (every method, feature and k; bounds as references)")
        if drawn:
            handles = _legend_handles(drawn, universe, bounds)
            fig.legend(handles=handles, loc="outside lower center",
                       ncols=max(1, min(len(handles), int(width / 1.8))), frameon=False)
    figures.save_figure(fig, out_pdf, out_png)
    return fig
