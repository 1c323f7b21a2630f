"""Stages of workflow/rules/maps.smk: Task 2b's global map, triangulated with known poses, whole
or in spatial parts (``_triangulate`` also makes the ground-truth model of
stages/ground_truth.py)."""
from __future__ import annotations

import json
import logging
import tempfile

from ..formats.dataset import Dataset
from ..formats.features_io import LocalFeatureReader, MatchStore, read_pairs
from ..infra.io_utils import atomic_write_text
from ..infra.options import TriangulationOptions

log = logging.getLogger("locbench")


def _triangulate(dataset: str, features: str, pairs: str, matches: str, model: str,
                 stats: str,
                 feature: str, options: TriangulationOptions, seed: int, threads: int):
    from ..geometry.sfm import model_statistics, triangulate_known_poses, write_model

    data = Dataset.read(dataset)
    pair_list = read_pairs(pairs)
    with MatchStore([matches]) as verified, LocalFeatureReader(features) as reader, \
            tempfile.TemporaryDirectory() as work_dir:
        reconstruction = triangulate_known_poses(data, None, reader, verified, pair_list,
                                                 options, work_dir, seed=seed,
                                                 num_threads=threads)
    write_model(reconstruction, model)
    summary = {"dataset": data.name, "feature": feature, "pairs": len(pair_list),
               **model_statistics(reconstruction)}
    atomic_write_text(stats, json.dumps(summary, indent=1))
    log.info("model: %s", summary)
    return reconstruction


def build_global_map(*, dataset: str, features: str, pairs: str, matches: str, model: str,
                     stats: str, index: str, feature: str, options: TriangulationOptions,
                     seed: int, threads: int = 1) -> None:
    """Triangulate the database images' matches with known poses and bundle-adjust the points
    (Task 2b's map: the COLMAP model, and the index localization reads); ``matches``: the
    map pairs' matches (the index of their parts, or one file)."""
    from ..geometry.sfm import MapIndex

    reconstruction = _triangulate(dataset, features, pairs, matches, model, stats, feature,
                                  options, seed, threads)
    MapIndex.from_reconstruction(reconstruction).write(index)


def map_partition(*, dataset: str, partition: str, parts: int, overlap_m: float) -> None:
    """Split the database images into ``parts`` spatial parts of the global map, each extended
    by ``overlap_m`` (locbench.geometry.sfm.map_parts), into ``partition`` (JSON)."""
    from ..geometry.sfm import partition_dataset

    split = partition_dataset(Dataset.read(dataset), parts, overlap_m)
    split.write(partition)
    log.info("%d map parts (margin %g m): cores of %s images, parts of %s images", split.count,
             overlap_m, [len(c) for c in split.cores], [len(m) for m in split.members])


def build_global_map_part(*, dataset: str, features: str, pairs: str, matches: str,
                          partition: str, part: str, model: str, stats: str, index: str,
                          feature: str, options: TriangulationOptions, seed: int,
                          threads: int = 1) -> None:
    """One spatial part of Task 2b's global map: the map pairs with both images in the part,
    triangulated with known poses from only the keypoints their verified matches use (COLMAP's
    database and model then hold those alone; the index maps back to feature keypoints)."""
    from ..geometry.sfm import (MapIndex, MapPartition, model_statistics,
                                triangulate_known_poses_compact, write_model)

    data = Dataset.read(dataset)
    split = MapPartition.read(partition)
    pair_list = split.pairs_of(part, read_pairs(pairs))
    if not pair_list:
        raise ValueError(f"map part {part}: none of the map pairs has both images in the part "
                         f"({len(split.members_of(part))} images)")
    with MatchStore([matches]) as verified, LocalFeatureReader(features) as reader, \
            tempfile.TemporaryDirectory() as work_dir:
        reconstruction, kept = triangulate_known_poses_compact(
            data, None, reader, verified, pair_list, options, work_dir, seed=seed,
            num_threads=threads)
    write_model(reconstruction, model)
    i = split.index_of(part)
    summary = {"dataset": data.name, "feature": feature, "part": part,
               "core_images": len(split.cores[i]), "part_images": len(split.members[i]),
               "pairs": len(pair_list),
               "kept_keypoints": int(sum(len(k.ids) for k in kept.values())),
               "feature_keypoints": int(sum(k.num_features for k in kept.values())),
               **model_statistics(reconstruction)}
    atomic_write_text(stats, json.dumps(summary, indent=1))
    log.info("model: %s", summary)
    MapIndex.from_reconstruction(reconstruction, kept).write(index)
