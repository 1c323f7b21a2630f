"""Stages of workflow/rules/retrieval.smk: rank the database for every query; P@k and R@k."""
from __future__ import annotations

import logging

import numpy as np
import pandas as pd

from ..formats.dataset import Dataset
from ..infra.io_utils import atomic_path
from ..infra.options import DescriptorSpec, RetrievalOptions
from ..retrieval.relevance import read_relevance
from ..retrieval.ranking import read_retrieval

log = logging.getLogger("locbench")


def retrieve(*, dataset: str, ranking: str, pairs: str, descriptor: DescriptorSpec,
             options: RetrievalOptions, descriptors: str | None = None,
             relevance: str | None = None, bases: list[str] | None = None,
             task1_thresholds: list[tuple[float, float]] | None = None) -> None:
    """Rank the database images of every query by descriptor similarity (top K); the oracle
    ranks by the ``relevance`` file, or, given ``task1_thresholds``, by what Task 1 counts as a
    success (its own ranking, ``retrieval/<oracle>@task1.h5``); the random bound by its seed.
    A fusion or diverse entry ranks from the rankings of its ``of`` descriptors (``bases``,
    their retrieval files in that order; locbench.retrieval.postprocess)."""
    from ..formats.features_io import read_global_descriptors
    from ..retrieval.ranking import (oracle_scores, random_scores, rank_database, rank_scores,
                                     task1_oracle_scores, write_pairs_txt, write_retrieval)

    data = Dataset.read(dataset)
    db_names = [im.name for im in data.mapping]
    query_names = [im.name for im in data.queries]
    if descriptor.kind == "random":
        indices, scores = rank_scores(random_scores(len(query_names), len(db_names),
                                                    descriptor.seed), options.top_k)
    elif descriptor.kind == "oracle" and task1_thresholds is not None:
        indices, scores = rank_scores(task1_oracle_scores(data, task1_thresholds, options.top_k),
                                      options.top_k)
    elif descriptor.kind in ("fusion", "diverse"):
        indices, scores = _postprocessed(data, descriptor, list(bases or []), options, dataset)
    elif descriptor.kind == "oracle":
        truth = read_relevance(relevance)
        indices, scores = rank_scores(oracle_scores(data, truth.extra.get("kind", "pose"), truth),
                                      options.top_k)
    else:
        desc = read_global_descriptors(descriptors)
        if desc["mapping"][0] != db_names or desc["query"][0] != query_names:
            raise SystemExit(f"{descriptors}: image names differ from {dataset}; re-run the "
                             "descriptor rule")
        indices, scores = rank_database(desc["query"][1], desc["mapping"][1], options.top_k,
                                        options.chunk_size)
    attrs = {"descriptor": descriptor.name, "kind": descriptor.kind, "seed": descriptor.seed}
    if task1_thresholds is not None:
        attrs["ranked_for"] = "task1"
    if descriptor.kind in ("fusion", "diverse"):
        attrs["of"] = " ".join(descriptor.params["of"])
    write_retrieval(ranking, query_names, db_names, indices, scores, attrs)
    write_pairs_txt(pairs, read_retrieval(ranking), options.top_k)
    log.info("%d queries ranked against %d database images (top %d)", len(query_names),
             len(db_names), indices.shape[1])


def _postprocessed(data: Dataset, descriptor: DescriptorSpec, bases: list[str],
                   options: RetrievalOptions, dataset: str):
    """A fusion's or diverse entry's ranking from its bases' retrieval files."""
    from ..retrieval.postprocess import diverse_ranking, fuse_rankings

    names = list(descriptor.params["of"])
    if len(bases) != len(names):
        raise SystemExit(f"{descriptor.name}: {len(bases)} base rankings given for the "
                         f"{len(names)} descriptors of `of` ({', '.join(names)})")
    rankings = [read_retrieval(path) for path in bases]
    db_names = [im.name for im in data.mapping]
    query_names = [im.name for im in data.queries]
    for name, path, ranked in zip(names, bases, rankings):
        if list(ranked.db_names) != db_names or list(ranked.query_names) != query_names:
            raise SystemExit(f"{path} ({name}): image names differ from {dataset}; re-run "
                             "its retrieval")
    params = descriptor.params
    if descriptor.kind == "fusion":
        return fuse_rankings(rankings, params["operator"], top_k=options.top_k,
                             rrf_k=float(params["rrf_k"]), names=names,
                             chunk_size=options.chunk_size)
    # Database poses only: a diverse list never looks at where the query is.
    return diverse_ranking(rankings[0], data.centers(data.mapping),
                           np.array([im.qvec for im in data.mapping], np.float64).reshape(-1, 4),
                           trade_off=float(params["lambda"]),
                           candidates=int(params["candidates"]),
                           distance_m=float(params["distance_m"]),
                           angle_deg=float(params["angle_deg"]))


def retrieval_metrics(*, dataset: str, ranking: str, covisibility: str, pose: str,
                      metrics: str, descriptor: str, ks: list[int]) -> None:
    """P@k and R@k of one descriptor under both relevance definitions, per query subset."""
    from ..retrieval.precision_recall import precision_recall_at_k

    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    rows = []
    for relevance_kind, path in (("covisibility", covisibility), ("pose", pose)):
        truth = read_relevance(path)
        if list(truth.query_names) != list(ranked.query_names):
            raise SystemExit(f"{ranking}: queries differ from the relevance file {path}")
        for subset in data.subsets:
            members = {q.name for q in data.queries_in(subset)}
            mask = np.array([n in members for n in ranked.query_names])
            for r in precision_recall_at_k(ranked.indices[mask], truth.relevant[mask], ks):
                for metric in ("P@k", "R@k"):
                    rows.append({"dataset": data.name, "subset": subset, "descriptor": descriptor,
                                 "relevance": relevance_kind, "k": r["k"], "metric": metric,
                                 "value": r[metric], "n_queries": r["n_queries"],
                                 "n_without_relevant": r["n_without_relevant"]})
    with atomic_path(metrics) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
