"""How each descriptor degrades along a difficulty sweep: its curve and where it halves.

A sweep's levels are datasets of the grid (locbench.sweeps.levels), so ``accuracy_ci.csv``
already holds each descriptor's accuracy at each level with its bootstrap interval over the
level's queries. This module picks, per sweep and task, one cell per level (Task 1's EWB, each
Task 2 with each local feature; every task at the k given; the loosest evaluated threshold;
all queries) and writes

- ``difficulty_curves.csv`` (columns :data:`CURVE_COLUMNS`): the points of the curves, level
  by level;
- ``difficulty.csv`` (:data:`HALF_COLUMNS`): per sweep, task and descriptor, the accuracy at
  the easiest level (the first listed) and at the hardest, and ``half_level``: the first level
  at which the accuracy falls below half of the easiest level's (empty where it never does
  within the levels, or where the easiest accuracy is 0). The bounds (oracle, random) get
  their rows too, marked ``is_bound``: the oracle's row says whether the sweep makes the
  task impossible or only the retrieval harder.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import pandas as pd

from ..localization.evaluation import ALL_SUBSET, format_threshold, parse_threshold

CURVE_COLUMNS = ("family", "base", "sweep", "degradation", "level", "level_index", "label",
                 "dataset", "task", "method", "feature", "k", "threshold", "descriptor",
                 "is_bound", "accuracy", "ci_low", "ci_high", "n_queries")
HALF_COLUMNS = ("family", "base", "sweep", "degradation", "task", "method", "feature", "k",
                "threshold", "descriptor", "is_bound", "easiest_level", "easiest_accuracy",
                "easiest_ci_low", "easiest_ci_high", "hardest_level", "hardest_accuracy",
                "hardest_ci_low", "hardest_ci_high", "half_level", "half_level_accuracy",
                "n_levels")
# Task 1's method on the curves: the one every descriptor and bound has.
CURVE_TASK1_METHOD = "ewb"


def loosest_threshold(thresholds: Sequence) -> str:
    """The table label of the loosest of (metres, degrees) thresholds (largest both ways)."""
    pairs = [tuple(map(float, t)) if not isinstance(t, str) else parse_threshold(t)
             for t in thresholds]
    if not pairs:
        raise ValueError("no thresholds: the difficulty curves need one")
    return format_threshold(*max(pairs))


def curve_k(task_ks: Sequence[int], wanted: int) -> int:
    """The k of a task's grid nearest to ``wanted`` (the smaller on a tie)."""
    ks = sorted(int(k) for k in task_ks)
    if not ks:
        raise ValueError("a task without k")
    return min(ks, key=lambda k: (abs(k - wanted), k))


def difficulty_curves(accuracy: pd.DataFrame, levels: Sequence[Mapping], threshold: str,
                      ks: Mapping[str, int]) -> pd.DataFrame:
    """The curve points (CURVE_COLUMNS) of ``levels`` (locbench.sweeps.levels.sweep_levels)
    from the rows of ``accuracy_ci.csv``: subset all, ``threshold``, each task at ``ks[task]``,
    Task 1 by EWB."""
    if not len(accuracy):
        return pd.DataFrame(columns=list(CURVE_COLUMNS))
    frame = accuracy.copy()
    frame["k"] = frame["k"].astype(int)
    frame = frame[(frame["subset"].astype(str) == ALL_SUBSET)
                  & (frame["threshold"].astype(str) == threshold)]
    rows = []
    for level in levels:
        here = frame[frame["dataset"].astype(str) == level["dataset"]]
        for task, k in ks.items():
            cells = here[(here["task"] == task) & (here["k"] == int(k))]
            if task == "task1":
                cells = cells[cells["method"].astype(str) == CURVE_TASK1_METHOD]
            for _, row in cells.iterrows():
                rows.append({**{key: level[key] for key in ("family", "base", "sweep",
                                                            "degradation", "level",
                                                            "level_index", "label", "dataset")},
                             "task": task, "method": row["method"], "feature": row["feature"],
                             "k": int(k), "threshold": threshold,
                             "descriptor": row["descriptor"], "is_bound": bool(row["is_bound"]),
                             "accuracy": row["accuracy"], "ci_low": row["ci_low"],
                             "ci_high": row["ci_high"], "n_queries": row["n_queries"]})
    out = pd.DataFrame(rows, columns=list(CURVE_COLUMNS))
    # The sweeps in the order the grid lists them, the tasks in theirs, each line's levels
    # from the easiest; features and descriptors as the accuracy table has them.
    families = list(dict.fromkeys(level["family"] for level in levels))
    order = pd.DataFrame({"f": out["family"].map(families.index),
                          "t": out["task"].map(list(ks).index)})
    index = order.assign(i=range(len(out))).sort_values(["f", "t"], kind="stable")["i"]
    return out.iloc[index.to_numpy()].reset_index(drop=True)


def half_levels(curves: pd.DataFrame) -> pd.DataFrame:
    """Per family, task, variant and descriptor (HALF_COLUMNS): the easiest and hardest
    levels' accuracies and the first level below half of the easiest's."""
    rows = []
    if not len(curves):
        return pd.DataFrame(columns=list(HALF_COLUMNS))
    keys = ["family", "task", "method", "feature", "descriptor"]
    for _, line in curves.groupby(keys, sort=False, dropna=False):
        line = line.sort_values("level_index")
        first, last = line.iloc[0], line.iloc[-1]
        easiest = float(first["accuracy"])
        half_level, half_accuracy = None, math.nan
        if math.isfinite(easiest) and easiest > 0:
            for _, point in line.iloc[1:].iterrows():
                if float(point["accuracy"]) < easiest / 2:
                    half_level, half_accuracy = point["level"], float(point["accuracy"])
                    break
        rows.append({"family": first["family"], "base": first["base"], "sweep": first["sweep"],
                     "degradation": first["degradation"], "task": first["task"],
                     "method": first["method"], "feature": first["feature"], "k": first["k"],
                     "threshold": first["threshold"], "descriptor": first["descriptor"],
                     "is_bound": first["is_bound"], "easiest_level": first["level"],
                     "easiest_accuracy": easiest, "easiest_ci_low": first["ci_low"],
                     "easiest_ci_high": first["ci_high"], "hardest_level": last["level"],
                     "hardest_accuracy": last["accuracy"], "hardest_ci_low": last["ci_low"],
                     "hardest_ci_high": last["ci_high"], "half_level": half_level,
                     "half_level_accuracy": half_accuracy, "n_levels": len(line)})
    return pd.DataFrame(rows, columns=list(HALF_COLUMNS))
