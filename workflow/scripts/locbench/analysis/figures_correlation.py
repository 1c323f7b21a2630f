"""The correlation figure (the paper's supplementary scatter plots): each task's accuracy
against P@k and R@k, one panel per dataset and subset, with the correlation coefficients of its
own points and their bootstrap intervals. The oracle and random bounds are drawn as references
(hollow markers) and are not points of any coefficient."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .figures import (_KEY, ACCURACY_LABEL, COEFFICIENT_LABELS, CORRELATION_COLUMNS,
                      DEFAULT_CORRELATION_TASKS, LOCALIZATION_COLUMNS, RETRIEVAL_COLUMNS,
                      TEXT_HEADROOM, _check_unique, _columns, _frame_panel, _ks, _legend,
                      _new_figure, _no_data, _resolve_feature, _restrict, _style_context,
                      _title, _universe, descriptor_order, descriptor_style, read_table,
                      save_figure, task_label, threshold_key, threshold_label)

# The coefficients drawn on a panel: those over every k (the paper's scatter plots pool k).
POOLED_SCOPE = "all k"


def correlation_points(localization, retrieval, task: str, method: str, feature: str | None,
                       threshold, relevance: str, metric: str) -> pd.DataFrame:
    """The scatter points of one task: localization accuracy at k joined with the retrieval
    metric at k on (dataset, subset, descriptor, k).

    Columns: dataset, subset, descriptor, k, retrieval (fraction), accuracy (fraction). Rows
    with a NaN on either side are dropped. ``feature`` None means "none" for Task 1 and the
    table's only feature for Task 2 (several features -> ValueError).
    """
    loc = read_table(localization, "localization", LOCALIZATION_COLUMNS)
    ret = read_table(retrieval, "retrieval", RETRIEVAL_COLUMNS)
    threshold = threshold_key(threshold)
    loc = loc[(loc["task"] == task) & (loc["method"] == method) & (loc["threshold"] == threshold)]
    feature = _resolve_feature(loc, task, feature)
    loc = loc[loc["feature"] == feature]
    ret = ret[(ret["relevance"] == relevance) & (ret["metric"] == metric)]
    what = f"{task}/{method}/{feature} at {threshold}"
    _check_unique(loc, f"localization table, {what}")
    _check_unique(ret, f"retrieval table, {relevance} {metric}")
    if len(loc) == 0 or len(ret) == 0:
        return pd.DataFrame({c: pd.Series(dtype=float if c in ("retrieval", "accuracy") else object)
                             for c in _KEY + ["retrieval", "accuracy"]})
    joined = loc[_KEY + ["accuracy"]].merge(ret[_KEY + ["value"]], on=_KEY, how="inner")
    joined = joined.rename(columns={"value": "retrieval"})
    joined["retrieval"] = pd.to_numeric(joined["retrieval"], errors="coerce")
    joined["accuracy"] = pd.to_numeric(joined["accuracy"], errors="coerce")
    joined = joined[np.isfinite(joined["retrieval"]) & np.isfinite(joined["accuracy"])]
    return joined[_KEY + ["retrieval", "accuracy"]].reset_index(drop=True)



def _fmt(value) -> str:
    value = float(value)
    return "n/a" if not math.isfinite(value) else f"{value:+.2f}"


def coefficient_text(rows: pd.DataFrame) -> str:
    """The text printed on a correlation panel: one line per coefficient with its CI."""
    if len(rows) == 0:
        return "no coefficients"
    lines = []
    for name, label in COEFFICIENT_LABELS:
        row = rows[rows["coefficient"] == name]
        if len(row) == 0:
            continue
        row = row.iloc[0]
        lines.append(f"{label} {_fmt(row['value'])} [{_fmt(row['ci_low'])}, {_fmt(row['ci_high'])}]")
    first = rows.iloc[0]
    if "confidence" in rows.columns and "n_points" in rows.columns:
        conf = float(first["confidence"])
        lines.append(f"[{conf * 100:g}% CI], {int(first['n_points'])} points")
    return "\n".join(lines) if lines else "no coefficients"


def plot_correlation(localization_table, retrieval_table, correlation_table, out_pdf, out_png,
                     threshold, relevance: str = "covisibility",
                     tasks=None, feature: str | None = None, descriptors=None,
                     bounds=("oracle", "random")) -> Figure:
    """Localization accuracy vs retrieval metric (the supplementary scatter plots).

    ``tasks``: (task, method) pairs, default Task 1 CSI, Task 2a local-sfm, Task 2b global-sfm
    (those present in the localization table). Rows: for each task a P@k row then an R@k row;
    columns: dataset / subset. A point per (descriptor, k): x = the retrieval metric at k
    under ``relevance``, y = accuracy (%) at k within ``threshold``; colour = descriptor,
    marker size grows with k. Each panel prints the Pearson / Spearman / Kendall coefficients
    of its own (dataset, subset, task, metric) row group of the correlation table with the
    bootstrap CI, so no coefficient is pooled over datasets. ``bounds`` are drawn hollow, as
    references: the table's coefficients leave them out.
    """
    loc = _restrict(read_table(localization_table, "localization", LOCALIZATION_COLUMNS),
                    descriptors)
    ret = _restrict(read_table(retrieval_table, "retrieval", RETRIEVAL_COLUMNS), descriptors)
    corr = read_table(correlation_table, "correlation", CORRELATION_COLUMNS)
    universe = _universe(loc, ret, descriptors=descriptors)
    key = threshold_key(threshold)
    if tasks is None:
        present = set(zip(loc["task"], loc["method"]))
        tasks = [t for t in DEFAULT_CORRELATION_TASKS if t in present] or list(DEFAULT_CORRELATION_TASKS)
    tasks = [(str(t), str(m)) for t, m in tasks]

    rows = []  # (task, method, feature, metric, points)
    for task, method in tasks:
        task_loc = loc[(loc["task"] == task) & (loc["method"] == method)]
        feat = _resolve_feature(task_loc, task, feature if task != "task1" else None)
        for metric in ("P@k", "R@k"):
            points = correlation_points(loc, ret, task, method, feat, key, relevance, metric)
            rows.append((task, method, feat, metric, points))
    panels = _columns(*[p for *_, p in rows])
    ks = _ks(*[p for *_, p in rows])
    size = {k: 14.0 + 16.0 * i for i, k in enumerate(ks)}

    with _style_context():
        fig, axes = _new_figure(len(rows), len(panels))
        drawn = set()
        for r, (task, method, feat, metric, points) in enumerate(rows):
            for c, panel in enumerate(panels):
                ax = axes[r, c]
                here = points[(points["dataset"] == panel[0]) & (points["subset"] == panel[1])]
                for descriptor in descriptor_order(here["descriptor"]):
                    d = here[here["descriptor"] == descriptor].sort_values("k")
                    style = descriptor_style(descriptor, universe)
                    reference = descriptor in bounds
                    ax.scatter(d["retrieval"].to_numpy(np.float64),
                               d["accuracy"].to_numpy(np.float64) * 100.0,
                               s=[size[int(k)] for k in d["k"]],
                               facecolors="none" if reference else style["color"],
                               edgecolors=style["color"] if reference else "white",
                               linewidths=0.9 if reference else 0.4, label=style["label"],
                               zorder=2 if reference else 3)
                    drawn.add(descriptor)
                if len(here) == 0:
                    _no_data(ax)
                group = corr[(corr["dataset"] == panel[0]) & (corr["subset"] == panel[1])
                             & (corr["task"] == task) & (corr["method"] == method)
                             & (corr["feature"] == feat) & (corr["threshold"] == key)
                             & (corr["relevance"] == relevance) & (corr["metric"] == metric)
                             & (corr["scope"] == POOLED_SCOPE if "scope" in corr.columns
                                else True)]
                if len(here):
                    # Headroom above the points for the coefficients, so they never hide one.
                    ax.autoscale_view()
                    low, high = ax.get_ylim()
                    ticks = [t for t in ax.get_yticks() if low <= t <= high]
                    ax.set_ylim(low, low + (high - low) / (1.0 - TEXT_HEADROOM))
                    ax.set_yticks(ticks)  # no tick labels in the headroom (e.g. 120 %)
                if len(here) or len(group):
                    ax.text(0.02, 0.98, coefficient_text(group), transform=ax.transAxes,
                            ha="left", va="top", fontsize=6, family="monospace",
                            bbox={"facecolor": "white", "alpha": 0.75, "edgecolor": "none",
                                  "pad": 1.5})
                _frame_panel(ax, r, c, len(rows), _title(panel),
                             f"{task_label(task, method, feat)}\n{ACCURACY_LABEL}")
                ax.set_xlabel(metric)  # P@k and R@k rows alternate: every x axis says which
        k_handles = [Line2D([], [], linestyle="none", marker="o", markerfacecolor="none",
                            markeredgecolor="#000000", markersize=math.sqrt(size[k]),
                            label=f"k={k}") for k in ks]
        _legend(fig, drawn, universe, extra=k_handles, lines=False)
        fig.suptitle(f"Localization accuracy within {threshold_label(key)} vs retrieval metrics "
                     f"({relevance} relevance)\nhollow markers: the bounds, references "
                     "outside the coefficients")
    save_figure(fig, out_pdf, out_png)
    return fig
