"""Localization metrics: pose errors, accuracy within (X m, Y deg) thresholds, median errors.

- position error ``||c_est - c_gt||`` (camera centres ``c = -R^T t``), in metres;
- rotation error ``arccos((trace(R_est^T R_gt) - 1) / 2)`` in degrees (cosine clipped to [-1, 1]);
- a query is localized *within* (X, Y) iff ``position_error < X and rotation_error < Y``, strict
  as in the paper's supplementary ("c_error < X and R_error < Y"): an error exactly at the
  threshold is NOT within;
- accuracy = (queries within) / (queries with ground truth), a fraction in [0, 1]. Every query
  with ground truth is in the denominator; a query without an estimate (failure) has infinite
  errors, is never within, and enters the medians as +inf, so a median is inf when more than
  half of the queries failed (the honest value: the median query was not localized). Queries
  without ground truth get NaN errors and are left out of the summary (counted separately).
"""
from __future__ import annotations

import math
import re

import numpy as np

from ..geometry.rigid import camera_center, quaternion_to_rotation, rotation_error_deg

ALL_SUBSET = "all"
# The method name that the rows of each Task 2 carry in the tables (Task 1's are its weightings,
# pose_approximation.METHODS).
TASK2_METHODS = {"task2a": "local-sfm", "task2b": "global-sfm"}


def cell_labels(task: str, variant: str) -> tuple[str, str]:
    """(method, feature) of a cell's variant: Task 1's variant is its method, Task 2's its local
    feature (the workflow's ``{task}/{descriptor}/{variant}/k{k}`` cell names)."""
    if task == "task1":
        return variant, "none"
    if task in TASK2_METHODS:
        return TASK2_METHODS[task], variant
    raise ValueError(f"unknown task {task!r} (expected task1, task2a or task2b)")

_THRESHOLD = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*m\s*,\s*"
                        r"([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*deg\s*$")


def _number(value: float) -> str:
    text = f"{float(value):.10g}"
    return text


def format_threshold(m: float, deg: float) -> str:
    """(0.25, 2) -> "0.25m,2deg"."""
    return f"{_number(m)}m,{_number(deg)}deg"


def parse_threshold(text: str) -> tuple[float, float]:
    """"0.25m,2deg" -> (0.25, 2.0); ValueError naming the text otherwise."""
    match = _THRESHOLD.match(str(text))
    if not match:
        raise ValueError(f"threshold {text!r} is not of the form '<metres>m,<degrees>deg' "
                         "(e.g. '0.25m,2deg')")
    return float(match.group(1)), float(match.group(2))


def pose_errors(est_qvec, est_tvec, gt_qvec, gt_tvec) -> tuple[float, float]:
    """(position_error_m, rotation_error_deg) between world-to-camera poses."""
    position = float(np.linalg.norm(camera_center(est_qvec, est_tvec) - camera_center(gt_qvec, gt_tvec)))
    rotation = rotation_error_deg(quaternion_to_rotation(est_qvec), quaternion_to_rotation(gt_qvec))
    return position, rotation


def within(position_error, rotation_error, max_m: float, max_deg: float):
    """Strictly below both thresholds (inf and NaN errors are never within)."""
    return (np.asarray(position_error) < max_m) & (np.asarray(rotation_error) < max_deg)


def _check_pose(pose, where: str):
    if pose is None:
        return None
    qvec, tvec = (np.asarray(v, np.float64).reshape(-1) for v in pose)
    if qvec.shape != (4,) or tvec.shape != (3,) or not (np.all(np.isfinite(qvec)) and
                                                        np.all(np.isfinite(tvec))):
        raise ValueError(f"{where}: expected a finite (qvec (4,), tvec (3,)) pose")
    if np.linalg.norm(qvec) < 1e-9:
        raise ValueError(f"{where}: zero quaternion")
    return qvec, tvec


def evaluate_queries(query_names, subsets_of_query: dict, estimated: dict, ground_truth: dict,
                     thresholds, subsets: list[str] | None = None, include_all: bool = True
                     ) -> tuple[list[dict], list[dict]]:
    """Per-query errors and per-(subset, threshold) summaries.

    ``estimated[name]`` is (qvec, tvec) or None / missing (not localized); ``ground_truth[name]``
    (qvec, tvec) or missing. ``subsets`` fixes the summary order (default: order of first
    appearance); ``include_all`` adds a subset "all" over every query unless one exists.

    per-query rows: {query, subsets ("day;night"), localized, has_ground_truth,
    position_error_m, rotation_error_deg, "within_<threshold>" for each threshold}.
    summary rows: {subset, threshold, accuracy, median_position_error_m,
    median_rotation_error_deg, n_queries, n_localized, n_without_ground_truth}.
    """
    thresholds = [(float(m), float(d)) for m, d in thresholds]
    for m, d in thresholds:
        if not (m > 0 and d > 0):
            raise ValueError(f"threshold ({m} m, {d} deg) must be positive")
    labels = [format_threshold(m, d) for m, d in thresholds]
    per_query = []
    for name in query_names:
        est = _check_pose(estimated.get(name), f"estimated pose of query {name!r}")
        gt = _check_pose(ground_truth.get(name), f"ground-truth pose of query {name!r}")
        if gt is None:
            pos = rot = math.nan
        elif est is None:
            pos = rot = math.inf
        else:
            pos, rot = pose_errors(est[0], est[1], gt[0], gt[1])
        row = {"query": name, "subsets": ";".join(subsets_of_query.get(name, [])),
               "localized": est is not None, "has_ground_truth": gt is not None,
               "position_error_m": pos, "rotation_error_deg": rot}
        for label, (m, d) in zip(labels, thresholds):
            row[f"within_{label}"] = bool(within(pos, rot, m, d))
        per_query.append(row)

    if subsets is None:
        subsets = []
        for name in query_names:
            for s in subsets_of_query.get(name, []):
                if s not in subsets:
                    subsets.append(s)
    subsets = list(subsets)
    members = {s: [r for r in per_query if s in subsets_of_query.get(r["query"], [])] for s in subsets}
    if include_all and ALL_SUBSET not in members:
        subsets.append(ALL_SUBSET)
        members[ALL_SUBSET] = per_query

    summary = []
    for subset in subsets:
        rows = [r for r in members[subset] if r["has_ground_truth"]]
        pos = np.array([r["position_error_m"] for r in rows], np.float64)
        rot = np.array([r["rotation_error_deg"] for r in rows], np.float64)
        n = len(rows)
        for label, (m, d) in zip(labels, thresholds):
            summary.append({
                "subset": subset,
                "threshold": label,
                "accuracy": float(within(pos, rot, m, d).mean()) if n else math.nan,
                "median_position_error_m": float(np.median(pos)) if n else math.nan,
                "median_rotation_error_deg": float(np.median(rot)) if n else math.nan,
                "n_queries": n,
                "n_localized": int(sum(r["localized"] for r in rows)),
                "n_without_ground_truth": len(members[subset]) - n,
            })
    return per_query, summary
