"""Stages of workflow/rules/maps.smk: Task 2b's global map, triangulated with known poses
(``_triangulate`` also makes the ground-truth model of stages/ground_truth.py)."""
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
