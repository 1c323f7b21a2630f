"""Stages of workflow/rules/localization.smk: the localization cells of one job (Task 1: every
method and k, over every query, evaluated in the same job; Task 2: every k, over one query
shard, gathered and evaluated by ``gather_localization``), and one cell's submission file."""
from __future__ import annotations

import csv
import logging
import os
import tempfile
from collections import Counter
from types import SimpleNamespace

import numpy as np

from ..formats.dataset import Dataset
from ..localization.evaluation import TASK2_METHODS
from ..formats.features_io import LocalFeatureReader, MatchStore
from ..infra.logs import Progress
from ..infra.options import (LocalModelOptions, PoseEstimationOptions, SubmissionNaming,
                             TriangulationOptions)
from ..localization.query_results import (QueryPose, read_job_poses, write_cell_submission,
                                          write_job, write_query_poses)
from ..retrieval.ranking import read_retrieval
from ..infra.sharding import part_of

log = logging.getLogger("locbench")


def _job_files(poses: str, errors: str, accuracy: str) -> SimpleNamespace:
    return SimpleNamespace(poses=poses, errors=errors, accuracy=accuracy)


def approximate_poses(*, dataset: str, ranking: str, methods: list[str], ks: list[int],
                      alpha: float, thresholds, descriptor: str, poses: str, errors: str,
                      accuracy: str, descriptors: str | None = None) -> None:
    """Task 1: each query pose as a combination of its top-k retrieved poses, for each method
    (EWB, BDI, CSI) and each k of ``ks``, into the job's poses, errors and accuracy files;
    without ``descriptors`` (the oracle and random bounds have no vectors) only EWB runs."""
    from ..formats.features_io import read_global_descriptors
    from ..localization.pose_approximation import approximate_poses as approximate

    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    db_poses = np.array([im.pose for im in data.mapping], dtype=np.float64)
    query_desc = db_desc = None
    if descriptors is not None:
        desc = read_global_descriptors(descriptors)
        query_desc, db_desc = desc["query"][1], desc["mapping"][1]
    cells = {}
    for k in ks:
        for method in methods:
            estimates = approximate(method, ranked.indices, query_desc, db_desc, db_poses, k,
                                    alpha=alpha, depths=ranked.depths(k))
            results = []
            for qi, (query, (qvec, tvec, _weights)) in enumerate(zip(data.queries, estimates)):
                used = ranked.retrieved_names(qi, k)
                results.append(QueryPose(query.name, query.subsets, tuple(qvec), tuple(tvec),
                                         n_retrieved=len(used), retrieved=used))
            labels = {"dataset": data.name, "descriptor": descriptor, "feature": "none",
                      "task": "task1", "method": method, "k": k}
            cells[method, k] = (labels, results)
            log.info("%s k=%d: %d queries approximated", method, k, len(results))
    # Rows in the order of the job's cells as the tables list them: method, then k.
    write_job(_job_files(poses, errors, accuracy), data,
              [cells[method, k] for method in methods for k in ks], thresholds)


def _localize_every_k(task, data, queries, ranked, ks, localize, poses, descriptor,
                      feature) -> None:
    """Each k of ``ks``: every query of the shard through ``localize(query, its top k)``, into
    the shard's poses file. A query that fails is a failed row, never dropped."""
    query_index = {query.name: qi for qi, query in enumerate(data.queries)}
    cells = []
    for k in ks:
        results = []
        progress = Progress(log, len(queries), f"{task} k={k} queries")
        for query in queries:
            retrieved = ranked.retrieved_names(query_index[query.name], k)
            results.append(localize(query, retrieved).to_query_pose(query.subsets, retrieved))
            progress()
        failures = Counter(r.reason for r in results if not r.localized)
        log.info("%s %s/%s k=%d: %d of %d localized; failures %s", task, descriptor, feature, k,
                 sum(r.localized for r in results), len(results), dict(failures))
        cells.append((TASK2_METHODS[task], k, results))
    write_query_poses(poses, cells, [query.name for query in queries])


def gather_localization(*, dataset: str, shards: list[str], task: str, descriptor: str,
                        feature: str, thresholds, poses: str, errors: str,
                        accuracy: str) -> None:
    """Gather a Task 2 job's query shards (in order) into its poses, errors and accuracy
    files, the same bytes as one unsharded job would write."""
    data = Dataset.read(dataset)
    cells: dict[tuple[str, int], list] = {}
    for shard in shards:
        for cell, results in read_job_poses(shard).items():
            cells.setdefault(cell, []).extend(results)
    labels = {"dataset": data.name, "descriptor": descriptor, "feature": feature, "task": task}
    write_job(_job_files(poses, errors, accuracy), data,
              [({**labels, "method": method, "k": k}, results)
               for (method, k), results in cells.items()], thresholds)
    log.info("%s %s/%s: %d shards, %d cells of %d queries", task, descriptor, feature,
             len(shards), len(cells), len(data.queries))


def write_submission(*, poses: str, method: str, k: int, naming: SubmissionNaming,
                     submission: str) -> None:
    """One cell's visuallocalization.net submission file, from its job's poses."""
    n = write_cell_submission(poses, method, k, naming, submission)
    log.info("%s (%s, k=%d): %d localized queries", submission, method, k, n)


def localize_local_sfm(*, dataset: str, features: str, ranking: str, matches: list[str],
                       ks: list[int], pose: PoseEstimationOptions, model: LocalModelOptions,
                       triangulation: TriangulationOptions, descriptor: str, feature: str,
                       poses: str, part: str = "1of1") -> None:
    """Task 2a: localize one shard of the queries (``part``) against a local model of their
    top-k retrieved images, for each k of ``ks``, into the shard's poses file (``matches``:
    the match parts holding every pair the shard's cells need, read pair by pair). One job
    serves every k: the inputs are read once."""
    from ..localization.pose_estimation import localize_with_local_model

    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    with MatchStore(matches) as verified, LocalFeatureReader(features) as reader, \
            tempfile.TemporaryDirectory() as work_dir:
        def localize(query, retrieved):
            return localize_with_local_model(query.name, reader[query.name],
                                             data.camera_of(query), retrieved, reader, data,
                                             verified, verified, pose, model, triangulation,
                                             work_dir=work_dir)

        _localize_every_k("task2a", data, part_of(data.queries, part), ranked, ks, localize,
                          poses, descriptor, feature)


def _map_files(index, partition) -> tuple[list[str], str | None]:
    """The map index files and the partition file of a Task 2b job (a rule's input lists)."""
    indexes = [index] if isinstance(index, (str, os.PathLike)) else list(index)
    if partition is not None and not isinstance(partition, (str, os.PathLike)):
        partition = list(partition)
        if len(partition) > 1:
            raise ValueError(f"localize_global_map: one partition file expected, got {partition}")
        partition = partition[0] if partition else None
    if partition is None and len(indexes) != 1:
        raise ValueError(f"localize_global_map: {len(indexes)} map indexes but no partition: "
                         "a map in parts needs its partition file")
    return [os.fspath(i) for i in indexes], (None if partition is None else os.fspath(partition))


def _best_of_parts(tried: list[str], results: dict[str, "QueryResult"]):
    """(the kept part, its result): the localized one with the most inliers, earlier in
    ``tried`` on ties; if none is localized, the first part's failure (map_parts docstring)."""
    localized = [p for p in tried if results[p].localized]
    if not localized:
        return tried[0], results[tried[0]]
    best = max(localized, key=lambda p: (results[p].n_inliers, -tried.index(p)))
    return best, results[best]


def _write_map_part_choices(path: str, rows: list[tuple]) -> None:
    from ..infra.io_utils import atomic_path

    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["query", "k", "map_part", "parts_tried", "inliers"])
        writer.writerows(rows)


def localize_global_map(*, dataset: str, features: str, ranking: str, matches: list[str],
                        index, ks: list[int], options: PoseEstimationOptions,
                        descriptor: str, feature: str, poses: str, map_parts: str | None = None,
                        partition=None, part: str = "1of1") -> None:
    """Task 2b: localize one shard of the queries (``part``) against the global map
    (``index``: its MapIndex file, or one per map part with ``partition``) through their top-k
    images, for each k of ``ks``, into the shard's poses file (``matches``: the query pairs'
    parts of the shard). With a map in parts, each query is localized in every part holding
    one of its top k and keeps the pose with the most inliers (geometry.sfm.map_parts);
    ``map_parts`` records the part each query and k were localized in (``1of1`` for one map,
    empty where no retrieved image is in the map). The parts are read one at a time."""
    from ..localization.pose_estimation import (NOT_IN_MODEL, QueryResult,
                                                localize_with_global_map)
    from ..geometry.sfm import MapIndex, MapPartition

    indexes, partition = _map_files(index, partition)
    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    queries = part_of(data.queries, part)
    query_index = {query.name: qi for qi, query in enumerate(data.queries)}
    choices: list[tuple] = []
    with MatchStore(matches) as verified, LocalFeatureReader(features) as reader:
        def against(global_map, query, retrieved):
            return localize_with_global_map(query.name, reader[query.name],
                                            data.camera_of(query), retrieved, global_map,
                                            reader, verified, options)

        if partition is None:
            global_map = MapIndex.read(indexes[0])

            def localize(query, retrieved):
                result = against(global_map, query, retrieved)
                choices.append((query.name, len(retrieved),
                                "1of1" if result.n_retrieved_used else "", "1of1",
                                result.n_inliers))
                return result
        else:
            split = MapPartition.read(partition)
            if len(indexes) != split.count:
                raise ValueError(f"localize_global_map: {len(indexes)} map indexes for a "
                                 f"partition of {split.count} parts")
            # Keyed by the number of images retrieved, what localize() below is given (k, or
            # fewer where the ranking holds fewer).
            top = {(k, query.name): ranked.retrieved_names(query_index[query.name], k)
                   for k in ks for query in queries}
            tries = {(len(retrieved), name): split.parts_to_try(retrieved)
                     for (_, name), retrieved in top.items()}
            results: dict[tuple, QueryResult] = {}
            for name, path in zip(split.names, indexes):
                wanted = sorted({(n, q) for (n, q), parts in tries.items() if name in parts})
                if not wanted:
                    continue
                part_map = MapIndex.read(path)  # one part held at a time
                for n, query_name in wanted:
                    query = data.image(query_name)
                    retrieved = ranked.retrieved_names(query_index[query_name], n)
                    results[n, query_name, name] = against(part_map, query, retrieved)
                del part_map
                log.info("map part %s: %d (query, k) localized against it", name, len(wanted))

            def localize(query, retrieved):
                k = len(retrieved)
                tried = tries[k, query.name]
                if not tried:
                    result = QueryResult(query.name, reason=NOT_IN_MODEL)
                    choices.append((query.name, k, "", "", ""))
                    return result
                of_parts = {p: results[k, query.name, p] for p in tried}
                kept, result = _best_of_parts(tried, of_parts)
                choices.append((query.name, k, kept, ";".join(tried),
                                ";".join(str(of_parts[p].n_inliers) for p in tried)))
                return result

        _localize_every_k("task2b", data, queries, ranked, ks, localize, poses, descriptor,
                          feature)
    if map_parts is not None:
        _write_map_part_choices(map_parts, choices)
