"""Localization: the three tasks' poses, and how they are evaluated.

``pose_approximation`` (Task 1), ``pose_estimation`` (Tasks 2a and 2b: PnP + RANSAC),
``evaluation`` (pose errors, accuracy within thresholds), ``query_results`` (one row per query
and run, localized or not).
"""
