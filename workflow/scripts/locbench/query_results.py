"""Per-query localization output: one row per query of the dataset, localized or not.

``poses.csv`` columns: name, subsets (``;``-joined), status (localized | failed), reason (empty
when localized), qw, qx, qy, qz, tx, ty, tz (world-to-camera; empty when failed),
n_retrieved, n_matches, n_correspondences, n_inliers, n_model_points, retrieved (``;``-joined
database image names used). ``submission.txt`` is the visuallocalization.net file:
``name qw qx qy qz tx ty tz`` for each localized query.
"""
from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import PurePosixPath

from .io_utils import atomic_path
from .options import SubmissionNaming

COLUMNS = ["name", "subsets", "status", "reason", "qw", "qx", "qy", "qz", "tx", "ty", "tz",
           "n_retrieved", "n_matches", "n_correspondences", "n_inliers", "n_model_points",
           "retrieved"]


@dataclass
class QueryPose:
    name: str
    subsets: tuple[str, ...]
    qvec: tuple[float, ...] | None = None
    tvec: tuple[float, ...] | None = None
    reason: str = ""
    n_retrieved: int = 0
    n_matches: int = 0
    n_correspondences: int = 0
    n_inliers: int = 0
    n_model_points: int = 0
    retrieved: list[str] = field(default_factory=list)

    @property
    def localized(self) -> bool:
        return self.qvec is not None

    def row(self) -> list:
        pose = (list(self.qvec) + list(self.tvec)) if self.localized else [""] * 7
        return [self.name, ";".join(self.subsets), "localized" if self.localized else "failed",
                "" if self.localized else (self.reason or "unknown"),
                *[repr(float(v)) if v != "" else "" for v in pose],
                self.n_retrieved, self.n_matches, self.n_correspondences, self.n_inliers,
                self.n_model_points, ";".join(self.retrieved)]


def write_query_poses(path: str | os.PathLike, results: list[QueryPose],
                      expected_names: list[str]) -> None:
    """Write one row per expected query, in that order; a missing or extra query is a bug."""
    by_name = {r.name: r for r in results}
    missing = [n for n in expected_names if n not in by_name]
    extra = [n for n in by_name if n not in set(expected_names)]
    if missing or extra or len(by_name) != len(results):
        raise ValueError(f"{path}: query results do not cover the dataset's queries exactly "
                         f"(missing {missing[:3]}, extra {extra[:3]})")
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(COLUMNS)
        for name in expected_names:
            writer.writerow(by_name[name].row())


def read_query_poses(path: str | os.PathLike) -> list[QueryPose]:
    out = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            localized = row["status"] == "localized"
            out.append(QueryPose(
                row["name"], tuple(s for s in row["subsets"].split(";") if s),
                tuple(float(row[c]) for c in ("qw", "qx", "qy", "qz")) if localized else None,
                tuple(float(row[c]) for c in ("tx", "ty", "tz")) if localized else None,
                row["reason"], int(row["n_retrieved"]), int(row["n_matches"]),
                int(row["n_correspondences"]), int(row["n_inliers"]), int(row["n_model_points"]),
                [s for s in row["retrieved"].split(";") if s]))
    return out


def submission_name(name: str, prefix: str = "", basename: bool = False,
                    components: int | None = None) -> str:
    """The image name the benchmark expects: Aachen wants the basename, RobotCar the last two
    components (``<camera>/<timestamp>.jpg`` of ``<condition>/<camera>/<timestamp>.jpg``)."""
    if basename:
        components = 1
    if components:
        name = "/".join(PurePosixPath(name).parts[-int(components):])
    return prefix + name


def write_submission(path: str | os.PathLike, results: list[QueryPose], prefix: str = "",
                     basename: bool = False, components: int | None = None) -> None:
    """visuallocalization.net format; non-localized queries are left out (counted as failures)."""
    with atomic_path(path) as tmp, open(tmp, "w") as out:
        for r in results:
            if r.localized and all(math.isfinite(v) for v in (*r.qvec, *r.tvec)):
                values = " ".join(f"{v:.10g}" for v in (*r.qvec, *r.tvec))
                out.write(f"{submission_name(r.name, prefix, basename, components)} {values}\n")


def write_run(outputs, dataset, results: list[QueryPose], thresholds, labels: dict,
              naming: SubmissionNaming) -> None:
    """Write every output of one localization run: poses, submission, errors and accuracy.

    The evaluation is part of the localization job (not a job of its own) because it costs
    milliseconds while a job costs a process start; a dataset without query ground truth gets
    the per-query errors as NaN and an accuracy table with no rows.
    ``labels``: dataset, descriptor, feature, task, method, k (the table's key columns).
    """
    import pandas as pd

    from .evaluation import evaluate_queries

    queries = dataset.queries
    write_query_poses(outputs.poses, results, [q.name for q in queries])
    write_submission(outputs.submission, results, naming.submission_prefix,
                     naming.submission_basename, naming.submission_components)
    estimated = {r.name: (r.qvec, r.tvec) if r.localized else None for r in results}
    ground_truth = {q.name: (q.qvec, q.tvec) for q in queries if q.pose is not None}
    per_query, summary = evaluate_queries([q.name for q in queries],
                                          {q.name: list(q.subsets) for q in queries},
                                          estimated, ground_truth,
                                          [tuple(t) for t in thresholds], subsets=dataset.subsets)
    errors = pd.DataFrame(per_query)
    errors["reason"] = [r.reason for r in results]
    summary = pd.DataFrame(summary)
    if not dataset.has_query_poses:
        summary = summary.iloc[0:0]
    for position, column in enumerate(("dataset", "descriptor", "feature", "task", "method", "k")):
        summary.insert(position if position == 0 else position + 1, column, labels[column])
    with atomic_path(outputs.errors) as tmp:
        errors.to_csv(tmp, index=False)
    with atomic_path(outputs.accuracy) as tmp:
        summary.to_csv(tmp, index=False)
