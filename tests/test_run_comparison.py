"""Two runs' tables side by side (locbench.analysis.run_comparison,
python -m tools.compare_runs)."""
import subprocess
import sys

import pandas as pd
import pytest
from conftest import REPO
from locbench.analysis.run_comparison import RunComparisonError, compare_runs, summary

KEYS = {"dataset": "d", "subset": "all", "descriptor": "gem", "feature": "none", "task": "task1",
        "method": "ewb", "threshold": "5m,10deg"}


def write_table(root, run, rows):
    path = root / run / "tables" / "localization.csv"
    path.parent.mkdir(parents=True)
    pd.DataFrame([{**KEYS, **row, "n_queries": 10} for row in rows]).to_csv(path, index=False)
    return path


def test_shared_rows_values_differences_and_rows_of_one_run(tmp_path):
    write_table(tmp_path, "a", [{"k": 1, "accuracy": 0.5}, {"k": 3, "accuracy": 0.7},
                                {"k": 5, "accuracy": None}, {"k": 10, "accuracy": 0.9}])
    write_table(tmp_path, "b", [{"k": 1, "accuracy": 0.5}, {"k": 3, "accuracy": 0.4},
                                {"k": 5, "accuracy": 0.2}, {"k": 20, "accuracy": 1.0}])
    c = compare_runs(tmp_path, "a", "b")
    assert (c.only_first, c.only_second) == (1, 1)
    shared = c.shared.set_index("k")
    assert list(shared.index) == [1, 3, 5]
    assert shared.loc[3, "accuracy_a"] == 0.7 and shared.loc[3, "accuracy_b"] == 0.4
    assert shared.loc[3, "difference"] == pytest.approx(-0.3)
    # A missing value against a number differs; equal values do not.
    assert list(shared["differs"]) == [False, True, True]
    text = summary(c)
    assert text.startswith("localization: 3 rows in both runs, 1 only in 'a', 1 only in 'b'")
    assert "2 shared rows differ" in text


def test_errors_name_the_file(tmp_path):
    write_table(tmp_path, "a", [{"k": 1, "accuracy": 0.5}])
    with pytest.raises(RunComparisonError, match=r"b/tables/localization\.csv: no such table"):
        compare_runs(tmp_path, "a", "b")
    write_table(tmp_path, "b", [{"k": 1, "accuracy": 0.5}, {"k": 1, "accuracy": 0.6}])
    with pytest.raises(RunComparisonError, match=r"b/tables/localization\.csv: the key .* twice"):
        compare_runs(tmp_path, "a", "b")
    with pytest.raises(RunComparisonError, match="compared with itself"):
        compare_runs(tmp_path, "a", "a")
    bad = tmp_path / "c" / "tables" / "localization.csv"
    bad.parent.mkdir(parents=True)
    bad.write_text("dataset,k\nd,1\n")
    with pytest.raises(RunComparisonError, match=r"c/tables/localization\.csv: not a "
                                                 r"localization table"):
        compare_runs(tmp_path, "a", "c")


def test_command_writes_the_shared_rows_and_dry_run_writes_nothing(tmp_path):
    write_table(tmp_path, "a", [{"k": 1, "accuracy": 0.5}])
    write_table(tmp_path, "b", [{"k": 1, "accuracy": 0.25}])
    command = [sys.executable, "-m", "tools.compare_runs", "a", "b", "--runs", str(tmp_path)]
    dry = subprocess.run([*command, "--dry-run"], cwd=REPO, capture_output=True, text=True)
    assert dry.returncode == 0 and "would write" in dry.stdout
    assert not (tmp_path / "compare").exists()
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    out = pd.read_csv(tmp_path / "compare" / "a-vs-b" / "localization.csv")
    assert out["difference"].tolist() == [-0.25]
    missing = subprocess.run([*command[:3], "a", "zz", "--runs", str(tmp_path)], cwd=REPO,
                             capture_output=True, text=True)
    assert missing.returncode == 1 and "zz/tables/localization.csv: no such table" in missing.stderr
