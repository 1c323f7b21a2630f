"""Stages of workflow/rules/matching.smk: image pairs, and their verified matches."""
from __future__ import annotations

import logging

from ..dataset import Dataset
from ..features_io import (LocalFeatureReader, canonical_pair, read_pairs, write_matches,
                           write_pairs)
from ..logs import Progress
from ..options import FrustumOptions, LightGlueOptions, MatchingOptions
from ..retrieval import read_retrieval, retrieval_pairs_needed

log = logging.getLogger("locbench")


def map_pairs(*, dataset: str, pairs: str, options: FrustumOptions) -> None:
    """Select database pairs whose viewing frusta overlap (the global map's pairs)."""
    from ..frustum import frustum_pairs

    write_pairs(pairs, frustum_pairs(Dataset.read(dataset), options, include_queries=False))


def ground_truth_pairs(*, dataset: str, pairs: str, options: FrustumOptions) -> None:
    """Pairs of all images, database and queries, whose frusta overlap (for the GT model)."""
    from ..frustum import frustum_pairs

    write_pairs(pairs, frustum_pairs(Dataset.read(dataset), options, include_queries=True))


def retrieval_pairs(*, map_pairs: str, rankings: list[str], pairs: str, query_k: int,
                    local_sfm_k: int) -> None:
    """List the pairs the last ranking's localization needs that no earlier shard holds (the
    map's pairs, then those of the earlier rankings)."""
    held = {canonical_pair(a, b) for a, b in read_pairs(map_pairs)}
    *earlier, own = rankings
    for path in earlier:
        held |= retrieval_pairs_needed(read_retrieval(path), query_k, local_sfm_k)
    mine = retrieval_pairs_needed(read_retrieval(own), query_k, local_sfm_k)
    new = sorted(mine - held)
    write_pairs(pairs, new)
    log.info("%s: needs %d pairs, %d not matched by an earlier shard", own, len(mine), len(new))


def match_features(*, dataset: str, features: str, pairs: str, matches: str, feature: str,
                   options: MatchingOptions, verify_queries_with_poses: bool, threads: int = 1,
                   lightglue: LightGlueOptions | None = None,
                   lightglue_weights: str | None = None) -> None:
    """Match the local features of one shard of pairs; verify the pairs of posed images with
    their known relative poses (pairs with a query only when ``verify_queries_with_poses``:
    the ground-truth model may use query poses, localization never); with
    ``options.verify_query_pairs``, the pairs with a query by two-view RANSAC. With
    ``lightglue`` options, LightGlue matches instead of mutual nearest neighbours, with the
    weights of ``lightglue_weights`` (the feature's kind, aliked or disk, or a file)."""
    from ..matching import match_pairs
    from ..verification import verify_pairs_with_known_poses, verify_query_pairs_by_ransac

    data = Dataset.read(dataset)
    pair_list = read_pairs(pairs)
    with LocalFeatureReader(features) as reader:
        progress = Progress(log, len(pair_list), "pairs matched")
        if lightglue is not None:
            from ..lightglue import match_pairs_lightglue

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
