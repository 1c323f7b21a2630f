"""One whole run of the harness: every stage timed, the targets checked, the files written."""
from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import asdict
from pathlib import Path
from collections.abc import Callable

import numpy as np

from locbench.formats.features_io import LocalFeatureReader, read_matches
from locbench.infra.io_utils import atomic_write_text
from locbench.wiring.layout import Layout
from locbench.wiring.stage_options import stage_options

from . import REPO
from .jobs import bench_job_fixed_cost, write_job_inputs
from .machine import machine_info, set_compute_threads
from .measure import Recorder
from .memory import bench_memory
from .plan import FULL_PLAN, QUICK_PLAN, PerfError, Plan
from .projection import (Measured, load_paper_config, project_paper_grid, projection_summary,
                         write_projection)
from .report import check_targets, plot_performance, read_csv, summary_table, write_csv
from .strecha import bench_r2d2_precision, strecha_entry
from .timings import (bench_descriptors, bench_local_features, bench_localization,
                      bench_map_building, bench_matching, bench_retrieval, bench_snakemake,
                      largest_block_entries, load_config, make_scene, map_dataset,
                      sift_features, ONE_PART, SCENE)


def run_performance(out_dir: str | os.PathLike, quick: bool = False, threads: int = 1,
                    repo_root: str | os.PathLike | None = None, seed: int | None = None,
                    snakemake: bool = True, log: Callable[[str], None] | None = print,
                    plan: Plan | None = None) -> dict:
    """Run every stage once (each timing: warm-up + median of repeats) and write
    ``out_dir/performance.csv``, ``performance.png``, ``performance.pdf``, ``machine.json`` and
    the paper grid's projected cost, ``paper_grid_cost.csv`` and ``paper_grid_cost.md``.

    Returns {"csv", "png", "pdf", "machine", "projection_csv", "projection_md" (paths),
    "targets", "summary", "projection", "seconds", "machine_info"}. ``seed`` defaults to the
    config's; the scene has its own (Plan.scene_seed).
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
    paper = load_paper_config(repo_root, config)
    seed = int(config["seed"] if seed is None else seed)
    set_compute_threads(threads)
    torch.manual_seed(seed)
    machine = machine_info(threads)
    machine["plan"] = asdict(plan)
    rec = Recorder(log)

    def phase(name):
        log(f"{name} [{time.perf_counter() - started:.0f} s]")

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
        layout = Layout(results=tmp / "results", logs=tmp / "logs", costs=tmp / "costs")
        log(f"scene: {plan.scene}, {plan.n_mapping} mapping + {plan.n_query} query images, "
            f"{plan.width}x{plan.height}")
        t0 = time.perf_counter()
        dataset, dataset_path = make_scene(plan, config, layout)
        rec.add("setup", "generate_scene", "images", plan.n_mapping + plan.n_query, "seconds",
                time.perf_counter() - t0, "s", note=f"{plan.scene} seed {plan.scene_seed}, one run")

        phase("descriptors")
        descriptors = bench_descriptors(rec, plan, config, dataset, repo_root, threads, seed)
        phase("local features")
        features_measured = bench_local_features(rec, plan, config, dataset, repo_root, threads)
        phase("r2d2 precision (strecha)")
        budget = paper_r2d2_budget(config, paper)
        precision = bench_r2d2_precision(rec, plan, config, repo_root, threads, tmp / "strecha",
                                         uncapped_budget=budget)
        precision_skipped = "" if precision else strecha_entry(config, repo_root)[1]

        features_path = layout.features(SCENE, "sift")
        Path(features_path).parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        sift_features(config, dataset_path, features_path, threads)
        rec.add("setup", "sift all images", "images", len(dataset.images), "seconds",
                time.perf_counter() - t0, "s", note="one run: features of the later stages")
        with LocalFeatureReader(features_path) as features:
            phase("matching")
            from locbench.formats.features_io import canonical_unique_pairs
            from locbench.geometry.frustum import frustum_pairs

            map_pairs = frustum_pairs(dataset, stage_options("map_pairs", config)["options"],
                                      include_queries=False)
            matching = bench_matching(rec, plan, config, features, map_pairs, threads)
            matched = canonical_unique_pairs(map_pairs)[:plan.match_pairs[-1]]
            block = largest_block_entries(features, matched, matching["batch_size"])
            phase("retrieval")
            retrieval = bench_retrieval(rec, plan, config, seed, threads)
            phase("map building")
            model = bench_map_building(rec, plan, config, dataset, features_path, threads,
                                       layout)
            phase("task 2a / 2b")
            loc = bench_localization(rec, plan, config, dataset, features, model,
                                     matching["seconds"] / matching["pairs"], threads,
                                     tmp / "local")
            sift_kp = float(np.mean([len(features[im.name]) for im in dataset.mapping]))
        phase("job fixed cost")
        inputs = write_job_inputs(dataset, dataset_path, features_path, loc,
                                  *largest_map_files(plan, layout),
                                  tmp / "jobs")
        job_cost = bench_job_fixed_cost(rec, config, inputs, repo_root, plan.job_repeats)
        phase("peak memory (one child process per stage)")
        memory = bench_memory(rec, memory_runs(plan, config, dataset, descriptors,
                                               features_measured, features_path, matched,
                                               matching, retrieval, inputs, threads, seed,
                                               tmp, layout))
        held = [len(read_matches(path).matches) for path in inputs.matches]
        n_map = plan.map_sizes[-1]
        # The measured runs' sizes, from which the projection grows each stage's memory.
        touched = {name for pair in matched for name in pair}
        drivers = {
            "matching": {"block": block, "images": len(touched), "kp": sift_kp,
                         "dim": matching["dim"],
                         "matches": matching["matches_per_pair"] * len(matched)},
            "task2a": {"matches": sum(held), "map_keypoints": 0.0,
                       "images": len(dataset.images), "kp": sift_kp},
            "task2b": {"matches": sum(held), "map_keypoints": n_map * sift_kp,
                       "images": len(dataset.images), "kp": sift_kp}}
        triangulation = rec.find("map_building", "seconds", "triangulation", size=n_map)
        uncapped = precision["r2d2"].keypoints_uncapped if precision and budget else None
        measured = Measured(
            harness_size=(plan.width, plan.height), descriptors=descriptors,
            features=features_measured, matching=matching, retrieval=retrieval,
            map={"images": n_map, "triangulation_s": triangulation[-1]["value"],
                 "matches": held[0], "keypoints": sift_kp},
            per_query=loc.per_query, job_cost=job_cost, memory=memory, drivers=drivers,
            pairs_per_image={d: pairs_per_image(dataset,
                                                stage_options("map_pairs", paper, d)["options"])
                             for d in paper["grid"]["datasets"]},
            r2d2_keypoints=uncapped,
            retrieval_unique_fraction=unique_query_pairs(dataset, loc, map_pairs))
        projection = project_paper_grid(paper, measured)
        phase("projection done")
    snakemake_s = None
    if snakemake:
        phase("snakemake -n all")
        snakemake_s = bench_snakemake(rec, repo_root, plan.snakemake_repeats,
                                      plan.snakemake_warmup)
    else:
        rec.add("snakemake", "-n all", "jobs", None, "seconds", None, "s", 0,
                note="skipped: not asked for")
    targets = check_targets(rec, matching, loc.per_query, snakemake_s, plan.loc_ks,
                            features=features_measured, precision=precision,
                            precision_skipped=precision_skipped, retrieval=retrieval,
                            job_cost=job_cost)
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
    paths.update(write_projection(projection, out, machine_line(machine)))
    summary = summary_table(read_csv(paths["csv"]))
    return {**{k: str(v) for k, v in paths.items()}, "targets": targets, "summary": summary,
            "projection": projection_summary(projection), "seconds": machine["seconds"],
            "machine_info": machine}


def largest_map_files(plan: Plan, layout: Layout) -> tuple[str, str]:
    """The matches and the track index of the largest map bench_map_building built."""
    name = map_dataset(plan.map_sizes[-1])
    return layout.match_part(name, "sift", "map", ONE_PART), layout.map_index(name, "sift")


def machine_line(machine: dict) -> str:
    """The machine in words, with its load: a shared machine's numbers say so."""
    return (f"{machine['cpu_model']}, {machine['usable_cpus']} CPUs, "
            f"{machine['harness_threads']} thread(s), load {machine['load_average'][0]:.1f} at "
            "the start")


def paper_r2d2_budget(config: dict, paper: dict) -> int | None:
    """The paper grid's R2D2 budget when its parameters are otherwise the default's (then the
    Strecha run counts its keypoints from the same extraction), else None."""
    ours, theirs = config["features"].get("r2d2"), paper["features"].get("r2d2")
    if not ours or not theirs or theirs.get("kind") != "r2d2":
        return None
    ignore = ("weights", "max_keypoints")
    same = {k: v for k, v in ours.items() if k not in ignore} == \
        {k: v for k, v in theirs.items() if k not in ignore}
    return int(theirs["max_keypoints"]) if same and "max_keypoints" in theirs else None


def unique_query_pairs(dataset, loc, map_pairs) -> float:
    """Share of the pairs the queries' rankings ask for (each query with its top k, and the
    pairs among its top k, at the harness's largest k) that are new: not asked by an earlier
    query, not in the map (rule retrieval_pairs lists those only)."""
    from locbench.formats.features_io import canonical_pair, pairs_among

    seen = {canonical_pair(a, b) for a, b in map_pairs}
    asked, new = 0, 0
    for q in dataset.queries:
        top = loc.retrieved[q.name][:loc.k_max]
        pairs = {canonical_pair(q.name, d) for d in top} | set(pairs_among(top))
        asked += len(pairs)
        new += len(pairs - seen)
        seen |= pairs
    return new / max(1, asked)


def pairs_per_image(dataset, options) -> float:
    """Frustum pairs per database image of the harness scene under a dataset's FrustumOptions."""
    from locbench.geometry.frustum import frustum_pairs

    pairs = frustum_pairs(dataset, options, include_queries=False)
    return 2.0 * len(pairs) / max(1, len(dataset.mapping))


def memory_runs(plan, config, dataset, descriptors, features, features_path, matched, matching,
                retrieval, inputs, threads, seed, tmp: Path, layout: Layout) -> list:
    """(stage, size_name, size, work, kwargs) of each stage's largest measured run."""
    runs = []
    pool = [im.path for im in dataset.queries + dataset.mapping]
    for name in ("netvlad",):  # the CNN: the largest per-image memory of the descriptors
        if name in descriptors:
            d = descriptors[name]
            runs.append(("descriptors", "images", d["images"], "descriptors",
                         {"kind": d["kind"], "params": d["params"], "fitted": d["fitted"],
                          "paths": pool[:d["images"]], "threads": threads}))
    images = dataset.queries + dataset.mapping
    for name in ("sift", "r2d2"):
        if name in features:
            f = features[name]
            chosen = images[:f["images"]]
            runs.append((f"local_features:{name}", "images", f["images"], "local_features",
                         {"kind": f["kind"], "params": f["params"],
                          "paths": [im.path for im in chosen],
                          "names": [im.name for im in chosen], "threads": threads}))
    runs.append(("matching", "pairs", len(matched), "matching",
                 {"features": features_path, "pairs": matched, "ratio": matching["ratio"],
                  "batch_size": matching["batch_size"], "threads": threads}))
    runs.append(("retrieval", "database images", retrieval["database"], "retrieval",
                 {"queries": retrieval["queries"], "database": retrieval["database"],
                  "dim": retrieval["dim"], "top_k": retrieval["top_k"],
                  "chunk_size": retrieval["chunk_size"], "seed": seed}))
    n = plan.map_sizes[-1]
    runs.append(("map_building", "database images", n, "map_building",
                 {"dataset": layout.dataset_json(map_dataset(n)), "features": features_path,
                  "config": config, "threads": threads, "results": str(tmp / "memory-map"),
                  "name": map_dataset(n)}))
    for task in ("task2a", "task2b"):
        (tmp / f"memory-{task}").mkdir(parents=True, exist_ok=True)
        runs.append((task, "queries", len(dataset.queries), "task2",
                     {"task": task, "inputs": inputs, "config": config,
                      "ks": list(plan.loc_ks), "folder": str(tmp / f"memory-{task}")}))
    return runs
