"""Measuring trained descriptors on a held-out dataset with the benchmark's own definitions.

``retrieval_report`` computes, for one descriptor on one evaluation dataset (mapping images =
the database, queries with ground truth), what the training is meant to improve:

- R@k under pose relevance (``relevance.pose_relevance``, 25 m / 45 deg) and under
  covisibility (at least one shared observed point) when observations are given;
- Task 1 accuracy within (5 m, 10 deg) of EWB and CSI at each k, and their median position
  and rotation errors (``pose_approximation.approximate_poses`` +
  ``evaluation.evaluate_queries``);
- the spread of database-to-database cosines (mean, std, 5th / 95th percentile of the
  off-diagonal similarities): a descriptor whose cosines all sit at one value cannot weigh.

It is the tests' and ``tools/training_experiment.py``'s yardstick, not a workflow
stage (the workflow computes the same metrics in its own rules).
"""
from __future__ import annotations

import numpy as np

from locbench.localization.evaluation import evaluate_queries
from locbench.geometry.rigid import viewing_direction
from locbench.localization.pose_approximation import approximate_poses
from locbench.retrieval.relevance import covisibility_relevance, pose_relevance
from locbench.retrieval.ranking import rank_database
from locbench.retrieval.precision_recall import precision_recall_at_k


def retrieval_report(dataset, db_desc: np.ndarray, query_desc: np.ndarray,
                     observed: dict | None = None, ks=(1, 5), task1_ks=(3, 5),
                     threshold=(5.0, 10.0), alpha: float = 8.0) -> dict:
    db, queries = dataset.mapping, dataset.queries
    if len(db_desc) != len(db) or len(query_desc) != len(queries):
        raise ValueError(f"{len(db_desc)} database / {len(query_desc)} query descriptors for "
                         f"{len(db)} mapping images and {len(queries)} queries")
    if not dataset.has_query_poses:
        raise ValueError(f"dataset {dataset.name!r}: the check needs query ground truth")
    top = max(max(ks), max(task1_ks))
    indices, _ = rank_database(query_desc, db_desc, top)
    qc, dc = dataset.centers(queries), dataset.centers(db)
    qd = np.array([viewing_direction(q.qvec) for q in queries])
    dd = np.array([viewing_direction(d.qvec) for d in db])
    out = {}
    relevances = {"pose": pose_relevance(qc, qd, dc, dd, 25.0, 45.0)}  # the paper's thresholds
    if observed is not None:
        relevances["covisibility"] = covisibility_relevance(
            [observed.get(q.name, set()) for q in queries],
            [observed.get(d.name, set()) for d in db])[0]
    for name, relevant in relevances.items():
        for row in precision_recall_at_k(indices, relevant, ks):
            out[f"R@{row['k']} {name}"] = row["R@k"]
    db_poses = np.array([d.pose for d in db], np.float64)
    names = [q.name for q in queries]
    truth = {q.name: (q.qvec, q.tvec) for q in queries}
    for method in ("ewb", "csi"):
        for k in task1_ks:
            poses = approximate_poses(method, indices, query_desc, db_desc, db_poses, k, alpha)
            estimated = {n: (qv, tv) for n, (qv, tv, _w) in zip(names, poses)}
            _rows, summary = evaluate_queries(names, {n: ["all"] for n in names}, estimated,
                                              truth, [threshold], subsets=["all"],
                                              include_all=False)
            out[f"task1 {method.upper()}@{k}"] = summary[0]["accuracy"]
            out[f"task1 {method.upper()}@{k} median m"] = summary[0]["median_position_error_m"]
            out[f"task1 {method.upper()}@{k} median deg"] = summary[0]["median_rotation_error_deg"]
    cos = np.asarray(db_desc, np.float64) @ np.asarray(db_desc, np.float64).T
    off = cos[~np.eye(len(cos), dtype=bool)]
    out.update({"db cos mean": float(off.mean()), "db cos std": float(off.std()),
                "db cos p5": float(np.quantile(off, 0.05)),
                "db cos p95": float(np.quantile(off, 0.95))})
    return out
