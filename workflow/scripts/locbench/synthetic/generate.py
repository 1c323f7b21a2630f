"""Generation of a synthetic scene as a benchmark dataset folder (kapture with exact visibility)."""
from __future__ import annotations

import json
import os
import shutil
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from ..formats.dataset import Camera
from ..geometry.rigid import quaternion_to_rotation, rotation_to_quaternion
from ..infra.io_utils import atomic_write_text, replace_directory
from ..formats.kapture import HEADER, write_kapture, write_observations
from .layouts import build_scene
from .renderer import _add_occluders, _degrade, _render, visible_points
from .scene import (CAMERA_ID, JPEG_QUALITY, OBSERVATION_INCIDENCE, OBSERVATION_RANGE, SCENE_KINDS,
                    SUBSETS, _check_positive, _check_seed, intrinsics, scene_extent)
from .views import _VIEWS

def view_rng(kind: str, seed: int, index: int) -> np.random.Generator:
    """The generator of the per-image randomness (exposure, noise, occluders, degradations) of
    view ``index`` (mapping views first, then queries in subset order), as generate_scene
    uses it: ``render(..., rng=view_rng(kind, seed, index))`` reproduces a mapping image."""
    return np.random.default_rng([int(seed), SCENE_KINDS.index(kind), 2, int(index)])



def _remove_stale(parent: Path, name: str) -> None:
    """Delete temporary folders of killed runs (their process is gone)."""
    for stale in parent.glob(f"{name}.tmp-*"):
        try:
            pid = int(stale.name.rsplit("-", 1)[1])
        except ValueError:
            continue
        alive = pid != os.getpid()
        if alive:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                alive = False
            except PermissionError:
                pass
        if not alive:
            shutil.rmtree(stale, ignore_errors=True)


def _write_keypoints(root: Path, keypoints: dict[str, np.ndarray]) -> None:
    folder = root / "reconstruction" / "keypoints" / "groundtruth"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "keypoints.txt").write_text(f"{HEADER}\n# name, dtype, dsize\n"
                                          "groundtruth, float32, 2\n", encoding="utf-8")
    for name, uv in keypoints.items():
        path = folder / f"{name}.kpt"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(np.ascontiguousarray(uv, dtype="<f4").tobytes())


def generate_scene(kind: str, out_dir, seed: int = 0, n_mapping: int = 100, n_query: int = 40,
                   width: int = 640, height: int = 480, layout: dict | None = None) -> dict:
    """Render a synthetic scene and write it as a benchmark dataset folder.

    ``layout`` changes the place itself (layouts.LAYOUT: more squares, another street length,
    another corridor); the same seed and layout give the same bytes.
    ``out_dir/mapping`` and ``out_dir/query`` are kaptures (images, poses, exact visibility of
    the surface points as ``groundtruth`` observations and keypoints), ``out_dir/subsets/
    <subset>.txt`` list the query names of each subset. ``n_query`` is split evenly over the
    subsets. Returns a summary (counts, extent in metres, visible points per image, seconds).
    """
    if kind not in SCENE_KINDS:
        raise ValueError(f"kind: unknown synthetic scene kind {kind!r}; expected one of "
                         f"{', '.join(SCENE_KINDS)}")
    for name, value in (("n_mapping", n_mapping), ("n_query", n_query), ("width", width),
                        ("height", height)):
        _check_positive(name, value)
    _check_seed(seed)
    subsets = SUBSETS[kind]
    if n_query < len(subsets):
        raise ValueError(f"n_query: {n_query} queries cannot fill the {len(subsets)} subsets "
                         f"{subsets} of scene {kind!r}")
    if width < 16 or height < 16:
        raise ValueError(f"width, height: {width}x{height} is too small (16 pixels at least)")
    start = time.perf_counter()
    kind_index = SCENE_KINDS.index(kind)
    scene = build_scene(kind, seed, layout)
    built = time.perf_counter()
    K = intrinsics(width, height)
    views = _VIEWS[kind](scene, np.random.default_rng([seed, kind_index, 1]), n_mapping, n_query)

    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(out_dir.parent, out_dir.name)
    tmp = out_dir.parent / f"{out_dir.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    camera = Camera("PINHOLE", width, height, (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    records = {"mapping": [], "query": []}
    poses = {"mapping": {}, "query": {}}
    observations = {"mapping": defaultdict(list), "query": defaultdict(list)}
    keypoints = {"mapping": {}, "query": {}}
    visible_counts = {"mapping": [], "query": []}
    subset_lists = {s: [] for s in subsets}
    try:
        for index, view in enumerate(views):
            # Render with exactly the rotation that the written quaternion encodes.
            qvec = rotation_to_quaternion(view.rotation)
            R = quaternion_to_rotation(qvec)
            t = -R @ view.center
            image_rng = view_rng(kind, seed, index)
            image, trace = _render(scene, K, R, t, width, height, view.condition, image_rng)
            depth = trace.depth
            if kind == "indoor" and view.role == "query":
                image, depth = _add_occluders(image, depth.copy(), K, R, image_rng,
                                              int(image_rng.integers(0, 4)))
                image = _degrade(image, image_rng)
            ids, uv = visible_points(scene, K, R, t, width, height, depth, trace.drawn,
                                     max_range=OBSERVATION_RANGE[kind],
                                     max_incidence=OBSERVATION_INCIDENCE[kind])
            role_root = tmp / view.role
            path = role_root / "sensors" / "records_data" / view.name
            path.parent.mkdir(parents=True, exist_ok=True)
            ok, buffer = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            if not ok:
                raise RuntimeError(f"{path}: JPEG encoding failed")
            path.write_bytes(buffer.tobytes())
            timestamp = len(records[view.role])
            records[view.role].append((timestamp, CAMERA_ID, view.name))
            poses[view.role][(timestamp, CAMERA_ID)] = tuple(qvec.tolist() + t.tolist())
            for feature_id, point in enumerate(ids.tolist()):
                observations[view.role][point].append((view.name, feature_id))
            keypoints[view.role][view.name] = uv
            visible_counts[view.role].append(len(ids))
            if view.subset is not None:
                subset_lists[view.subset].append(view.name)
        for role in ("mapping", "query"):
            role_root = tmp / role
            write_kapture(role_root, {CAMERA_ID: camera}, records[role], poses[role])
            write_observations(role_root, scene.points, observations[role])
            _write_keypoints(role_root, keypoints[role])
        for subset, names in subset_lists.items():
            atomic_write_text(tmp / "subsets" / f"{subset}.txt", "".join(f"{n}\n" for n in names))
        counts = {role: len(records[role]) for role in records}
        summary = {
            "kind": kind, "seed": int(seed), "layout": dict(layout or {}), "width": width,
            "height": height,
            "focal_px": float(K[0, 0]), "n_mapping": counts["mapping"], "n_query": counts["query"],
            "queries_per_subset": {s: len(v) for s, v in subset_lists.items()},
            "n_points": int(len(scene.points)), "n_surfaces": scene.n_quads,
            "extent_m": round(scene_extent(scene), 3),
            "mean_visible_points_mapping": round(float(np.mean(visible_counts["mapping"])), 1),
            "mean_visible_points_query": round(float(np.mean(visible_counts["query"])), 1),
            "min_visible_points": int(min(min(v) for v in visible_counts.values())),
        }
        atomic_write_text(tmp / "scene.json", json.dumps(summary, indent=1, sort_keys=True) + "\n")
        replace_directory(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    end = time.perf_counter()
    summary.update({"seconds": round(end - start, 2), "seconds_build": round(built - start, 2)})
    return summary
