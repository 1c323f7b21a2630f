"""Two runs side by side: the rows their tables share, each run's value and the difference.

Runs keep their tables in ``results/runs/<run>/tables/`` (config key ``run``). Two runs with
other protocol parameters, features or matchers on the same datasets share the rows whose key
(dataset, subset, descriptor, ...) both have; the rows only one run has are counted apart, so
that a comparison never silently drops half of a table.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

# Per table: the columns that identify a row, and the value compared.
TABLES = {
    "localization": (("dataset", "subset", "descriptor", "feature", "task", "method", "k",
                      "threshold"), "accuracy"),
    "retrieval_metrics": (("dataset", "subset", "descriptor", "relevance", "k", "metric"),
                          "value"),
    "maps": (("dataset", "feature"), "num_points"),
}


class RunComparisonError(ValueError):
    """A run's table is missing or not the table asked for; the message names the file."""


@dataclass
class RunComparison:
    first: str
    second: str
    table: str
    shared: pd.DataFrame  # key columns, <value>_<first>, <value>_<second>, difference, differs
    only_first: int
    only_second: int


def table_path(runs_root: str | os.PathLike, run: str, table: str) -> Path:
    return Path(runs_root) / run / "tables" / f"{table}.csv"


def _read(path: Path, table: str) -> pd.DataFrame:
    if not path.is_file():
        raise RunComparisonError(f"{path}: no such table (has that run been built? "
                                 f"snakemake all --configfile ... with its run name)")
    keys, value = TABLES[table]
    frame = pd.read_csv(path, keep_default_na=False, na_values=[""])
    missing = [c for c in (*keys, value) if c not in frame.columns]
    if missing:
        raise RunComparisonError(f"{path}: not a {table} table, columns {missing} are missing")
    frame = frame[[*keys, value]]
    duplicated = frame.duplicated(list(keys))
    if duplicated.any():
        row = frame[duplicated].iloc[0].to_dict()
        raise RunComparisonError(f"{path}: the key {row} appears twice")
    return frame


def compare_runs(runs_root: str | os.PathLike, first: str, second: str,
                 table: str = "localization") -> RunComparison:
    """The rows of ``table`` that both runs have, with both values and second - first."""
    if table not in TABLES:
        raise RunComparisonError(f"table {table!r}: expected one of {sorted(TABLES)}")
    if first == second:
        raise RunComparisonError(f"run {first!r} compared with itself")
    keys, value = TABLES[table]
    a = _read(table_path(runs_root, first, table), table)
    b = _read(table_path(runs_root, second, table), table)
    merged = a.merge(b, on=list(keys), how="outer", suffixes=(f"_{first}", f"_{second}"),
                     indicator=True)
    shared = merged[merged["_merge"] == "both"].drop(columns="_merge").reset_index(drop=True)
    va, vb = shared[f"{value}_{first}"], shared[f"{value}_{second}"]
    shared["difference"] = vb - va
    # A value against a missing one (NaN) differs; two missing values do not.
    shared["differs"] = ~((va == vb) | (va.isna() & vb.isna()))
    counts = merged["_merge"].value_counts()
    return RunComparison(first, second, table, shared, int(counts.get("left_only", 0)),
                         int(counts.get("right_only", 0)))


def summary(comparison: RunComparison, largest: int = 10) -> str:
    """A few lines for a terminal: the counts and the largest differences."""
    c = comparison
    shared = c.shared
    lines = [(f"{c.table}: {len(shared)} rows in both runs, {c.only_first} only in "
              f"{c.first!r}, {c.only_second} only in {c.second!r}")]
    if len(shared):
        changed = shared[shared["differs"]]
        mean = shared["difference"].mean()
        lines.append(f"{len(changed)} shared rows differ; mean difference "
                     f"({c.second} - {c.first}) {mean:+.4g}")
        if len(changed):
            order = changed["difference"].abs().sort_values(ascending=False, na_position="first")
            lines.append(changed.loc[order.index].head(largest).drop(columns="differs")
                         .to_string(index=False))
    return "\n".join(lines)
