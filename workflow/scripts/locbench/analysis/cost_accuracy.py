"""What a cell of the grid costs per query, beside its accuracy (table cost_per_query).

For every localization cell (dataset, task, descriptor, Task 1 method or local feature, k):

- **pairs per query**, from the images the cell's job actually used (its ``poses.csv``,
  column ``retrieved``: an adaptive ranking's query lists its top min(k, k_q)): Task 2b
  matches the query with each of its n images (n query pairs), Task 2a also the n(n-1)/2
  pairs among them (database pairs), Task 1 none. A ``rerank`` in the descriptor's chain
  (itself or a base, transitively) needs the query matched with its base's top K'
  (``candidates``) with its own feature: with the task's feature that is the union,
  max(n, K') query pairs (the re-ranked top k lies within the K'), with another feature K'
  pairs more. Pairs are counted per query as if the cell ran alone: the workflow matches a
  pair once for every descriptor that needs it, which is a saving of the grid, not of the
  method.
- **seconds per query**, from the run's cost table (Snakemake's ``benchmark:`` files): CPU
  seconds, not wall seconds, since jobs that share a loaded machine wait for it (the
  post-processing run's Task 2 jobs took 10 times the wall time of the default run's for half
  the CPU time), each part divided by the dataset's queries:
  ``retrieval_s``: every vector descriptor of the chain, its encoding job's query share
  (times Q / (Q + N) of its images) and its ``retrieve`` job (the bounds: their ``retrieve``
  job); ``postprocess_s``: the ``retrieve`` jobs of the post-processed rankings of the chain
  (a fusion's, a diverse, a rerank's with its verification, an adaptive's); ``matching_s``:
  the cell's pairs per query times the dataset's seconds per matched pair of that feature
  (the ``match_retrieval_pairs`` jobs of the feature that matched pairs, over those pairs, their
  fixed cost included; the jobs left no pair, as a rerank's or an adaptive's after its base,
  are not a cost of matching); ``localization_s``: the Task 2 job's seconds (every
  query shard), shared among its k in proportion to the pairs each k used (Task 1's jobs are
  not benchmarked, a second for every method and k: 0). The global map (built once per
  dataset and feature, not per query) and the local features (extracted for every image
  whatever the ranking) are left out.
- **accuracy** at the threshold (the localization table's, over all the dataset's queries).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

COST_COLUMNS = ("dataset", "task", "method", "feature", "descriptor", "kind", "bound", "base",
                "k", "n_queries", "images_per_query", "query_pairs_per_query",
                "database_pairs_per_query", "pairs_per_query", "pairs_vs_base",
                "retrieval_s", "postprocess_s", "matching_s", "localization_s",
                "seconds_per_query", "threshold", "accuracy")
POSTPROCESSED = ("fusion", "diverse", "rerank", "adaptive")


class CostError(ValueError):
    """Bad input to the cost table; the message names the cell or file."""


def chain_of(name: str, descriptors: Mapping[str, Mapping]) -> list[str]:
    """``name`` and every descriptor it is made of, transitively, each once (first seen)."""
    seen: dict[str, None] = {}
    todo = [name]
    while todo:
        current = todo.pop(0)
        if current in seen:
            continue
        if current not in descriptors:
            raise CostError(f"descriptor {current!r} (in the chain of {name!r}) has no entry")
        seen[current] = None
        entry = descriptors[current]
        if entry["kind"] in POSTPROCESSED:
            todo.extend(entry.get("of", []))
    return list(seen)


def rerank_candidates(name: str, descriptors: Mapping[str, Mapping]) -> dict[str, int]:
    """feature -> the most candidates K' a rerank of ``name``'s chain matches with it."""
    out: dict[str, int] = {}
    for d in chain_of(name, descriptors):
        entry = descriptors[d]
        if entry["kind"] == "rerank":
            out[entry["feature"]] = max(out.get(entry["feature"], 0), int(entry["candidates"]))
    return out


def pairs_of(task: str, feature: str, n_images: np.ndarray,
             reranked: Mapping[str, int]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """feature -> (query pairs, database pairs) per query, float arrays (Q,)."""
    n = np.asarray(n_images, np.float64)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if task in ("task2a", "task2b"):
        database = n * (n - 1) / 2 if task == "task2a" else np.zeros_like(n)
        out[feature] = (n.copy(), database)
    for rerank_feature, candidates in reranked.items():
        query, database = out.get(rerank_feature, (np.zeros_like(n), np.zeros_like(n)))
        out[rerank_feature] = (np.maximum(query, candidates), database)
    return out


def images_used(poses: pd.DataFrame, method: str, k: int, where: str) -> np.ndarray:
    """Per query, how many images a cell of a job's poses file used (its ``retrieved``)."""
    rows = poses[(poses["method"].astype(str) == str(method)) & (poses["k"] == int(k))]
    if rows.empty:
        raise CostError(f"{where}: no rows of method {method!r} at k = {k}")
    retrieved = rows["retrieved"].fillna("").astype(str)
    return np.array([len([x for x in r.split(";") if x]) for r in retrieved], np.float64)


SECONDS = "cpu_seconds"  # the cost table's column a cell's seconds are summed from


def _seconds(cost: pd.DataFrame, dataset: str, jobs: Sequence[str]) -> float:
    found = cost[(cost["dataset"] == dataset) & cost["job"].isin(list(jobs))]
    return float(found[SECONDS].sum())


def cost_per_query_rows(cells: Sequence[Mapping], poses: Mapping[str, pd.DataFrame],
                        cost: pd.DataFrame, localization: pd.DataFrame,
                        jobs: Sequence[Mapping], pair_counts: Mapping[str, int],
                        sizes: Mapping[str, tuple[int, int]],
                        descriptors: Mapping[str, Mapping], bounds: Sequence[str],
                        threshold: str) -> list[dict]:
    """One row of COST_COLUMNS per cell (module docstring).

    ``cells``: {dataset, task, descriptor, method, feature, k, poses} (the job's poses file,
    a key of ``poses``); ``cost``: the cost table's per-job rows (dataset, job, cpu_seconds);
    ``jobs``: {dataset, role, descriptor, feature, task, job}, role ``encode``, ``retrieve``,
    ``match`` or ``localize``, naming the cost table's jobs; ``pair_counts``: (dataset,
    descriptor) -> the pairs of its retrieval pair lists (matched once per feature);
    ``sizes``: dataset -> (queries, database images); ``descriptors``: name -> entry (kind,
    of, and a rerank's feature and candidates) of every descriptor ranked."""
    cost = cost[cost["job"] != "(total)"]
    by_role: dict[tuple, list[str]] = {}
    for job in jobs:
        key = (job["dataset"], job["role"], job.get("descriptor"), job.get("feature"),
               job.get("task"))
        by_role.setdefault(key, []).append(job["job"])
    matched: dict[tuple[str, str], list[float]] = {}
    for (dataset, role, descriptor, feature, _t), names in by_role.items():
        pairs = pair_counts.get((dataset, descriptor), 0)
        if role == "match" and pairs:
            total = matched.setdefault((dataset, feature), [0.0, 0.0])
            total[0] += _seconds(cost, dataset, names)
            total[1] += pairs
    match_rate = {key: seconds / pairs for key, (seconds, pairs) in matched.items()}
    accuracy = localization[(localization["threshold"] == threshold)
                            & (localization["subset"] == "all")].set_index(
        ["dataset", "task", "method", "feature", "descriptor", "k"])["accuracy"]
    rows = []
    # Per job (dataset, task, descriptor, feature): each k's pairs, to share its seconds.
    weights: dict[tuple, dict[int, float]] = {}
    staged = []
    for cell in cells:
        where = (f"cell {cell['dataset']}/{cell['task']}/{cell['descriptor']}/"
                 f"{cell['method'] if cell['task'] == 'task1' else cell['feature']}/"
                 f"k{cell['k']} ({cell['poses']})")
        n = images_used(poses[cell["poses"]], cell["method"], cell["k"], where)
        reranked = rerank_candidates(cell["descriptor"], descriptors)
        pairs = pairs_of(cell["task"], cell["feature"], n, reranked)
        query = sum((q for q, _ in pairs.values()), np.zeros_like(n))
        database = sum((d for _, d in pairs.values()), np.zeros_like(n))
        job = (cell["dataset"], cell["task"], cell["descriptor"], cell["feature"])
        own = pairs.get(cell["feature"], (np.zeros_like(n), np.zeros_like(n)))
        weights.setdefault(job, {})[int(cell["k"])] = float((own[0] + own[1]).sum())
        staged.append((cell, n, pairs, query, database, job))
    for cell, n, pairs, query, database, job in staged:
        dataset, descriptor = cell["dataset"], cell["descriptor"]
        n_queries, n_db = sizes[dataset]
        if len(n) != n_queries:
            raise CostError(f"cell {dataset}/{cell['task']}/{descriptor}/k{cell['k']}: "
                            f"{len(n)} queries in {cell['poses']}, the dataset has {n_queries}")
        chain = chain_of(descriptor, descriptors)
        retrieval = postprocess = 0.0
        for d in chain:
            ranked = by_role.get((dataset, "retrieve", d, None, None), [])
            if cell["task"] == "task1":
                ranked = ranked + by_role.get((dataset, "retrieve", d, None, "task1"), [])
            seconds = _seconds(cost, dataset, ranked)
            if descriptors[d]["kind"] in POSTPROCESSED:
                postprocess += seconds
            else:
                encoded = _seconds(cost, dataset, by_role.get((dataset, "encode", d, None,
                                                               None), []))
                retrieval += seconds + encoded * n_queries / (n_queries + n_db)
        matching = sum(float((q + d).sum()) * match_rate.get((dataset, f), 0.0)
                       for f, (q, d) in pairs.items())
        localization_s = 0.0
        if cell["task"] != "task1":
            total = _seconds(cost, dataset, by_role.get((dataset, "localize", descriptor,
                                                         cell["feature"], cell["task"]), []))
            share = weights[job]
            whole = sum(share.values())
            localization_s = total * (share[int(cell["k"])] / whole if whole else
                                      1.0 / len(share))
        entry = descriptors[descriptor]
        key = (dataset, cell["task"], cell["method"], cell["feature"], descriptor,
               int(cell["k"]))
        rows.append({
            "dataset": dataset, "task": cell["task"], "method": cell["method"],
            "feature": cell["feature"], "descriptor": descriptor, "kind": entry["kind"],
            "bound": descriptor in bounds,
            "base": entry["of"][0] if entry["kind"] in POSTPROCESSED else "",
            "k": int(cell["k"]), "n_queries": n_queries,
            "images_per_query": float(n.mean()) if len(n) else float("nan"),
            "query_pairs_per_query": float(query.sum()) / n_queries,
            "database_pairs_per_query": float(database.sum()) / n_queries,
            "pairs_per_query": float((query + database).sum()) / n_queries,
            "pairs_vs_base": float("nan"),
            "retrieval_s": retrieval / n_queries, "postprocess_s": postprocess / n_queries,
            "matching_s": matching / n_queries, "localization_s": localization_s / n_queries,
            "seconds_per_query": (retrieval + postprocess + matching + localization_s)
            / n_queries,
            "threshold": threshold,
            "accuracy": float(accuracy.get(key, float("nan")))})
    # A post-processing's pairs against its base's in the same cell (the base's Task 1 EWB).
    index = {(r["dataset"], r["task"], r["method"], r["feature"], r["descriptor"], r["k"]): r
             for r in rows}
    for r in rows:
        if r["base"]:
            base = index.get((r["dataset"], r["task"], r["method"], r["feature"], r["base"],
                              r["k"]))
            if base is not None and base["pairs_per_query"] > 0:
                r["pairs_vs_base"] = r["pairs_per_query"] / base["pairs_per_query"]
    return rows


def pareto_front(cost: np.ndarray, accuracy: np.ndarray) -> np.ndarray:
    """Indices of the points no other point dominates (at most the cost and at least the
    accuracy, one of them strictly), by ascending cost: each is more accurate than every
    cheaper one. Ties of cost and accuracy keep the first of them."""
    cost = np.asarray(cost, np.float64)
    accuracy = np.asarray(accuracy, np.float64)
    keep = np.isfinite(cost) & np.isfinite(accuracy)
    order = [i for i in np.lexsort((-accuracy, cost)) if keep[i]]
    front, best = [], -np.inf
    for i in order:
        if accuracy[i] > best:
            front.append(int(i))
            best = accuracy[i]
    return np.array(front, np.int64)
