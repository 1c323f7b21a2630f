"""Correlation between retrieval metrics and localization accuracy, with bootstrap CIs.

The paper only shows scatter plots of (retrieval metric at k, localization accuracy at k), one
point per descriptor x k. This module gives the points and the Pearson, Spearman and Kendall
(tau-b) coefficients over them, with percentile bootstrap confidence intervals over *queries*:
the query set is resampled with replacement, every descriptor's P@k / R@k and accuracy are
recomputed on the resample (the same resample for every point, since they share the queries),
and the coefficient is recomputed.

Input: an iterable of point records (dicts), one per (group, descriptor, k)::

    {"task": "task1", "method": "csi", "threshold": "5m,10deg", "relevance": "covisibility",
     "metric": "R@k",                       # any keys besides the reserved ones form the group
     "descriptor": "netvlad", "k": 10,
     "retrieval": float (Q,),               # per-query contribution: P@k -> hits / k,
                                            # R@k -> 1.0 / 0.0; NaN = query without relevant image
     "localized": bool or float (Q,),       # localized within the threshold (NaN = no ground truth)
     "queries": [names] (optional)}         # checked equal across a group's points

(``retrieval_metrics.per_query_retrieval`` and the ``within_<threshold>`` columns of
``evaluation.evaluate_queries`` give these vectors.) The point value is ``nanmean(retrieval)``
and ``nanmean(localized)``, i.e. exactly the reported P@k / R@k (queries without relevant
images left out) and accuracy (failures included).

Degenerate cases give NaN, silently: fewer than 3 points, or constant x or y (also per
resample; the CI is taken over the resamples where the coefficient is defined, and
``n_boot_valid`` says how many).
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy import stats

from ..infra.aggregate import row_sums

RESERVED = ("descriptor", "k", "retrieval", "localized", "queries")
COEFFICIENTS = ("pearson", "spearman", "kendall")
MIN_POINTS = 3


def _group_key(record: dict) -> tuple:
    return tuple((key, record[key]) for key in record if key not in RESERVED)


def _groups(records) -> dict[tuple, list[dict]]:
    groups: dict[tuple, list[dict]] = {}
    for record in records:
        for key in ("descriptor", "k", "retrieval", "localized"):
            if key not in record:
                raise ValueError(f"correlation point {_group_key(record)} lacks {key!r}")
        groups.setdefault(_group_key(record), []).append(record)
    for key, points in groups.items():
        seen = set()
        sizes = set()
        for p in points:
            ident = (p["descriptor"], p["k"])
            if ident in seen:
                raise ValueError(f"correlation group {dict(key)}: point {ident} appears twice")
            seen.add(ident)
            r, loc = np.asarray(p["retrieval"]), np.asarray(p["localized"])
            if r.ndim != 1 or r.shape != loc.shape:
                raise ValueError(f"correlation group {dict(key)}, point {ident}: retrieval "
                                 f"{r.shape} and localized {loc.shape} must be the same (Q,)")
            sizes.add(len(r))
        if len(sizes) > 1:
            raise ValueError(f"correlation group {dict(key)}: points have different query counts "
                             f"{sorted(sizes)}; the bootstrap needs the same queries everywhere")
        names = [tuple(p["queries"]) for p in points if p.get("queries") is not None]
        if names and any(n != names[0] for n in names):
            raise ValueError(f"correlation group {dict(key)}: points are over different query lists")
    return groups


def _nanmean_rows(values: np.ndarray) -> np.ndarray:
    finite = np.isfinite(values)
    count = finite.sum(axis=-1)
    total = row_sums(np.where(finite, values, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


# -- coefficients, vectorised over rows (bootstrap resamples) -------------------------------

def _pearson_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    xc = x - x.mean(axis=1, keepdims=True)
    yc = y - y.mean(axis=1, keepdims=True)
    den = np.sqrt((xc * xc).sum(axis=1) * (yc * yc).sum(axis=1))
    constant = (np.ptp(x, axis=1) == 0) | (np.ptp(y, axis=1) == 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.clip((xc * yc).sum(axis=1) / den, -1.0, 1.0)
    return np.where(constant, np.nan, r)


def _spearman_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    constant = (np.ptp(x, axis=1) == 0) | (np.ptp(y, axis=1) == 0)
    r = _pearson_rows(stats.rankdata(x, axis=1), stats.rankdata(y, axis=1))
    return np.where(constant, np.nan, r)


def _kendall_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Kendall's tau-b (scipy's default variant): sum sx sy / sqrt(sum sx^2 sum sy^2) over pairs."""
    i, j = np.triu_indices(x.shape[1], 1)
    sx = np.sign(x[:, j] - x[:, i])
    sy = np.sign(y[:, j] - y[:, i])
    den = np.sqrt((sx * sx).sum(axis=1) * (sy * sy).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(den > 0, (sx * sy).sum(axis=1) / den, np.nan)
    return np.clip(tau, -1.0, 1.0)


_ROWS = {"pearson": _pearson_rows, "spearman": _spearman_rows, "kendall": _kendall_rows}


def _coefficients_rows(x: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
    """Each coefficient per row; points with NaN x or y are dropped row by row."""
    out = {name: np.full(len(x), np.nan) for name in COEFFICIENTS}
    finite = np.isfinite(x) & np.isfinite(y)
    full = finite.all(axis=1)
    if x.shape[1] >= MIN_POINTS and full.any():
        for name, fn in _ROWS.items():
            out[name][full] = fn(x[full], y[full])
    for row in np.nonzero(~full)[0]:
        keep = finite[row]
        if keep.sum() >= MIN_POINTS:
            for name, fn in _ROWS.items():
                out[name][row] = fn(x[row:row + 1, keep], y[row:row + 1, keep])[0]
    return out


def coefficient(x, y, kind: str) -> tuple[float, float]:
    """(coefficient, p-value) by scipy.stats; NaN for < 3 finite points or constant input."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if len(x) < MIN_POINTS or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan"), float("nan")
    fn = {"pearson": stats.pearsonr, "spearman": stats.spearmanr, "kendall": stats.kendalltau}[kind]
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        result = fn(x, y)
    return float(np.clip(result[0], -1, 1)), float(result[1])


# -- tables ---------------------------------------------------------------------------------

def _point_values(points: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    x = np.array([_nanmean_rows(np.asarray(p["retrieval"], np.float64)) for p in points])
    y = np.array([_nanmean_rows(np.asarray(p["localized"], np.float64)) for p in points])
    return x, y


def correlation_points(pairs_by_query) -> list[dict]:
    """Scatter-plot rows: {group keys..., descriptor, k, retrieval, accuracy,
    n_queries_retrieval (queries with a relevant image), n_queries}."""
    rows = []
    for key, points in _groups(pairs_by_query).items():
        for p in points:
            r = np.asarray(p["retrieval"], np.float64)
            loc = np.asarray(p["localized"], np.float64)
            rows.append({**dict(key), "descriptor": p["descriptor"], "k": int(p["k"]),
                         "retrieval": float(_nanmean_rows(r)), "accuracy": float(_nanmean_rows(loc)),
                         "n_queries_retrieval": int(np.isfinite(r).sum()),
                         "n_queries": int(np.isfinite(loc).sum())})
    return rows


def correlation_table(pairs_by_query, n_boot: int = 1000, seed: int = 0,
                      confidence: float = 0.95) -> list[dict]:
    """One row per group and coefficient: {group keys..., coefficient, value, p_value, ci_low,
    ci_high, confidence, n_points, n_queries, n_boot, n_boot_valid}.

    Resamples come from ``np.random.default_rng(seed)`` afresh for every group, so a group's
    result does not depend on which other groups are in the table.
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if int(n_boot) < 0:
        raise ValueError(f"n_boot must be >= 0, got {n_boot}")
    low_q, high_q = 50 * (1 - confidence), 50 * (1 + confidence)
    rows = []
    for key, points in _groups(pairs_by_query).items():
        x, y = _point_values(points)
        n_q = len(np.asarray(points[0]["retrieval"]))
        boot = {name: np.empty(0) for name in COEFFICIENTS}
        if int(n_boot) > 0 and n_q > 0 and len(points) >= MIN_POINTS:
            sample = np.random.default_rng(seed).integers(0, n_q, size=(int(n_boot), n_q))
            bx = np.empty((int(n_boot), len(points)))
            by = np.empty((int(n_boot), len(points)))
            for j, p in enumerate(points):
                bx[:, j] = _nanmean_rows(np.asarray(p["retrieval"], np.float64)[sample])
                by[:, j] = _nanmean_rows(np.asarray(p["localized"], np.float64)[sample])
            boot = _coefficients_rows(bx, by)
        for name in COEFFICIENTS:
            value, p_value = coefficient(x, y, name)
            valid = boot[name][np.isfinite(boot[name])]
            lo, hi = (np.percentile(valid, [low_q, high_q]) if len(valid) else (np.nan, np.nan))
            rows.append({**dict(key), "coefficient": name, "value": value, "p_value": p_value,
                         "ci_low": float(lo), "ci_high": float(hi), "confidence": float(confidence),
                         "n_points": int((np.isfinite(x) & np.isfinite(y)).sum()),
                         "n_queries": int(n_q), "n_boot": int(n_boot),
                         "n_boot_valid": int(len(valid))})
    return rows
