"""Inputs shared by test_sfm.py and test_localize.py: SIFT features, pose-verified matches and
the global map of Strecha's mapping images, each computed once per test session.

Deliberately independent of the library's own feature, matching and verification stages
(tested elsewhere): plain OpenCV SIFT, a mutual-nearest-neighbour matcher and a Sampson-error
check under the known poses, written here in a few lines.
"""
from __future__ import annotations

import functools
from pathlib import Path

import cv2
import numpy as np

from locbench.formats.features_io import LocalFeatures, build_pair_matches, canonical_pair
from locbench.geometry.frustum import select_pairs_by_frustum
from locbench.formats.kapture import read_kapture_dataset
from locbench.geometry.sfm import MapIndex, triangulate_known_poses

from tools.harness import defaults

NUM_KEYPOINTS = 2000
SAMPSON_MAX_PX = 2.0  # the README measures 0.12-0.28 px median epipolar error on these poses


@functools.lru_cache(maxsize=None)
def dataset(root: str):
    return read_kapture_dataset("strecha", root)


class _LazySift(dict):
    """name -> LocalFeatures, extracted on first access (test_sfm needs no query image)."""

    def __init__(self, ds):
        super().__init__()
        self.ds = ds
        cv2.setNumThreads(1)
        self.sift = cv2.SIFT_create(nfeatures=NUM_KEYPOINTS)

    def __contains__(self, name):
        return any(im.name == name for im in self.ds.images)

    def __missing__(self, name):
        gray = cv2.imread(self.ds.image(name).path, cv2.IMREAD_GRAYSCALE)
        keypoints, descriptors = self.sift.detectAndCompute(gray, None)
        xy = np.array([k.pt for k in keypoints], np.float32).reshape(-1, 2) + 0.5
        descriptors = descriptors / np.linalg.norm(descriptors, axis=1, keepdims=True)
        self[name] = LocalFeatures(xy, descriptors.astype(np.float32),
                                   np.array([k.response for k in keypoints], np.float32))
        return self[name]


@functools.lru_cache(maxsize=None)
def features(root: str):
    """SIFT (OpenCV) at full 768x512; keypoints in COLMAP convention (+0.5)."""
    return _LazySift(dataset(root))


def mutual_nn(f0: LocalFeatures, f1: LocalFeatures) -> np.ndarray:
    """(M, 2) mutual nearest neighbours by descriptor similarity."""
    sim = f0.descriptors @ f1.descriptors.T
    best01, best10 = sim.argmax(1), sim.argmax(0)
    idx = np.arange(len(best01))
    keep = best10[best01] == idx
    return np.stack([idx[keep], best01[keep]], axis=1)


def _fundamental(ds, name0, name1):
    a, b = ds.image(name0), ds.image(name1)
    K0 = ds.camera_of(a).calibration_matrix()
    K1 = ds.camera_of(b).calibration_matrix()
    R = b.rotation @ a.rotation.T
    t = b.tvec - R @ a.tvec
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    return np.linalg.inv(K1).T @ tx @ R @ np.linalg.inv(K0)


def sampson_px(F, x0, x1):
    h0 = np.hstack([x0, np.ones((len(x0), 1))])
    h1 = np.hstack([x1, np.ones((len(x1), 1))])
    Fx0, Ftx1 = h0 @ F.T, h1 @ F
    num = np.abs(np.sum(h1 * Fx0, axis=1))
    return num / np.sqrt(Fx0[:, 0] ** 2 + Fx0[:, 1] ** 2 + Ftx1[:, 0] ** 2 + Ftx1[:, 1] ** 2)


def verified_matches(root: str, pairs):
    """PairMatches (canonical pairs) with the Sampson-error inlier flags under the true poses."""
    ds, feats = dataset(root), features(root)
    pairs = sorted({canonical_pair(a, b) for a, b in pairs})
    per_pair, scores, inliers = [], [], []
    for a, b in pairs:
        m = mutual_nn(feats[a], feats[b])
        x0 = feats[a].keypoints[m[:, 0]].astype(np.float64)
        x1 = feats[b].keypoints[m[:, 1]].astype(np.float64)
        per_pair.append(m)
        scores.append(np.einsum("ij,ij->i", feats[a].descriptors[m[:, 0]],
                                feats[b].descriptors[m[:, 1]]))
        inliers.append(sampson_px(_fundamental(ds, a, b), x0, x1) < SAMPSON_MAX_PX)
    return build_pair_matches(pairs, per_pair, scores, inliers)


def frustum_input(ds, images):
    return [(im.name, ds.camera_of(im).calibration_matrix(), im.rotation, im.tvec,
             (ds.camera_of(im).width, ds.camera_of(im).height)) for im in images]


@functools.lru_cache(maxsize=None)
def global_pairs(root: str):
    ds = dataset(root)
    return [(a, b) for a, b, _ in select_pairs_by_frustum(frustum_input(ds, ds.mapping),
                                                           far=50.0)]


@functools.lru_cache(maxsize=None)
def global_matches(root: str):
    return verified_matches(root, global_pairs(root))


@functools.lru_cache(maxsize=None)
def global_map(root: str):
    """The Task 2b map: triangulated with the true poses, points bundle-adjusted."""
    ds = dataset(root)
    return triangulate_known_poses(ds, None, features(root), global_matches(root),
                                   global_pairs(root), defaults.triangulation())


@functools.lru_cache(maxsize=None)
def global_index(root: str) -> MapIndex:
    return MapIndex.from_reconstruction(global_map(root))


def nearest_mapping_images(root: str, query_name: str, k: int) -> list[str]:
    """Stand-in for retrieval: the k mapping images with the nearest camera centres."""
    ds = dataset(root)
    centres = ds.centers(ds.mapping)
    order = np.argsort(np.linalg.norm(centres - ds.image(query_name).center, axis=1),
                       kind="stable")
    return [ds.mapping[i].name for i in order[:k]]


def root_of(path: Path) -> str:
    return str(Path(path).resolve())
