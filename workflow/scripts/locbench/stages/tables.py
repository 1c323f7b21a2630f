"""Stages of workflow/rules/tables.smk: the run's tables, gathered from per-job files."""
from __future__ import annotations

import json
import logging

import numpy as np
import pandas as pd

from ..infra.io_utils import atomic_path
from ..infra.options import BootstrapOptions

log = logging.getLogger("locbench")


def _concat_tables(*, parts: list[str], table: str) -> None:
    """Concatenate per-job CSV tables (or JSON statistics, one row each) into one CSV."""
    frames = []
    for path in parts:
        if str(path).endswith(".json"):
            with open(path) as f:
                frames.append(pd.DataFrame([json.load(f)]))
        else:
            frames.append(pd.read_csv(path))
    result = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    with atomic_path(table) as tmp:
        result.to_csv(tmp, index=False, float_format="%.6g")
    log.info("%d rows from %d files", len(result), len(frames))


# The rules localization_table, retrieval_metrics_table and maps_table concatenate.
localization_table = retrieval_metrics_table = maps_table = _concat_tables


def cost_table(*, measurements: list[str], jobs: list[dict], table: str) -> None:
    """One row per measured job (its stage, seconds, CPU seconds, peak memory), then the totals
    per dataset and stage. ``jobs[i]`` ({dataset, stage, job}) labels ``measurements[i]``, a
    file of Snakemake's ``benchmark:`` directive."""
    if len(jobs) != len(measurements):
        raise ValueError(f"cost_table: {len(measurements)} measurement files but {len(jobs)} "
                         "job labels")
    rows = []
    for path, job in zip(measurements, jobs):
        measured = pd.read_csv(path, sep="\t")
        rows.append({"dataset": job["dataset"], "stage": job["stage"], "job": job["job"],
                     "seconds": float(measured["s"].iloc[-1]),
                     "cpu_seconds": float(measured["cpu_time"].iloc[-1]),
                     "max_rss_mb": float(measured["max_rss"].iloc[-1])})
    per_job = pd.DataFrame(rows)
    totals = (per_job.groupby(["dataset", "stage"], as_index=False)
              .agg(seconds=("seconds", "sum"), cpu_seconds=("cpu_seconds", "sum"),
                   max_rss_mb=("max_rss_mb", "max"), jobs=("job", "count")))
    totals["job"] = "(total)"
    with atomic_path(table) as tmp:
        pd.concat([per_job.assign(jobs=1), totals], ignore_index=True).to_csv(
            tmp, index=False, float_format="%.4g")
    log.info("\n%s", totals.to_string(index=False))


def cost_per_query_table(*, localization: str, cost: str, poses: list[str],
                         datasets: list[str], pairs: list[str], table: str, cells: list[dict],
                         jobs: list[dict], pair_lists: dict[str, dict[str, list[str]]],
                         descriptors: dict,
                         bounds: list[str], threshold: str) -> None:
    """Each cell's pairs and seconds per query beside its accuracy at ``threshold``
    (locbench.analysis.cost_accuracy): ``poses`` the localization jobs' files (each cell's
    ``poses`` names one), ``datasets`` the dataset files, ``pairs`` every retrieval pair list
    of the grid, ``pair_lists`` the same by dataset and descriptor (their lines are the pairs
    matched per feature), ``jobs`` the cost table's jobs by role."""
    from ..analysis.cost_accuracy import COST_COLUMNS, cost_per_query_rows
    from ..formats.dataset import Dataset
    from ..formats.features_io import iter_pairs

    sizes = {}
    for path in datasets:
        data = Dataset.read(path)
        sizes[data.name] = (len(data.queries), len(data.mapping))
    listed = sorted(path for lists in pair_lists.values() for paths in lists.values()
                    for path in paths)
    if listed != sorted(pairs):
        raise SystemExit(f"cost_per_query_table: the pair lists by dataset ({len(listed)}) are "
                         f"not the input pair lists ({len(pairs)})")
    pair_counts = {(dataset, descriptor): sum(sum(1 for _ in iter_pairs(path)) for path in paths)
                   for dataset, lists in pair_lists.items()
                   for descriptor, paths in lists.items()}
    rows = cost_per_query_rows(cells, {path: pd.read_csv(path) for path in poses},
                               pd.read_csv(cost), pd.read_csv(localization), jobs, pair_counts,
                               sizes, descriptors, bounds, threshold)
    with atomic_path(table) as tmp:
        pd.DataFrame(rows, columns=list(COST_COLUMNS)).to_csv(tmp, index=False,
                                                               float_format="%.6g")
    log.info("%d cells' cost per query", len(rows))


def query_outcomes_table(*, table: str, cells: list[dict]) -> None:
    """Gather every cell's per-query outcomes (its errors.csv) into one table under the cell's
    labels: the one input of the per-query analyses."""
    from ..analysis.query_outcomes import write_outcomes_table

    rows = write_outcomes_table(cells, table)
    log.info("%d per-query rows of %d cells", rows, len(cells))


def correlation_table(*, correlation: str, outcomes: str, cells: list[dict],
                      datasets: dict[str, str],
                      rankings: dict[str, dict[str, str]], relevance: dict[str, dict[str, str]],
                      thresholds, bounds: list[str], options: BootstrapOptions) -> None:
    """Correlate each retrieval metric with each task's accuracy, with bootstrap confidence
    intervals over queries: over the points of every (descriptor, k) (scope "all k", the
    paper's scatter plots) and over the descriptors at each k (scope "k=<k>", where k cannot
    stand in for descriptor quality). The ``bounds`` are references, never points.

    ``cells``: one {dataset, task, method, feature, descriptor, variant, k} per localization
    cell, whose per-query outcomes are in ``outcomes`` (query_outcomes_table);
    ``datasets[name]`` the dataset file; ``rankings[name][descriptor]``
    the retrieval files; ``relevance[name][kind]`` the ground-truth relevance files.
    """
    from ..analysis.correlation import correlation_table as coefficients
    from ..formats.dataset import Dataset
    from ..localization.evaluation import format_threshold
    from ..retrieval.precision_recall import per_query_retrieval
    from ..retrieval.relevance import read_relevance
    from ..retrieval.ranking import read_retrieval

    from ..analysis.query_outcomes import OutcomesTable

    labels = [format_threshold(m, d) for m, d in thresholds]
    table = OutcomesTable(outcomes)
    records = []
    loaded: dict = {}
    for cell in (r for r in cells if r["descriptor"] not in bounds):
        name = cell["dataset"]
        if name not in loaded:
            data = Dataset.read(datasets[name])
            truth = {kind: read_relevance(path).relevant
                     for kind, path in relevance[name].items()}
            loaded = {name: (data, truth, {})}
        data, truth, ranked = loaded[name]
        if cell["descriptor"] not in ranked:
            ranked[cell["descriptor"]] = read_retrieval(rankings[name][cell["descriptor"]])
        ranking = ranked[cell["descriptor"]]
        errors = table.cell(cell).errors.set_index("query").loc[[q.name for q in data.queries]]
        for subset in data.subsets:
            mask = np.array([subset in q.subsets for q in data.queries])
            for kind, relevant in truth.items():
                contributions = per_query_retrieval(ranking.cut_indices()[mask], relevant[mask],
                                                    cell["k"])
                for metric, values in contributions.items():
                    for threshold in labels:
                        localized = errors[f"within_{threshold}"].to_numpy(dtype=float)[mask]
                        for scope in ("all k", f"k={cell['k']}"):
                            records.append({"dataset": name, "subset": subset,
                                            "task": cell["task"], "method": cell["method"],
                                            "feature": cell["feature"], "threshold": threshold,
                                            "relevance": kind, "metric": metric, "scope": scope,
                                            "descriptor": cell["descriptor"], "k": cell["k"],
                                            "retrieval": values, "localized": localized})
    rows = coefficients(records, n_boot=options.bootstrap, seed=options.seed,
                        confidence=options.confidence)
    with atomic_path(correlation) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False, float_format="%.6g")
    log.info("%d correlation rows from %d points", len(rows), len(records))
