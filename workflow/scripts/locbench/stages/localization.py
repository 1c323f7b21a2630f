"""Stages of workflow/rules/task1.smk, task2a.smk and task2b.smk: the localization runs of one
job (Task 1: every method and k; Task 2: every k) over every query of a dataset, evaluated in
the same job (their errors and accuracy), and one run's submission file."""
from __future__ import annotations

import logging
import tempfile
from collections import Counter
from types import SimpleNamespace

import numpy as np

from ..dataset import Dataset
from ..evaluation import TASK2_METHODS
from ..features_io import LocalFeatureReader, merge_matches, read_matches
from ..logs import Progress
from ..options import (LocalModelOptions, PoseEstimationOptions, SubmissionNaming,
                       TriangulationOptions)
from ..query_results import QueryPose, write_job, write_run_submission
from ..retrieval import read_retrieval

log = logging.getLogger("locbench")


def _job_files(poses: str, errors: str, accuracy: str) -> SimpleNamespace:
    return SimpleNamespace(poses=poses, errors=errors, accuracy=accuracy)


def approximate_poses(*, dataset: str, ranking: str, methods: list[str], ks: list[int],
                      alpha: float, thresholds, descriptor: str, poses: str, errors: str,
                      accuracy: str, descriptors: str | None = None) -> None:
    """Task 1: each query pose as a combination of its top-k retrieved poses, for each method
    (EWB, BDI, CSI) and each k of ``ks``, into the job's poses, errors and accuracy files;
    without ``descriptors`` (the oracle and random bounds have no vectors) only EWB runs."""
    from ..features_io import read_global_descriptors
    from ..pose_approximation import approximate_poses as approximate

    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    db_poses = np.array([im.pose for im in data.mapping], dtype=np.float64)
    query_desc = db_desc = None
    if descriptors is not None:
        desc = read_global_descriptors(descriptors)
        query_desc, db_desc = desc["query"][1], desc["mapping"][1]
    runs = {}
    for k in ks:
        for method in methods:
            estimates = approximate(method, ranked.indices, query_desc, db_desc, db_poses, k,
                                    alpha=alpha)
            results = []
            for qi, (query, (qvec, tvec, _weights)) in enumerate(zip(data.queries, estimates)):
                used = ranked.retrieved_names(qi, k)
                results.append(QueryPose(query.name, query.subsets, tuple(qvec), tuple(tvec),
                                         n_retrieved=len(used), retrieved=used))
            labels = {"dataset": data.name, "descriptor": descriptor, "feature": "none",
                      "task": "task1", "method": method, "k": k}
            runs[method, k] = (labels, results)
            log.info("%s k=%d: %d queries approximated", method, k, len(results))
    # Rows in the order of the job's runs as the tables list them: method, then k.
    write_job(_job_files(poses, errors, accuracy), data,
              [runs[method, k] for method in methods for k in ks], thresholds)


def _localize_every_k(task, data, ranked, ks, localize, files, thresholds, descriptor,
                      feature) -> None:
    """Each k of ``ks``: every query through ``localize(query, its top k)``; then the job's
    files. A query that fails is a failed row, never dropped."""
    runs = []
    for k in ks:
        results = []
        progress = Progress(log, len(data.queries), f"{task} k={k} queries")
        for qi, query in enumerate(data.queries):
            retrieved = ranked.retrieved_names(qi, k)
            results.append(localize(query, retrieved).to_query_pose(query.subsets, retrieved))
            progress()
        failures = Counter(r.reason for r in results if not r.localized)
        log.info("%s %s/%s k=%d: %d of %d localized; failures %s", task, descriptor, feature, k,
                 sum(r.localized for r in results), len(results), dict(failures))
        runs.append(({"dataset": data.name, "descriptor": descriptor, "feature": feature,
                      "task": task, "method": TASK2_METHODS[task], "k": k}, results))
    write_job(files, data, runs, thresholds)


def write_submission(*, poses: str, method: str, k: int, naming: SubmissionNaming,
                     submission: str) -> None:
    """One run's visuallocalization.net submission file, from its job's poses."""
    n = write_run_submission(poses, method, k, naming, submission)
    log.info("%s (%s, k=%d): %d localized queries", submission, method, k, n)


def localize_local_sfm(*, dataset: str, features: str, ranking: str, matches: list[str],
                       ks: list[int], pose: PoseEstimationOptions, model: LocalModelOptions,
                       triangulation: TriangulationOptions, thresholds, descriptor: str,
                       feature: str, poses: str, errors: str, accuracy: str) -> None:
    """Task 2a: localize every query against a local model of its top-k retrieved images, for
    each k of ``ks``, into the job's poses, errors and accuracy files (``matches``: the shards
    holding every pair the runs need). One job serves every k: the inputs are read once."""
    from ..pose_estimation import localize_with_local_model

    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    verified = merge_matches([read_matches(path) for path in matches])
    with LocalFeatureReader(features) as reader, tempfile.TemporaryDirectory() as work_dir:
        def localize(query, retrieved):
            return localize_with_local_model(query.name, reader[query.name],
                                             data.camera_of(query), retrieved, reader, data,
                                             verified, verified, pose, model, triangulation,
                                             work_dir=work_dir)

        _localize_every_k("task2a", data, ranked, ks, localize,
                          _job_files(poses, errors, accuracy), thresholds, descriptor, feature)


def localize_global_map(*, dataset: str, features: str, ranking: str, matches: list[str],
                        index: str, ks: list[int], options: PoseEstimationOptions, thresholds,
                        descriptor: str, feature: str, poses: str, errors: str,
                        accuracy: str) -> None:
    """Task 2b: localize every query against the global map (``index``: its MapIndex file)
    through its top-k images, for each k of ``ks``, into the job's poses, errors and accuracy
    files."""
    from ..pose_estimation import localize_with_global_map
    from ..sfm import MapIndex

    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    verified = merge_matches([read_matches(path) for path in matches])
    global_map = MapIndex.read(index)
    with LocalFeatureReader(features) as reader:
        def localize(query, retrieved):
            return localize_with_global_map(query.name, reader[query.name],
                                            data.camera_of(query), retrieved, global_map,
                                            reader, verified, options)

        _localize_every_k("task2b", data, ranked, ks, localize,
                          _job_files(poses, errors, accuracy), thresholds, descriptor, feature)
