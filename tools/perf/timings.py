"""Each stage's measurement: the library's functions and the workflow's stage functions,
configured by the default configuration through locbench.wiring.stage_options (the options the
workflow's rules pass), timed at the sizes of a Plan."""
from __future__ import annotations

import importlib.util
import json
import math
import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from locbench import stages
from locbench.formats.dataset import Dataset
from locbench.wiring.stage_options import stage_options, with_dataset

from locbench.infra.sharding import part_names
from locbench.wiring.layout import Layout

from .machine import set_compute_threads
from .measure import Measurement, Recorder, load_average, measure, measure_kernel
from .plan import DESCRIPTOR_KINDS, FEATURE_NAMES, FEATURE_VARIANTS, PerfError, Plan


def load_config(repo_root: Path) -> dict:
    """config/config.yaml validated against config/schema.yaml (defaults filled in), as the
    Snakefile sees it."""
    import yaml
    from snakemake.utils import validate

    paths = [repo_root / "config" / "config.yaml", repo_root / "config" / "schema.yaml"]
    for path in paths:
        if not path.is_file():
            raise PerfError(f"{path}: not found (repo_root {repo_root} must be the repository)")
    config = yaml.safe_load(paths[0].read_text())
    validate(config, str(paths[1]))
    return config


def _entry(config: dict, section: str, name: str, repo_root: Path) -> dict:
    if name not in config.get(section, {}):
        raise PerfError(f"config {section}: no entry {name!r}")
    entry = dict(config[section][name])
    if isinstance(entry.get("weights"), str) and not Path(entry["weights"]).is_absolute():
        # Config paths are relative to the repository root, where snakemake runs.
        entry["weights"] = str(repo_root / entry["weights"])
    return entry


# The harness's files are the workflow's, in its layout under a temporary results root: the
# scene is the dataset SCENE; each map it builds, of the scene's first n mapping images, the
# dataset map_dataset(n); a dataset's shards are all 1, as in the default config.
SCENE = "scene"
(ONE_PART,) = part_names(1)


def map_dataset(n_mapping: int) -> str:
    """The name of the dataset of the scene's first ``n_mapping`` mapping images."""
    return f"{SCENE}-{n_mapping}"


def _made(path: str) -> str:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return path


def make_scene(plan: Plan, config: dict, layout: Layout) -> tuple[Dataset, str]:
    """The plan's synthetic scene, generated and imported by the workflow's stages."""
    name = f"perf-{plan.scene}"
    entry = {"format": "synthetic", "scene": plan.scene, "seed": plan.scene_seed,
             "n_mapping": plan.n_mapping, "n_query": plan.n_query, "width": plan.width,
             "height": plan.height, "layout": {}}
    scene = with_dataset(config, name, entry)
    kapture = layout.synthetic_kapture(SCENE)
    stages.generate_synthetic_scene(kapture=kapture,
                                    **stage_options("generate_synthetic_scene", scene, name))
    path = _made(layout.dataset_json(SCENE))
    stages.import_dataset(dataset=path, name=name, kapture=kapture,
                          **stage_options("import_dataset", scene, name))
    return Dataset.read(path), path


def sub_dataset(dataset: Dataset, n_mapping: int, path: str) -> str:
    """A dataset file holding the first ``n_mapping`` mapping images (and no query)."""
    images = dataset.mapping[:n_mapping]
    Dataset(f"{dataset.name}-{n_mapping}", dataset.cameras, images,
            dataset.subsets).write(_made(path))
    return path


def clear_descriptor_caches() -> int:
    """Empty the in-process per-image caches of the global descriptors (densevlad's VLADs,
    the CNN's feature maps): a repeat must encode its images, not find them cached."""
    from locbench import global_descriptors
    from locbench.global_descriptors._common import ArrayCache

    cleared = 0
    for name, module in list(sys.modules.items()):
        if not name.startswith(global_descriptors.__name__):
            continue
        for value in vars(module).values():
            if isinstance(value, ArrayCache):
                value.clear()
                cleared += 1
    return cleared


def bench_descriptors(rec: Recorder, plan: Plan, config: dict, dataset, repo_root: Path,
                      threads: int, seed: int) -> dict:
    """Images/s of each descriptor kind; returns, per kind, {kind, params, fitted, s_per_image,
    images, dim} at its largest size."""
    from locbench.global_descriptors import encode_images, fit_descriptor

    out = {}
    fit_paths = [im.path for im in dataset.mapping[:plan.descriptor_fit_images]]
    pool = [im.path for im in dataset.queries + dataset.mapping]
    for name in DESCRIPTOR_KINDS:
        entry = _entry(config, "descriptors", name, repo_root)
        kind = entry.pop("kind")
        params = {**entry, **plan.descriptor_overrides.get(name, {})}
        note = f"params {json.dumps(params, sort_keys=True)}" if params else "default params"
        t0 = time.perf_counter()
        fitted = fit_descriptor(kind, params, fit_paths, seed=seed, threads=threads)
        rec.add("descriptors", name, "fit images", len(fit_paths), "fit_seconds",
                time.perf_counter() - t0, "s", 1, note="one run (setup of the encoding)")

        def encode(paths):
            clear_descriptor_caches()
            return encode_images(kind, params, fitted, paths, threads=threads)

        encode(pool[:1])  # loads the network
        dim = None
        for n in plan.descriptor_images:
            m = measure(lambda: encode(pool[:n]), plan.repeats, 0)
            dim = m.result.shape[1]
            rec.timing("descriptors", name, "images", n, m, note, work=n, work_unit="images")
        rec.add("descriptors", name, "images", plan.descriptor_images[-1], "dim", dim, "",
                note="output dimension" + (" (PCA capped at fit images - 1)"
                                           if "pca_components" in fitted else ""))
        out[name] = {"kind": kind, "params": params, "fitted": fitted, "dim": int(dim),
                     "s_per_image": m.median / n, "images": n}
    return out


def feature_params(config: dict, name: str, repo_root: Path, plan: Plan | None = None
                   ) -> tuple[str, dict]:
    """(kind, parameters) of a measured feature: its config entry (a variant's base entry with
    the variant's parameters over it), then the plan's overrides of that entry."""
    base, extra = FEATURE_VARIANTS.get(name, (name, {}))
    entry = _entry(config, "features", base, repo_root)
    kind = entry.pop("kind")
    overrides = plan.feature_overrides.get(base, {}) if plan is not None else {}
    return kind, {**entry, **overrides, **extra}


def bench_local_features(rec: Recorder, plan: Plan, config: dict, dataset, repo_root: Path,
                         threads: int) -> dict:
    """Images/s of each feature (and variant) on the same images; returns, per measured
    feature, {images_per_s, s_per_image, keypoints, dim, images, params} at its largest size."""
    from locbench.local_features import check_weights, extract_features

    images = dataset.queries + dataset.mapping
    out = {}
    for name in FEATURE_NAMES:
        base = FEATURE_VARIANTS.get(name, (name,))[0]
        if base not in config["features"]:
            rec.add("local_features", name, "images", None, "images_per_s", None, "images/s",
                    0, note="skipped: not defined in the default config")
            continue
        kind, params = feature_params(config, name, repo_root, plan)
        try:
            check_weights(kind, params)
        except FileNotFoundError as error:
            rec.add("local_features", name, "images", None, "images_per_s", None, "images/s", 0,
                    note=f"skipped: {error}")
            rec.log(f"  local_features {name}: skipped ({error})")
            continue
        shown = {k: v for k, v in params.items() if k != "weights"}
        note = f"params {json.dumps(shown, sort_keys=True)}" if shown else "default params"
        extract_features(kind, params, [images[0].path], [images[0].name], threads=threads)
        for n in plan.feature_images.get(name, (1,)):
            chosen = images[:n]
            m = measure(lambda: extract_features(kind, params, [im.path for im in chosen],
                                                 [im.name for im in chosen], threads=threads),
                        plan.repeats, 0)
            rec.timing("local_features", name, "images", n, m, note, work=n, work_unit="images")
            counts = [len(f) for f in m.result.values()]
            dims = [f.descriptors.shape[1] for f in m.result.values()]
        rec.add("local_features", name, "images", n, "keypoints_per_image",
                float(np.mean(counts)), "keypoints", note=note)
        out[name] = {"images_per_s": n / m.median, "s_per_image": m.median / n,
                     "keypoints": float(np.mean(counts)), "dim": int(dims[0]), "images": n,
                     "kind": kind, "params": params, "note": note}
    return out


def matmul_rates(n0: int, n1: int, d: int, threads: int, repeats: int = 5, seed: int = 0
                 ) -> dict[str, Measurement]:
    """Per-call time of an (n0, d) x (d, n1) float32 product: numpy (BLAS) and torch.matmul,
    both with the second operand stored (n1, d) and transposed, as the matcher does, and
    written into a preallocated output (the matcher reuses its buffer)."""
    import torch

    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n0, d), dtype=np.float32)
    b = rng.standard_normal((n1, d), dtype=np.float32)
    out = np.empty((n0, n1), np.float32)
    set_compute_threads(threads)
    numpy_m = measure_kernel(lambda: np.matmul(a, b.T, out=out), repeats)
    ta, tb, tout = torch.from_numpy(a), torch.from_numpy(b), torch.empty(n0, n1)
    with torch.inference_mode():
        torch_m = measure_kernel(lambda: torch.matmul(ta, tb.T, out=tout), repeats)
    return {"numpy": numpy_m, "torch": torch_m}


def largest_block_entries(features, pairs, batch_size: int) -> int:
    """Entries of the largest similarity block match_pairs forms on ``pairs``: an owner's rows
    (a row chunk of them when a pair is over the budget) x its stacked partners' keypoints."""
    from locbench.formats.features_io import canonical_unique_pairs
    from locbench.matching.mutual_nn import assign_pairs, row_chunks, stack_partners

    largest = 0
    for owner, partners in assign_pairs(canonical_unique_pairs(pairs)).items():
        rows = len(features[owner])
        sizes = [len(features[partner]) for _, partner in partners]
        start = 0
        for count in stack_partners(rows, sizes, batch_size):
            cols = sum(sizes[start:start + count])
            start += count
            chunk = max(stop - begin for begin, stop in row_chunks(rows, cols))
            largest = max(largest, chunk * cols)
    return largest


def bench_matching(rec: Recorder, plan: Plan, config: dict, features, pairs, threads: int
                   ) -> dict:
    from locbench.formats.features_io import canonical_unique_pairs
    from locbench.matching.mutual_nn import match_pairs, stack_partners

    options = stage_options("match_features", config, feature="sift")["options"]
    pairs = canonical_unique_pairs(pairs)
    if len(pairs) < plan.match_pairs[-1]:
        raise PerfError(f"matching: the scene has {len(pairs)} frustum pairs, the plan asks "
                        f"for {plan.match_pairs[-1]}; lower Plan.match_pairs")

    def run(selected):
        return match_pairs(features, selected, ratio=options.ratio,
                           batch_size=options.batch_size, threads=threads)

    run(pairs[:plan.match_pairs[0]])
    note = f"ratio {options.ratio}, batch_size {options.batch_size}, SIFT"
    out = {}
    for n in plan.match_pairs:
        selected = pairs[:n]
        m = measure(lambda: run(selected), plan.repeats, 0)
        sizes = np.array([(len(features[a]), len(features[b])) for a, b in selected], np.float64)
        dim = features[selected[0][0]].descriptors.shape[1]
        flops = float(np.sum(2.0 * sizes[:, 0] * sizes[:, 1] * dim))
        rec.timing("matching", "match_pairs", "pairs", n, m, note, work=n, work_unit="pairs")
        rec.add("matching", "match_pairs", "pairs", n, "gflops", flops / m.median / 1e9,
                "GFLOP/s", m.repeats, m.spread, note="2*N0*N1*D per pair / median time")
        out = {"seconds": m.median, "pairs": n, "flops": flops, "dim": dim,
               "mean_n0": float(sizes[:, 0].mean()), "mean_n1": float(sizes[:, 1].mean()),
               "side": int(round(math.sqrt(np.mean(sizes[:, 0] * sizes[:, 1])))),
               "matches_per_pair": len(m.result.matches) / n, "repeats": m.repeats,
               "batch_size": options.batch_size, "ratio": options.ratio}
    rec.add("matching", "match_pairs", "pairs", out["pairs"], "keypoints_per_image",
            (out["mean_n0"] + out["mean_n1"]) / 2, "keypoints", note=f"D = {out['dim']}")
    rec.add("matching", "match_pairs", "pairs", out["pairs"], "matches_per_pair",
            out["matches_per_pair"], "matches")
    # The products at the same FLOP count per pair: a square (s, D) x (D, s) with
    # s^2 = mean(N0 N1); and, where the matcher stacks partners at this size, at its width.
    side, dim = out["side"], out["dim"]
    stacked = next(stack_partners(side, [side] * options.batch_size, options.batch_size))
    shapes = {"pair": (side, side)}
    if stacked > 1:
        shapes[f"stacked x{stacked}"] = (side, side * stacked)
    for label, (n0, n1) in shapes.items():
        for lib, m in matmul_rates(n0, n1, dim, threads).items():
            rec.add("matching", f"{lib}-f32 {label}", "shape", f"{n0}x{dim}x{n1}", "gflops",
                    2.0 * n0 * n1 * dim / m.median / 1e9, "GFLOP/s", m.repeats, m.spread,
                    note=f"{lib} float32 product, {threads} thread(s)")
            out[f"{lib}_{label}_gflops"] = 2.0 * n0 * n1 * dim / m.median / 1e9
    out["matching_gflops"] = out["flops"] / out["seconds"] / 1e9
    return out


def bench_retrieval(rec: Recorder, plan: Plan, config: dict, seed: int, threads: int = 1
                    ) -> dict:
    """rank_database at each database size, and at the largest one the float32 products of
    the same shapes (queries x dim) x (dim x database) by numpy and torch. Returns {queries,
    dim, database, seconds, gflops, numpy_gflops, torch_gflops, top_k, chunk_size} of the
    largest size."""
    from locbench.retrieval.ranking import rank_database

    top_k, chunk = config["retrieval"]["top_k"], config["retrieval"]["chunk_size"]
    rng = np.random.default_rng(seed)

    def unit(n):
        x = rng.standard_normal((n, plan.retrieval_dim), dtype=np.float32)
        return x / np.linalg.norm(x, axis=1, keepdims=True)

    queries = unit(plan.retrieval_queries)
    database = unit(plan.retrieval_db_sizes[-1])
    rank_database(queries[:4], database[:plan.retrieval_db_sizes[0]], top_k, chunk)
    note = (f"{plan.retrieval_queries} queries, {plan.retrieval_dim}-d random unit descriptors, "
            f"top_k {top_k}")
    for n in plan.retrieval_db_sizes:
        db = np.ascontiguousarray(database[:n])
        m = measure(lambda: rank_database(queries, db, top_k, chunk), plan.repeats, 0)
        rec.timing("retrieval", "rank_database", "database images", n, m, note,
                   work=plan.retrieval_queries, work_unit="queries")
    q, d, n = plan.retrieval_queries, plan.retrieval_dim, plan.retrieval_db_sizes[-1]
    shape = f"{q}x{d}x{n}"
    flops = 2.0 * q * d * n
    out = {"queries": q, "dim": d, "database": n, "seconds": m.median,
           "gflops": flops / m.median / 1e9, "top_k": top_k, "chunk_size": chunk}
    rec.add("retrieval", "rank_database", "shape", shape, "gflops", out["gflops"], "GFLOP/s",
            m.repeats, m.spread, note=f"2*Q*D*N / median time at the largest database; {note}")
    database = db = None  # freed before the products allocate their own operands
    for lib, km in matmul_rates(q, n, d, threads, seed=seed).items():
        rate = flops / km.median / 1e9
        out[f"{lib}_gflops"] = rate
        rec.add("retrieval", f"{lib}-f32 product", "shape", shape, "gflops", rate, "GFLOP/s",
                km.repeats, km.spread, note=f"{lib} float32 (Q x D) x (D x N), {threads} "
                                            "thread(s): the shapes of rank_database's product")
    return out


def _build_map(dataset_path: str, features: str, config: dict, threads: int, layout: Layout,
               name: str, parts: dict):
    """The workflow's map stages on one dataset file (the layout's dataset ``name``):
    map_pairs, match_features (with the verification of database pairs), build_global_map."""
    from locbench.geometry.sfm import read_model

    data = Dataset.read(dataset_path)
    pairs = _made(layout.pairs(name, "map"))
    matches = _made(layout.match_part(name, "sift", "map", ONE_PART))
    model, stats = layout.map_model(name, "sift"), _made(layout.map_stats(name, "sift"))
    index = layout.map_index(name, "sift")
    t0 = time.perf_counter()
    stages.map_pairs(dataset=dataset_path, pairs=pairs, **stage_options("map_pairs", config))
    t1 = time.perf_counter()
    stages.match_features(dataset=dataset_path, features=features, pairs=pairs, matches=matches,
                          feature="sift", **stage_options("match_features", config, feature="sift"),
                          verify_queries_with_poses=False, threads=threads)
    t2 = time.perf_counter()
    stages.build_global_map(dataset=dataset_path, features=features, pairs=pairs,
                            matches=matches, model=model, stats=stats, index=index,
                            feature="sift", **stage_options("build_global_map", config),
                            threads=threads)
    t3 = time.perf_counter()
    for key, value in (("pairs", t1 - t0), ("matching and verification", t2 - t1),
                       ("triangulation", t3 - t2)):
        parts.setdefault(key, []).append(value)
    with open(stats) as f:
        n_pairs = json.load(f)["pairs"]
    del data
    return read_model(model), n_pairs


def bench_map_building(rec: Recorder, plan: Plan, config: dict, dataset, features: str,
                       threads: int, layout: Layout):
    subsets = {n: sub_dataset(dataset, n, layout.dataset_json(map_dataset(n)))
               for n in plan.map_sizes}
    first = plan.map_sizes[0]
    _build_map(subsets[first], features, config, threads, layout, map_dataset(first), {})
    model = None
    for n in plan.map_sizes:
        parts: dict[str, list] = {}
        m = measure(lambda: _build_map(subsets[n], features, config, threads, layout,
                                       map_dataset(n), parts),
                    plan.repeats, 0)
        model, n_pairs = m.result
        note = "stages map_pairs + match_features + build_global_map"
        rec.timing("map_building", "total", "database images", n, m, note)
        rec.add("map_building", "total", "database images", n, "s_per_100_images",
                m.median / n * 100, "s/100 images", m.repeats, m.spread)
        for key, values in parts.items():
            rec.add("map_building", key, "database images", n, "seconds",
                    statistics.median(values), "s", len(values),
                    (max(values) - min(values)) / max(statistics.median(values), 1e-12))
        rec.add("map_building", "total", "database images", n, "pairs", n_pairs, "pairs")
        rec.add("map_building", "total", "database images", n, "points3D", model.num_points3D(),
                "points")
        rec.log("    parts: " + ", ".join(f"{k} {statistics.median(v):.3g} s"
                                         for k, v in parts.items()))
    return model


def interleaved_queries(dataset) -> list:
    """Queries taken from each subset in turn (day, night, day, ...): the first n queries of a
    run then mix the conditions as the whole set does, whose per-query costs differ."""
    groups = [dataset.queries_in(s) for s in dataset.subsets] or [dataset.queries]
    out, seen = [], set()
    for i in range(max((len(g) for g in groups), default=0)):
        for group in groups:
            if i < len(group) and group[i].name not in seen:
                out.append(group[i])
                seen.add(group[i].name)
    return out + [q for q in dataset.queries if q.name not in seen]


@dataclass
class LocalizationBench:
    """What the Task 2 timings measured and used: s/query per (task, k) (and per
    ("<task>+matching", k)); the matches of every query and top-k pair (verified as the
    workflow's shards are), and the pose-oracle ranking of every query (``k_max`` names)."""
    per_query: dict
    matches: object  # PairMatches
    retrieved: dict
    k_max: int


def bench_localization(rec: Recorder, plan: Plan, config: dict, dataset, features, model,
                       s_per_pair: float, threads: int, work_dir: Path) -> LocalizationBench:
    from locbench.formats.features_io import canonical_pair, pairs_among
    from locbench.matching.mutual_nn import match_pairs
    from locbench.localization.pose_estimation import (localize_with_global_map,
                                                       localize_with_local_model)
    from locbench.retrieval.ranking import oracle_scores, rank_scores
    from locbench.geometry.sfm import MapIndex
    from locbench.matching.verification import verify_pairs_with_known_poses

    matching = stage_options("match_features", config, feature="sift")["options"]
    k_max = max(plan.loc_ks + (plan.loc_queries_k,))
    n_max = max(plan.loc_queries + (plan.loc_k_queries,))
    queries = interleaved_queries(dataset)[:n_max]
    # Retrieval by the pose oracle: the harness times localization, and a fixed, mostly
    # localizable ranking keeps the work per query representative (PnP on real inliers).
    indices, _ = rank_scores(oracle_scores(dataset, "pose"), k_max)
    # Every query's (not only the timed ones'): the job inputs of later stages are written
    # from these.
    retrieved = {q.name: [dataset.mapping[j].name for j in indices[qi, :k_max]]
                 for qi, q in enumerate(dataset.queries)}

    def needed(task, names, k):
        out = set()
        for q in names:
            top = retrieved[q][:k]
            out.update(canonical_pair(q, d) for d in top)
            if task == "task2a":
                out.update(pairs_among(top))
        return out

    all_pairs = sorted(needed("task2a", retrieved, k_max))
    t0 = time.perf_counter()
    matches = match_pairs(features, all_pairs, ratio=matching.ratio,
                          batch_size=matching.batch_size, threads=threads)
    matches.inlier, _ = verify_pairs_with_known_poses(dataset, features, matches,
                                                      matching.max_sampson_error_px)
    rec.add("task2a", "setup: matching", "pairs", len(all_pairs), "seconds",
            time.perf_counter() - t0, "s", 1,
            note="one run: the query and top-k pairs both tasks use (not part of s/query)")
    t0 = time.perf_counter()
    index = MapIndex.from_reconstruction(model)
    rec.add("task2b", "setup: map index", "database images", len(dataset.mapping), "seconds",
            time.perf_counter() - t0, "s", 1, note="one run per map")

    local_sfm = stage_options("localize_local_sfm", config)
    pose = {"task2a": local_sfm["pose"],
            "task2b": stage_options("localize_global_map", config)["options"]}
    local_model, triangulation = local_sfm["model"], local_sfm["triangulation"]

    def run(task, n, k):
        results = []
        for q in queries[:n]:
            top = retrieved[q.name][:k]
            camera = dataset.camera_of(q)
            if task == "task2b":
                r = localize_with_global_map(q.name, features[q.name], camera, top, index,
                                             features, matches, pose["task2b"])
            else:
                r = localize_with_local_model(q.name, features[q.name], camera, top, features,
                                              dataset, matches, matches, pose["task2a"],
                                              local_model, triangulation,
                                              work_dir=str(work_dir))
            results.append(r)
        return results

    cache: dict[tuple, Measurement] = {}
    per_query: dict[tuple, float] = {}
    for task in ("task2a", "task2b"):
        run(task, 1, plan.loc_ks[0])  # warm-up
        runs = [("k", plan.loc_k_queries, k) for k in plan.loc_ks] + \
               [("queries", n, plan.loc_queries_k) for n in plan.loc_queries]
        for size_name, n, k in runs:
            if (task, n, k) not in cache:
                cache[task, n, k] = measure(lambda: run(task, n, k), plan.repeats, 0)
            m = cache[task, n, k]
            variant = "local model" if task == "task2a" else "global map"
            note = f"{n} queries, k = {k}, matches precomputed, pose-oracle retrieval"
            size = k if size_name == "k" else n
            rec.add(task, variant, size_name, size, "seconds", m.median, "s", m.repeats,
                    m.spread, note)
            rec.add(task, variant, size_name, size, "s_per_query", m.median / n, "s/query",
                    m.repeats, m.spread, note)
            localized = sum(r.localized for r in m.result)
            rec.add(task, variant, size_name, size, "localized_fraction", localized / n, "",
                    note=note)
            if size_name == "k":
                per_query[task, k] = m.median / n
                # The matching each task needs, amortised over the queries as the workflow
                # matches each pair once: 2a's k(k-1)/2 database pairs are shared between
                # queries that retrieve the same images.
                pairs_per_query = len(needed(task, [q.name for q in queries[:n]], k)) / n
                rec.add(task, "with matching", "k", k, "s_per_query",
                        m.median / n + pairs_per_query * s_per_pair, "s/query", m.repeats,
                        m.spread, note=f"{pairs_per_query:.1f} pairs/query at "
                                       f"{s_per_pair * 1e3:.1f} ms/pair (matching stage)")
                per_query[task + "+matching", k] = m.median / n + pairs_per_query * s_per_pair
            rec.log(f"  {task:15s} {size_name}={size} ({n} queries, k={k}): "
                    f"{m.median / n:.4g} s/query (spread {m.spread:.0%}, load "
                    f"{load_average():.2f})")
    return LocalizationBench(per_query, matches, retrieved, k_max)


def bench_snakemake(rec: Recorder, repo_root: Path, repeats: int, warmup: int,
                    timeout_s: float = 300.0) -> float | None:
    """Median wall time of ``python -m snakemake -n all`` in the repository, or None."""
    if importlib.util.find_spec("snakemake") is None:
        rec.add("snakemake", "-n all", "jobs", None, "seconds", None, "s", 0,
                note="skipped: snakemake is not importable")
        return None
    command = [sys.executable, "-m", "snakemake", "-n", "all"]
    outcome = {}

    def run():
        done = subprocess.run(command, cwd=repo_root, capture_output=True, text=True,
                              timeout=timeout_s, check=False)
        outcome["rc"], outcome["out"], outcome["err"] = done.returncode, done.stdout, done.stderr

    try:
        m = measure(run, max(1, repeats), warmup)
    except subprocess.TimeoutExpired:
        rec.add("snakemake", "-n all", "jobs", None, "seconds", None, "s", 0,
                note=f"failed: no answer within {timeout_s:.0f} s")
        return None
    if outcome["rc"] != 0:
        last = (outcome["err"].strip().splitlines() or ["?"])[-1]
        rec.add("snakemake", "-n all", "jobs", None, "seconds", None, "s", 0,
                note=f"failed (exit {outcome['rc']}): {last[:200]}")
        return None
    jobs = re.search(r"^total\s+(\d+)\s*$", outcome["out"] + outcome["err"], re.MULTILINE)
    n_jobs = int(jobs.group(1)) if jobs else None
    rec.timing("snakemake", "-n all", "jobs", n_jobs, m,
               note=f"{' '.join(command[1:])} in {repo_root}: parse + DAG of the default config "
                    f"({n_jobs} jobs to run given the results present); process start included")
    return m.median


def sift_features(config: dict, dataset_path: str, features: str, threads: int) -> None:
    """SIFT of every image by the workflow's extraction stage (the later stages' features)."""
    stages.extract_local_features(dataset=dataset_path, features=features, threads=threads,
                                  **stage_options("extract_local_features", config,
                                                  feature="sift"))


__all__ = ["LocalizationBench", "bench_descriptors", "bench_local_features",
           "bench_localization", "bench_map_building", "bench_matching", "bench_retrieval",
           "bench_snakemake", "feature_params", "interleaved_queries", "largest_block_entries",
           "load_config", "make_scene", "map_dataset", "matmul_rates", "sift_features",
           "sub_dataset", "SCENE", "ONE_PART"]
