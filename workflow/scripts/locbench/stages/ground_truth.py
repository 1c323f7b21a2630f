"""Stages of workflow/rules/ground_truth.smk: relevance of database images to each query, by pose
or by covisibility, and the known-pose model of database and query images that defines
covisibility where a dataset has no observations of its own."""
from __future__ import annotations

import logging

from ..formats.dataset import Dataset
from ..formats.features_io import write_pairs
from ..infra.options import FrustumOptions, PoseRelevanceOptions, TriangulationOptions
from ..retrieval.relevance import covisibility_relevance as relevance_by_covisibility
from ..retrieval.relevance import dataset_pose_relevance
from ..retrieval.relevance import write_relevance
from .maps import _triangulate  # the global map's triangulation, shared with build_global_map

log = logging.getLogger("locbench")


def pose_relevance(*, dataset: str, relevance: str, options: PoseRelevanceOptions) -> None:
    """Mark database images within the distance and angle of each query as relevant."""
    data = Dataset.read(dataset)
    relevant, extra = dataset_pose_relevance(data, options.max_distance_m, options.max_angle_deg,
                                             options.angle)
    write_relevance(relevance, [q.name for q in data.queries], [d.name for d in data.mapping],
                    relevant, {"kind": "pose", "max_distance_m": options.max_distance_m,
                               "max_angle_deg": options.max_angle_deg, "angle": options.angle})
    log.info("pose relevance: %.2f relevant database images per query", relevant.sum(1).mean())


def covisibility_relevance(*, dataset: str, relevance: str, kapture: str | None = None,
                           model: str | None = None, feature: str | None = None,
                           source: str | None = None, base_relevance: str | None = None
                           ) -> None:
    """Mark database images that observe a 3D point in common with each query as relevant:
    by the observations a kapture ships (``kapture``: a synthetic scene's exact visibility, or
    a real dataset's own ``reconstruction/observations.txt`` in its mapping and query kaptures,
    of the same 3D points), or by a known-pose triangulation of database and query images
    (``model``, triangulated from the local ``feature``). ``source`` says which, for the
    relevance file and the log. A sweep level (``base_relevance``: its base's covisibility
    file) takes its base's ground truth restricted to its own database: degraded or relit
    queries see what the base's queries see."""
    data = Dataset.read(dataset)
    if base_relevance is not None:
        _restricted_covisibility(data, relevance, base_relevance, source)
        return
    if kapture is not None:
        from ..formats.kapture import read_observed_points

        observed = read_observed_points(f"{kapture}/mapping")
        observed.update(read_observed_points(f"{kapture}/query"))
        source = source or "exact visibility"
    else:
        from ..geometry.sfm import point_observations, read_model

        observed = point_observations(read_model(model))
        source = source or f"a known-pose triangulation of {feature} features"
    db, queries = data.mapping, data.queries
    relevant, iou = relevance_by_covisibility([observed.get(q.name, set()) for q in queries],
                                              [observed.get(d.name, set()) for d in db])
    write_relevance(relevance, [q.name for q in queries], [d.name for d in db], relevant,
                    {"kind": "covisibility", "source": source, "iou": iou,
                     "feature": feature or f"none ({source})"})
    log.info("covisibility (%s): %.2f relevant database images per query; %d queries observe "
             "no point", source, relevant.sum(1).mean(),
             sum(not observed.get(q.name) for q in queries))


def _restricted_covisibility(data: Dataset, relevance: str, base_relevance: str,
                             source: str | None) -> None:
    import numpy as np

    from ..retrieval.relevance import read_relevance
    from ..sweeps.derive import restricted_relevance

    base = read_relevance(base_relevance)
    queries, db, relevant = restricted_relevance(base.query_names, base.db_names, base.relevant,
                                                 data)
    shape = base.relevant.shape
    db_index = {n: i for i, n in enumerate(base.db_names)}
    query_index = {n: i for i, n in enumerate(base.query_names)}
    keep = [db_index[n] for n in db]
    rows = [query_index[n] for n in queries]
    extra = {}
    for key, value in base.extra.items():
        if np.ndim(value) == 2 and np.shape(value) == shape:
            value = np.asarray(value)[np.ix_(rows, keep)]
        extra[key] = value
    extra["source"] = source or f"its base's ({base.extra.get('source', 'covisibility')})"
    write_relevance(relevance, queries, db, relevant, extra)
    log.info("covisibility (%s): %.2f relevant database images per query, %d of the base's %d "
             "database images", extra["source"], relevant.sum(1).mean(), len(db), shape[1])


def ground_truth_pairs(*, dataset: str, pairs: str, options: FrustumOptions) -> None:
    """Pairs of all images, database and queries, whose frusta overlap (for the GT model)."""
    from ..geometry.frustum import frustum_pairs

    write_pairs(pairs, frustum_pairs(Dataset.read(dataset), options, include_queries=True))


def ground_truth_model(*, dataset: str, features: str, pairs: str, matches: str,
                       model: str,
                       stats: str, feature: str, options: TriangulationOptions, seed: int,
                       threads: int = 1) -> None:
    """Triangulate database and query images with their known poses (the covisibility ground
    truth of real datasets)."""
    _triangulate(dataset, features, pairs, matches, model, stats, feature, options, seed,
                 threads)
