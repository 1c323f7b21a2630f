"""Every cell's per-query outcomes gathered in one table read back exactly as each cell's own
errors.csv (the one input of the per-query analyses)."""
import pandas as pd
import pytest
from helpers.analysis import errors_frame, line_scene

from locbench.analysis.query_outcomes import (OutcomesTable, PredictivenessError, read_cell,
                                              write_outcomes_table)

GOOD, COARSE, FAILED = (0.1, 0.5, ""), (3.0, 5.0, ""), (None, None, "too few inliers")


def test_gathered_table_reads_back_as_each_errors_file(tmp_path):
    scene = line_scene(n_queries=5, n_db=6, subsets=[("day",), ("day",), ("night",),
                                                     ("night",), ("day", "night")])
    outcomes = {("task1", "a", "ewb", 3): [GOOD, COARSE, FAILED, None, GOOD],
                ("task2b", "a", "sift", 5): [FAILED, FAILED, GOOD, COARSE, None],
                ("task2b", "b", "sift", 5): [GOOD] * 5}
    records = []
    for (task, descriptor, variant, k), per_query in outcomes.items():
        path = tmp_path / task / descriptor / variant / f"k{k}" / "errors.csv"
        path.parent.mkdir(parents=True)
        errors_frame(scene["query_names"], scene["query_centers"], per_query,
                     scene["query_subsets"]).to_csv(path, index=False)
        records.append({"dataset": "line", "task": task, "descriptor": descriptor,
                        "variant": variant, "k": k, "errors": str(path)})
    table_path = tmp_path / "query_outcomes.csv"
    assert write_outcomes_table(records, table_path) == 15
    table = OutcomesTable(table_path)
    for record in records:
        gathered = table.cell(record)
        own = read_cell(record["errors"], record["dataset"], record["task"],
                        record["descriptor"], record["variant"], record["k"])
        pd.testing.assert_frame_equal(gathered.errors, own.errors)
        assert (gathered.method, gathered.feature, gathered.k) == (own.method, own.feature,
                                                                   own.k)
    with pytest.raises(PredictivenessError, match=r"query_outcomes\.csv: no rows of cell .*'c'"):
        table.cell(dict(records[0], descriptor="c"))
    with pytest.raises(FileNotFoundError, match="absent.csv"):
        OutcomesTable(tmp_path / "absent.csv")
