"""Per-query localization output: one row per query of the dataset and cell, localized or not.

A localization job serves several cells (Task 1: every method and k; Task 2: every k) and writes
three files for all of them, each row keyed by the cell's ``method`` and ``k``:

- ``poses.csv``: method, k, name, subsets (``;``-joined), status (localized | failed), reason
  (empty when localized), qw, qx, qy, qz, tx, ty, tz (world-to-camera; empty when failed),
  n_retrieved, n_matches, n_correspondences, n_inliers, n_model_points, retrieved
  (``;``-joined database image names used);
- ``errors.csv``: method, k, then ``evaluation.evaluate_queries``'s per-query columns and the
  failure reason;
- ``accuracy.csv``: the accuracy per subset and threshold, under the table's key columns.

One file per job, not per cell, because Snakemake's cost in planning grows with the files it
tracks: 4 files for each of the default's 648 cells made up 91% of them.

``submission.txt`` is the visuallocalization.net file of one cell, written from the job's
``poses.csv`` (``write_cell_submission``): ``name qw qx qy qz tx ty tz`` per localized query.
"""
from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import PurePosixPath

from ..infra.io_utils import atomic_path
from ..infra.options import SubmissionNaming

CELL_KEY = ["method", "k"]  # the leading columns of a job's poses.csv and errors.csv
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


def _check_covers(where, results: list[QueryPose], expected_names: list[str]) -> None:
    """One row per expected query; a missing or extra query is a bug."""
    by_name = {r.name for r in results}
    missing = [n for n in expected_names if n not in by_name]
    extra = [n for n in by_name if n not in set(expected_names)]
    if missing or extra or len(by_name) != len(results):
        raise ValueError(f"{where}: query results do not cover the dataset's queries exactly "
                         f"(missing {missing[:3]}, extra {extra[:3]})")


def write_query_poses(path: str | os.PathLike, cells: list[tuple[str, int, list[QueryPose]]],
                      expected_names: list[str]) -> None:
    """Write every cell's (method, k, results) rows, one per expected query in that order."""
    for method, k, results in cells:
        _check_covers(f"{path} ({method}, k={k})", results, expected_names)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(CELL_KEY + COLUMNS)
        for method, k, results in cells:
            by_name = {r.name: r for r in results}
            for name in expected_names:
                writer.writerow([method, k, *by_name[name].row()])


def _query_pose(row: dict) -> QueryPose:
    localized = row["status"] == "localized"
    return QueryPose(
        row["name"], tuple(s for s in row["subsets"].split(";") if s),
        tuple(float(row[c]) for c in ("qw", "qx", "qy", "qz")) if localized else None,
        tuple(float(row[c]) for c in ("tx", "ty", "tz")) if localized else None,
        row["reason"], int(row["n_retrieved"]), int(row["n_matches"]),
        int(row["n_correspondences"]), int(row["n_inliers"]), int(row["n_model_points"]),
        [s for s in row["retrieved"].split(";") if s])


def _rows(path: str | os.PathLike):
    """(line number, method, k, QueryPose) of every row of a poses file, in file order."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        absent = [c for c in CELL_KEY + COLUMNS if c not in (reader.fieldnames or [])]
        if absent:
            raise ValueError(f"{path}: missing column(s) {absent}")
        for line, row in enumerate(reader, start=2):
            try:
                yield line, row["method"], int(row["k"]), _query_pose(row)
            except ValueError as error:
                raise ValueError(f"{path}, line {line}: {error}") from error


def read_query_poses(path: str | os.PathLike, method: str, k: int) -> list[QueryPose]:
    """The rows of one cell (``method``, ``k``) of a job's poses.csv, in file order."""
    out = [pose for _, m, kk, pose in _rows(path) if m == method and kk == int(k)]
    if not out:
        raise ValueError(f"{path}: no rows of cell method={method!r}, k={k}")
    return out


def read_job_poses(path: str | os.PathLike) -> dict[tuple[str, int], list[QueryPose]]:
    """Every cell's rows of a poses file (a job's, or one query shard's), by (method, k) in
    the order the cells first appear; a shard without queries has none."""
    cells: dict[tuple[str, int], list[QueryPose]] = {}
    for _, method, k, pose in _rows(path):
        cells.setdefault((method, k), []).append(pose)
    return cells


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


def write_cell_submission(poses: str | os.PathLike, method: str, k: int,
                          naming: SubmissionNaming, submission: str | os.PathLike) -> int:
    """One cell's submission file from its job's poses.csv; returns the queries it lists."""
    results = read_query_poses(poses, method, k)
    write_submission(submission, results, naming.submission_prefix, naming.submission_basename,
                     naming.submission_components)
    return sum(r.localized for r in results)


def write_job(outputs, dataset, cells: list[tuple[dict, list[QueryPose]]], thresholds) -> None:
    """Write the files of one localization job (``outputs``: poses, errors, accuracy) for its
    cells, each a (labels, one QueryPose per query) pair; labels: dataset, descriptor, feature,
    task, method, k (the accuracy table's key columns).

    The evaluation is part of the localization job (not a job of its own) because it costs
    milliseconds while a job costs a process start; a dataset without query ground truth gets
    the per-query errors as NaN and an accuracy table with no rows.
    """
    import pandas as pd

    from .evaluation import evaluate_queries

    queries = dataset.queries
    names = [q.name for q in queries]
    write_query_poses(outputs.poses, [(labels["method"], labels["k"], results)
                                      for labels, results in cells], names)
    ground_truth = {q.name: (q.qvec, q.tvec) for q in queries if q.pose is not None}
    errors, summaries = [], []
    for labels, results in cells:
        estimated = {r.name: (r.qvec, r.tvec) if r.localized else None for r in results}
        per_query, summary = evaluate_queries(names, {q.name: list(q.subsets) for q in queries},
                                              estimated, ground_truth,
                                              [tuple(t) for t in thresholds],
                                              subsets=dataset.subsets)
        by_name = {r.name: r for r in results}
        cell_errors = pd.DataFrame(per_query)
        cell_errors["reason"] = [by_name[name].reason for name in names]
        for position, column in enumerate(CELL_KEY):
            cell_errors.insert(position, column, labels[column])
        errors.append(cell_errors)
        summary = pd.DataFrame(summary)
        if not dataset.has_query_poses:
            summary = summary.iloc[0:0]
        for position, column in enumerate(("dataset", "descriptor", "feature", "task", "method",
                                           "k")):
            summary.insert(position if position == 0 else position + 1, column, labels[column])
        summaries.append(summary)
    with atomic_path(outputs.errors) as tmp:
        pd.concat(errors, ignore_index=True).to_csv(tmp, index=False)
    with atomic_path(outputs.accuracy) as tmp:
        pd.concat(summaries, ignore_index=True).to_csv(tmp, index=False)
