"""Pose errors, threshold accuracy (strict edges), failures in the denominator, medians."""
import math

import numpy as np
import pytest

from locbench.localization.evaluation import (evaluate_queries, format_threshold, parse_threshold,
                                              pose_errors, within)
from locbench.geometry.rigid import look_at, quaternion_to_rotation, rotation_to_quaternion

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def pose_at(center, q=IDENTITY):
    """World-to-camera (q, t) of a camera with rotation q at centre c."""
    return np.asarray(q, float), -quaternion_to_rotation(q) @ np.asarray(center, float)


def z_rotation(deg):
    a = np.radians(deg) / 2
    return np.array([np.cos(a), 0.0, 0.0, np.sin(a)])


def test_pose_errors_by_hand():
    # Translation only: centres 3-4-5 apart, same rotation.
    assert pose_errors(*pose_at([3, 4, 0]), *pose_at([0, 0, 0])) == pytest.approx((5.0, 0.0))
    # 90 deg rotation about x, same centre: t differs but the centre does not.
    qx90 = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0])
    position, rotation = pose_errors(*pose_at([1, 2, 3], qx90), *pose_at([1, 2, 3]))
    assert position == pytest.approx(0.0, abs=1e-12) and rotation == pytest.approx(90.0)
    # Both, and the sign of a quaternion does not matter; 180 deg is the maximum.
    q = rotation_to_quaternion(look_at([0, 0, 0], [1, 1, 0]))
    assert pose_errors(*pose_at([0, 1, 0], -q), *pose_at([0, 0, 0], q)) == pytest.approx((1.0, 0.0),
                                                                                         abs=1e-6)
    assert pose_errors(*pose_at([0, 0, 0], z_rotation(180)), *pose_at([0, 0, 0]))[1] == \
        pytest.approx(180.0)


def test_thresholds_format_and_parse():
    assert format_threshold(0.25, 2) == "0.25m,2deg"
    assert format_threshold(5, 10.0) == "5m,10deg"
    assert [parse_threshold(t) for t in ("0.25m,2deg", "0.5m,5deg", " 5 m , 10 deg")] == \
        [(0.25, 2.0), (0.5, 5.0), (5.0, 10.0)]
    assert parse_threshold(format_threshold(0.1, 1.5)) == (0.1, 1.5)
    with pytest.raises(ValueError, match="'5m'"):
        parse_threshold("5m")


def test_within_is_strict():
    assert within(0.25, 1.0, 0.25, 2.0) == False  # noqa: E712  position exactly at threshold
    assert within(0.1, 2.0, 0.25, 2.0) == False  # noqa: E712  rotation exactly at threshold
    assert within(np.nextafter(0.25, 0), np.nextafter(2.0, 0), 0.25, 2.0) == True  # noqa: E712
    assert within(math.inf, math.inf, 5, 10) == False  # noqa: E712
    assert within(math.nan, 0.0, 5, 10) == False  # noqa: E712


def test_evaluate_queries_edges_failures_and_medians():
    gt = {f"q{i}": pose_at([0, 0, 0]) for i in range(6)}
    del gt["q5"]  # no ground truth: reported, never counted
    estimated = {
        "q0": pose_at([0.25, 0, 0]),  # exactly 0.25 m: not within (0.25 m, 2 deg)
        "q1": pose_at([0.1, 0, 0], z_rotation(1.0)),  # within all
        "q2": pose_at([0, 0, 0], z_rotation(5.0)),  # 5 deg exactly: not within (0.5, 5)
        "q3": None,  # not localized
        # q4 missing from the estimates: not localized either
        "q5": pose_at([0, 0, 0]),
    }
    subsets = {"q0": ["day"], "q1": ["day"], "q2": ["night"], "q3": ["night"], "q4": ["night"],
               "q5": ["night"]}
    names = [f"q{i}" for i in range(6)]
    # A 5 deg rotation is not exactly 5.0 after rounding; the medium threshold is set to the
    # computed error itself so that the edge is exact.
    q2_rotation = pose_errors(*estimated["q2"], *gt["q2"])[1]
    assert q2_rotation == pytest.approx(5.0, abs=1e-9)
    per_query, summary = evaluate_queries(names, subsets, estimated, gt,
                                          [(0.25, 2), (0.5, q2_rotation), (5, 10)])
    by_name = {r["query"]: r for r in per_query}
    assert by_name["q0"]["position_error_m"] == pytest.approx(0.25, abs=1e-15)
    assert by_name["q2"]["rotation_error_deg"] == q2_rotation
    assert by_name["q3"]["localized"] is False and by_name["q3"]["position_error_m"] == math.inf
    assert by_name["q4"]["rotation_error_deg"] == math.inf
    assert by_name["q5"]["has_ground_truth"] is False and math.isnan(by_name["q5"]["position_error_m"])
    assert by_name["q1"]["within_0.25m,2deg"] and not by_name["q0"]["within_0.25m,2deg"]
    assert by_name["q0"]["within_0.5m,5deg"]

    rows = {(r["subset"], r["threshold"]): r for r in summary}
    assert [r["subset"] for r in summary[::3]] == ["day", "night", "all"]
    # all: 5 queries with ground truth; 0.25m,2deg -> q1 only.
    assert rows["all", "0.25m,2deg"]["accuracy"] == pytest.approx(1 / 5)
    assert rows["all", "0.5m,5deg"]["accuracy"] == pytest.approx(2 / 5)  # q0, q1 (q2 is 5 deg)
    assert rows["all", "5m,10deg"]["accuracy"] == pytest.approx(3 / 5)  # q0, q1, q2
    assert rows["all", "5m,10deg"]["n_queries"] == 5
    assert rows["all", "5m,10deg"]["n_localized"] == 3
    assert rows["all", "5m,10deg"]["n_without_ground_truth"] == 1
    # Median position over [0.25, 0.1, 0, inf, inf] = 0.25; rotation [0, 1, 5, inf, inf] = 5.
    assert rows["all", "5m,10deg"]["median_position_error_m"] == pytest.approx(0.25)
    assert rows["all", "5m,10deg"]["median_rotation_error_deg"] == pytest.approx(5.0)
    # night: q2, q3, q4 (q5 lacks ground truth); two failures -> medians are inf.
    night = rows["night", "5m,10deg"]
    assert night["accuracy"] == pytest.approx(1 / 3) and night["n_queries"] == 3
    assert night["median_position_error_m"] == math.inf
    assert rows["day", "0.25m,2deg"]["accuracy"] == pytest.approx(0.5)


def test_evaluate_queries_no_ground_truth_and_bad_pose():
    per_query, summary = evaluate_queries(["a"], {"a": ["all"]}, {"a": pose_at([0, 0, 0])}, {},
                                          [(5, 10)])
    assert len(summary) == 1 and summary[0]["subset"] == "all"
    assert math.isnan(summary[0]["accuracy"]) and summary[0]["n_queries"] == 0
    with pytest.raises(ValueError, match="query 'a'"):
        evaluate_queries(["a"], {}, {"a": (np.zeros(4), np.zeros(3))}, {"a": pose_at([0, 0, 0])},
                         [(5, 10)])
