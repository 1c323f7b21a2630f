"""R2D2's match precision in bfloat16 and float32 on the real dataset with known poses (config
datasets.strecha, ../shared/data/strecha): the default's precision must not cost matches.

The dataset is imported by the workflow's stage (as rule import_dataset does); R2D2 is extracted
on its mapping images at the default config's parameters in each precision; the frustum pairs of
those images (rule map_pairs' selection, the config's map_pairs options) are matched by the
workflow's matcher (mutual nearest neighbours, the config's ratio); a match is right when its
Sampson error under the ground-truth relative pose is below matching.max_sampson_error_px (the
library's check of database pairs, verification.verify_pairs_with_known_poses).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from locbench import stages
from locbench.formats.dataset import Dataset
from locbench.wiring.stage_options import stage_options

from .measure import Recorder
from .plan import Plan

PRECISIONS = (("r2d2", "bfloat16"), ("r2d2-float32", "float32"))


@dataclass
class PrecisionResult:
    """One precision's extraction and matches on Strecha."""
    variant: str
    precision: float  # right matches / matches over every pair
    matches: int
    pairs: int
    images: int
    seconds: float  # extraction of the images (one run, network loaded)
    keypoints: float  # mean per image at the default's max_keypoints
    keypoints_uncapped: float  # mean per image at ``uncapped_budget``
    uncapped_budget: int


def strecha_entry(config: dict, repo_root: Path) -> tuple[dict | None, str]:
    """The config's strecha entry with its path resolved against the repository, or None and
    why it cannot be measured."""
    entry = config.get("datasets", {}).get("strecha")
    if entry is None:
        return None, "config datasets: no entry 'strecha'"
    if entry.get("format") != "kapture":
        return None, f"config datasets.strecha: format {entry.get('format')!r}, not kapture"
    path = Path(entry["path"])
    path = path if path.is_absolute() else repo_root / path
    if not (path / "mapping").is_dir():
        return None, f"{path}: not found (datasets.strecha.path; ../shared is not checked out)"
    return {**entry, "path": str(path)}, ""


def _truncate(features: dict, n: int) -> dict:
    """The first ``n`` keypoints of each image: R2D2 sorts them by score (stable), so these are
    exactly what extraction with max_keypoints = n returns."""
    from locbench.formats.features_io import LocalFeatures

    return {name: LocalFeatures(f.keypoints[:n], f.descriptors[:n], f.scores[:n])
            for name, f in features.items()}


def bench_r2d2_precision(rec: Recorder, plan: Plan, config: dict, repo_root: Path,
                         threads: int, work_dir: Path, uncapped_budget: int | None = None
                         ) -> dict | None:
    """Rows 'r2d2_precision' of both precisions; returns {variant: PrecisionResult, 'delta',
    'threshold_px', 'pairs', 'images'} or None (a skipped row says why).

    ``uncapped_budget``: a larger max_keypoints to count keypoints at (the paper grid's R2D2
    budget) from the same extraction, whose first max_keypoints are then the default's."""
    from locbench.local_features import check_weights, extract_features
    from locbench.matching.mutual_nn import match_pairs
    from locbench.geometry.frustum import frustum_pairs
    from locbench.matching.verification import verify_pairs_with_known_poses

    from .timings import feature_params

    entry, why = strecha_entry(config, repo_root)
    if entry is None:
        for variant, _ in PRECISIONS:
            rec.add("r2d2_precision", variant, "pairs", None, "precision", None, "",
                    0, note=f"skipped: {why}")
        rec.log(f"  r2d2 precision: skipped ({why})")
        return None
    kind, base = feature_params(config, "r2d2", repo_root)
    try:
        check_weights(kind, base)
    except FileNotFoundError as error:
        for variant, _ in PRECISIONS:
            rec.add("r2d2_precision", variant, "pairs", None, "precision", None, "", 0,
                    note=f"skipped: {error}")
        return None
    work_dir.mkdir(parents=True, exist_ok=True)
    path = str(work_dir / "strecha.json")
    stages.import_dataset(dataset=path, name="strecha", entry=entry, kapture=None,
                          threads=threads)
    dataset = Dataset.read(path)
    images = dataset.mapping[:plan.strecha_images] if plan.strecha_images else dataset.mapping
    subset = Dataset(dataset.name, dataset.cameras, images, dataset.subsets)
    pairs = frustum_pairs(subset, stage_options("map_pairs", config)["options"],
                          include_queries=False)
    if not pairs:
        for variant, _ in PRECISIONS:
            rec.add("r2d2_precision", variant, "pairs", 0, "precision", None, "", 0,
                    note=f"skipped: no frustum pair among the {len(images)} Strecha images")
        return None
    matching = stage_options("match_features", config, feature="sift")["options"]
    threshold = matching.max_sampson_error_px
    budget = int(base["max_keypoints"])
    wide = max(budget, int(uncapped_budget or budget))
    out = {"threshold_px": threshold, "pairs": len(pairs), "images": len(images)}
    for variant, precision in PRECISIONS:
        params = {**base, "precision": precision, "max_keypoints": wide}
        paths, names = [im.path for im in images], [im.name for im in images]
        extract_features(kind, params, paths[:1], names[:1], threads=threads)  # loads the net
        t0 = time.perf_counter()
        extracted = extract_features(kind, params, paths, names, threads=threads)
        seconds = time.perf_counter() - t0
        uncapped = float(np.mean([len(f) for f in extracted.values()]))
        features = _truncate(extracted, budget)
        matches = match_pairs(features, pairs, ratio=matching.ratio,
                              batch_size=matching.batch_size, threads=threads)
        right, _ = verify_pairs_with_known_poses(dataset, features, matches, threshold)
        result = PrecisionResult(variant, float(right.mean()) if len(right) else float("nan"),
                                 len(right), len(pairs), len(images), seconds,
                                 float(np.mean([len(f) for f in features.values()])), uncapped,
                                 wide)
        out[variant] = result
        note = (f"{precision}; {len(images)} Strecha mapping images, {len(pairs)} frustum pairs, "
                f"mutual NN ratio {matching.ratio}; right: Sampson error < {threshold} px "
                "under the ground-truth poses")
        rec.add("r2d2_precision", variant, "pairs", len(pairs), "precision", result.precision,
                "", note=note)
        rec.add("r2d2_precision", variant, "pairs", len(pairs), "matches_per_pair",
                result.matches / len(pairs), "matches", note=note)
        rec.add("r2d2_precision", variant, "images", len(images), "images_per_s",
                len(images) / seconds, "images/s", note="one run on the real 768x512 images")
        rec.add("r2d2_precision", variant, "images", len(images), "keypoints_per_image",
                result.keypoints, "keypoints", note=f"max_keypoints {budget}")
        if wide > budget:
            rec.add("r2d2_precision", variant, "images", len(images), "keypoints_uncapped",
                    uncapped, "keypoints", note=f"max_keypoints {wide} (the paper grid's)")
        rec.log(f"  r2d2 {precision}: precision {result.precision:.4f} of {result.matches} "
                f"matches, {len(images) / seconds:.3g} images/s")
    first, second = (out[v] for v, _ in PRECISIONS)
    out["delta"] = abs(first.precision - second.precision)
    return out
