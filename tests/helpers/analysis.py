"""Small scenes for the per-query analyses (predictiveness, failures, gallery).

Errors tables are made the way the workflow makes them: estimated poses are the ground truth
moved by a chosen distance (and turned by a chosen angle), evaluated by the real
``evaluation.evaluate_queries``, with the localizer's ``reason`` column added, and optionally
written to and read back from an ``errors.csv`` in the workflow's cell layout.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from locbench.localization.evaluation import evaluate_queries
from locbench.analysis.query_outcomes import Cell, QuerySet, cell_labels, read_cell

THRESHOLDS = [(0.25, 2.0), (5.0, 10.0)]
LOW, HIGH = "5m,10deg", "0.25m,2deg"


def pose_at(center, yaw_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera (qvec, tvec) of a camera at ``center`` turned by ``yaw_deg`` about y."""
    half = math.radians(yaw_deg) / 2
    qvec = np.array([math.cos(half), 0.0, math.sin(half), 0.0])
    w, x, y, z = qvec
    rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return qvec, -rotation @ np.asarray(center, np.float64)


def errors_frame(names, gt_centers, outcomes, subsets=None, thresholds=THRESHOLDS
                 ) -> pd.DataFrame:
    """errors.csv rows of one cell.

    ``outcomes[i]``: (position_error_m, rotation_error_deg, reason) -- position None means the
    query failed with ``reason`` -- or None for a query without ground truth (its
    ``gt_centers`` row is ignored).
    """
    return evaluated_cell(names, gt_centers, outcomes, subsets, thresholds)[0]


def evaluated_cell(names, gt_centers, outcomes, subsets=None, thresholds=THRESHOLDS
                   ) -> tuple[pd.DataFrame, list[dict]]:
    """The errors.csv rows of one cell (as :func:`errors_frame`) and the accuracy rows that
    ``evaluate_queries`` summarises them into (per subset, "all" added, and threshold)."""
    subsets = subsets or [("all",)] * len(names)
    estimated, ground_truth, reasons = {}, {}, []
    for name, center, outcome in zip(names, gt_centers, outcomes):
        if outcome is None:
            estimated[name] = pose_at(center)
            reasons.append("")
            continue
        ground_truth[name] = pose_at(center)
        position, rotation, reason = outcome
        if position is None:
            reasons.append(reason)
            continue
        estimated[name] = pose_at(np.asarray(center, np.float64) + [position, 0.0, 0.0], rotation)
        reasons.append("")
    per_query, summary = evaluate_queries(list(names),
                                          {n: list(s) for n, s in zip(names, subsets)},
                                          estimated, ground_truth, thresholds)
    frame = pd.DataFrame(per_query)
    frame["reason"] = reasons
    return frame, summary


def cell_of(dataset: str, task: str, descriptor: str, variant: str, k: int, errors,
            root: Path | None = None) -> Cell:
    """A Cell; with ``root`` written to root/{dataset}/{task}/{descriptor}/{variant}/k{k}/errors.csv
    and read back through ``read_cell`` (the workflow's path, the labels as the rule gives them)."""
    if root is None:
        method, feature = cell_labels(task, variant)
        return Cell(dataset, task, method, feature, descriptor, k, errors)
    path = Path(root) / dataset / task / descriptor / variant / f"k{k}" / "errors.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    errors.to_csv(path, index=False)
    return read_cell(path, dataset, task, descriptor, variant, k)


def line_scene(n_queries: int = 6, n_db: int = 8, subsets=None) -> dict:
    """Database cameras every 10 m along x; query i 1 m beside database image i.

    Covisibility: query i sees database images i and i + 1. Pose relevance: within 12 m.
    Returns centres, relevance matrices and names (rankings are the tests' choice).
    """
    db_centers = np.array([[10.0 * j, 0.0, 0.0] for j in range(n_db)])
    query_centers = np.array([[10.0 * i + 1.0, 0.0, 0.0] for i in range(n_queries)])
    covisibility = np.zeros((n_queries, n_db), bool)
    for i in range(n_queries):
        covisibility[i, i] = True
        if i + 1 < n_db:
            covisibility[i, i + 1] = True
    distance = np.linalg.norm(query_centers[:, None] - db_centers[None], axis=2)
    return {"query_names": [f"q{i}" for i in range(n_queries)],
            "db_names": [f"db{j}" for j in range(n_db)],
            "query_centers": query_centers, "db_centers": db_centers,
            "relevance": {"covisibility": covisibility, "pose": distance <= 12.0},
            "query_subsets": subsets or [("all",)] * n_queries}


def query_set(scene: dict, rankings: dict, dataset: str = "line", subsets=None,
              image_paths=None) -> QuerySet:
    subset_names = subsets or list(dict.fromkeys(s for q in scene["query_subsets"] for s in q))
    return QuerySet(dataset, scene["query_names"], scene["query_subsets"], subset_names,
                    scene["query_centers"], scene["db_centers"], scene["relevance"],
                    {d: np.asarray(r) for d, r in rankings.items()}, scene["db_names"],
                    dict(image_paths or {}))
