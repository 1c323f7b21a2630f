"""The difficulty figure: each task's accuracy against the level of each sweep.

One column per sweep (family), one row per task (Task 1 by EWB; Task 2a and Task 2b with each
local feature); in each panel one line per descriptor with its bootstrap band, the oracle and
random bounds drawn as references in their fixed styles. The levels are evenly spaced on the
x axis in the order the sweep lists them (easiest on the left), labelled with their values.
"""
from __future__ import annotations

import pandas as pd

from .difficulty import CURVE_COLUMNS
from .figures import (_frame_panel, _legend, _new_figure, _no_data, _style_context,
                      descriptor_order, descriptor_style, read_table, save_figure, task_label,
                      threshold_label)

# What a sweep's levels measure, for the x axis.
LEVEL_UNITS = {"viewpoint_gap": "withheld within (m)", "density": "every n-th image",
               "illumination": "darkness (0 day, 1 night)"}
DEGRADATION_UNITS = {"blur": "blur sigma (px)", "noise": "noise sigma (grey levels)",
                     "jpeg": "JPEG quality", "resolution": "resolution scale"}
BAND_ALPHA = 0.15


def level_unit(sweep: str, degradation) -> str:
    if sweep == "quality":
        return DEGRADATION_UNITS.get(str(degradation), "quality")
    return LEVEL_UNITS.get(sweep, sweep)


def _level_text(value) -> str:
    value = float(value)
    return str(int(value)) if value.is_integer() else f"{value:g}"


def plot_difficulty(curves_table, out_pdf, out_png, descriptors=None):
    """Draw ``difficulty_curves.csv`` (locbench.analysis.difficulty); returns the Figure."""
    curves = read_table(curves_table, "difficulty curves", CURVE_COLUMNS)
    if descriptors is not None and len(curves):
        curves = curves[curves["descriptor"].isin([str(d) for d in descriptors])]
    universe = sorted(set(curves["descriptor"])) if descriptors is None else \
        [str(d) for d in descriptors]
    families = list(dict.fromkeys(curves["family"])) if len(curves) else [""]
    rows = []
    if len(curves):
        for task in ("task1", "task2a", "task2b"):
            here = curves[curves["task"] == task]
            for feature in dict.fromkeys(here["feature"]):
                rows.append((task, feature))
    rows = rows or [("", "")]
    thresholds = sorted(set(curves["threshold"])) if len(curves) else []
    with _style_context():
        fig, axes = _new_figure(len(rows), len(families))
        drawn = set()
        for c, family in enumerate(families):
            of_family = curves[curves["family"] == family] if len(curves) else curves
            levels = (of_family[["level_index", "level"]].drop_duplicates()
                      .sort_values("level_index") if len(of_family) else pd.DataFrame())
            first = of_family.iloc[0] if len(of_family) else None
            for r, (task, feature) in enumerate(rows):
                ax = axes[r, c]
                here = of_family[(of_family["task"] == task) & (of_family["feature"] == feature)] \
                    if len(of_family) else of_family
                k = int(here["k"].iloc[0]) if len(here) else None
                if len(here) == 0:
                    _no_data(ax)
                for descriptor in descriptor_order(set(here["descriptor"]) if len(here) else ()):
                    line = here[here["descriptor"] == descriptor].sort_values("level_index")
                    x = line["level_index"].to_numpy(int)
                    style = descriptor_style(descriptor, universe)
                    ax.plot(x, 100.0 * line["accuracy"].to_numpy(float), **style)
                    ax.fill_between(x, 100.0 * line["ci_low"].to_numpy(float),
                                    100.0 * line["ci_high"].to_numpy(float),
                                    color=style["color"], alpha=BAND_ALPHA, linewidth=0)
                    drawn.add(descriptor)
                if len(levels):
                    ax.set_xticks(levels["level_index"].to_numpy(int),
                                  [_level_text(v) for v in levels["level"]])
                    ax.set_ylim(-3, 103)
                title = (f"{family} ({first['base']})" if first is not None else "no data")
                method = "ewb" if task == "task1" else None
                ylabel = (f"{task_label(task, method, feature if task != 'task1' else None)}"
                          f", k={k}\n% localized" if task else "% localized")
                xlabel = level_unit(first["sweep"], first["degradation"]) \
                    if first is not None else "level"
                _frame_panel(ax, r, c, len(rows), title, ylabel, xlabel)
        _legend(fig, drawn, universe)
        within = f" within {threshold_label(thresholds[0])}" if len(thresholds) == 1 else ""
        fig.suptitle(f"Accuracy against difficulty{within} (bands: bootstrap intervals)")
    save_figure(fig, out_pdf, out_png)
    return fig
