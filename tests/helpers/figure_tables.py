"""Every table the figure rules read, shaped like a workflow grid (datasets and their subsets,
descriptors, features, Task 1 methods, k, thresholds), built by the workflow's own code from
per-query outcomes.

Each dataset is a line scene (tests/helpers/analysis.py) with one query subset or two. A
descriptor's ranking comes from scores that mix the true camera distance with seeded noise
(its "quality"; the oracle ranks covisible images first, random is ``random_scores``), ranked
by ``retrieval.rank_scores``. A cell's outcome per query depends on whether a covisible image is
in its top k, so that accuracies, failure causes and gaps differ between descriptors the way
they do in a real run. From there on the real code makes the tables: P@k / R@k by
``precision_recall_at_k`` per subset (as rule retrieval_metrics), accuracies by
``evaluate_queries`` (as a localization job), the correlation records as
``stages.tables.correlation_table`` builds them and ``correlation.correlation_table``, the
failure causes and the oracle gap by ``failures``, the AUCs by ``predictiveness_table``. The
cost per query (``cost_accuracy.COST_COLUMNS``) takes each cell's accuracy over all its
queries and seeded seconds that grow with k and differ by descriptor and task.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from helpers.analysis import cell_of, evaluated_cell, line_scene, query_set
from locbench.analysis import correlation, failures, predictiveness
from locbench.analysis.cost_accuracy import COST_COLUMNS
from locbench.localization.evaluation import TASK2_METHODS, format_threshold
from locbench.localization.pose_estimation import FAILURE_REASONS
from locbench.retrieval.precision_recall import per_query_retrieval, precision_recall_at_k
from locbench.retrieval.ranking import random_scores, rank_scores

BOUNDS = ("oracle", "random")
RELEVANCE_KINDS = ("covisibility", "pose")
# How far a descriptor's ranking follows the true distance (1: exactly; the rest is noise).
QUALITY = {"densevlad": 0.6, "densevlad-mono": 0.5, "gem": 0.45, "netvlad": 0.55,
           "netvlad-pr": 0.6, "netvlad-loc": 0.7}


@dataclass
class GridTables:
    retrieval: pd.DataFrame
    localization: pd.DataFrame
    correlation: pd.DataFrame
    failures: pd.DataFrame
    oracle_gap: pd.DataFrame
    predictiveness: pd.DataFrame
    cost_per_query: pd.DataFrame


def _quality(descriptor: str, descriptors) -> float:
    if descriptor in QUALITY:
        return QUALITY[descriptor]
    # Other names: a quality by their rank among the sorted names, so that a table does not
    # depend on the order the names are given in.
    rank = sorted(descriptors).index(descriptor)
    return float(np.random.default_rng([11, rank]).uniform(0.35, 0.75))


def _ranking(descriptor: str, quality: float, scene: dict, top: int, seed) -> np.ndarray:
    distance = np.linalg.norm(scene["query_centers"][:, None] - scene["db_centers"][None], axis=2)
    if descriptor == "oracle":
        scores = (1000.0 * scene["relevance"]["covisibility"]
                  + 100.0 * scene["relevance"]["pose"] - distance)
    elif descriptor == "random":
        scores = random_scores(*distance.shape, seed=seed[-1])
    else:
        noise = np.random.default_rng(seed).standard_normal(distance.shape)
        scores = -quality * distance / 10.0 + (1.0 - quality) * 4.0 * noise
    return rank_scores(scores, top)[0].astype(np.int64)


def _outcomes(task: str, hit: np.ndarray, rng: np.random.Generator) -> list[tuple]:
    """(position error, rotation error, reason) per query; a query with a covisible image in
    its top k is mostly localized accurately, one without mostly fails (Task 2) or lands far
    off (Task 1, which always gives a pose)."""
    out = []
    for h in hit:
        if task == "task1":
            out.append((float(rng.exponential(2.0 if h else 20.0)),
                        float(rng.exponential(3.0 if h else 15.0)), ""))
        elif rng.random() < (0.1 if h else 0.7):
            out.append((None, None, str(rng.choice(FAILURE_REASONS))))
        else:
            out.append((float(rng.exponential(0.4 if h else 4.0)),
                        float(rng.exponential(1.5 if h else 6.0)), ""))
    return out


def grid_tables(datasets: dict[str, list[str]], descriptors, features, task1_methods,
                ks: dict[str, list[int]], thresholds, analysed=None, n_queries: int = 12,
                n_db: int = 30, n_boot: int = 20, seed: int = 0) -> GridTables:
    """The tables of a grid: ``datasets`` name -> its query subsets (["day", "night"], or
    ["all"] for a dataset without subsets); ``ks`` task -> k (and "retrieval"); ``thresholds``
    (m, deg) pairs of the evaluation. Task 1's bounds run EWB only, as in the workflow (no
    vectors for BDI / CSI).

    ``analysed``: the threshold labels of the per-query analyses (correlation, failures, gap,
    predictiveness; default every threshold). Their cost grows with each threshold while a
    figure draws one, so a test of the figures may name only that one. ``n_boot`` bootstrap
    resamples: few, as a figure only draws the intervals.
    """
    descriptors = [str(d) for d in descriptors]
    labels = ([format_threshold(m, d) for m, d in thresholds] if analysed is None
              else list(analysed))
    top = max(max(v) for v in ks.values())
    retrieval_rows, localization_rows, records, cells, query_sets = [], [], [], [], {}
    for d_index, (dataset, subsets) in enumerate(datasets.items()):
        # Queries split evenly over the subsets, in blocks (the synthetic scenes' day / night).
        query_subsets = [(subsets[i * len(subsets) // n_queries],) for i in range(n_queries)]
        scene = line_scene(n_queries, n_db, subsets=query_subsets)
        rankings = {d: _ranking(d, _quality(d, descriptors), scene, top, [seed, d_index, i])
                    for i, d in enumerate(descriptors)}
        qs = query_set(scene, rankings, dataset=dataset, subsets=list(subsets))
        query_sets[dataset] = qs
        masks = {s: np.array([s in q for q in query_subsets]) for s in subsets}
        for descriptor, ranking in rankings.items():
            for kind in RELEVANCE_KINDS:
                relevant = scene["relevance"][kind]
                for subset, mask in masks.items():
                    for r in precision_recall_at_k(ranking[mask], relevant[mask], ks["retrieval"]):
                        for metric in ("P@k", "R@k"):
                            retrieval_rows.append({
                                "dataset": dataset, "subset": subset, "descriptor": descriptor,
                                "relevance": kind, "k": r["k"], "metric": metric,
                                "value": r[metric], "n_queries": r["n_queries"],
                                "n_without_relevant": r["n_without_relevant"]})
        jobs = []
        for descriptor in descriptors:
            if "task1" in ks:
                methods = ["ewb"] if descriptor in BOUNDS else list(task1_methods)
                jobs += [("task1", descriptor, m, k) for m in methods for k in ks["task1"]]
            for task in ("task2a", "task2b"):
                if task in ks:
                    jobs += [(task, descriptor, f, k) for f in features for k in ks[task]]
        covisible = scene["relevance"]["covisibility"]
        for j, (task, descriptor, variant, k) in enumerate(jobs):
            ranking = rankings[descriptor]
            hit = np.take_along_axis(covisible, ranking[:, :k], axis=1).any(axis=1)
            rng = np.random.default_rng([seed, d_index, j])
            errors, summary = evaluated_cell(scene["query_names"], scene["query_centers"],
                                             _outcomes(task, hit, rng), query_subsets, thresholds)
            cell = cell_of(dataset, task, descriptor, variant, k, errors)
            cells.append(cell)
            localization_rows += [{"dataset": dataset, "descriptor": descriptor,
                                   "feature": cell.feature, "task": task, "method": cell.method,
                                   "k": k, **row} for row in summary]
            if descriptor in BOUNDS:
                continue  # the bounds are references, never points of a coefficient
            for subset, mask in masks.items():
                for kind in RELEVANCE_KINDS:
                    values = per_query_retrieval(ranking[mask], scene["relevance"][kind][mask], k)
                    for metric, per_query in values.items():
                        for label in labels:
                            localized = errors[f"within_{label}"].to_numpy(float)[mask]
                            for scope in ("all k", f"k={k}"):
                                records.append({
                                    "dataset": dataset, "subset": subset, "task": task,
                                    "method": cell.method, "feature": cell.feature,
                                    "threshold": label, "relevance": kind, "metric": metric,
                                    "scope": scope, "descriptor": descriptor, "k": k,
                                    "retrieval": per_query, "localized": localized})
    oracle = "oracle" if "oracle" in descriptors else None
    costs = []
    for row in localization_rows:
        if row["subset"] != "all":
            continue
        rng = np.random.default_rng([seed, descriptors.index(row["descriptor"]), row["k"]])
        task = {"task1": 0.02, "task2a": 2.0, "task2b": 0.5}[row["task"]]
        seconds = task * (1 + row["k"] / 5) * rng.uniform(0.5, 2.0)
        pairs = 0.0 if row["task"] == "task1" else float(row["k"])
        costs.append({**{c: float("nan") for c in COST_COLUMNS},
                      **{key: row[key] for key in ("dataset", "task", "method", "feature",
                                                   "descriptor", "k", "threshold",
                                                   "accuracy")},
                      "kind": row["descriptor"], "bound": row["descriptor"] in BOUNDS,
                      "base": "", "n_queries": n_queries, "pairs_per_query": pairs,
                      "seconds_per_query": seconds})
    return GridTables(
        retrieval=pd.DataFrame(retrieval_rows),
        localization=pd.DataFrame(localization_rows),
        correlation=pd.DataFrame(correlation.correlation_table(records, n_boot=n_boot,
                                                               seed=seed)),
        failures=pd.DataFrame(failures.failure_table(cells, query_sets, labels),
                              columns=failures.FAILURE_COLUMNS),
        oracle_gap=pd.DataFrame(failures.oracle_gap_table(cells, query_sets, labels,
                                                          oracle=oracle, n_boot=n_boot,
                                                          seed=seed) if oracle else [],
                                columns=failures.GAP_COLUMNS),
        predictiveness=pd.DataFrame(predictiveness.predictiveness_table(
            cells, query_sets, labels, bounds=[b for b in BOUNDS if b in descriptors],
            n_boot=n_boot, seed=seed), columns=predictiveness.TABLE_COLUMNS),
        cost_per_query=pd.DataFrame(costs, columns=list(COST_COLUMNS)))


def write_tables(tables: GridTables, folder) -> dict[str, str]:
    """The tables as the workflow's CSV files (what the figure rules read): name -> path."""
    paths = {}
    for name in ("retrieval", "localization", "correlation", "failures", "oracle_gap",
                 "predictiveness", "cost_per_query"):
        path = folder / f"{name}.csv"
        predictiveness.write_table(getattr(tables, name).to_dict("records"), path,
                                   list(getattr(tables, name).columns))
        paths[name] = str(path)
    return paths



# The sweeps of the difficulty figure's tables: (family, base, kind, degradation, levels), one
# of each kind, as config/sweeps.yaml defines them.
SWEEPS = (("handheld-gap", "synthetic-handheld", "viewpoint_gap", None, [0, 2, 4]),
          ("driving-density", "synthetic-driving", "density", None, [1, 2, 4]),
          ("handheld-light", "synthetic-handheld", "illumination", None, [0, 0.25, 0.5, 0.75, 1]),
          ("handheld-jpeg", "synthetic-handheld", "quality", "jpeg", [90, 30, 10, 5]))


def difficulty_curves_table(descriptors, features, ks: dict[str, list[int]], threshold: str,
                            k: int = 5, seed: int = 0) -> pd.DataFrame:
    """The difficulty curves (``difficulty_curves.csv``) of the four SWEEPS, made by the
    workflow's own ``difficulty_curves`` from accuracy rows shaped like ``accuracy_ci.csv``:
    each descriptor's accuracy falls with the level at a rate of its own (seeded), the oracle
    least, random at the bottom."""
    from locbench.analysis.difficulty import curve_k, difficulty_curves
    from locbench.sweeps.levels import level_name

    rng = np.random.default_rng(seed)
    levels, rows = [], []
    for family, base, kind, degradation, values in SWEEPS:
        for index, value in enumerate(values):
            dataset = level_name(base, kind, value, degradation)
            levels.append({"family": family, "base": base, "sweep": kind,
                           "degradation": degradation, "level": value, "level_index": index,
                           "label": dataset.split("@")[1], "dataset": dataset})
    cells = [("task1", "ewb", "none")] + [(task, TASK2_METHODS[task], f)
                                         for task in ("task2a", "task2b") if task in ks
                                         for f in features]
    for descriptor in descriptors:
        start = {"oracle": 0.95, "random": 0.1}.get(descriptor, rng.uniform(0.4, 0.85))
        fall = {"oracle": 0.05, "random": 0.02}.get(descriptor, rng.uniform(0.1, 0.35))
        for level in levels:
            for task, method, feature in cells:
                accuracy = max(0.0, start - fall * level["level_index"])
                rows.append({"dataset": level["dataset"], "subset": "all", "task": task,
                             "method": method, "feature": feature,
                             "k": curve_k(ks[task], k), "threshold": threshold,
                             "descriptor": descriptor, "is_bound": descriptor in BOUNDS,
                             "accuracy": accuracy, "ci_low": max(0.0, accuracy - 0.08),
                             "ci_high": min(1.0, accuracy + 0.08), "n_queries": 40})
    return difficulty_curves(pd.DataFrame(rows), levels, threshold,
                             {task: curve_k(ks[task], k) for task, *_ in cells})
