"""Figures of the per-query analyses: failure causes, the oracle gap, predictiveness.

Conventions of ``figures.py``: Figure without pyplot, drawn and saved under its fixed style so
that the same table gives the same PDF / PNG bytes (``figures.save_figure``); one column per
(dataset, subset) (``figures.panels_of``: "all" only for single-subset datasets), one row per
task (task, method, feature), panel titles "dataset / subset", one figure-level legend,
"no data" on an empty panel, descriptor colours from ``figures.descriptor_style`` (here on the
descriptor names beside the bars, darkened where too pale to read, as the bars' own colours
are the causes).

- :func:`plot_failures`: per descriptor (and k), a stacked bar of the share of queries lost
  to each cause (``failures.CAUSES``); the bar's length is 100 % minus the accuracy.
- :func:`plot_oracle_gap`: per descriptor (and k), the gap to the oracle (accuracy points)
  split into its retrieval part and its downstream part (positive parts stacked right from 0,
  negative parts left), the total as a diamond with its bootstrap CI.

  Both draw horizontal bars, one per (descriptor, k), the first descriptor on top and the
  same order in every panel: the descriptor names (in their colours) and the k labels are
  written once per row, left of its first panel, and every other descriptor's group lies on a
  faint band that leads the eye across the row. Names of any length then never run into each
  other, and more descriptors make the figure taller (``BAR_PITCH`` per bar) rather than
  crowd it.
- :func:`plot_predictiveness`: per retrieval measure (and relevance), the ROC AUC over the
  descriptors' (query, descriptor) points with its bootstrap CI, one marker colour per k; the
  best measure at each k is a star (hollow when its CI overlaps the runner-up's); the bounds'
  own AUCs are small reference crosses in their colours; the 0.5 chance line dashed.
"""
from __future__ import annotations

import math

import matplotlib
import matplotlib.cm
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.textpath import text_to_path

from . import figures
from .failures import CAUSES, DEFAULT_ORACLE, FAILURE_COLUMNS, GAP_COLUMNS
from .figures import (DEFAULT_CORRELATION_TASKS, NO_DATA, PANEL_SIZE, descriptor_order,
                      descriptor_style, panel_title, panels_of, read_table, save_figure,
                      task_label, threshold_key, threshold_label)
from .predictiveness import (DESCRIPTORS_UNDER_TEST, NO_RELEVANCE, TABLE_COLUMNS, _measure_order,
                             best_measures)

# Cause colours: a qualitative palette none of the descriptor colours use, so that a stack is
# never read as a descriptor.
CAUSE_COLOURS = {"retrieval": "#5e3c99", "matching": "#e08214", "model": "#fdb863",
                 "registration": "#b2abd2", "wrong pose": "#8c8c8c"}
DOWNSTREAM_COLOUR = "#bdbdbd"
TOTAL_COLOUR = "#000000"
MEASURE_LABELS = {"relevant_in_top_k": "relevant\nin top k", "precision_at_k": "P@k",
                  "top1_pose_distance_m": "top-1\ndistance"}
RELEVANCE_LABELS = {"covisibility": "covis.", "pose": "pose", NO_RELEVANCE: ""}
UNDEFINED = "AUC undefined:\nall points localized, or none"
BAR_WIDTH = 0.8
GROUP_GAP = 0.6  # free bar widths between two descriptors' groups
# Inches per bar along the descriptor axis: a k label of K_FONT_SIZE points is 6.7 points tall
# (14 px at 150 dpi), and 0.115 in (8.3 points) leaves it air to its neighbours.
BAR_PITCH = 0.115
K_FONT_SIZE = 6
BAND_COLOUR = "#f2f2f2"
# Inches of a bar figure beside its panels: per row the panel title and the value ticks, at
# the left the row label, the descriptor names and the k labels, and in all the suptitle,
# the value label and the legend.
BAR_ROW_EXTRA = 0.55
BAR_LABEL_COLUMN = 1.8
BAR_FIGURE_EXTRA = 1.3
TASK_ORDER = {"task1": 0, "task2a": 1, "task2b": 2}
METHOD_ORDER = {"ewb": 0, "bdi": 1, "csi": 2}


def _style():
    # The exact look of figures.py (its rc, applied at drawing and saving time).
    return figures._style_context()


def _new_figure(n_rows: int, n_cols: int, width_per_panel: float = PANEL_SIZE[0]):
    fig = Figure(figsize=(max(width_per_panel * n_cols + 0.4, 6.0), PANEL_SIZE[1] * n_rows + 1.1),
                 layout="constrained")
    return fig, fig.subplots(n_rows, n_cols, squeeze=False)


def _no_data(ax) -> None:
    ax.set_xticks([])
    ax.set_yticks([])
    _no_data_text(ax)


def _no_data_text(ax) -> None:
    ax.text(0.5, 0.5, NO_DATA, transform=ax.transAxes, ha="center", va="center",
            color="#7f7f7f", fontsize=9)


def _columns(frame) -> list[tuple[str, str]]:
    return panels_of(frame) or [("", "")]


def _title(panel) -> str:
    return panel_title(*panel) if panel != ("", "") else NO_DATA


def _task_rows(frame: pd.DataFrame, tasks=None, feature=None) -> list[tuple[str, str, str]]:
    """(task, method, feature) rows present in ``frame``; ``tasks``: (task, method) pairs or
    task names to keep; ``feature``: the Task 2 feature to keep (Task 1's is "none")."""
    present = []
    if len(frame):
        present = list(dict.fromkeys(zip(frame["task"], frame["method"], frame["feature"])))
    if tasks is not None:
        wanted = [(t, None) if isinstance(t, str) else (str(t[0]), str(t[1])) for t in tasks]
        present = [p for p in present if any(p[0] == t and (m is None or p[1] == m)
                                             for t, m in wanted)]
    if feature is not None:
        present = [p for p in present if p[0] == "task1" or p[2] == str(feature)]
    present.sort(key=lambda p: (TASK_ORDER.get(p[0], 9), METHOD_ORDER.get(p[1], 9), p))
    return present or [("", "", "")]


def _in_rows(frame: pd.DataFrame, rows) -> pd.DataFrame:
    """The rows of ``frame`` that belong to one of the figure's (task, method, feature) rows."""
    if len(frame) == 0:
        return frame
    keys = pd.Series(list(zip(frame["task"], frame["method"], frame["feature"])), index=frame.index)
    return frame[keys.isin(rows)]


def _row_label(row) -> str:
    task, method, feature = row
    return task_label(task, method, feature) if task else NO_DATA


def _select(frame: pd.DataFrame, row, panel) -> pd.DataFrame:
    task, method, feature = row
    return frame[(frame["task"] == task) & (frame["method"] == method)
                 & (frame["feature"] == feature) & (frame["dataset"] == panel[0])
                 & (frame["subset"] == panel[1])]


def _bar_layout(descriptors, ks) -> tuple[dict, list[float]]:
    """The position of every (descriptor, k) bar along the descriptor axis and the centre of
    each descriptor's group."""
    x, centres, position = {}, [], 0.0
    for d in descriptors:
        start = position
        for k in ks:
            x[(d, k)] = position
            position += 1.0
        centres.append((start + position - 1.0) / 2)
        position += GROUP_GAP
    return x, centres


def _relative_luminance(rgb) -> float:
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return float(0.2126 * linear[0] + 0.7152 * linear[1] + 0.0722 * linear[2])


def name_colour(descriptor: str, universe=None) -> str:
    """The colour of a descriptor's name on a bar figure: its line colour
    (``descriptor_style``), darkened with its hue kept until it contrasts 4.5:1 with the
    white page (WCAG's level for text of this size). The pale fallback colours of the names
    beyond the fixed ones (#dbdb8d: 1.45:1) are lines one can see but names one cannot read."""
    rgb = np.array(matplotlib.colors.to_rgb(descriptor_style(descriptor, universe)["color"]))
    scale = 1.0
    while 1.05 / (_relative_luminance(rgb * scale) + 0.05) < 4.5:
        scale -= 0.01
    return matplotlib.colors.to_hex(rgb * scale)


def _k_label_room(ks) -> float:
    """Points from the axis to the right end of the descriptor names: the k labels' ticks,
    their pad and the widest k label (measured in the k labels' font), and a gap."""
    widest = max(text_to_path.get_text_width_height_descent(
        f"k={k}", FontProperties(size=K_FONT_SIZE), ismath=False)[0] for k in ks)
    return (matplotlib.rcParams["ytick.major.size"] + matplotlib.rcParams["ytick.major.pad"]
            + widest + 3.0)


def _descriptor_axis(ax, y: dict, centres, descriptors, ks, universe, labelled: bool,
                     row_label: str) -> None:
    """The vertical descriptor axis of a bar panel, the first descriptor on top. ``labelled``
    (a row's first panel): k beside every bar (when there are several), the descriptor beside
    its group in the descriptor's colour (a secondary axis, so that constrained layout makes
    room) and the row label left of them; the other panels share the positions unlabelled."""
    positions = [y[(d, k)] for d in descriptors for k in ks]
    ax.set_ylim(max(positions) + 0.5, min(positions) - 0.5)
    ax.grid(False, axis="y")
    for i, d in enumerate(descriptors):
        if i % 2:
            ax.axhspan(y[(d, ks[0])] - 0.5 - GROUP_GAP / 2, y[(d, ks[-1])] + 0.5 + GROUP_GAP / 2,
                       color=BAND_COLOUR, linewidth=0, zorder=0)
    names = [descriptor_style(d, universe)["label"] for d in descriptors]
    texts = []
    if len(ks) > 1:
        ax.set_yticks(positions, [f"k={k}" for _ in descriptors for k in ks],
                      fontsize=K_FONT_SIZE)
        if labelled:
            secondary = ax.secondary_yaxis("left")
            secondary.set_yticks(centres, names)
            secondary.tick_params(axis="y", length=0, pad=_k_label_room(ks))
            secondary.spines["left"].set_visible(False)
            secondary.set_ylabel(row_label)
            texts = secondary.get_yticklabels()
    else:
        ax.set_yticks(centres, names)
        if labelled:
            ax.set_ylabel(row_label)
            texts = ax.get_yticklabels()
    if not labelled:
        ax.tick_params(axis="y", labelleft=False)
    for text, d in zip(texts, descriptors):
        text.set_color(name_colour(d, universe))


def _restrict(frame: pd.DataFrame, descriptors) -> pd.DataFrame:
    if descriptors is None or len(frame) == 0:
        return frame
    return frame[frame["descriptor"].isin([str(d) for d in descriptors])]


def _ks(frame: pd.DataFrame, ks) -> list[int]:
    if ks is not None:
        return sorted(int(k) for k in ks)
    return sorted({int(k) for k in frame["k"]}) if len(frame) else []


def _grid(rows, panels, suptitle, draw, ylabel, legend_handles, out_pdf, out_png,
          width=PANEL_SIZE[0]):
    """rows x panels axes; ``draw(ax, row, panel)`` returns whether it drew anything."""
    with _style():
        fig, axes = _new_figure(len(rows), len(panels), width)
        for r, row in enumerate(rows):
            for c, panel in enumerate(panels):
                ax = axes[r, c]
                if not draw(ax, row, panel):
                    _no_data(ax)
                ax.set_title(_title(panel))
                if c == 0:
                    ax.set_ylabel(f"{_row_label(row)}\n{ylabel}")
        _figure_legend(fig, legend_handles())
        fig.suptitle(suptitle)
    save_figure(fig, out_pdf, out_png)
    return fig


def _figure_legend(fig, handles) -> None:
    if handles:
        # As many legend columns as fit the figure's width (about 1.6 in each), so that a
        # long legend wraps instead of running off a one-column figure.
        fit = max(1, int(fig.get_figwidth() / 1.6))
        fig.legend(handles=handles, loc="outside lower center",
                   ncols=min(len(handles), fit, 8), frameon=False)


def _bar_grid(rows, panels, descriptors, ks, universe, suptitle, draw, xlabel,
              legend_handles, out_pdf, out_png):
    """rows x panels axes of horizontal bars at the same heights in every panel (one per
    (descriptor, k) of ``descriptors`` x ``ks``); ``draw(ax, row, panel, y)`` draws the bar
    of (d, k) at y[(d, k)] and returns whether it drew anything. The figure is as tall as its
    bars need (``BAR_PITCH`` each), the descriptor axis labelled once per row."""
    y, centres = _bar_layout(descriptors, ks)
    span = max(y.values()) + 1.0 if y else 0.0  # in bar pitches, half a bar free at each end
    panel_height = max(PANEL_SIZE[1] - BAR_ROW_EXTRA, BAR_PITCH * span)
    with _style():
        fig = Figure(figsize=(PANEL_SIZE[0] * len(panels) + BAR_LABEL_COLUMN,
                              (panel_height + BAR_ROW_EXTRA) * len(rows) + BAR_FIGURE_EXTRA),
                     layout="constrained")
        axes = fig.subplots(len(rows), len(panels), squeeze=False)
        for r, row in enumerate(rows):
            for c, panel in enumerate(panels):
                ax = axes[r, c]
                if not y:
                    _no_data(ax)
                    if c == 0:
                        ax.set_ylabel(_row_label(row))
                else:
                    if not draw(ax, row, panel, y):
                        _no_data_text(ax)  # keeping the descriptor axis the row shares
                    _descriptor_axis(ax, y, centres, descriptors, ks, universe, c == 0,
                                     _row_label(row))
                ax.set_title(_title(panel))
                if r == len(rows) - 1:
                    ax.set_xlabel(xlabel)
        _figure_legend(fig, legend_handles())
        fig.suptitle(suptitle)
    save_figure(fig, out_pdf, out_png)
    return fig


# ----------------------------------------------------------------------------- failures

def plot_failures(failures_table, out_pdf, out_png, threshold,
                  relevance: str = "covisibility", tasks=None, feature=None, ks=None,
                  descriptors=None) -> Figure:
    """Stacked bars of failure causes (``failures.csv``), per task row and dataset/subset
    column; a bar per descriptor and k, segments = share (%) of the queries per cause."""
    table = _restrict(read_table(failures_table, "failures", FAILURE_COLUMNS), descriptors)
    key = threshold_key(threshold)
    sel = table[(table["threshold"] == key) & (table["relevance"] == relevance)] if len(table) else table
    rows = _task_rows(sel, tasks, feature)
    sel = _in_rows(sel, rows)
    kk = _ks(sel, ks)
    sel = sel[sel["k"].isin(kk)] if len(sel) else sel
    universe = sorted(set(sel["descriptor"])) if descriptors is None else [str(d) for d in descriptors]
    panels = _columns(sel)

    def draw(ax, row, panel, y):
        here = _select(sel, row, panel)
        if len(here) == 0:
            return False
        doubled = here.duplicated(["descriptor", "k", "cause"], keep=False)
        if doubled.any():
            first = here[doubled].iloc[0]
            raise ValueError(f"failures table: several rows for {row}, {panel}, "
                             f"{first['descriptor']}, k={first['k']}, {first['cause']}")
        shares = {(d, int(k), c): v * 100.0 for d, k, c, v in
                  zip(here["descriptor"], here["k"], here["cause"],
                      pd.to_numeric(here["share"], errors="coerce"))}
        left = {b: 0.0 for b in y}
        for cause in CAUSES:
            ys, widths, lefts, gids = [], [], [], []
            for (d, k), position in y.items():
                share = shares.get((d, k, cause), math.nan)
                if not math.isfinite(share):
                    continue
                ys.append(position)
                widths.append(share)
                lefts.append(left[(d, k)])
                gids.append(f"{d}|{k}|{cause}")
                left[(d, k)] += share
            bars = ax.barh(ys, widths, BAR_WIDTH, left=lefts, color=CAUSE_COLOURS[cause],
                           label=cause, edgecolor="white", linewidth=0.3)
            for patch, gid in zip(bars.patches, gids):
                patch.set_gid(gid)
        ax.set_xlim(0, 100)
        return True

    return _bar_grid(rows, panels, descriptor_order(sel["descriptor"]) if len(sel) else [], kk,
                     universe,
                     f"Why queries are not localized within {threshold_label(key)}\n"
                     f"(retrieval: no {relevance}-relevant image in the top k, whatever failed after)",
                     draw, "not localized (%)",
                     lambda: [Patch(color=CAUSE_COLOURS[c], label=c) for c in CAUSES],
                     out_pdf, out_png)


# ----------------------------------------------------------------------------- oracle gap

def plot_oracle_gap(gap_table, out_pdf, out_png, threshold,
                    relevance: str = "covisibility", tasks=None, feature=None, ks=None,
                    descriptors=None) -> Figure:
    """The gap to the oracle (``oracle_gap.csv``) per descriptor and k, split into the
    retrieval part and the downstream part; the total gap with its bootstrap CI."""
    table = _restrict(read_table(gap_table, "oracle gap", GAP_COLUMNS), descriptors)
    key = threshold_key(threshold)
    sel = table[(table["threshold"] == key) & (table["relevance"] == relevance)] if len(table) else table
    rows = _task_rows(sel, tasks, feature)
    sel = _in_rows(sel, rows)
    kk = _ks(sel, ks)
    sel = sel[sel["k"].isin(kk)] if len(sel) else sel
    universe = sorted(set(sel["descriptor"]) | {DEFAULT_ORACLE}) if descriptors is None \
        else [str(d) for d in descriptors]
    panels = _columns(sel)

    def draw(ax, row, panel, y):
        here = _select(sel, row, panel)
        if len(here) == 0:
            return False
        doubled = here.duplicated(["descriptor", "k"], keep=False)
        if doubled.any():
            first = here[doubled].iloc[0]
            raise ValueError(f"oracle gap table: several rows for {row}, {panel}, "
                             f"{first['descriptor']}, k={first['k']}")
        by_bar = {(str(d), int(k)): i for i, (d, k) in enumerate(zip(here["descriptor"], here["k"]))}
        parts = {"retrieval": ([], [], [], []), "downstream": ([], [], [], [])}
        totals = ([], [], [], [])
        for (d, k), position in y.items():
            if (d, k) not in by_bar:
                continue
            m = here.iloc[by_bar[(d, k)]]
            right = left = 0.0
            for part in ("retrieval", "downstream"):
                value = float(m[f"{part}_part"]) * 100.0
                if not math.isfinite(value):
                    continue
                # Positive parts stack rightwards from 0, negative ones leftwards, so that the
                # bars never overlap and their ends read as sums.
                base = right if value >= 0 else left
                ys, ws, bs, gids = parts[part]
                ys.append(position)
                ws.append(value)
                bs.append(base)
                gids.append(f"{d}|{k}|{part}")
                if value >= 0:
                    right += value
                else:
                    left += value
            gap = float(m["gap"]) * 100.0
            if math.isfinite(gap):
                low, high = float(m["gap_ci_low"]) * 100.0, float(m["gap_ci_high"]) * 100.0
                totals[0].append(gap)
                totals[1].append(position)
                totals[2].append(gap - low if math.isfinite(low) else 0.0)
                totals[3].append(high - gap if math.isfinite(high) else 0.0)
        for part, colour in (("retrieval", CAUSE_COLOURS["retrieval"]),
                             ("downstream", DOWNSTREAM_COLOUR)):
            ys, ws, bs, gids = parts[part]
            bars = ax.barh(ys, ws, BAR_WIDTH, left=bs, color=colour, label=f"{part} part",
                           edgecolor="white", linewidth=0.3)
            for patch, gid in zip(bars.patches, gids):
                patch.set_gid(gid)
        if totals[0]:
            ax.errorbar(totals[0], totals[1], xerr=[totals[2], totals[3]], fmt="D",
                        color=TOTAL_COLOUR, markersize=3.0, elinewidth=0.8, capsize=1.5,
                        label="gap", zorder=4)
        ax.axvline(0.0, color="#000000", linewidth=0.6)
        return True

    def handles():
        return [Patch(color=CAUSE_COLOURS["retrieval"], label="retrieval part"),
                Patch(color=DOWNSTREAM_COLOUR, label="downstream part"),
                Line2D([], [], color=TOTAL_COLOUR, marker="D", markersize=3.0,
                       linestyle="none", label="gap (with CI)")]

    return _bar_grid(rows, panels, descriptor_order(sel["descriptor"]) if len(sel) else [], kk,
                     universe,
                     f"Accuracy gap to the oracle within {threshold_label(key)}\n"
                     f"retrieval part (extra retrieval failures, {relevance}) + downstream part",
                     draw, "gap to the oracle (accuracy points, %)", handles, out_pdf, out_png)


# ----------------------------------------------------------------------------- predictiveness

def measure_label(measure: str, relevance: str) -> str:
    label = MEASURE_LABELS.get(measure, measure)
    extra = RELEVANCE_LABELS.get(relevance, relevance)
    return f"{label}\n({extra})" if extra else label


def _k_colours(ks) -> dict[int, str]:
    cmap = matplotlib.colormaps["viridis"]
    if len(ks) == 1:
        return {ks[0]: matplotlib.colors.to_hex(cmap(0.35))}
    return {k: matplotlib.colors.to_hex(cmap(0.85 * i / (len(ks) - 1))) for i, k in enumerate(ks)}


def plot_predictiveness(predictiveness_table, out_pdf, out_png, threshold,
                        tasks=None, feature=None, ks=None) -> Figure:
    """AUC (with CI) of each retrieval measure per task row and dataset/subset column
    (``predictiveness.csv``), one colour per k, the best measure per k a star."""
    table = read_table(predictiveness_table, "predictiveness", TABLE_COLUMNS)
    key = threshold_key(threshold)
    sel = table[table["threshold"] == key] if len(table) else table
    if tasks is None and len(sel):
        present = set(zip(sel["task"], sel["method"]))
        tasks = [t for t in DEFAULT_CORRELATION_TASKS if t in present] or None
    rows = _task_rows(sel, tasks, feature)
    sel = _in_rows(sel, rows)
    kk = _ks(sel, ks)
    sel = sel[sel["k"].isin(kk)] if len(sel) else sel
    panels = _columns(sel)
    best = pd.DataFrame(best_measures(sel)) if len(sel) else pd.DataFrame()
    colours = _k_colours(kk) if kk else {}
    bounds_seen: set[str] = set()
    stars_seen = {"filled": False, "hollow": False}

    def draw(ax, row, panel):
        here = _select(sel, row, panel)
        if len(here) == 0:
            return False
        candidates = sorted(set(zip(here["measure"], here["relevance"])),
                            key=lambda mr: _measure_order(*mr))
        width = 0.8 / max(1, len(kk))
        drawn_any = False
        for i, k in enumerate(kk):
            offset = (i - (len(kk) - 1) / 2) * width
            mine = here[here["k"] == k]
            drawn_any = drawn_any or bool(np.isfinite(mine["auc"].to_numpy(np.float64)).any())
            winner = None
            if len(best):
                b = best[(best["task"] == row[0]) & (best["method"] == row[1])
                         & (best["feature"] == row[2]) & (best["dataset"] == panel[0])
                         & (best["subset"] == panel[1]) & (best["k"] == k)
                         & (best["threshold"] == key)]
                if len(b) and b.iloc[0]["best_measure"]:
                    overlap = b.iloc[0]["ci_overlap"]
                    winner = (b.iloc[0]["best_measure"], b.iloc[0]["best_relevance"],
                              overlap is not None and not pd.isna(overlap) and bool(overlap))
            for j, (measure, relevance) in enumerate(candidates):
                x = j + offset
                point = mine[(mine["measure"] == measure) & (mine["relevance"] == relevance)]
                tested = point[point["points"] == DESCRIPTORS_UNDER_TEST]
                if len(tested) and math.isfinite(float(tested.iloc[0]["auc"])):
                    r = tested.iloc[0]
                    value = float(r["auc"])
                    low, high = float(r["ci_low"]), float(r["ci_high"])
                    yerr = [[value - low if math.isfinite(low) else 0.0],
                            [high - value if math.isfinite(high) else 0.0]]
                    is_best = winner is not None and winner[:2] == (measure, relevance)
                    marker = "*" if is_best else "o"
                    face = "none" if is_best and winner[2] else colours[k]
                    if is_best:
                        stars_seen["hollow" if winner[2] else "filled"] = True
                    ax.errorbar([x], [value], yerr=yerr, fmt=marker, color=colours[k],
                                markerfacecolor=face, markersize=8.0 if is_best else 3.5,
                                elinewidth=0.8, capsize=1.5, zorder=3,
                                gid=f"{measure}|{relevance}|{k}|{'best' if is_best else 'point'}")
                for bound in point["points"]:
                    if bound == DESCRIPTORS_UNDER_TEST:
                        continue
                    r = point[point["points"] == bound].iloc[0]
                    if math.isfinite(float(r["auc"])):
                        style = descriptor_style(bound)
                        ax.plot([x], [float(r["auc"])], marker="x", linestyle="none",
                                color=style["color"], markersize=4.0, zorder=2,
                                gid=f"{measure}|{relevance}|{k}|{bound}")
                        bounds_seen.add(bound)
        ax.axhline(0.5, color="#7f7f7f", linestyle="--", linewidth=0.8)
        ax.set_ylim(-0.03, 1.06)  # room for a star at AUC 1
        if not drawn_any:
            # Rows exist but no AUC is defined: every point localized, or none.
            ax.text(0.5, 0.75, UNDEFINED, transform=ax.transAxes, ha="center", va="center",
                    color="#7f7f7f", fontsize=7)
        ax.set_xlim(-0.6, len(candidates) - 0.4)
        ax.set_xticks(range(len(candidates)), [measure_label(*c) for c in candidates], fontsize=6)
        ax.grid(False, axis="x")
        return True

    def handles():
        out = [Line2D([], [], marker="o", linestyle="none", color=colours[k], label=f"k={k}")
               for k in kk]
        if stars_seen["filled"]:
            out.append(Line2D([], [], marker="*", linestyle="none", color="#000000",
                              markersize=8.0, label="best measure"))
        if stars_seen["hollow"]:
            out.append(Line2D([], [], marker="*", linestyle="none", color="#000000",
                              markerfacecolor="none", markersize=8.0,
                              label="best, CI overlaps runner-up"))
        for bound in descriptor_order(bounds_seen):
            out.append(Line2D([], [], marker="x", linestyle="none",
                              color=descriptor_style(bound)["color"],
                              label=f"{descriptor_style(bound)['label']} (reference)"))
        return out

    return _grid(rows, panels,
                 f"Does a query's retrieval predict its localization within {threshold_label(key)}?\n"
                 "ROC AUC over (query, descriptor) points, bootstrap CI over queries, 0.5 = chance",
                 draw, "ROC AUC", handles, out_pdf, out_png, width=max(PANEL_SIZE[0], 3.2))
