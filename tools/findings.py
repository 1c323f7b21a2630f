"""A run's findings as Markdown: python -m tools.findings RUN [--out FILE] [--dry-run]

From results/runs/<RUN>/tables/{accuracy_ci,comparisons,retrieval_comparisons}.csv (rule
descriptor_comparison_table): for each task, dataset and k, every descriptor's accuracy with
its bootstrap interval, the winner among the descriptors under test and whether its lead over
the runner-up is decided (the paired interval excludes 0); the trained localization
descriptor against each other descriptor; R@k of the place-recognition descriptor against
the untrained heads; and each post-processed ranking minus its base, per task, feature, scene
and query subset (day and night apart: re-ranking is reported to help at night and to hurt on
easy day queries). The numbers are the tables'; this only selects and formats them.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

TABLES = ("accuracy_ci", "comparisons", "retrieval_comparisons")


def _ci(value, low, high) -> str:
    if pd.isna(value):
        return "n/a"
    return f"{value:.2f} [{low:.2f}, {high:.2f}]"


def _diff(row) -> str:
    mark = "" if row["decided"] else " (undecided)"
    return (f"{row['difference']:+.2f} [{row['ci_low']:+.2f}, {row['ci_high']:+.2f}]{mark}")


def _pair(pairs: pd.DataFrame, a: str, b: str) -> pd.Series | None:
    """The comparison of a against b (sign flipped if the table holds b - a)."""
    direct = pairs[(pairs["first"] == a) & (pairs["second"] == b)]
    if len(direct):
        return direct.iloc[0]
    flipped = pairs[(pairs["first"] == b) & (pairs["second"] == a)]
    if not len(flipped):
        return None
    row = flipped.iloc[0].copy()
    # + 0.0: a flipped 0 prints as 0.00, not -0.00.
    row["difference"], row["ci_low"], row["ci_high"] = (-row["difference"] + 0.0,
                                                        -row["ci_high"] + 0.0,
                                                        -row["ci_low"] + 0.0)
    return row


def accuracy_section(accuracy, pairs, task, threshold, ks, methods, subset="all") -> list[str]:
    lines = []
    for dataset in sorted(accuracy["dataset"].unique()):
        for k in ks:
            sel = accuracy[(accuracy.dataset == dataset) & (accuracy.task == task)
                           & (accuracy.threshold == threshold) & (accuracy.k == k)
                           & (accuracy.subset == subset)]
            if sel.empty:
                continue
            variants = [m for m in methods if m in set(sel["method"])] if task == "task1" \
                else sorted(set(sel["feature"]))
            column = "method" if task == "task1" else "feature"
            lines += [f"**{dataset}**, k = {k} (n = {int(sel['n_queries'].max())} queries)", "",
                      "| descriptor | " + " | ".join(variants) + " |",
                      "| --- | " + " | ".join("---" for _ in variants) + " |"]
            order = list(dict.fromkeys(sel["descriptor"]))
            for d in order:
                cells = []
                for v in variants:
                    r = sel[(sel.descriptor == d) & (sel[column] == v)]
                    cells.append(_ci(*r.iloc[0][["accuracy", "ci_low", "ci_high"]])
                                 if len(r) else "")
                bound = bool(sel[sel.descriptor == d]["is_bound"].iloc[0])
                lines.append(f"| {d}{' (bound)' if bound else ''} | " + " | ".join(cells) + " |")
            lines.append("")
            for v in variants:
                tested = sel[(sel[column] == v) & ~sel["is_bound"].astype(bool)]
                if len(tested) < 2:
                    continue
                ranked = tested.sort_values("accuracy", ascending=False, kind="stable")
                best, second = ranked.iloc[0]["descriptor"], ranked.iloc[1]["descriptor"]
                group = pairs[(pairs.dataset == dataset) & (pairs.task == task)
                              & (pairs.threshold == threshold) & (pairs.k == k)
                              & (pairs.subset == subset) & (pairs[column] == v)]
                row = _pair(group, best, second)
                if row is not None:
                    lines.append(f"- {v}: best {best}, ahead of {second} by {_diff(row)}")
            lines.append("")
    return lines


def focus_section(pairs, focus, task, threshold, ks, variant_column, variant, datasets,
                  subset="all") -> list[str]:
    lines = []
    for dataset in datasets:
        for k in ks:
            group = pairs[(pairs.dataset == dataset) & (pairs.task == task)
                          & (pairs.threshold == threshold) & (pairs.k == k)
                          & (pairs.subset == subset) & (pairs[variant_column] == variant)]
            others = sorted((set(group["first"]) | set(group["second"])) - {focus})
            cells = []
            for other in others:
                row = _pair(group, focus, other)
                if row is not None:
                    cells.append(f"{other} {_diff(row)}")
            if cells:
                lines.append(f"- {dataset}, k = {k}: {focus} minus " + "; ".join(cells))
    return lines + [""]


def retrieval_section(retrieval, focus, others, k, relevance) -> list[str]:
    lines = []
    for dataset in sorted(retrieval["dataset"].unique()):
        group = retrieval[(retrieval.dataset == dataset) & (retrieval.subset == "all")
                          & (retrieval.metric == "R@k") & (retrieval.k == k)
                          & (retrieval.relevance == relevance)]
        cells = []
        for other in others:
            row = _pair(group, focus, other)
            if row is not None:
                value = row["value_first"] if row["first"] == focus else row["value_second"]
                cells.append(f"{other} {_diff(row)}")
        if cells:
            lines.append(f"- {dataset}: R@{k} ({relevance}) of {focus} {value:.2f}; minus "
                         + "; ".join(cells))
    return lines + [""]


def postprocessing_section(pairs, versus, threshold, k) -> list[str]:
    """One row per (post-processed, base) pair and task (Task 1: EWB, the method they run;
    Tasks 2: per feature), one column per scene and subset: the paired difference at k."""
    pairs = pairs[(pairs.threshold == threshold) & (pairs.k == k)]
    columns = list(dict.fromkeys(zip(pairs["dataset"], pairs["subset"])))
    lines = ["| post-processed − base | task | " + " | ".join(
                 f"{d.replace('synthetic-', '')} {s}" for d, s in columns) + " |",
             "| --- | --- | " + " | ".join("---" for _ in columns) + " |"]
    for post, base in versus:
        for task, method in (("task1", "ewb"), ("task2a", "local-sfm"), ("task2b", "global-sfm")):
            group = pairs[(pairs.task == task) & (pairs.method == method)]
            for feature in sorted(set(group["feature"])):
                cells = []
                for dataset, subset in columns:
                    row = _pair(group[(group.feature == feature) & (group.dataset == dataset)
                                      & (group.subset == subset)], post, base)
                    cells.append("" if row is None else
                                 f"{_diff(row).replace(' (undecided)', '')}"
                                 f"{' *' if row['decided'] else ''}")
                if any(cells):
                    label = task if task == "task1" else f"{task} {feature}"
                    lines.append(f"| {post} − {base} | {label} | " + " | ".join(cells) + " |")
    return lines + ["", "`*`: the paired interval excludes 0.", ""]


def findings(tables: Path, task1_threshold: str, task2_threshold: str, task1_ks, task2_ks,
             focus: str, place_recognition: str, untrained, versus=(),
             postprocessing_threshold: str = "5m,10deg", postprocessing_k: int = 5) -> str:
    accuracy = pd.read_csv(tables / "accuracy_ci.csv")
    pairs = pd.read_csv(tables / "comparisons.csv")
    retrieval = pd.read_csv(tables / "retrieval_comparisons.csv")
    lines = ["# Findings", "",
             f"Accuracy [95% bootstrap interval over queries]; differences are paired "
             f"(first minus second). Tables: {tables}.", "",
             f"## Task 1, pose approximation, within {task1_threshold}", ""]
    lines += accuracy_section(accuracy, pairs, "task1", task1_threshold, task1_ks,
                              ["ewb", "bdi", "csi"])
    datasets = sorted(accuracy["dataset"].unique())
    for method in ("ewb", "bdi", "csi"):
        lines += [f"### {focus} against the others, Task 1 {method.upper()}", ""]
        lines += focus_section(pairs, focus, "task1", task1_threshold, task1_ks, "method",
                               method, datasets)
    for task, title in (("task2a", "Task 2a, local SfM"), ("task2b", "Task 2b, global map")):
        lines += [f"## {title}, within {task2_threshold}", ""]
        lines += accuracy_section(accuracy, pairs, task, task2_threshold, task2_ks, [])
    lines += [f"## Retrieval: {place_recognition} against the untrained heads", ""]
    for relevance in ("covisibility", "pose"):
        lines += retrieval_section(retrieval, place_recognition, list(untrained), 5, relevance)
    present = set(pairs["first"]) | set(pairs["second"])
    versus = [(post, base) for post, base in versus if {post, base} <= present]
    if versus:
        lines += [f"## Post-processed rankings minus their bases, within "
                  f"{postprocessing_threshold}, k = {postprocessing_k}", ""]
        lines += postprocessing_section(pairs, versus, postprocessing_threshold,
                                        postprocessing_k)
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.findings",
                                     description="A run's findings as Markdown.")
    parser.add_argument("run", help="run name (config key `run`), e.g. default")
    parser.add_argument("--runs", default="results/runs", help="folder of the runs")
    parser.add_argument("--out", help="Markdown file (default results/runs/<run>/findings.md)")
    parser.add_argument("--focus", default="netvlad-loc",
                        help="the descriptor compared with every other one on Task 1")
    parser.add_argument("--place-recognition", default="netvlad-pr",
                        help="the descriptor whose R@5 is compared with the untrained heads")
    parser.add_argument("--untrained", nargs="+", default=["gem", "netvlad"],
                        help="the untrained heads")
    # The thresholds of the README's Findings: Task 1 at the figures' default one, Tasks 2a and
    # 2b at the medium one.
    parser.add_argument("--task1-threshold", default="5m,10deg",
                        help="threshold of the Task 1 section, as the tables spell it")
    parser.add_argument("--task2-threshold", default="0.5m,5deg",
                        help="threshold of the Task 2a and 2b sections, as the tables spell it")
    parser.add_argument("--task1-k", nargs="+", type=int, default=[3, 5])
    parser.add_argument("--task2-k", nargs="+", type=int, default=[5, 10])
    parser.add_argument("--versus", nargs="*", metavar="POST:BASE",
                        default=["netvlad-densevlad-rrf:netvlad", "netvlad-densevlad-rrf:densevlad",
                                 "netvlad-diverse:netvlad", "netvlad-rerank:netvlad"],
                        help="post-processed rankings against their bases (pairs the tables "
                             "lack are left out; default: the default grid's three)")
    parser.add_argument("--postprocessing-k", type=int, default=5)
    parser.add_argument("--postprocessing-threshold", default="5m,10deg")
    parser.add_argument("--dry-run", action="store_true",
                        help="say what would be read and written, read nothing")
    args = parser.parse_args(argv)
    tables = Path(args.runs) / args.run / "tables"
    out = Path(args.out) if args.out else Path(args.runs) / args.run / "findings.md"
    if args.dry_run:
        for name in TABLES:
            path = tables / f"{name}.csv"
            print(f"would read {path}{'' if path.is_file() else ' (not built yet)'}")
        print(f"would write {out}")
        return 0
    missing = [str(tables / f"{n}.csv") for n in TABLES if not (tables / f"{n}.csv").is_file()]
    if missing:
        print(f"error: {', '.join(missing)}: not built (snakemake --cores 2 "
              f"{tables}/comparisons.csv)", file=sys.stderr)
        return 1
    text = findings(tables, task1_threshold=args.task1_threshold,
                    task2_threshold=args.task2_threshold, task1_ks=args.task1_k,
                    task2_ks=args.task2_k, focus=args.focus,
                    place_recognition=args.place_recognition, untrained=tuple(args.untrained),
                    versus=[tuple(v.split(":", 1)) for v in args.versus],
                    postprocessing_threshold=args.postprocessing_threshold,
                    postprocessing_k=args.postprocessing_k)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    print(text)
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
