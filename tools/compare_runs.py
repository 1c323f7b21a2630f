"""Compare two runs' tables: python -m tools.compare_runs FIRST SECOND [--table T] [--out CSV]

Reads results/runs/<run>/tables/<table>.csv of both runs, prints how many rows both have and
the largest differences (second - first), and writes the shared rows with both values to
--out (default results/runs/compare/<first>-vs-<second>/<table>.csv). With --dry-run it only
says what it would read and write.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "workflow" / "scripts"))

from locbench.infra.io_utils import atomic_path  # noqa: E402
from locbench.analysis.run_comparison import (  # noqa: E402
    TABLES,
    RunComparisonError,
    compare_runs,
    summary,
    table_path,
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.compare_runs",
                                     description="Two runs' tables side by side.")
    parser.add_argument("first", help="run name (config key `run`), e.g. strecha")
    parser.add_argument("second", help="the other run's name, e.g. lightglue")
    parser.add_argument("--table", default="localization", choices=sorted(TABLES))
    parser.add_argument("--runs", default="results/runs", help="folder of the runs")
    parser.add_argument("--out", help="CSV of the shared rows (default under "
                                      "results/runs/compare/)")
    parser.add_argument("--dry-run", action="store_true",
                        help="say what would be read and written, read nothing")
    args = parser.parse_args(argv)
    out = Path(args.out) if args.out else (
        Path(args.runs) / "compare" / f"{args.first}-vs-{args.second}" / f"{args.table}.csv")
    if args.dry_run:
        for run in (args.first, args.second):
            path = table_path(args.runs, run, args.table)
            print(f"would read {path}{'' if path.is_file() else ' (not built yet)'}")
        print(f"would write {out}")
        return 0
    try:
        comparison = compare_runs(args.runs, args.first, args.second, args.table)
    except RunComparisonError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(summary(comparison))
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        comparison.shared.to_csv(tmp, index=False)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
