"""The harness's outputs: the targets, performance.csv, the scaling figure and the summary."""
from __future__ import annotations

import csv
import math
import os

import numpy as np

from locbench.infra.io_utils import atomic_path

from .measure import Recorder
from .plan import (CSV_COLUMNS, PANELS, TARGET_JOB_FIXED_S, TARGET_MATCHING_RATIO,
                   TARGET_R2D2_PRECISION_DELTA, TARGET_R2D2_SPEEDUP, TARGET_RETRIEVAL_RATIO,
                   TARGET_SNAKEMAKE_S, TARGET_TASK2_RATIO)


def check_targets(rec: Recorder, matching: dict | None, per_query: dict | None,
                  snakemake_s: float | None, ks, features: dict | None = None,
                  precision: dict | None = None, precision_skipped: str = "",
                  retrieval: dict | None = None, job_cost: dict | None = None) -> list[dict]:
    """Rows of the targets (stage 'target'); returns [{target, value, limit, met}].

    ``features``: bench_local_features' result; ``precision``: bench_r2d2_precision's (None:
    skipped, ``precision_skipped`` says why); ``retrieval``: bench_retrieval's; ``job_cost``:
    bench_job_fixed_cost's."""
    targets = []

    def add(name, variant, size, value, unit, limit, met, note):
        if value is None:
            status = "skipped"
        else:
            status = "info" if limit is None else ("MET" if met else "NOT MET")
        rec.add("target", variant, "k" if size is not None else "", size, name, value, unit,
                note=f"{status}: {note}")
        targets.append({"target": name, "variant": variant, "size": size, "value": value,
                        "limit": limit, "met": met, "note": note})

    if matching:
        ratio = matching["matching_gflops"] / matching["numpy_pair_gflops"]
        add("a_matching_over_numpy", "match_pairs / numpy-f32", None, ratio, "x",
            TARGET_MATCHING_RATIO, ratio >= TARGET_MATCHING_RATIO,
            f"match_pairs {matching['matching_gflops']:.1f} GFLOP/s on {matching['pairs']} "
            f"pairs of {matching['mean_n0']:.0f} x {matching['mean_n1']:.0f} keypoints on "
            f"average, D = {matching['dim']}, batch_size {matching['batch_size']} (products "
            f"(N0 x D) x (D x N1)) vs numpy float32 {matching['numpy_pair_gflops']:.1f} GFLOP/s "
            f"at ({matching['side']} x {matching['dim']}) x ({matching['dim']} x "
            f"{matching['side']}), side^2 = mean N0 N1 (torch.matmul "
            f"{matching['torch_pair_gflops']:.1f}); target >= {TARGET_MATCHING_RATIO}")
        ratio_t = matching["matching_gflops"] / matching["torch_pair_gflops"]
        add("a_matching_over_torch", "match_pairs / torch.matmul", None, ratio_t, "x", None,
            None, "informational: against torch.matmul of the same shape")
    if per_query:
        for k in ks:
            ratio = per_query["task2a", k] / per_query["task2b", k]
            add("b_task2a_over_task2b", "localization only", k, ratio, "x", TARGET_TASK2_RATIO,
                ratio <= TARGET_TASK2_RATIO,
                f"2a {per_query['task2a', k]:.4g} s/query vs 2b {per_query['task2b', k]:.4g} "
                f"s/query (matches precomputed, as the workflow's jobs); target <= "
                f"{TARGET_TASK2_RATIO}")
        for k in ks:
            a, b = per_query["task2a+matching", k], per_query["task2b+matching", k]
            add("b_task2a_over_task2b", "with matching", k, a / b, "x", None, None,
                f"informational: 2a {a:.4g} vs 2b {b:.4g} s/query including the matching each "
                "needs (2b's map amortised away)")
    _r2d2_targets(add, features, precision, precision_skipped)
    if retrieval:
        ratio = retrieval["gflops"] / retrieval["numpy_gflops"]
        shape = f"({retrieval['queries']} x {retrieval['dim']}) x ({retrieval['dim']} x " \
                f"{retrieval['database']})"
        add("e_retrieval_over_numpy", "rank_database / numpy-f32", None, ratio, "x",
            TARGET_RETRIEVAL_RATIO, ratio >= TARGET_RETRIEVAL_RATIO,
            f"rank_database {retrieval['gflops']:.1f} GFLOP/s (2 Q D N / median time, "
            f"top_k {retrieval['top_k']}, chunk_size {retrieval['chunk_size']}) vs numpy "
            f"float32 {retrieval['numpy_gflops']:.1f} GFLOP/s at {shape} (torch.matmul "
            f"{retrieval['torch_gflops']:.1f}); target >= {TARGET_RETRIEVAL_RATIO}")
    for task, cost in (job_cost or {}).items():
        parts = max(cost.read_parts.items(), key=lambda kv: kv[1]) if cost.read_parts \
            else ("-", 0.0)
        shown = ", ".join(f"{name} {s:.2f} s" for name, s in cost.top_imports)
        dominant = "imports" if cost.import_s >= cost.read_s else "input reading"
        add("f_job_fixed_cost", task, None, cost.fixed_s, "s", TARGET_JOB_FIXED_S,
            cost.fixed_s <= TARGET_JOB_FIXED_S,
            f"fresh interpreter + imports {cost.import_s:.3f} s (of which python start "
            f"{cost.python_s:.3f} s; largest imports {shown}) + inputs {cost.read_s:.3f} s "
            f"(largest: {parts[0]} {parts[1]:.3f} s; the harness scene) = {cost.fixed_s:.3f} s "
            f"per job, {cost.per_k_s:.3f} s per (job, k) over k = {cost.ks}; {dominant} "
            f"dominate; target <= {TARGET_JOB_FIXED_S} s per job")
    if snakemake_s is not None:
        add("c_snakemake_dry_run", "-n all", None, snakemake_s, "s", TARGET_SNAKEMAKE_S,
            snakemake_s < TARGET_SNAKEMAKE_S, f"median {snakemake_s:.2f} s; target < "
                                              f"{TARGET_SNAKEMAKE_S} s")
    else:
        add("c_snakemake_dry_run", "-n all", None, None, "s", TARGET_SNAKEMAKE_S, None,
            "not measured (see the snakemake row)")
    return targets


def _r2d2_targets(add, features, precision, precision_skipped) -> None:
    bf16, f32 = ((features or {}).get(name) for name in ("r2d2", "r2d2-float32"))
    if bf16 and f32:
        ratio = bf16["images_per_s"] / f32["images_per_s"]
        add("d_r2d2_bf16_over_f32", "r2d2 / r2d2-float32", None, ratio, "x",
            TARGET_R2D2_SPEEDUP, ratio >= TARGET_R2D2_SPEEDUP,
            f"bfloat16 {bf16['images_per_s']:.3g} images/s vs float32 "
            f"{f32['images_per_s']:.3g} images/s on the same {bf16['images']} image(s), "
            f"{bf16['note']} (float32: the same but the precision); target >= "
            f"{TARGET_R2D2_SPEEDUP}")
    else:
        add("d_r2d2_bf16_over_f32", "r2d2 / r2d2-float32", None, None, "x",
            TARGET_R2D2_SPEEDUP, None, "not measured (see the local_features rows)")
    if precision:
        a, b = precision["r2d2"], precision["r2d2-float32"]
        delta = precision["delta"]
        add("d_r2d2_precision_delta", "|bf16 - f32| (Strecha)", None, delta, "",
            TARGET_R2D2_PRECISION_DELTA, delta <= TARGET_R2D2_PRECISION_DELTA,
            f"match precision bfloat16 {a.precision:.4f} ({a.matches} matches) vs float32 "
            f"{b.precision:.4f} ({b.matches}) on {precision['pairs']} frustum pairs of "
            f"{precision['images']} Strecha mapping images; right: Sampson error < "
            f"{precision['threshold_px']} px under the ground-truth poses; target <= "
            f"{TARGET_R2D2_PRECISION_DELTA}")
    else:
        add("d_r2d2_precision_delta", "|bf16 - f32| (Strecha)", None, None, "",
            TARGET_R2D2_PRECISION_DELTA, None, precision_skipped or "not measured")


# -- output --------------------------------------------------------------------------------------

def write_csv(rows: list[dict], path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for row in rows:
            row = dict(row)
            if isinstance(row["value"], float):
                row["value"] = "" if math.isnan(row["value"]) else f"{row['value']:.6g}"
            writer.writerow(row)


def read_csv(path: str | os.PathLike) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _panel_series(rows, stages, size_name, metric):
    series: dict[str, list] = {}
    for r in rows:
        if r["stage"] in stages and r["size_name"] == size_name and r["metric"] == metric \
                and r["value"] not in ("", None) and r["size"] not in ("", None) \
                and not r["variant"].startswith("setup"):
            label = r["variant"] if len(stages) == 1 else f"{r['stage']} ({r['variant']})"
            series.setdefault(label, []).append((float(r["size"]), float(r["value"])))
    return {label: sorted(points) for label, points in series.items()}


def panel_titles() -> list[str]:
    return [p[3] for p in PANELS]


def plot_performance(csv_path: str | os.PathLike, png_path: str | os.PathLike,
                   pdf_path: str | os.PathLike, machine: dict | None = None):
    """The scaling curves, one log-log panel per stage; returns the matplotlib Figure.

    The panel titles are also written into the files' metadata (PNG 'Description', PDF
    'Subject'), so that a reader can check which panels a file holds without the CSV.
    """
    from matplotlib import ticker
    from matplotlib.figure import Figure

    rows = read_csv(csv_path)
    cols = 4
    nrows = math.ceil(len(PANELS) / cols)
    fig = Figure(figsize=(4.2 * cols, 3.6 * nrows))
    axes = fig.subplots(nrows, cols, squeeze=False)
    for ax, (stages, size_name, metric, title, ylabel) in zip(axes.flat, PANELS):
        series = _panel_series(rows, stages, size_name, metric)
        for label, points in series.items():
            x, y = zip(*points)
            ax.plot(x, y, marker="o", label=label)
        if series:
            # A slope-1 guide through the smallest point: linear growth for comparison.
            x0, y0 = min(p for pts in series.values() for p in pts)
            xs = np.array([x0, max(p[0] for pts in series.values() for p in pts)])
            ax.plot(xs, y0 * xs / x0, color="0.6", linestyle=":", linewidth=1, label="linear")
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        ax.set_xscale("log")
        ax.set_yscale("log")
        sizes = sorted({p[0] for pts in series.values() for p in pts})
        if sizes:
            # The measured sizes as plain ticks: "2 x 10^0" says less than "2".
            ax.set_xticks(sizes)
            ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(ticker.NullFormatter())
        ax.set_xlabel(f"number of {size_name}" if size_name != "k" else "k (retrieved images)")
        ax.set_ylabel(f"{ylabel} (median)")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(PANELS):]:
        targets = [r for r in rows if r["stage"] == "target"]
        ax.axis("off")
        lines = [f"{r['metric']} [{r['variant']}{' k=' + r['size'] if r['size'] else ''}]: "
                 f"{float(r['value']):.3g}{r['unit']}  {r['note'].split(':')[0]}"
                 for r in targets if r["value"] not in ("", None)]
        ax.text(0, 1, "Targets\n" + "\n".join(lines), va="top", fontsize=6.5, family="monospace",
                transform=ax.transAxes)
    if machine:
        fig.suptitle(f"locbench stages on {machine.get('cpu_model')} "
                     f"({machine.get('usable_cpus')} CPUs, {machine.get('harness_threads')} "
                     f"thread(s), load {machine.get('load_average', [float('nan')])[0]:.2f})",
                     fontsize=11)
    fig.tight_layout()
    description = "panels: " + "; ".join(panel_titles())
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, format="png", dpi=110,
                    metadata={"Title": "locbench performance", "Description": description})
    with atomic_path(pdf_path) as tmp:
        fig.savefig(tmp, format="pdf",
                    metadata={"Title": "locbench performance", "Subject": description})
    return fig


def summary_table(rows: list[dict]) -> str:
    """The rows a reader wants first: throughputs, per-query costs, the targets."""
    def fmt(value):
        if value in ("", None) or (isinstance(value, float) and math.isnan(value)):
            return "-"
        value = float(value)
        return f"{value:.4g}"

    keep_metrics = {"images_per_s", "pairs_per_s", "gflops", "queries_per_s", "s_per_100_images",
                    "s_per_query", "seconds", "fit_seconds", "localized_fraction", "precision",
                    "import_seconds", "read_seconds", "fixed_seconds", "peak_rss_mb",
                    "increment_mb"}
    lines = [f"{'stage':15s} {'variant':26s} {'size':>24s} {'metric':20s} {'value':>10s} "
             f"{'unit':12s} {'n':>2s} {'spread':>7s} {'load':>5s}"]
    for r in rows:
        if r["stage"] in ("target",) or r["metric"] not in keep_metrics:
            continue
        if r["metric"] == "seconds" and r["variant"] in ("total", "local model", "global map"):
            continue  # the per-image / per-query rows say the same
        size = f"{r['size_name']}={r['size']}" if r["size"] not in ("", None) else r["size_name"]
        spread = f"{float(r['spread']):.0%}" if r["spread"] not in ("", None) else ""
        lines.append(f"{r['stage']:15s} {r['variant'][:26]:26s} {size[:24]:>24s} "
                     f"{r['metric']:20s} {fmt(r['value']):>10s} {r['unit'][:12]:12s} "
                     f"{r['repeats']:>2} {spread:>7s} {fmt(r['load']):>5s}"
                     + (f"  [{r['note']}]" if str(r["note"]).startswith("skipped") else ""))
    lines.append("")
    lines.append("Targets")
    for r in rows:
        if r["stage"] == "target":
            size = f" k={r['size']}" if r["size"] not in ("", None) else ""
            lines.append(f"  {r['metric']} [{r['variant']}{size}]: {fmt(r['value'])} "
                         f"{r['unit']} -- {r['note']}")
    return "\n".join(lines)
