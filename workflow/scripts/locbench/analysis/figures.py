"""The paper's figures from the workflow's CSV tables (matplotlib, Agg, no pyplot).

Inputs are the aggregate tables (pandas DataFrames, or paths to the CSV files):

- retrieval: ``dataset, subset, descriptor, relevance, k, metric, value, ...`` (P@k / R@k in [0, 1])
- localization: ``dataset, subset, descriptor, feature, task, method, k, threshold, accuracy, ...``
  (accuracy a fraction in [0, 1]; plotted in percent)
- correlation: ``dataset, subset, task, method, feature, threshold, relevance, metric,
  coefficient, value, ci_low, ci_high, confidence, n_points, ...``

Layout conventions shared by every figure:

- one column per (dataset, subset) in order of first appearance in the table; the subset
  ``all`` (added by the evaluation over every query) is dropped when the dataset has other
  subsets, so a day/night dataset gives "day" and "night" columns and a single-subset dataset
  one "all" column -- the paper's Aachen day, Aachen night, ..., Baidu;
- panel titles "dataset / subset"; the row's meaning goes into the y label of its left-most
  panel, "k (retrieved images)" labels the x axes of the bottom row;
- one colour (and line style) per descriptor in every figure, from :func:`descriptor_style`;
- one figure-level legend; a panel without data says "no data" instead of failing;
- :func:`save_figure` writes PDF and PNG through ``atomic_path`` without timestamps or
  software tags, so the same table gives the same bytes.

The correlation figure follows the supplementary scatter plots: per task one P@k row and one
R@k row, one column per dataset/subset, so that every panel is exactly one group of the
correlation table and its Pearson / Spearman / Kendall coefficients (with the bootstrap CI)
can be printed on it without pooling points of different datasets.
"""
from __future__ import annotations

import logging
import os
from pathlib import Path

import matplotlib
import matplotlib.style
import matplotlib.ticker
import numpy as np
import pandas as pd
# Figures are built without pyplot: no global figure registry, no GUI backend, and nothing
# here switches the backend of a program that imports the library. Saving goes through Agg
# (PNG) and the PDF backend, chosen by format.
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..localization.evaluation import ALL_SUBSET, TASK2_METHODS, format_threshold, parse_threshold
from ..infra.io_utils import atomic_path
from ..localization.pose_approximation import METHODS as TASK1_METHODS

# Fixed styles for the paper's and the workflow's usual descriptors; bounds in black / grey.
_KNOWN = {
    "densevlad": ("#1f77b4", "-", "DenseVLAD"),
    "densevlad-mono": ("#17becf", "-", "DenseVLAD-mono"),
    "gem": ("#2ca02c", "-", "GeM"),
    "netvlad": ("#ff7f0e", "-", "NetVLAD"),
    "apgem": ("#d62728", "-", "AP-GeM"),
    "netvlad-vgg16": ("#8c564b", "-", "NetVLAD-VGG16"),
    "delg": ("#9467bd", "-", "DELG"),
    "oracle": ("#000000", "--", "oracle"),
    "random": ("#7f7f7f", ":", "random"),
}
_BOUNDS = ("oracle", "random")
# Colours none of the fixed names use; cycled with a new line style once exhausted.
_FALLBACK_COLOURS = ("#e377c2", "#bcbd22", "#aec7e8", "#ffbb78", "#98df8a", "#ff9896",
                     "#c5b0d5", "#c49c94", "#f7b6d2", "#dbdb8d")
_FALLBACK_STYLES = ("-", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (8, 2)))

TASK_LABELS = {"task1": "Task 1", "task2a": "Task 2a", "task2b": "Task 2b"}
METHOD_LABELS = {"ewb": "EWB", "bdi": "BDI", "csi": "CSI", "local-sfm": "local SfM",
                 "global-sfm": "global SfM"}
DEFAULT_CORRELATION_TASKS = (("task1", "csi"), ("task2a", "local-sfm"), ("task2b", "global-sfm"))
COEFFICIENT_LABELS = (("pearson", "Pearson r"), ("spearman", "Spearman \u03c1"),
                      ("kendall", "Kendall \u03c4"))

K_LABEL = "k (retrieved images)"
ACCURACY_LABEL = "accuracy (%)"
NO_DATA = "no data"

RETRIEVAL_COLUMNS = ("dataset", "subset", "descriptor", "relevance", "k", "metric", "value")
LOCALIZATION_COLUMNS = ("dataset", "subset", "descriptor", "feature", "task", "method", "k",
                        "threshold", "accuracy")
CORRELATION_COLUMNS = ("dataset", "subset", "task", "method", "feature", "threshold",
                       "relevance", "metric", "coefficient", "value", "ci_low", "ci_high")
_KEY = ["dataset", "subset", "descriptor", "k"]

# Fixed look, whatever the user's matplotlibrc says, so that output bytes depend on the data only.
_RC = {
    "font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8, "xtick.labelsize": 7,
    "ytick.labelsize": 7, "legend.fontsize": 8, "lines.linewidth": 1.5, "lines.markersize": 3.5,
    "axes.grid": True, "grid.alpha": 0.3, "pdf.fonttype": 42, "savefig.dpi": 150,
    "svg.hashsalt": "locbench",
}
PANEL_SIZE = (2.6, 2.1)  # inches per panel (width, height)
TEXT_HEADROOM = 0.34  # share of a correlation panel's height kept free for the coefficients


# ----------------------------------------------------------------------------- styles, labels

def descriptor_style(name: str, universe=None) -> dict:
    """Line style of a descriptor: {"color", "linestyle", "marker", "label"} for ``ax.plot``.

    The usual names have fixed colours (oracle black dashed, random grey dotted). Any other
    name gets a colour of a fallback palette by its rank among the *other* names of
    ``universe`` (sorted), so figures drawn over the same descriptors agree; without a
    universe it is ranked among itself alone (the first fallback colour).
    """
    name = str(name)
    if name in _KNOWN:
        colour, style, label = _KNOWN[name]
    else:
        others = sorted({str(n) for n in (universe or ()) if str(n) not in _KNOWN} | {name})
        rank = others.index(name)
        colour = _FALLBACK_COLOURS[rank % len(_FALLBACK_COLOURS)]
        style = _FALLBACK_STYLES[(rank // len(_FALLBACK_COLOURS)) % len(_FALLBACK_STYLES)]
        label = name
    return {"color": colour, "linestyle": style, "marker": "o", "label": label}


def descriptor_order(names) -> list[str]:
    """Legend order: the paper's names in their fixed order, other names sorted, bounds last."""
    names = {str(n) for n in names}
    fixed = [n for n in _KNOWN if n in names and n not in _BOUNDS]
    return fixed + sorted(names - set(_KNOWN)) + [n for n in _BOUNDS if n in names]


def threshold_key(threshold) -> str:
    """Canonical table spelling of a threshold: "5m,10deg" / "5 m, 10deg" / (5, 10) -> "5m,10deg"."""
    if isinstance(threshold, (tuple, list)) and len(threshold) == 2:
        return format_threshold(float(threshold[0]), float(threshold[1]))
    return format_threshold(*parse_threshold(str(threshold)))


def threshold_label(threshold) -> str:
    """"0.25m,2deg" -> "(0.25 m, 2°)"."""
    m, deg = parse_threshold(threshold_key(threshold))
    return f"({m:g} m, {deg:g}\u00b0)"


def panel_title(dataset: str, subset: str) -> str:
    return f"{dataset} / {subset}"


def task_label(task: str, method: str | None = None, feature: str | None = None) -> str:
    label = TASK_LABELS.get(task, task)
    if task == "task1" and method:
        return f"{label} {METHOD_LABELS.get(method, method)}"
    extra = [x for x in (None if method == TASK2_METHODS.get(task) else method,
                         None if feature in (None, "none") else feature) if x]
    return f"{label} ({', '.join(extra)})" if extra else label


# ----------------------------------------------------------------------------- tables

def read_table(table, what: str, required) -> pd.DataFrame:
    """A DataFrame (copied) or a CSV path -> DataFrame with ``required`` columns, k as int.

    An empty table (no rows, even no header: the concatenation of zero job tables) is valid
    and gives empty figures; a table with rows but without a required column is an error.
    """
    source = what
    if table is None:
        frame = pd.DataFrame()
    elif isinstance(table, (str, os.PathLike)):
        path = Path(table)
        source = f"{what} table {path}"
        if not path.exists():
            raise FileNotFoundError(f"{source} does not exist")
        try:
            frame = pd.read_csv(path, dtype={"dataset": str, "subset": str, "descriptor": str})
        except pd.errors.EmptyDataError:
            frame = pd.DataFrame()
    elif isinstance(table, pd.DataFrame):
        frame = table.copy()
        source = f"{what} table"
    else:
        raise TypeError(f"{what} table must be a DataFrame or a CSV path, got {type(table).__name__}")
    if len(frame) == 0:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in required})
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise ValueError(f"{source}: missing column(s) {missing} (it has {list(frame.columns)})")
    k = pd.to_numeric(frame["k"], errors="coerce") if "k" in frame.columns else None
    if k is not None:
        if k.isna().any() or (k != k.round()).any():
            bad = frame.loc[k.isna() | (k != k.round()), "k"].iloc[0]
            raise ValueError(f"{source}: column k must hold integers, found {bad!r}")
        frame["k"] = k.astype(int)
    for column in ("dataset", "subset", "descriptor", "feature", "task", "method", "threshold",
                   "relevance", "metric", "coefficient"):
        if column in frame.columns:
            frame[column] = frame[column].astype(str)
    return frame


def panels_of(*frames) -> list[tuple[str, str]]:
    """(dataset, subset) columns in order of first appearance; "all" only for single-subset datasets."""
    seen: list[tuple[str, str]] = []
    for frame in frames:
        if len(frame):
            for pair in zip(frame["dataset"], frame["subset"]):
                if pair not in seen:
                    seen.append(pair)
    subsets: dict[str, list[str]] = {}
    for dataset, subset in seen:
        subsets.setdefault(dataset, []).append(subset)
    return [(d, s) for d, s in seen if s != ALL_SUBSET or subsets[d] == [ALL_SUBSET]]


def _check_unique(frame: pd.DataFrame, what: str) -> None:
    dup = frame.duplicated(_KEY, keep=False)
    if dup.any():
        row = frame.loc[dup, _KEY].iloc[0].to_dict()
        raise ValueError(f"{what}: several rows for {row} (select one feature / method / "
                         "threshold, or deduplicate the table)")


def _series(frame: pd.DataFrame, value: str, scale: float = 1.0) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """descriptor -> (k, value * scale) sorted by k, NaN values left out."""
    out = {}
    for descriptor, rows in frame.groupby("descriptor", sort=False):
        rows = rows.sort_values("k")
        y = pd.to_numeric(rows[value], errors="coerce").to_numpy(np.float64) * scale
        x = rows["k"].to_numpy(np.int64)
        keep = np.isfinite(y)
        if keep.any():
            out[str(descriptor)] = (x[keep], y[keep])
    return out


def _resolve_feature(loc: pd.DataFrame, task: str, feature: str | None) -> str:
    if feature is not None:
        return str(feature)
    if task == "task1":
        return "none"
    features = list(dict.fromkeys(loc["feature"]))
    if len(features) > 1:
        raise ValueError(f"{task}: the localization table has several local features {features}; "
                         "say which one to plot (feature=...)")
    return features[0] if features else "none"


# ----------------------------------------------------------------------------- drawing

def _new_figure(n_rows: int, n_cols: int):
    # At least ~6 in wide so that the title and the legend fit above a single column.
    fig = Figure(figsize=(max(PANEL_SIZE[0] * n_cols + 0.4, 6.0), PANEL_SIZE[1] * n_rows + 0.9),
                 layout="constrained")
    axes = fig.subplots(n_rows, n_cols, squeeze=False)
    return fig, axes


def _no_data(ax) -> None:
    ax.set_xticks([])
    ax.set_yticks([])
    ax.text(0.5, 0.5, NO_DATA, transform=ax.transAxes, ha="center", va="center",
            color="#7f7f7f", fontsize=9)


def _frame_panel(ax, row: int, col: int, n_rows: int, title: str, ylabel: str,
                 xlabel: str = K_LABEL) -> None:
    ax.set_title(title)
    if col == 0:
        ax.set_ylabel(ylabel)
    if row == n_rows - 1:
        ax.set_xlabel(xlabel)


def _draw_lines(ax, series: dict, universe, ks) -> list[str]:
    drawn = []
    for descriptor in descriptor_order(series):
        x, y = series[descriptor]
        ax.plot(x, y, **descriptor_style(descriptor, universe))
        drawn.append(descriptor)
    if not drawn:
        _no_data(ax)
    elif ks:
        # k grows roughly geometrically (1, 2, 5, 10, 20, 50): a log axis keeps small k apart.
        ax.set_xscale("log")
        ax.set_xticks(ks, [str(k) for k in ks])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    return drawn


def _legend(fig, drawn: set, universe, extra: list | None = None, lines: bool = True) -> None:
    handles = []
    for d in descriptor_order(drawn):
        style = descriptor_style(d, universe)
        if not lines:
            style = {**style, "linestyle": "none"}
        handles.append(Line2D([], [], **style))
    handles += extra or []
    if handles:
        fig.legend(handles=handles, loc="outside lower center",
                   ncols=min(len(handles), 8), frameon=False)


def save_figure(fig: Figure, out_pdf, out_png, dpi: int = 150) -> None:
    """Write ``fig`` as PDF and PNG, each through a temp file renamed into place; no timestamps.

    A path given as None is not written (the plot functions pass theirs through, so a caller
    that only wants the returned Figure can skip the files).
    """
    # The PDF backend's font subsetter (fontTools) logs every glyph at INFO into the job log.
    logging.getLogger("fontTools").setLevel(logging.WARNING)
    with _style_context():
        if out_pdf is not None:
            with atomic_path(out_pdf) as tmp:
                fig.savefig(tmp, format="pdf", metadata={"CreationDate": None, "Producer": None,
                                                         "Creator": None})
        if out_png is not None:
            with atomic_path(out_png) as tmp:
                fig.savefig(tmp, format="png", dpi=dpi, metadata={"Software": None})


def _style_context():
    # "default" first so that a user style cannot leak in, then the fixed look.
    return matplotlib.style.context(["default", _RC])


def _ks(*frames) -> list[int]:
    ks = set()
    for frame in frames:
        if len(frame):
            ks.update(int(k) for k in frame["k"])
    return sorted(ks)


def _universe(*frames, descriptors=None) -> list[str]:
    if descriptors is not None:
        return [str(d) for d in descriptors]
    names = set()
    for frame in frames:
        if len(frame) and "descriptor" in frame.columns:
            names.update(frame["descriptor"])
    return sorted(names)


def _restrict(frame: pd.DataFrame, descriptors) -> pd.DataFrame:
    if descriptors is None or len(frame) == 0:
        return frame
    return frame[frame["descriptor"].isin([str(d) for d in descriptors])]


def _columns(*frames) -> list[tuple[str, str]]:
    # A figure always has at least one column, so empty input still gives a (no data) figure.
    return panels_of(*frames) or [("", "")]


def _title(panel) -> str:
    return panel_title(*panel) if panel != ("", "") else NO_DATA


def _line_grid(rows, panels, universe, ks, suptitle, out_pdf, out_png):
    """rows: [(ylabel, {panel: series})]; one line per descriptor per panel."""
    with _style_context():
        fig, axes = _new_figure(len(rows), len(panels))
        drawn = set()
        for r, (ylabel, by_panel) in enumerate(rows):
            for c, panel in enumerate(panels):
                ax = axes[r, c]
                drawn.update(_draw_lines(ax, by_panel.get(panel, {}), universe, ks))
                _frame_panel(ax, r, c, len(rows), _title(panel), ylabel)
        _legend(fig, drawn, universe)
        fig.suptitle(suptitle)
    save_figure(fig, out_pdf, out_png)
    return fig


def _by_panel(frame: pd.DataFrame, panels, value: str, scale: float, what: str) -> dict:
    out = {}
    for panel in panels:
        rows = frame[(frame["dataset"] == panel[0]) & (frame["subset"] == panel[1])]
        _check_unique(rows, f"{what}, {panel_title(*panel)}")
        out[panel] = _series(rows, value, scale)
    return out


# ----------------------------------------------------------------------------- figures

def plot_retrieval(retrieval_table, out_pdf, out_png, relevance: str = "covisibility",
                   descriptors=None) -> Figure:
    """Landmark retrieval / place recognition (paper Fig. "retrieval").

    Rows: P@k, R@k; columns: dataset / subset; one line per descriptor, x = k, y in [0, 1].
    """
    ret = _restrict(read_table(retrieval_table, "retrieval", RETRIEVAL_COLUMNS), descriptors)
    universe = _universe(ret, descriptors=descriptors)
    sel = ret[ret["relevance"] == relevance]
    panels = _columns(sel)
    rows = [(metric, _by_panel(sel[sel["metric"] == metric], panels, "value", 1.0,
                               f"retrieval table, {relevance} {metric}"))
            for metric in ("P@k", "R@k")]
    return _line_grid(rows, panels, universe, _ks(sel),
                      f"Landmark retrieval (P@k) and place recognition (R@k), {relevance} relevance",
                      out_pdf, out_png)


def plot_relevance(retrieval_table, out_pdf, out_png, descriptors=None) -> Figure:
    """P@k and R@k under both relevance definitions (supplementary P@k / R@k curves).

    Rows: P@k covisibility, P@k pose, R@k covisibility, R@k pose; columns: dataset / subset.
    """
    ret = _restrict(read_table(retrieval_table, "retrieval", RETRIEVAL_COLUMNS), descriptors)
    universe = _universe(ret, descriptors=descriptors)
    panels = _columns(ret)
    rows = []
    for metric in ("P@k", "R@k"):
        for relevance in ("covisibility", "pose"):
            sel = ret[(ret["metric"] == metric) & (ret["relevance"] == relevance)]
            rows.append((f"{metric} ({relevance})",
                         _by_panel(sel, panels, "value", 1.0,
                                   f"retrieval table, {relevance} {metric}")))
    return _line_grid(rows, panels, universe, _ks(ret),
                      "Retrieval metrics by visual overlap (covisibility) and by pose proximity",
                      out_pdf, out_png)


def plot_task1(localization_table, out_pdf, out_png, threshold,
               methods=TASK1_METHODS, descriptors=None) -> Figure:
    """Task 1, pose approximation (paper Fig. "pose_approximation").

    Rows: EWB, BDI, CSI (``methods``); columns: dataset / subset; accuracy (%) within
    ``threshold`` vs k, one line per descriptor (the bounds only where they were run: EWB).
    """
    loc = _restrict(read_table(localization_table, "localization", LOCALIZATION_COLUMNS),
                    descriptors)
    universe = _universe(loc, descriptors=descriptors)
    key = threshold_key(threshold)
    sel = loc[(loc["task"] == "task1") & (loc["threshold"] == key)]
    panels = _columns(sel)
    rows = [(f"{METHOD_LABELS.get(m, m)}\n{ACCURACY_LABEL}",
             _by_panel(sel[sel["method"] == m], panels, "accuracy", 100.0,
                       f"localization table, task1 {m} at {key}"))
            for m in methods]
    return _line_grid(rows, panels, universe, _ks(sel),
                      f"Task 1 (pose approximation), accuracy within {threshold_label(key)}",
                      out_pdf, out_png)


def plot_task2(localization_table, task: str, feature: str | None, out_pdf, out_png,
               thresholds, method: str | None = None,
               descriptors=None) -> Figure:
    """Task 2a / 2b for one local feature (paper Figs. "local_SFM", "global_SFM" and the
    supplementary per-feature figures).

    Rows: one per threshold (high, then low accuracy); columns: dataset / subset; accuracy (%)
    vs k, one line per descriptor. ``method`` defaults to local-sfm / global-sfm.
    """
    if task not in TASK2_METHODS:
        raise ValueError(f"task must be one of {sorted(TASK2_METHODS)}, got {task!r}")
    loc = _restrict(read_table(localization_table, "localization", LOCALIZATION_COLUMNS),
                    descriptors)
    universe = _universe(loc, descriptors=descriptors)
    method = method or TASK2_METHODS[task]
    sel = loc[(loc["task"] == task) & (loc["method"] == method)]
    feature = _resolve_feature(sel, task, feature)
    sel = sel[sel["feature"] == feature]
    keys = [threshold_key(t) for t in thresholds]
    panels = _columns(sel[sel["threshold"].isin(keys)])
    rows = [(f"{ACCURACY_LABEL}\n{threshold_label(key)}",
             _by_panel(sel[sel["threshold"] == key], panels, "accuracy", 100.0,
                       f"localization table, {task} {method} {feature} at {key}"))
            for key in keys]
    name = {"task2a": "pose estimation without a global map",
            "task2b": "pose estimation with a global map"}[task]
    return _line_grid(rows, panels, universe, _ks(sel),
                      f"{TASK_LABELS[task]} ({name}), {method}, {feature}", out_pdf, out_png)
