"""Degenerate data is counted, not crashed on: an image without keypoints, a query with no
match, a query that fails every way, all written as one row per query with its reason."""
import cv2
import numpy as np
import pytest

from tools.harness import defaults
from helpers import strecha_sfm as data
from locbench.formats.features_io import LocalFeatureReader, LocalFeatures, write_local_features
from locbench.local_features import extract_features
from locbench.localization.pose_estimation import FEW_CORRESPONDENCES, localize_with_global_map
from locbench.matching.mutual_nn import match_descriptors, match_pairs
from locbench.infra.options import SubmissionNaming
from locbench.localization.query_results import (QueryPose, read_query_poses, write_cell_submission,
                                                 write_job)

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow


def test_image_without_keypoints_goes_through_extraction_matching_and_localization(
        strecha_root, tmp_path):
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((512, 768, 3), 128, np.uint8))
    root = data.root_of(strecha_root)
    ds, feats = data.dataset(root), data.features(root)
    real = ds.mapping[0]
    extracted = extract_features("sift", {"max_keypoints": 512}, [str(blank), real.path],
                                 ["blank.png", real.name])
    assert len(extracted["blank.png"]) == 0 and len(extracted[real.name]) > 100
    assert extracted["blank.png"].descriptors.shape == (0, 128)
    path = tmp_path / "features.h5"
    write_local_features(path, extracted)
    with LocalFeatureReader(path) as reader:
        matches = match_pairs(reader, [("blank.png", real.name)], ratio=0.9)
    assert len(matches) == 1 and len(matches.get("blank.png", real.name)) == 0

    query = ds.queries[0]
    empty = LocalFeatures(np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32),
                          np.zeros(0, np.float32))
    result = localize_with_global_map(query.name, empty, ds.camera_of(query),
                                      data.nearest_mapping_images(root, query.name, 3),
                                      data.global_index(root), feats,
                                      lambda f0, f1: match_descriptors(f0.descriptors,
                                                                       f1.descriptors, 0.9)[0],
                                      defaults.pose_estimation())
    assert result.status == "failed" and result.reason == FEW_CORRESPONDENCES


def test_failed_queries_stay_in_every_output(strecha, tmp_path):
    """Half the queries fail: they keep their row, their reason, and count in the accuracy."""
    class Outputs:
        poses = tmp_path / "poses.csv"
        errors = tmp_path / "errors.csv"
        accuracy = tmp_path / "accuracy.csv"

    results = []
    for i, q in enumerate(strecha.queries):
        if i % 2:
            results.append(QueryPose(q.name, q.subsets, reason="too few inliers"))
        else:
            results.append(QueryPose(q.name, q.subsets, tuple(q.qvec), tuple(q.tvec)))
    labels = {"dataset": "strecha", "descriptor": "d", "feature": "f", "task": "task2b",
              "method": "global-sfm", "k": 5}
    write_job(Outputs, strecha, [(labels, results)], [[0.25, 2.0]])
    rows = read_query_poses(Outputs.poses, "global-sfm", 5)
    assert [r.name for r in rows] == [q.name for q in strecha.queries]
    assert [r.reason for r in rows if not r.localized] == ["too few inliers"] * 5
    submission = tmp_path / "submission.txt"
    assert write_cell_submission(Outputs.poses, "global-sfm", 5, SubmissionNaming("", False, None),
                                 submission) == 6
    assert len(submission.read_text().splitlines()) == 6
    import pandas as pd
    accuracy = pd.read_csv(Outputs.accuracy)
    assert accuracy.loc[0, "n_queries"] == 11
    assert abs(accuracy.loc[0, "accuracy"] - 6 / 11) < 1e-12


def test_a_job_writes_every_cell_keyed_by_method_and_k(strecha, tmp_path):
    """One job's files hold all its cells; each cell reads back alone, in dataset order, through
    the poses, the errors and the submission; a cell the job did not make is an error."""
    from locbench.analysis.query_outcomes import PredictivenessError, read_cell

    class Outputs:
        poses = tmp_path / "poses.csv"
        errors = tmp_path / "errors.csv"
        accuracy = tmp_path / "accuracy.csv"

    def cell(k, failed_every):
        results = [QueryPose(q.name, q.subsets, reason="too few inliers") if i % failed_every == 0
                   else QueryPose(q.name, q.subsets, tuple(q.qvec), tuple(q.tvec))
                   for i, q in enumerate(strecha.queries)]
        return ({"dataset": "strecha", "descriptor": "d", "feature": "sift", "task": "task2b",
                 "method": "global-sfm", "k": k}, results)

    write_job(Outputs, strecha, [cell(3, 2), cell(10, 3)], [[0.25, 2.0]])
    names = [q.name for q in strecha.queries]
    import pandas as pd
    accuracy = pd.read_csv(Outputs.accuracy)
    assert list(accuracy["k"].unique()) == [3, 10]
    for k, n_failed in ((3, 6), (10, 4)):
        rows = read_query_poses(Outputs.poses, "global-sfm", k)
        assert [r.name for r in rows] == names
        assert sum(not r.localized for r in rows) == n_failed
        errors = read_cell(Outputs.errors, "strecha", "task2b", "d", "sift", k).errors
        assert list(errors["query"]) == names and "k" not in errors.columns
        assert int((~errors["localized"]).sum()) == n_failed
        all_rows = accuracy[(accuracy.k == k) & (accuracy.subset == "all")]
        assert all_rows["n_localized"].item() == 11 - n_failed
        assert write_cell_submission(Outputs.poses, "global-sfm", k,
                                     SubmissionNaming("", False, None),
                                     tmp_path / f"k{k}.txt") == 11 - n_failed
    with pytest.raises(ValueError, match=r"poses\.csv: no rows of cell method='global-sfm', k=5"):
        read_query_poses(Outputs.poses, "global-sfm", 5)
    with pytest.raises(PredictivenessError, match=r"errors\.csv: no rows of cell .*k=5"):
        read_cell(Outputs.errors, "strecha", "task2b", "d", "sift", 5)
    with pytest.raises(ValueError, match=r"\(global-sfm, k=3\): query results do not cover"):
        write_job(Outputs, strecha, [(cell(3, 2)[0], cell(3, 2)[1][1:])], [[0.25, 2.0]])
