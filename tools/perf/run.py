"""One whole run of the harness: every stage timed, the targets checked, the files written."""
from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable

from locbench.features_io import LocalFeatureReader
from locbench.io_utils import atomic_write_text

from . import REPO
from .machine import machine_info, set_compute_threads
from .measure import Recorder
from .plan import FULL_PLAN, QUICK_PLAN, PerfError, Plan
from .report import check_targets, plot_performance, read_csv, summary_table, write_csv
from .timings import (bench_descriptors, bench_local_features, bench_localization,
                      bench_map_building, bench_matching, bench_retrieval, bench_snakemake,
                      load_config, make_scene, sift_features)


def run_performance(out_dir: str | os.PathLike, quick: bool = False, threads: int = 1,
                    repo_root: str | os.PathLike | None = None, seed: int | None = None,
                    snakemake: bool = True, log: Callable[[str], None] | None = print,
                    plan: Plan | None = None) -> dict:
    """Run every stage once (each timing: warm-up + median of repeats) and write
    ``out_dir/performance.csv``, ``performance.png``, ``performance.pdf`` and ``machine.json``.

    Returns {"csv", "png", "pdf", "machine" (paths), "targets", "summary", "seconds",
    "machine_info"}. ``seed`` defaults to the config's; the scene has its own
    (Plan.scene_seed).
    """
    import torch

    started = time.perf_counter()
    log = log or (lambda message: None)
    threads = int(threads)
    if threads < 1:
        raise PerfError(f"threads must be >= 1, got {threads}")
    repo_root = Path(repo_root) if repo_root else REPO
    plan = plan or (QUICK_PLAN if quick else FULL_PLAN)
    plan.check()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = load_config(repo_root)
    seed = int(config["seed"] if seed is None else seed)
    set_compute_threads(threads)
    torch.manual_seed(seed)
    machine = machine_info(threads)
    machine["plan"] = asdict(plan)
    rec = Recorder(log)
    log(f"machine: {machine['cpu_model']}, {machine['usable_cpus']} CPUs, {threads} thread(s), "
        f"numpy {machine['numpy']} ({machine['numpy_blas'].get('name')}, "
        f"{machine['numpy_blas'].get('threads')} threads), torch {machine['torch']}; "
        f"{machine['uptime']}")
    for key, value in (("load_1min", machine["load_average"][0]),
                       ("load_5min", machine["load_average"][1]),
                       ("logical_cpus", machine["logical_cpus"]),
                       ("threads", threads), ("torch_threads", machine["torch_threads"]),
                       ("numpy_blas_threads", machine["numpy_blas"].get("threads"))):
        rec.add("machine", key, "", None, key, value, "", note=machine["cpu_model"])

    with tempfile.TemporaryDirectory(prefix="locbench-perf.") as tmp:
        tmp = Path(tmp)
        log(f"scene: {plan.scene}, {plan.n_mapping} mapping + {plan.n_query} query images, "
            f"{plan.width}x{plan.height}")
        t0 = time.perf_counter()
        dataset, dataset_path = make_scene(plan, tmp / "scene")
        rec.add("setup", "generate_scene", "images", plan.n_mapping + plan.n_query, "seconds",
                time.perf_counter() - t0, "s", note=f"{plan.scene} seed {plan.scene_seed}, one run")

        log("descriptors")
        bench_descriptors(rec, plan, config, dataset, repo_root, threads, seed)
        log("local features")
        bench_local_features(rec, plan, config, dataset, repo_root, threads)

        features_path = str(tmp / "sift.h5")
        t0 = time.perf_counter()
        sift_features(config, dataset_path, features_path, threads)
        rec.add("setup", "sift all images", "images", len(dataset.images), "seconds",
                time.perf_counter() - t0, "s", note="one run: features of the later stages")
        with LocalFeatureReader(features_path) as features:
            log("matching")
            from locbench.options import FrustumOptions
            from locbench.stages.matching import frustum_pairs

            map_pairs = frustum_pairs(dataset, FrustumOptions.from_config(config["global_map"]),
                                      include_queries=False)
            matching = bench_matching(rec, plan, config, features, map_pairs, threads)
            log("retrieval")
            bench_retrieval(rec, plan, config, seed)
            log("map building")
            model = bench_map_building(rec, plan, config, dataset, features_path, threads,
                                       tmp / "maps")
            log("task 2a / 2b")
            per_query = bench_localization(rec, plan, config, dataset, features, model,
                                           matching["seconds"] / matching["pairs"], threads,
                                           tmp / "local")
    snakemake_s = None
    if snakemake:
        log("snakemake -n all")
        snakemake_s = bench_snakemake(rec, repo_root, plan.snakemake_repeats,
                                      plan.snakemake_warmup)
    else:
        rec.add("snakemake", "-n all", "jobs", None, "seconds", None, "s", 0,
                note="skipped: not asked for")
    targets = check_targets(rec, matching, per_query, snakemake_s, plan.loc_ks)
    machine["load_average_end"] = list(os.getloadavg())
    machine["seconds"] = round(time.perf_counter() - started, 1)
    rec.add("machine", "load_1min_end", "", None, "load_1min_end", machine["load_average_end"][0],
            "")
    rec.add("machine", "total", "", None, "harness_seconds", machine["seconds"], "s")

    paths = {"csv": out / "performance.csv", "png": out / "performance.png",
             "pdf": out / "performance.pdf", "machine": out / "machine.json"}
    write_csv(rec.rows, paths["csv"])
    atomic_write_text(paths["machine"], json.dumps(machine, indent=1, default=str) + "\n")
    plot_performance(paths["csv"], paths["png"], paths["pdf"], machine)
    summary = summary_table(read_csv(paths["csv"]))
    return {**{k: str(v) for k, v in paths.items()}, "targets": targets, "summary": summary,
            "seconds": machine["seconds"], "machine_info": machine}
