"""Performance benchmark of the library's stages on the machine it runs on (one run, one CSV).

What it measures, each with a warm-up call and the median of ``repeats`` timed calls:

* descriptors: images/s of ``global_descriptors.encode_images`` per kind (densevlad,
  densevlad-mono, gem, netvlad), fitted on the scene's mapping images (fit time recorded once);
* local_features: images/s of ``local_features.extract_features`` (sift, and r2d2 / aliked when
  their weights exist), with the parameters of the default config;
* matching: pairs/s of ``matching.match_pairs`` on the scene's SIFT features and frustum pairs,
  the FLOP rate of its descriptor products (2 N0 N1 D per pair) and, at the same shape, the
  rate of numpy's float32 matrix product and of ``torch.matmul``;
* retrieval: queries/s of ``retrieval.rank_database`` on random unit descriptors (4096-d) for
  three database sizes;
* map_building: frustum pairs + matching + verification with the known poses +
  ``sfm.triangulate_known_poses``, for three numbers of database images (the first N of a
  street whose images are evenly spaced, so that the density of views stays the same);
* task2a / task2b: seconds per query of ``localize.localize_with_local_model`` and
  ``localize.localize_with_global_map`` (matches precomputed, as in the workflow's jobs) for
  three k and three numbers of queries;
* snakemake: wall time of ``python -m snakemake -n all`` in the repository (parse + DAG).

and the three targets of the issue: (a) matching >= 50% of numpy's float32 FLOP rate, (b) Task
2a at most 3x Task 2b per query at the same k, (c) ``snakemake -n all`` under 3 s.

Every row of ``benchmark.csv`` carries the 1-minute load average when it was measured: the
machine is shared, and a load above the core count means the numbers are slowed by others.
"""
from __future__ import annotations

import copy
import csv
import ctypes
import importlib.util
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

CSV_COLUMNS = ("stage", "variant", "size_name", "size", "metric", "value", "unit", "repeats",
               "spread", "load", "note")
DESCRIPTOR_KINDS = ("densevlad", "densevlad-mono", "gem", "netvlad")
FEATURE_NAMES = ("sift", "r2d2", "aliked")
TARGET_MATCHING_RATIO = 0.5
TARGET_TASK2_RATIO = 3.0
TARGET_SNAKEMAKE_S = 3.0

# Panels of the scaling figure: (stages, size_name, metric, title, y label). Localization gets
# two panels (vs queries, vs k) with both tasks in each, so that 2a and 2b are compared directly.
PANELS = (
    (("descriptors",), "images", "seconds", "Global descriptors", "seconds"),
    (("local_features",), "images", "seconds", "Local features", "seconds"),
    (("matching",), "pairs", "seconds", "Matching (match_pairs)", "seconds"),
    (("retrieval",), "database images", "seconds", "Retrieval (rank_database)", "seconds"),
    (("map_building",), "database images", "seconds", "Map building", "seconds"),
    (("task2a", "task2b"), "queries", "seconds", "Task 2a / 2b vs queries", "seconds"),
    (("task2a", "task2b"), "k", "s_per_query", "Task 2a / 2b vs k", "seconds per query"),
)


class BenchmarkError(RuntimeError):
    """The benchmark cannot run as asked; the message names the parameter or file."""


# -- plan ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Plan:
    """Sizes of one run. ``map_sizes[-1]`` must be ``n_mapping``: that map serves Task 2b."""
    name: str
    scene: str = "driving"
    scene_seed: int = 2
    n_mapping: int = 100  # the schema's default synthetic scene size
    n_query: int = 16
    width: int = 640
    height: int = 480
    descriptor_fit_images: int = 24
    descriptor_images: tuple = (1, 2, 4)
    # Per kind, parameters over the config's (only the quick run uses them: a k-means of the
    # default vocabulary alone takes ~20 s here).
    descriptor_overrides: dict = field(default_factory=dict)
    feature_images: dict = field(default_factory=lambda: {"sift": (2, 4, 8), "aliked": (1, 2, 4),
                                                          "r2d2": (1, 2)})
    feature_overrides: dict = field(default_factory=dict)
    match_pairs: tuple = (100, 200, 400)
    retrieval_dim: int = 4096
    retrieval_db_sizes: tuple = (1000, 5000, 20000)
    retrieval_queries: int = 100
    map_sizes: tuple = (25, 50, 100)
    loc_ks: tuple = (5, 10, 20)
    loc_k_queries: int = 8  # queries of the k scaling
    loc_queries: tuple = (4, 8, 16)
    loc_queries_k: int = 10  # k of the query scaling
    repeats: int = 3
    warmup: int = 1
    snakemake_repeats: int = 3
    snakemake_warmup: int = 1

    def check(self) -> None:
        if self.repeats < 1 or self.warmup < 0:
            raise BenchmarkError(f"plan {self.name}: repeats must be >= 1 and warmup >= 0")
        if self.map_sizes[-1] != self.n_mapping:
            raise BenchmarkError(f"plan {self.name}: the largest map size {self.map_sizes[-1]} "
                                 f"must be n_mapping = {self.n_mapping} (Task 2b uses that map)")
        if max(self.loc_ks + (self.loc_queries_k,)) > self.n_mapping:
            raise BenchmarkError(f"plan {self.name}: k up to {max(self.loc_ks)} needs at least as "
                                 f"many database images, got n_mapping = {self.n_mapping}")
        if max(self.loc_queries + (self.loc_k_queries,)) > self.n_query:
            raise BenchmarkError(f"plan {self.name}: {max(self.loc_queries)} queries asked, the "
                                 f"scene has n_query = {self.n_query}")
        if self.descriptor_fit_images > self.n_mapping:
            raise BenchmarkError(f"plan {self.name}: descriptor_fit_images > n_mapping")


FULL_PLAN = Plan("full")
QUICK_PLAN = Plan(
    # 24 database images: the winding street's views are then 6 m apart, close enough for
    # the pose oracle's top k to localize (at 12 m apart nothing registers).
    "quick", n_mapping=24, n_query=4, width=320, height=240, descriptor_fit_images=12,
    descriptor_images=(1, 2, 3),
    descriptor_overrides={
        "densevlad": {"vocabulary_size": 8, "max_training_descriptors": 2000,
                      "kmeans_iterations": 3, "max_side": 320},
        "densevlad-mono": {"vocabulary_size": 8, "max_training_descriptors": 2000,
                           "kmeans_iterations": 3, "max_side": 320},
        "gem": {"max_side": 320},
        "netvlad": {"clusters": 8, "max_training_descriptors": 2000, "max_side": 320}},
    feature_images={"sift": (1, 2, 4), "aliked": (1, 2), "r2d2": (1,)},
    feature_overrides={"r2d2": {"min_size": 128, "max_size": 160, "max_keypoints": 1000},
                       "aliked": {"max_keypoints": 1000}},
    match_pairs=(5, 10, 20), retrieval_dim=4096, retrieval_db_sizes=(250, 500, 1000),
    retrieval_queries=20, map_sizes=(8, 16, 24), loc_ks=(2, 3, 5), loc_k_queries=2,
    loc_queries=(1, 2, 4), loc_queries_k=3, snakemake_repeats=1, snakemake_warmup=0)


# -- measuring -----------------------------------------------------------------------------------

@dataclass
class Measurement:
    seconds: list  # wall time of each timed call
    cpu_seconds: list  # process CPU time of each call (threads summed)
    result: object = None  # what the last call returned

    @property
    def median(self) -> float:
        return float(statistics.median(self.seconds))

    @property
    def spread(self) -> float:
        """(max - min) / median of the repeats: how noisy the measurement was."""
        return float((max(self.seconds) - min(self.seconds)) / self.median) if self.median else 0.0

    @property
    def repeats(self) -> int:
        return len(self.seconds)


def measure(fn: Callable[[], object], repeats: int = 3, warmup: int = 1) -> Measurement:
    """Call ``fn`` ``warmup`` times untimed, then ``repeats`` times timed."""
    for _ in range(warmup):
        fn()
    wall, cpu, result = [], [], None
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        result = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return Measurement(wall, cpu, result)


def measure_kernel(fn: Callable[[], object], repeats: int = 5, min_seconds: float = 0.1
                   ) -> Measurement:
    """Per-call time of a short kernel: each repeat runs it in a loop of >= ``min_seconds``."""
    fn()
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    loops = max(1, int(math.ceil(min_seconds / once)))
    wall, cpu = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(loops):
            fn()
        wall.append((time.perf_counter() - t0) / loops)
        cpu.append((time.process_time() - c0) / loops)
    return Measurement(wall, cpu)


def load_average() -> float:
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return float("nan")


class Recorder:
    """Rows of benchmark.csv, each stamped with the load average when it was recorded."""

    def __init__(self, log: Callable[[str], None] | None = None):
        self.rows: list[dict] = []
        self.log = log or (lambda message: None)

    def add(self, stage, variant, size_name, size, metric, value, unit, repeats=1, spread=None,
            note=""):
        row = {"stage": stage, "variant": variant, "size_name": size_name,
               "size": "" if size is None else size, "metric": metric,
               "value": float("nan") if value is None else float(value), "unit": unit,
               "repeats": int(repeats), "spread": "" if spread is None else round(float(spread), 4),
               "load": round(load_average(), 2), "note": note}
        self.rows.append(row)
        return row

    def timing(self, stage, variant, size_name, size, m: Measurement, note="", work=None,
               work_unit=None):
        """A 'seconds' row (median call) and, with ``work``, a throughput row (work / s)."""
        self.add(stage, variant, size_name, size, "seconds", m.median, "s", m.repeats, m.spread,
                 note)
        if work is not None:
            self.add(stage, variant, size_name, size, f"{work_unit}_per_s", work / m.median,
                     f"{work_unit}/s", m.repeats, m.spread, note)
        self.log(f"  {stage:15s} {variant:18s} {size_name}={size}: {m.median:.4g} s "
                 f"(spread {m.spread:.0%}, load {load_average():.2f})")

    def find(self, stage, metric, variant=None, size=None) -> list[dict]:
        return [r for r in self.rows if r["stage"] == stage and r["metric"] == metric
                and (variant is None or r["variant"] == variant)
                and (size is None or r["size"] == size)]


# -- machine -------------------------------------------------------------------------------------

def _openblas():
    """numpy's OpenBLAS (ctypes handle, symbol suffix) from the loaded libraries, or None."""
    try:
        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps
                            if "openblas" in line.lower() and ".so" in line})
    except OSError:
        return None
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix, suffix in (("scipy_openblas_", "64_"), ("scipy_openblas_", ""),
                               ("openblas_", "64_"), ("openblas_", "")):
            if hasattr(lib, f"{prefix}get_num_threads{suffix}"):
                return lib, prefix, suffix, path
    return None


def blas_threads(set_to: int | None = None) -> int | None:
    """numpy's BLAS thread count (set it first when ``set_to`` is given); None if unknown.

    threadpoolctl is not installed here, so OpenBLAS is asked directly: numpy's and torch's
    products must run on the same number of threads for their FLOP rates to compare.
    """
    found = _openblas()
    if found is None:
        return None
    lib, prefix, suffix, _ = found
    if set_to is not None:
        setter = getattr(lib, f"{prefix}set_num_threads{suffix}", None)
        if setter is not None:
            setter.argtypes = [ctypes.c_int]
            setter(int(set_to))
    return int(getattr(lib, f"{prefix}get_num_threads{suffix}")())


def machine_info(threads: int) -> dict:
    import torch

    cpu_model, mhz = "unknown", None
    try:
        text = Path("/proc/cpuinfo").read_text()
        match = re.search(r"^model name\s*:\s*(.+)$", text, re.M)
        cpu_model = match.group(1).strip() if match else cpu_model
        match = re.search(r"^cpu MHz\s*:\s*([\d.]+)$", text, re.M)
        mhz = float(match.group(1)) if match else None
        flags = re.search(r"^flags\s*:\s*(.+)$", text, re.M)
        simd = sorted({f for f in (flags.group(1).split() if flags else [])
                       if f in ("avx", "avx2", "fma", "avx512f", "avx512_bf16", "amx_tile")})
    except OSError:
        simd = []
    blas = {}
    try:
        deps = np.show_config(mode="dicts").get("Build Dependencies", {})
        blas = {key: deps.get("blas", {}).get(key) for key in ("name", "version",
                                                               "openblas configuration")}
    except Exception as error:  # the layout of show_config is not a stable API
        blas = {"error": str(error)}
    found = _openblas()
    if found is not None:
        lib, prefix, suffix, path = found
        core = getattr(lib, f"{prefix}get_corename{suffix}", None)
        if core is not None:
            core.restype = ctypes.c_char_p
            blas["corename"] = core().decode()
        blas["library"] = path
    blas["threads"] = blas_threads()
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    try:
        memory_gb = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 30, 1)
    except (ValueError, OSError):
        memory_gb = None
    try:
        uptime = subprocess.run(["uptime"], capture_output=True, text=True,
                                timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        uptime = ""
    import cv2
    import pycolmap
    return {
        "cpu_model": cpu_model, "cpu_mhz": mhz, "simd": simd, "logical_cpus": os.cpu_count(),
        "usable_cpus": affinity, "memory_gb": memory_gb, "platform": platform.platform(),
        "python": platform.python_version(), "numpy": np.__version__,
        "numpy_blas": blas, "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
        "torch_interop_threads": torch.get_num_interop_threads(),
        "torch_blas": "MKL" if torch.backends.mkl.is_available() else "unknown",
        "opencv": cv2.__version__, "opencv_threads": cv2.getNumThreads(),
        "pycolmap": pycolmap.__version__, "benchmark_threads": threads,
        "env": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                                "MKL_NUM_THREADS")},
        "load_average": list(os.getloadavg()), "uptime": uptime,
    }


def set_threads(threads: int) -> None:
    """Every compute library on ``threads`` threads (torch, numpy's BLAS, OpenCV)."""
    import cv2
    import torch
    torch.set_num_threads(threads)
    blas_threads(threads)
    cv2.setNumThreads(threads)


# -- the default config --------------------------------------------------------------------------

def _resolve(schema: dict, node: dict) -> dict:
    if "$ref" not in node:
        return node
    target = schema
    for part in node["$ref"].lstrip("#/").split("/"):
        target = target[part]
    merged = dict(target)
    merged.update({k: v for k, v in node.items() if k != "$ref"})
    merged["properties"] = {**target.get("properties", {}), **node.get("properties", {})}
    return merged


def fill_schema_defaults(config: dict, schema: dict) -> dict:
    """A copy of ``config`` with the schema's defaults of absent keys filled in (recursively
    through object properties and $refs), as Snakemake's ``validate(..., set_default=True)``."""
    def fill(value, node):
        node = _resolve(schema, node)
        if not isinstance(value, dict):
            return value
        for key, sub in node.get("properties", {}).items():
            sub = _resolve(schema, sub)
            if key not in value and "default" in sub:
                value[key] = copy.deepcopy(sub["default"])
            if key in value:
                value[key] = fill(value[key], sub)
        return value

    return fill(copy.deepcopy(config), schema)


def load_default_config(repo_root: str | os.PathLike) -> dict:
    """config/config.yaml with config/schema.yaml's defaults, as the workflow sees it."""
    import yaml
    root = Path(repo_root)
    paths = [root / "config" / "config.yaml", root / "config" / "schema.yaml"]
    for path in paths:
        if not path.is_file():
            raise BenchmarkError(f"{path}: not found (repo_root {root} must be the repository)")
    config, schema = (yaml.safe_load(p.read_text()) for p in paths)
    return fill_schema_defaults(config, schema)


def _entry_params(config: dict, section: str, name: str, repo_root: Path) -> dict:
    if name not in config.get(section, {}):
        raise BenchmarkError(f"config {section}: no entry {name!r}")
    params = {k: v for k, v in config[section][name].items() if k != "kind"}
    if isinstance(params.get("weights"), str) and not os.path.isabs(params["weights"]):
        # Config paths are relative to the repository root, where snakemake runs.
        params["weights"] = str(repo_root / params["weights"])
    return params


def _kind(config: dict, section: str, name: str) -> str:
    return config[section][name]["kind"]


# -- scene and shared helpers ----------------------------------------------------------------------

def make_scene(plan: Plan, folder: Path):
    from .kapture import read_kapture_dataset
    from .synthetic import SUBSETS, generate_scene
    summary = generate_scene(plan.scene, folder, seed=plan.scene_seed, n_mapping=plan.n_mapping,
                             n_query=plan.n_query, width=plan.width, height=plan.height)
    subsets = {s: f"subsets/{s}.txt" for s in SUBSETS[plan.scene]}
    return read_kapture_dataset(f"benchmark-{plan.scene}", folder, subsets), summary


def frustum_pairs(dataset, images, options: dict) -> list[tuple[str, str]]:
    from .frustum import select_pairs_by_frustum
    cams = [(im.name, dataset.camera_of(im).calibration_matrix(), im.rotation, im.tvec,
             (dataset.camera_of(im).width, dataset.camera_of(im).height)) for im in images]
    return [(a, b) for a, b, _ in select_pairs_by_frustum(
        cams, far=options["far_m"], min_radius=options["min_radius_m"],
        top_n_per_image=options["top_n_per_image"])]


def verify_database_pairs(dataset, features, matches, max_error_px: float):
    """Set ``matches.inlier`` as the workflow's match job does (database pairs only)."""
    from .verification import verify_pairs_with_known_poses
    matches.inlier, _ = verify_pairs_with_known_poses(dataset, features, matches, max_error_px)
    return matches


# -- stages --------------------------------------------------------------------------------------

def clear_descriptor_caches() -> int:
    """Empty the in-process per-image caches of the global descriptors (densevlad's VLADs,
    the CNN's feature maps): a repeat must encode its images, not find them cached."""
    from . import global_descriptors
    from .global_descriptors._common import ArrayCache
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
                      threads: int, seed: int) -> None:
    from .global_descriptors import encode_images, fit_descriptor
    fit_paths = [im.path for im in dataset.mapping[:plan.descriptor_fit_images]]
    pool = [im.path for im in dataset.queries + dataset.mapping]
    for name in DESCRIPTOR_KINDS:
        kind = _kind(config, "descriptors", name)
        params = {**_entry_params(config, "descriptors", name, repo_root),
                  **plan.descriptor_overrides.get(name, {})}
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


def bench_local_features(rec: Recorder, plan: Plan, config: dict, dataset, repo_root: Path,
                         threads: int) -> None:
    from .local_features import check_weights, extract_features
    images = dataset.queries + dataset.mapping
    for name in FEATURE_NAMES:
        if name not in config["features"]:
            rec.add("local_features", name, "images", None, "images_per_s", None, "images/s",
                    0, note="skipped: not defined in the default config")
            continue
        kind = _kind(config, "features", name)
        params = {**_entry_params(config, "features", name, repo_root),
                  **plan.feature_overrides.get(name, {})}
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
        rec.add("local_features", name, "images", n, "keypoints_per_image",
                float(np.mean(counts)), "keypoints", note=note)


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
    set_threads(threads)
    numpy_m = measure_kernel(lambda: np.matmul(a, b.T, out=out), repeats)
    ta, tb, tout = torch.from_numpy(a), torch.from_numpy(b), torch.empty(n0, n1)
    with torch.inference_mode():
        torch_m = measure_kernel(lambda: torch.matmul(ta, tb.T, out=tout), repeats)
    return {"numpy": numpy_m, "torch": torch_m}


def bench_matching(rec: Recorder, plan: Plan, config: dict, features, pairs, threads: int
                   ) -> dict:
    from .matching import canonical_unique_pairs, match_pairs
    opts = config["matching"]
    pairs = canonical_unique_pairs(pairs)
    if len(pairs) < plan.match_pairs[-1]:
        raise BenchmarkError(f"matching: the scene has {len(pairs)} frustum pairs, the plan asks "
                             f"for {plan.match_pairs[-1]}; lower Plan.match_pairs")

    def run(selected):
        return match_pairs(features, selected, ratio=opts["ratio"], batch_size=opts["batch_size"],
                           threads=threads)

    run(pairs[:plan.match_pairs[0]])
    note = f"ratio {opts['ratio']}, batch_size {opts['batch_size']}, SIFT"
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
               "matches_per_pair": len(m.result.matches) / n, "repeats": m.repeats}
    rec.add("matching", "match_pairs", "pairs", out["pairs"], "keypoints_per_image",
            (out["mean_n0"] + out["mean_n1"]) / 2, "keypoints", note=f"D = {out['dim']}")
    rec.add("matching", "match_pairs", "pairs", out["pairs"], "matches_per_pair",
            out["matches_per_pair"], "matches")
    # The products at the same FLOP count per pair: a square (s, D) x (D, s) with
    # s^2 = mean(N0 N1); and at the stacked width the matcher multiplies at once.
    side, dim = out["side"], out["dim"]
    shapes = {"pair": (side, side), f"stacked x{opts['batch_size']}":
              (side, side * opts["batch_size"])}
    for label, (n0, n1) in shapes.items():
        rates = matmul_rates(n0, n1, dim, threads)
        for lib, m in rates.items():
            rec.add("matching", f"{lib}-f32 {label}", "shape", f"{n0}x{dim}x{n1}", "gflops",
                    2.0 * n0 * n1 * dim / m.median / 1e9, "GFLOP/s", m.repeats, m.spread,
                    note=f"{lib} float32 product, {threads} thread(s)")
            out[f"{lib}_{label}_gflops"] = 2.0 * n0 * n1 * dim / m.median / 1e9
    out["matching_gflops"] = out["flops"] / out["seconds"] / 1e9
    return out


def bench_retrieval(rec: Recorder, plan: Plan, config: dict, seed: int) -> None:
    from .retrieval import rank_database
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


def _build_map(dataset, features, images, config, threads, work_dir, parts):
    from .matching import match_pairs
    from .sfm import triangulate_known_poses
    g, mo = config["global_map"], config["matching"]
    t0 = time.perf_counter()
    pairs = frustum_pairs(dataset, images, g)
    t1 = time.perf_counter()
    matches = match_pairs(features, pairs, ratio=mo["ratio"], batch_size=mo["batch_size"],
                          threads=threads)
    t2 = time.perf_counter()
    verify_database_pairs(dataset, features, matches, mo["max_sampson_error_px"])
    t3 = time.perf_counter()
    options = {"min_tri_angle_deg": g["min_triangulation_angle_deg"],
               "max_reproj_error_px": g["max_reprojection_error_px"], "num_threads": threads}
    model = triangulate_known_poses(dataset, None, features, matches, pairs, work_dir, options)
    t4 = time.perf_counter()
    for key, value in (("pairs", t1 - t0), ("matching", t2 - t1), ("verification", t3 - t2),
                       ("triangulation", t4 - t3)):
        parts.setdefault(key, []).append(value)
    return model, len(pairs)


def bench_map_building(rec: Recorder, plan: Plan, config: dict, dataset, features, threads: int,
                       work_dir: Path):
    model = None
    _build_map(dataset, features, dataset.mapping[:plan.map_sizes[0]], config, threads,
               work_dir, {})
    for n in plan.map_sizes:
        parts: dict[str, list] = {}
        m = measure(lambda: _build_map(dataset, features, dataset.mapping[:n], config, threads,
                                       work_dir, parts), plan.repeats, 0)
        model, n_pairs = m.result
        note = "frustum pairs + match_pairs + pose verification + triangulate_known_poses"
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
        rec.log(f"    parts: " + ", ".join(f"{k} {statistics.median(v):.3g} s"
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


def bench_localization(rec: Recorder, plan: Plan, config: dict, dataset, features, model,
                       s_per_pair: float, threads: int, work_dir: Path) -> dict:
    from .features_io import canonical_pair
    from .localize import localize_with_global_map, localize_with_local_model
    from .matching import match_pairs
    from .retrieval import oracle_scores, rank_scores
    from .sfm import MapIndex

    mo = config["matching"]
    k_max = max(plan.loc_ks + (plan.loc_queries_k,))
    n_max = max(plan.loc_queries + (plan.loc_k_queries,))
    queries = interleaved_queries(dataset)[:n_max]
    # Retrieval by the pose oracle: the benchmark times localization, and a fixed, mostly
    # localizable ranking keeps the work per query representative (PnP on real inliers).
    indices, _ = rank_scores(oracle_scores(dataset, "pose"), k_max)
    retrieved = {q.name: [dataset.mapping[j].name for j in indices[qi, :k_max]]
                 for qi, q in enumerate(queries)}

    def needed(task, names, k):
        out = set()
        for q in names:
            top = retrieved[q][:k]
            out.update(canonical_pair(q, d) for d in top)
            if task == "task2a":
                out.update(canonical_pair(a, b) for i, a in enumerate(top) for b in top[i + 1:])
        return out

    all_pairs = sorted(needed("task2a", retrieved, k_max))
    t0 = time.perf_counter()
    matches = match_pairs(features, all_pairs, ratio=mo["ratio"], batch_size=mo["batch_size"],
                          threads=threads)
    verify_database_pairs(dataset, features, matches, mo["max_sampson_error_px"])
    rec.add("task2a", "setup: matching", "pairs", len(all_pairs), "seconds",
            time.perf_counter() - t0, "s", 1,
            note="one run: the query and top-k pairs both tasks use (not part of s/query)")
    t0 = time.perf_counter()
    index = MapIndex.from_reconstruction(model)
    rec.add("task2b", "setup: map index", "database images", len(dataset.mapping), "seconds",
            time.perf_counter() - t0, "s", 1, note="one run per map")

    base = {"seed": config["seed"]}
    opts_b = {**{k: v for k, v in config["task2b"].items()}, **base}
    g = config["global_map"]
    opts_a = {**config["task2a"], **base, "work_dir": str(work_dir),
              "triangulation": {"min_tri_angle_deg": g["min_triangulation_angle_deg"],
                                "max_reproj_error_px": g["max_reprojection_error_px"]}}

    def run(task, n, k):
        results = []
        for q in queries[:n]:
            top = retrieved[q.name][:k]
            camera = dataset.camera_of(q)
            if task == "task2b":
                r = localize_with_global_map(q.name, features[q.name], camera, top, index,
                                             features, matches, opts_b)
            else:
                r = localize_with_local_model(q.name, features[q.name], camera, top, features,
                                              dataset, matches, matches, opts_a)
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
    return per_query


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
                              timeout=timeout_s)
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
    jobs = re.search(r"^total\s+(\d+)\s*$", outcome["out"] + outcome["err"], re.M)
    n_jobs = int(jobs.group(1)) if jobs else None
    rec.timing("snakemake", "-n all", "jobs", n_jobs, m,
               note=f"{' '.join(command[1:])} in {repo_root}: parse + DAG of the default config "
                    f"({n_jobs} jobs to run given the results present); process start included")
    return m.median


def check_targets(rec: Recorder, matching: dict | None, per_query: dict | None,
                  snakemake_s: float | None, ks) -> list[dict]:
    """Rows of the three targets (stage 'target'); returns [{target, value, limit, met}]."""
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
            f"matching {matching['matching_gflops']:.1f} GFLOP/s vs numpy float32 "
            f"{matching['numpy_pair_gflops']:.1f} GFLOP/s at {matching['side']}x"
            f"{matching['dim']}x{matching['side']} (torch.matmul "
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
    if snakemake_s is not None:
        add("c_snakemake_dry_run", "-n all", None, snakemake_s, "s", TARGET_SNAKEMAKE_S,
            snakemake_s < TARGET_SNAKEMAKE_S, f"median {snakemake_s:.2f} s; target < "
                                              f"{TARGET_SNAKEMAKE_S} s")
    else:
        add("c_snakemake_dry_run", "-n all", None, None, "s", TARGET_SNAKEMAKE_S, None,
            "not measured (see the snakemake row)")
    return targets


# -- output --------------------------------------------------------------------------------------

def write_csv(rows: list[dict], path: str | os.PathLike) -> None:
    from .io_utils import atomic_path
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


def plot_benchmark(csv_path: str | os.PathLike, png_path: str | os.PathLike,
                   pdf_path: str | os.PathLike, machine: dict | None = None):
    """The scaling curves, one log-log panel per stage; returns the matplotlib Figure.

    The panel titles are also written into the files' metadata (PNG 'Description', PDF
    'Subject'), so that a reader can check which panels a file holds without the CSV.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker
    from .io_utils import atomic_path

    rows = read_csv(csv_path)
    cols = 4
    nrows = math.ceil(len(PANELS) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.6 * nrows), squeeze=False)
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
                     f"({machine.get('usable_cpus')} CPUs, {machine.get('benchmark_threads')} "
                     f"thread(s), load {machine.get('load_average', [float('nan')])[0]:.2f})",
                     fontsize=11)
    fig.tight_layout()
    description = "panels: " + "; ".join(panel_titles())
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, format="png", dpi=110,
                    metadata={"Title": "locbench benchmark", "Description": description})
    with atomic_path(pdf_path) as tmp:
        fig.savefig(tmp, format="pdf",
                    metadata={"Title": "locbench benchmark", "Subject": description})
    plt.close(fig)
    return fig


def summary_table(rows: list[dict]) -> str:
    """The rows a reader wants first: throughputs, per-query costs, the targets."""
    def fmt(value):
        if value in ("", None) or (isinstance(value, float) and math.isnan(value)):
            return "-"
        value = float(value)
        return f"{value:.4g}"

    keep_metrics = {"images_per_s", "pairs_per_s", "gflops", "queries_per_s", "s_per_100_images",
                    "s_per_query", "seconds", "fit_seconds", "localized_fraction"}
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


# -- the run -------------------------------------------------------------------------------------

def run_benchmark(out_dir: str | os.PathLike, quick: bool = False, threads: int = 1,
                  repo_root: str | os.PathLike | None = None, seed: int | None = None,
                  snakemake: bool = True, log: Callable[[str], None] | None = print,
                  plan: Plan | None = None) -> dict:
    """Run every stage once (each timing: warm-up + median of repeats) and write
    ``out_dir/benchmark.csv``, ``benchmark.png``, ``benchmark.pdf`` and ``machine.json``.

    Returns {"csv", "png", "pdf", "machine" (paths), "targets", "summary", "seconds",
    "machine_info"}. ``seed``
    defaults to the config's; the scene has its own (Plan.scene_seed).
    """
    import torch
    from .local_features import extract_features

    started = time.perf_counter()
    log = log or (lambda message: None)
    threads = int(threads)
    if threads < 1:
        raise BenchmarkError(f"threads must be >= 1, got {threads}")
    repo_root = Path(repo_root) if repo_root else Path(__file__).resolve().parents[3]
    plan = plan or (QUICK_PLAN if quick else FULL_PLAN)
    plan.check()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = load_default_config(repo_root)
    seed = int(config["seed"] if seed is None else seed)
    set_threads(threads)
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

    targets = []
    with tempfile.TemporaryDirectory(prefix="locbench-benchmark.") as tmp:
        tmp = Path(tmp)
        log(f"scene: {plan.scene}, {plan.n_mapping} mapping + {plan.n_query} query images, "
            f"{plan.width}x{plan.height}")
        t0 = time.perf_counter()
        dataset, _ = make_scene(plan, tmp / "scene")
        rec.add("setup", "generate_scene", "images", plan.n_mapping + plan.n_query, "seconds",
                time.perf_counter() - t0, "s", note=f"{plan.scene} seed {plan.scene_seed}, one run")

        log("descriptors")
        bench_descriptors(rec, plan, config, dataset, repo_root, threads, seed)
        log("local features")
        bench_local_features(rec, plan, config, dataset, repo_root, threads)

        images = dataset.mapping + dataset.queries
        sift = _entry_params(config, "features", "sift", repo_root)
        t0 = time.perf_counter()
        features = extract_features("sift", sift, [im.path for im in images],
                                    [im.name for im in images], threads=threads)
        rec.add("setup", "sift all images", "images", len(images), "seconds",
                time.perf_counter() - t0, "s", note="one run: features of the later stages")

        log("matching")
        map_pairs = frustum_pairs(dataset, dataset.mapping, config["global_map"])
        matching = bench_matching(rec, plan, config, features, map_pairs, threads)
        log("retrieval")
        bench_retrieval(rec, plan, config, seed)
        log("map building")
        model = bench_map_building(rec, plan, config, dataset, features, threads, tmp / "maps")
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
    rec.add("machine", "total", "", None, "benchmark_seconds", machine["seconds"], "s")

    paths = {"csv": out / "benchmark.csv", "png": out / "benchmark.png",
             "pdf": out / "benchmark.pdf", "machine": out / "machine.json"}
    write_csv(rec.rows, paths["csv"])
    from .io_utils import atomic_write_text
    atomic_write_text(paths["machine"], json.dumps(machine, indent=1, default=str) + "\n")
    plot_benchmark(paths["csv"], paths["png"], paths["pdf"], machine)
    summary = summary_table(read_csv(paths["csv"]))
    return {**{k: str(v) for k, v in paths.items()}, "targets": targets, "summary": summary,
            "seconds": machine["seconds"], "machine_info": machine}
