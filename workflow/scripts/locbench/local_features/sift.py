"""SIFT / RootSIFT keypoints and descriptors with OpenCV."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

from ..formats.features_io import LocalFeatures
from ._common import (ParamSpec, Progress, bool_param, int_param, l2_normalize_rows, read_image,
                      resize_max_side)

PARAMS = ParamSpec(
    "sift",
    max_keypoints=(2048, int_param(minimum=1)),
    root=(True, bool_param()),
    max_side=(0, int_param(minimum=0, allow_none=True)),
)


def _sift_one(detector, path: str, p: dict) -> LocalFeatures:
    image = read_image(path, gray=True)
    small, sx, sy = resize_max_side(image, p["max_side"] or 0)
    cv_keypoints, descriptors = detector.detectAndCompute(small, None)
    if not cv_keypoints:
        return LocalFeatures(np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32),
                             np.zeros(0, np.float32))
    responses = np.array([k.response for k in cv_keypoints], np.float32)
    # OpenCV's nfeatures cut keeps ties past the limit; a stable sort makes the cut exact and
    # reproducible.
    order = np.argsort(-responses, kind="stable")[:p["max_keypoints"]]
    xy = np.array([cv_keypoints[i].pt for i in order], np.float64)
    # OpenCV's origin is the centre of the first pixel; COLMAP's is its top-left corner.
    keypoints = np.stack([(xy[:, 0] + 0.5) * sx, (xy[:, 1] + 0.5) * sy], axis=1)
    descriptors = descriptors[order].astype(np.float32)
    if p["root"]:
        # RootSIFT (Arandjelovic & Zisserman 2012): L1-normalise, then square root; rows end up
        # with unit L2 norm, so the dot product is the Hellinger kernel.
        descriptors = np.sqrt(descriptors / np.maximum(descriptors.sum(1, keepdims=True), 1e-12))
    descriptors = l2_normalize_rows(descriptors)
    return LocalFeatures(keypoints.astype(np.float32), descriptors, responses[order])


def extract_sift(params: dict, image_paths: list[str], image_names: list[str], threads: int = 1,
                 progress: Progress | None = None) -> dict[str, LocalFeatures]:
    p = PARAMS(params)
    previous = cv2.getNumThreads()
    # Parallel over images: OpenCV's SIFT scales poorly with its own threads.
    cv2.setNumThreads(1)
    try:
        def run(index: int) -> LocalFeatures:
            # One detector per call: cv::SIFT objects keep state between calls and are not
            # documented as thread-safe.
            detector = cv2.SIFT_create(nfeatures=p["max_keypoints"], enable_precise_upscale=True)
            return _sift_one(detector, image_paths[index], p)

        out: dict[str, LocalFeatures] = {}
        with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
            for done, (name, result) in enumerate(
                    zip(image_names, pool.map(run, range(len(image_paths)))), start=1):
                out[name] = result
                if progress is not None:
                    progress(done, len(image_paths))
        return out
    finally:
        cv2.setNumThreads(previous)
