"""Aggregates that the order of their values cannot change.

A floating-point sum depends on the order of its terms, and the order of points in a model, of
images in a reconstruction or of jobs in a run is not a property of the data. Every mean the
tables and statistics files report goes through these: ``math.fsum`` is correctly rounded, so it
gives the same bits for any order of the same values; the vectorised form sorts each row first.
"""
from __future__ import annotations

import math

import numpy as np


def exact_sum(values) -> float:
    """The correctly rounded sum of ``values`` (any order gives the same result)."""
    return math.fsum(np.asarray(values, np.float64).ravel().tolist())


def exact_mean(values) -> float:
    """The mean of ``values`` from their correctly rounded sum; NaN when there are none."""
    values = np.asarray(values, np.float64).ravel()
    return exact_sum(values) / len(values) if len(values) else float("nan")


def row_sums(values: np.ndarray) -> np.ndarray:
    """Sums along the last axis, each row summed in sorted order: the result depends on the
    values of a row, not on their order (vectorised, for bootstrap resamples)."""
    return np.sort(np.asarray(values, np.float64), axis=-1).sum(axis=-1)
