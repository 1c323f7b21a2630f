"""Stages of workflow/rules/matching.smk: image pairs, and their verified matches."""
from __future__ import annotations

import logging

from ..formats.dataset import Dataset
from ..formats.features_io import (LocalFeatureReader, canonical_pair, iter_pairs,
                                   link_match_parts as link_parts, write_matches, write_pairs)
from ..infra.logs import Progress
from ..infra.options import FrustumOptions, LightGlueOptions, MatchingOptions
from ..retrieval.ranking import read_retrieval
from ..infra.sharding import part_bounds, part_of

log = logging.getLogger("locbench")


def map_pairs(*, dataset: str, pairs: str, options: FrustumOptions) -> None:
    """Select database pairs whose viewing frusta overlap (the global map's pairs)."""
    from ..geometry.frustum import frustum_pairs

    write_pairs(pairs, frustum_pairs(Dataset.read(dataset), options, include_queries=False))


def retrieval_pairs(*, map_pairs: str, rankings: list[str], query_pairs: str,
                    database_pairs: str, query_k: int, local_sfm_k: int) -> None:
    """List the pairs the last ranking's localization needs that no earlier shard holds (the
    map's pairs, then those of the earlier rankings): each query with its top ``query_k``
    (grouped by query, in ranking order, query first), and the database pairs among each
    query's top ``local_sfm_k`` (Task 2a's local models; sorted)."""
    from ..retrieval.ranking import database_pairs_needed, query_pairs_needed

    held_queries: set[tuple[str, str]] = set()
    held_database = {canonical_pair(a, b) for a, b in iter_pairs(map_pairs)}
    *earlier, own = rankings
    for path in earlier:
        ranking = read_retrieval(path)
        held_queries.update(query_pairs_needed(ranking, query_k))
        held_database |= database_pairs_needed(ranking, local_sfm_k)
    ranking = read_retrieval(own)
    mine_queries = query_pairs_needed(ranking, query_k)
    new_queries = [pair for pair in mine_queries if pair not in held_queries]
    mine_database = database_pairs_needed(ranking, local_sfm_k)
    new_database = sorted(mine_database - held_database)
    write_pairs(query_pairs, new_queries)
    write_pairs(database_pairs, new_database)
    log.info("%s: needs %d query pairs (%d not matched by an earlier shard) and %d database "
             "pairs (%d new)", own, len(mine_queries), len(new_queries), len(mine_database),
             len(new_database))


def _pairs_of_part(pairs: str, part: str, data: Dataset, by_query: bool):
    """The pairs of one part of a pairs file, read line by line (a job holds its part only):
    those of the part's queries (``by_query``: the query shards of localization), or the
    part's contiguous run of lines."""
    if by_query:
        queries = {query.name for query in part_of(data.queries, part)}
        return [(a, b) for a, b in iter_pairs(pairs) if a in queries or b in queries]
    start, stop = part_bounds(sum(1 for _ in iter_pairs(pairs)), part)
    return [pair for index, pair in enumerate(iter_pairs(pairs)) if start <= index < stop]


def match_retrieval_pairs(*, dataset: str, features: str, query_pairs: str,
                          database_pairs: str, query_matches: str, database_matches: str,
                          feature: str, options: MatchingOptions, part: str = "1of1",
                          threads: int = 1, lightglue: LightGlueOptions | None = None,
                          lightglue_weights: str | None = None) -> None:
    """Match the new retrieval pairs of one query shard (``part``): its queries' pairs, and
    the same part of the new database pairs (a contiguous run), into two files, so that Task
    2b reads only the first. One job, not two: each costs a process and the features' index."""
    common = dict(dataset=dataset, features=features, feature=feature, options=options,
                  verify_queries_with_poses=False, threads=threads, part=part,
                  lightglue=lightglue, lightglue_weights=lightglue_weights)
    match_features(pairs=query_pairs, matches=query_matches, by_query=True, **common)
    match_features(pairs=database_pairs, matches=database_matches, by_query=False, **common)


def match_features(*, dataset: str, features: str, pairs: str, matches: str, feature: str,
                   options: MatchingOptions, verify_queries_with_poses: bool, threads: int = 1,
                   part: str = "1of1", by_query: bool = False,
                   lightglue: LightGlueOptions | None = None,
                   lightglue_weights: str | None = None) -> None:
    """Match the local features of one part of a pairs file (``part``: a contiguous run of its
    lines, or with ``by_query`` the pairs of one query shard); verify the pairs of posed images with
    their known relative poses (pairs with a query only when ``verify_queries_with_poses``:
    the ground-truth model may use query poses, localization never); with
    ``options.verify_query_pairs``, the pairs with a query by two-view RANSAC. With
    ``lightglue`` options, LightGlue matches instead of mutual nearest neighbours, with the
    weights of ``lightglue_weights`` (the feature's kind, aliked or disk, or a file)."""
    from ..matching.mutual_nn import match_pairs
    from ..matching.verification import verify_pairs_with_known_poses, verify_query_pairs_by_ransac

    data = Dataset.read(dataset)
    pair_list = _pairs_of_part(pairs, part, data, by_query)
    with LocalFeatureReader(features) as reader:
        progress = Progress(log, len(pair_list), "pairs matched")
        if lightglue is not None:
            from ..matching.lightglue import match_pairs_lightglue

            sizes = {im.name: (data.camera_of(im).width, data.camera_of(im).height)
                     for im in data.images}
            matched = match_pairs_lightglue(reader, pair_list, sizes, lightglue_weights,
                                            threads=threads, progress=progress,
                                            depth_confidence=lightglue.depth_confidence,
                                            width_confidence=lightglue.width_confidence,
                                            filter_threshold=lightglue.filter_threshold)
        else:
            matched = match_pairs(reader, pair_list, ratio=options.ratio,
                                  batch_size=options.batch_size, threads=threads,
                                  progress=progress)
        inlier, n_verified = verify_pairs_with_known_poses(
            data, reader, matched, options.max_sampson_error_px,
            include_queries=verify_queries_with_poses)
        if options.verify_query_pairs and not verify_queries_with_poses:
            n_ransac = verify_query_pairs_by_ransac(data, reader, matched, inlier,
                                                    options.query_ransac_threshold_px,
                                                    options.query_min_inliers)
            log.info("%d query pairs verified by two-view RANSAC", n_ransac)
    matched.inlier = inlier
    write_matches(matches, matched, {"feature": feature,
                                     "matcher": "nn" if lightglue is None else "lightglue",
                                     "ratio": -1.0 if options.ratio is None else options.ratio})
    log.info("%d pairs, %d matches, %d pairs verified with known poses (%.1f%% inliers)",
             len(pair_list), len(inlier), n_verified,
             100.0 * inlier.mean() if len(inlier) else 0.0)


def link_match_parts(*, parts: list[str], index: str) -> None:
    """Link a list of match parts into one file that every reader of them names (a Task 2a
    shard reads the map's and every descriptor's database parts: hundreds on RobotCar)."""
    link_parts(index, parts)
    log.info("%s: %d parts linked", index, len(parts))
