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
             relevance: str | None = None,
             task1_thresholds: list[tuple[float, float]] | None = None) -> None:
    """Rank the database images of every query by descriptor similarity (top K); the oracle
    ranks by the ``relevance`` file, or, given ``task1_thresholds``, by what Task 1 counts as a
    success (its own ranking, ``retrieval/<oracle>@task1.h5``); the random bound by its seed."""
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
    write_retrieval(ranking, query_names, db_names, indices, scores, attrs)
    write_pairs_txt(pairs, read_retrieval(ranking), options.top_k)
    log.info("%d queries ranked against %d database images (top %d)", len(query_names),
             len(db_names), indices.shape[1])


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
