"""Stages of workflow/rules/retrieval.smk: rank the database for every query; P@k and R@k."""
from __future__ import annotations

import logging

import numpy as np
import pandas as pd

from ..formats.dataset import Dataset
from ..infra.io_utils import atomic_path
from ..infra.options import DescriptorSpec, MatchingOptions, RetrievalOptions
from ..retrieval.relevance import read_relevance
from ..retrieval.ranking import read_retrieval

log = logging.getLogger("locbench")


def retrieve(*, dataset: str, ranking: str, pairs: str, descriptor: DescriptorSpec,
             options: RetrievalOptions, descriptors: str | None = None,
             relevance: str | None = None, bases: list[str] | None = None,
             task1_thresholds: list[tuple[float, float]] | None = None,
             matches: list[str] | None = None, features: str | None = None,
             matching: MatchingOptions | None = None) -> None:
    """Rank the database images of every query by descriptor similarity (top K); the oracle
    ranks by the ``relevance`` file, or, given ``task1_thresholds``, by what Task 1 counts as a
    success (its own ranking, ``retrieval/<oracle>@task1.h5``); the random bound by its seed.
    A fusion, diverse or rerank entry ranks from the rankings of its ``of`` descriptors (``bases``,
    their retrieval files in that order; locbench.retrieval.postprocess). A rerank entry also
    reads the query matches of its base's Task 2 pairs (``matches``, the shared files of
    match_retrieval_pairs), the local ``features`` they index, and the ``matching`` options
    (whether those matches are RANSAC-verified already, and RANSAC's threshold)."""
    from ..formats.features_io import read_global_descriptors
    from ..retrieval.ranking import (oracle_scores, random_scores, rank_database, rank_scores,
                                     task1_oracle_scores, write_pairs_txt, write_retrieval)

    data = Dataset.read(dataset)
    db_names = [im.name for im in data.mapping]
    query_names = [im.name for im in data.queries]
    query_k = None
    if descriptor.kind == "random":
        indices, scores = rank_scores(random_scores(len(query_names), len(db_names),
                                                    descriptor.seed), options.top_k)
    elif descriptor.kind == "oracle" and task1_thresholds is not None:
        indices, scores = rank_scores(task1_oracle_scores(data, task1_thresholds, options.top_k),
                                      options.top_k)
    elif descriptor.kind == "adaptive":
        indices, scores, query_k = _adaptive(data, descriptor, list(bases or []), dataset)
    elif descriptor.kind in ("fusion", "diverse", "rerank"):
        indices, scores = _postprocessed(data, descriptor, list(bases or []), options, dataset,
                                         matches=matches, features=features, matching=matching)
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
    if descriptor.kind in ("fusion", "diverse", "rerank", "adaptive"):
        attrs["of"] = " ".join(descriptor.params["of"])
    if descriptor.kind == "adaptive":
        attrs.update(ratio=float(descriptor.params["ratio"]),
                     min_k=int(descriptor.params["min_k"]))
    if descriptor.kind == "rerank":
        attrs.update(feature=descriptor.params["feature"],
                     verification=descriptor.params["verification"],
                     candidates=int(descriptor.params["candidates"]))
    write_retrieval(ranking, query_names, db_names, indices, scores, attrs, query_k=query_k)
    write_pairs_txt(pairs, read_retrieval(ranking), options.top_k)
    log.info("%d queries ranked against %d database images (top %d)", len(query_names),
             len(db_names), indices.shape[1])
    if query_k is not None:
        log.info("adaptive k per query: mean %.2f, min %d, max %d", float(np.mean(query_k)),
                 int(query_k.min()), int(query_k.max()))


def _adaptive(data: Dataset, descriptor: DescriptorSpec, bases: list[str], dataset: str):
    """An adaptive entry's ranking: its base's list unchanged, with each query's own k
    (locbench.retrieval.postprocess.adaptive_query_k) stored beside it."""
    from ..retrieval.postprocess import adaptive_query_k

    (name,) = descriptor.params["of"]
    if len(bases) != 1:
        raise SystemExit(f"{descriptor.name}: an adaptive entry reads one base ranking "
                         f"({name}), the rule gave {len(bases)}")
    base = read_retrieval(bases[0])
    if list(base.db_names) != [im.name for im in data.mapping] or \
            list(base.query_names) != [im.name for im in data.queries]:
        raise SystemExit(f"{bases[0]} ({name}): image names differ from {dataset}; re-run its "
                         "retrieval")
    if base.query_k is not None:
        raise SystemExit(f"{descriptor.name}: its base {name} is adaptive already ({bases[0]})")
    params = descriptor.params
    try:
        query_k = adaptive_query_k(base, float(params["ratio"]), int(params["min_k"]),
                                   None if params.get("max_k") is None else int(params["max_k"]))
    except ValueError as error:
        raise SystemExit(f"descriptors.{descriptor.name}: {error}") from error
    return base.indices, base.scores, query_k


def adaptive_k(*, dataset: str, ranking: str, table: str, ks: list[int]) -> None:
    """The record of an adaptive ranking's per-query k (rule adaptive_k), one row per query:
    its subsets, its own k (``k_q``, stored in the ranking file, which every task reads), its
    top score and the score of its last retrieved image, and the images it retrieves at each
    k of ``ks`` (``min(k, k_q)``, column ``k<k>``)."""
    data = Dataset.read(dataset)
    ranked = read_retrieval(ranking)
    if ranked.query_k is None:
        raise SystemExit(f"{ranking}: not an adaptive ranking (it holds no query_k); re-run its "
                         "retrieve job")
    if list(ranked.query_names) != [q.name for q in data.queries]:
        raise SystemExit(f"{ranking}: queries differ from {dataset}; re-run its retrieval")
    rows = np.arange(len(ranked.query_names))
    frame = pd.DataFrame({
        "query": ranked.query_names,
        "subsets": [" ".join(q.subsets) for q in data.queries],
        "k_q": ranked.query_k.astype(int),
        "top_score": ranked.scores[:, 0],
        "last_score": ranked.scores[rows, np.minimum(ranked.query_k, ranked.top_k) - 1]})
    for k in ks:
        frame[f"k{k}"] = ranked.depths(k)
    with atomic_path(table) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.6g")
    log.info("%s: k per query mean %.2f (%d to %d) over %d queries", ranking,
             float(frame["k_q"].mean()), int(frame["k_q"].min()), int(frame["k_q"].max()),
             len(frame))


def _postprocessed(data: Dataset, descriptor: DescriptorSpec, bases: list[str],
                   options: RetrievalOptions, dataset: str, *, matches: list[str] | None = None,
                   features: str | None = None, matching: MatchingOptions | None = None):
    """A fusion's, diverse or rerank entry's ranking from its bases' retrieval files."""
    from ..retrieval.postprocess import diverse_ranking, fuse_rankings, rerank_by_inliers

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
    if descriptor.kind == "rerank":
        if not matches or features is None or matching is None:
            raise SystemExit(f"{descriptor.name}: a rerank reads its base's query matches, the "
                             "local features and the matching options; the rule gave "
                             f"matches={matches!r}, features={features!r}, "
                             f"matching={matching!r}")
        candidates = min(int(params["candidates"]), rankings[0].top_k)
        inliers = _candidate_inliers(data, rankings[0], candidates, matches, features,
                                    params["verification"], matching, descriptor.name)
        return rerank_by_inliers(rankings[0], inliers, candidates)
    # Database poses only: a diverse list never looks at where the query is.
    return diverse_ranking(rankings[0], data.centers(data.mapping),
                           np.array([im.qvec for im in data.mapping], np.float64).reshape(-1, 4),
                           trade_off=float(params["lambda"]),
                           candidates=int(params["candidates"]),
                           distance_m=float(params["distance_m"]),
                           angle_deg=float(params["angle_deg"]))


def _candidate_inliers(data: Dataset, ranking, candidates: int, matches: list[str],
                      features: str, verification: str, matching: MatchingOptions,
                      name: str) -> np.ndarray:
    """(Q, candidates) counts of the matches between each query and its base's top
    ``candidates``, read from the shared match files (a MatchStore over ``matches``), never
    matched again: ``verification`` none counts the tentative matches; ransac the two-view
    RANSAC inliers, which the files hold already when the matching verified query pairs
    (``matching.verify_query_pairs``), and which are computed here otherwise, by the same
    function, threshold and seed as the matching would have used."""
    from ..formats.features_io import LocalFeatureReader, MatchStore, build_pair_matches
    from ..matching.verification import verify_query_pairs_by_ransac

    if verification not in ("ransac", "none"):
        raise SystemExit(f"{name}: verification must be ransac or none, got {verification!r}")
    counts = np.zeros((len(ranking.query_names), candidates), np.int64)
    with MatchStore(matches) as store, LocalFeatureReader(features) as reader:
        for q, query in enumerate(ranking.query_names):
            pairs = [(query, ranking.db_names[i]) for i in ranking.indices[q, :candidates]]
            missing = [pair for pair in pairs if pair not in store]
            if missing:
                raise SystemExit(f"{name}: the pair {missing[0]} of a query and one of its "
                                 f"base's top {candidates} is not in its base's query matches "
                                 f"({len(matches)} files, e.g. {matches[0]}); re-run the base's "
                                 "retrieval_pairs and match_retrieval_pairs")
            if verification == "none":
                counts[q] = [len(store.get(a, b)) for a, b in pairs]
            elif matching.verify_query_pairs:
                counts[q] = [len(store.get(a, b, inliers_only=True)) for a, b in pairs]
            else:
                found = [store.get(a, b) for a, b in pairs]
                packed = build_pair_matches(pairs, found, [np.zeros(len(m)) for m in found])
                inlier = np.ones(len(packed.matches), bool)
                verify_query_pairs_by_ransac(data, reader, packed, inlier,
                                             matching.query_ransac_threshold_px,
                                             matching.query_min_inliers)
                bounds = packed.offsets
                counts[q] = [int(inlier[lo:hi].sum()) for lo, hi in zip(bounds[:-1], bounds[1:])]
    return counts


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
            # An adaptive ranking's positions beyond a query's k are not retrieved (P@k's
            # convention: locbench.retrieval.precision_recall).
            for r in precision_recall_at_k(ranked.cut_indices()[mask], truth.relevant[mask], ks):
                for metric in ("P@k", "R@k"):
                    rows.append({"dataset": data.name, "subset": subset, "descriptor": descriptor,
                                 "relevance": relevance_kind, "k": r["k"], "metric": metric,
                                 "value": r[metric], "n_queries": r["n_queries"],
                                 "n_without_relevant": r["n_without_relevant"]})
    with atomic_path(metrics) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
