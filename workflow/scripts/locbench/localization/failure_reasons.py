"""The fixed vocabulary of the reasons a query is not localized (Tasks 2a and 2b), written in
the per-query results. Apart from pose_estimation so that the analyses that read the reasons
(failures, gallery, figures) do not import pycolmap."""
from __future__ import annotations

NOT_IN_MODEL = "no retrieved image in the model"  # 2b: no retrieved image is in the global map
MODEL_TOO_SMALL = "model too small"  # 2a: < min_images_in_model images or < min_model_points
FEW_CORRESPONDENCES = "too few correspondences"  # fewer 2D-3D candidates than min_inliers
PNP_FAILED = "pnp failed"  # RANSAC found no pose at all
FEW_INLIERS = "too few inliers"  # fewer than min_inliers, or a smaller share than min_inlier_ratio
FAILURE_REASONS = (NOT_IN_MODEL, MODEL_TOO_SMALL, FEW_CORRESPONDENCES, PNP_FAILED, FEW_INLIERS)
