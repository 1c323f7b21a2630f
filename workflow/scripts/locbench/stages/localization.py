"""Stages of workflow/rules/task1.smk, task2a.smk and task2b.smk: one localization run over
every query of a dataset, evaluated in the same job (its errors and accuracy)."""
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
from ..query_results import QueryPose, write_run
from ..retrieval import read_retrieval

log = logging.getLogger("locbench")

RUN_PARTS = ("poses", "submission", "errors", "accuracy")


def _run_files(poses: str, submission: str, errors: str, accuracy: str) -> SimpleNamespace:
    return SimpleNamespace(poses=poses, submission=submission, errors=errors, accuracy=accuracy)


def approximate_poses(*, dataset: str, ranking: str, methods: list[str], ks: list[int],
                      alpha: float, thresholds, naming: SubmissionNaming, descriptor: str,
                      descriptors: str | None = None, **outputs: str) -> None:
    """Task 1: each query pose as a combination of its top-k retrieved poses, for each method
    (EWB, BDI, CSI) and each k of ``ks``. ``outputs`` holds ``<method>_k<k>_<part>`` paths for
    the parts of RUN_PARTS; without ``descriptors`` (the oracle and random bounds have no
    vectors) only EWB runs."""
    from ..features_io import read_global_descriptors
    from ..pose_approximation import approximate_poses as approximate

    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    db_poses = np.array([im.pose for im in data.mapping], dtype=np.float64)
    query_desc = db_desc = None
    if descriptors is not None:
        desc = read_global_descriptors(descriptors)
        query_desc, db_desc = desc["query"][1], desc["mapping"][1]
    for k in ks:
        for method in methods:
            estimates = approximate(method, ranked.indices, query_desc, db_desc, db_poses, k,
                                    alpha=alpha)
            results = []
            for qi, (query, (qvec, tvec, _weights)) in enumerate(zip(data.queries, estimates)):
                used = ranked.retrieved_names(qi, k)
                results.append(QueryPose(query.name, query.subsets, tuple(qvec), tuple(tvec),
                                         n_retrieved=len(used), retrieved=used))
            files = _run_files(**{part: outputs[f"{method}_k{k}_{part}"] for part in RUN_PARTS})
            labels = {"dataset": data.name, "descriptor": descriptor, "feature": "none",
                      "task": "task1", "method": method, "k": k}
            write_run(files, data, results, thresholds, labels, naming)
            log.info("%s k=%d: %d queries approximated", method, k, len(results))


def _write_task2_run(task, data, results, files, thresholds, naming, descriptor, feature, k):
    labels = {"dataset": data.name, "descriptor": descriptor, "feature": feature, "task": task,
              "method": TASK2_METHODS[task], "k": k}
    write_run(files, data, results, thresholds, labels, naming)
    failures = Counter(r.reason for r in results if not r.localized)
    log.info("%s %s/%s k=%d: %d of %d localized; failures %s", task, descriptor, feature, k,
             sum(r.localized for r in results), len(results), dict(failures))


def _localize_every_k(task, data, ranked, ks, localize, outputs, thresholds, naming, descriptor,
                      feature) -> None:
    """Each k of ``ks``: every query through ``localize(query, its top k)``, then its run's
    files. A query that fails is a failed row, never dropped."""
    for k in ks:
        results = []
        progress = Progress(log, len(data.queries), f"{task} k={k} queries")
        for qi, query in enumerate(data.queries):
            retrieved = ranked.retrieved_names(qi, k)
            results.append(localize(query, retrieved).to_query_pose(query.subsets, retrieved))
            progress()
        _write_task2_run(task, data, results, task2_files(outputs, k), thresholds, naming,
                         descriptor, feature, k)


def task2_files(outputs: dict, k: int) -> SimpleNamespace:
    """The run files of one k among a job's outputs (named ``k<k>_<part>``)."""
    return _run_files(**{part: outputs[f"k{k}_{part}"] for part in RUN_PARTS})


def localize_local_sfm(*, dataset: str, features: str, ranking: str, matches: list[str],
                       ks: list[int], pose: PoseEstimationOptions, model: LocalModelOptions,
                       triangulation: TriangulationOptions, thresholds,
                       naming: SubmissionNaming, descriptor: str, feature: str,
                       **outputs: str) -> None:
    """Task 2a: localize every query against a local model of its top-k retrieved images, for
    each k of ``ks`` (``outputs``: ``k<k>_<part>`` for the parts of RUN_PARTS; ``matches``:
    the shards holding every pair the runs need). One job serves every k: the inputs are
    read once."""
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

        _localize_every_k("task2a", data, ranked, ks, localize, outputs, thresholds, naming,
                          descriptor, feature)


def localize_global_map(*, dataset: str, features: str, ranking: str, matches: list[str],
                        model: str, ks: list[int], options: PoseEstimationOptions, thresholds,
                        naming: SubmissionNaming, descriptor: str, feature: str,
                        **outputs: str) -> None:
    """Task 2b: localize every query against the global map through its top-k images, for
    each k of ``ks`` (``outputs`` as for localize_local_sfm)."""
    from ..pose_estimation import localize_with_global_map
    from ..sfm import MapIndex, read_model

    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    verified = merge_matches([read_matches(path) for path in matches])
    index = MapIndex.from_reconstruction(read_model(model))
    with LocalFeatureReader(features) as reader:
        def localize(query, retrieved):
            return localize_with_global_map(query.name, reader[query.name],
                                            data.camera_of(query), retrieved, index, reader,
                                            verified, options)

        _localize_every_k("task2b", data, ranked, ks, localize, outputs, thresholds, naming,
                          descriptor, feature)
