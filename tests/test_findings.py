"""tools/findings.py's post-processing section: each post-processed ranking minus its base,
read from a hand-made comparisons table (the workflow's own tables are checked by
tests/test_workflow.py::test_findings_are_written_from_the_run_tables)."""
import pandas as pd

from tools.findings import postprocessing_section


def comparison(dataset, subset, task, method, feature, first, second, difference, low, high,
               k=5, threshold="5m,10deg"):
    return dict(dataset=dataset, subset=subset, task=task, method=method, feature=feature, k=k,
                threshold=threshold, first=first, second=second, difference=difference,
                ci_low=low, ci_high=high, decided=low > 0 or high < 0)


def test_each_post_processed_ranking_is_shown_minus_its_base_per_subset():
    pairs = pd.DataFrame([
        # The table holds base - post here: the section flips it, interval too.
        comparison("synthetic-driving", "day", "task1", "ewb", "none", "netvlad", "rr",
                   0.10, 0.0, 0.25),
        comparison("synthetic-driving", "night", "task1", "ewb", "none", "rr", "netvlad",
                   0.30, 0.10, 0.45),
        comparison("synthetic-driving", "night", "task2a", "local-sfm", "sift", "rr", "netvlad",
                   0.0, 0.0, 0.0),
        # Another k, another threshold and Task 1 with CSI are not the section's.
        comparison("synthetic-driving", "day", "task1", "ewb", "none", "rr", "netvlad",
                   0.9, 0.8, 1.0, k=10),
        comparison("synthetic-driving", "day", "task1", "ewb", "none", "rr", "netvlad",
                   0.9, 0.8, 1.0, threshold="0.5m,5deg"),
        comparison("synthetic-driving", "day", "task1", "csi", "none", "rr", "netvlad",
                   0.9, 0.8, 1.0),
    ])
    lines = postprocessing_section(pairs, [("rr", "netvlad")], "5m,10deg", 5)
    assert lines[0] == "| post-processed − base | task | driving day | driving night |"
    rows = [line for line in lines if line.startswith("| rr")]
    assert rows == [
        "| rr − netvlad | task1 | -0.10 [-0.25, +0.00] | +0.30 [+0.10, +0.45] * |",
        "| rr − netvlad | task2a sift |  | +0.00 [+0.00, +0.00] |",
    ]
