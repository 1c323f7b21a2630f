"""What the paper's grid (config/paper.yaml) costs: CPU-hours and peak memory of each stage on
each dataset, projected from this run's measurements and the datasets' sizes.

Every row says how it was projected (the ``assumption`` column). CPU time is the measured rate
of the same library code scaled by the work that drives it (products of keypoints for matching,
pixels for features, queries x database x dim for retrieval, ...); peak memory is the measured
baseline child (the imports) plus the measured increment of the stage's largest run scaled by
the quantity that holds that stage's memory. Matching of retrieval pairs is likely an upper bound:
queries share their pairs as much as on the harness's small scene, where fewer queries per place
share fewer.
"""
from __future__ import annotations

import copy
import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from locbench.infra.io_utils import atomic_path, atomic_write_text
from locbench.wiring.stage_options import stage_options

from .plan import PAPER_CONFIG, PAPER_DATASETS, PerfError

PROJECTION_COLUMNS = ("stage", "dataset", "jobs", "cpu_hours", "peak_memory_gb", "assumption")
GB = 1e9
MATCH_BYTES = 21  # one match in memory: two int64 indices, a float32 score, a bool inlier
# Global descriptor dimensions of the paper's precomputed features (the kapture downloader's
# files; not readable before the download): AP-GeM and DELG 2048, DenseVLAD and NetVLAD 4096.
PRECOMPUTED_DIMS = {"apgem": 2048, "delg": 2048, "densevlad": 4096, "netvlad": 4096}
DEFAULT_DESCRIPTOR_DIM = 4096
# Precomputed local features (D2-Net from the kapture tools): no budget in the config, keypoints
# unknown before the import. Assumed 10,000 per image, 512-d.
PRECOMPUTED_KEYPOINTS = 10000
PRECOMPUTED_FEATURE_DIM = 512
FEATURE_DIMS = {"sift": 128, "r2d2": 128, "aliked": 128, "disk": 128}


def load_paper_config(repo_root: Path, config: dict) -> dict:
    """config/paper.yaml merged over the default key by key (as ``--configfile`` merges it) and
    validated against the schema."""
    import yaml
    from snakemake.exceptions import WorkflowError
    from snakemake.utils import update_config, validate

    path = repo_root / PAPER_CONFIG
    if not path.is_file():
        raise PerfError(f"{path}: not found (the paper grid's configuration)")
    merged = copy.deepcopy(config)
    update_config(merged, yaml.safe_load(path.read_text()))
    try:
        validate(merged, str(repo_root / "config" / "schema.yaml"))
    except WorkflowError as error:  # it holds the schema's message
        raise PerfError(f"{path}: does not validate against config/schema.yaml: {error}")
    unknown = [d for d in merged["grid"]["datasets"] if d not in PAPER_DATASETS]
    if unknown:
        raise PerfError(f"{path}: grid.datasets names {unknown}, whose sizes the harness does "
                        f"not know (tools/perf/plan.py PAPER_DATASETS: {sorted(PAPER_DATASETS)})")
    return merged


@dataclass
class Measured:
    """This run's numbers the projection scales (all from the same run)."""
    harness_size: tuple  # (width, height) of the harness's images
    descriptors: dict  # bench_descriptors: kind name -> {s_per_image, dim, ...}
    features: dict  # bench_local_features: name -> {s_per_image, keypoints, dim, params, ...}
    matching: dict  # bench_matching
    retrieval: dict  # bench_retrieval
    map: dict  # {images, triangulation_s, matches, keypoints}
    per_query: dict  # (task, k) -> s/query (matches precomputed)
    job_cost: dict  # task -> jobs.JobCost
    memory: dict  # stage -> memory.PeakMemory ("baseline" included)
    drivers: dict  # stage -> the measured value of the quantity that drives its memory
    pairs_per_image: dict  # paper dataset -> frustum pairs per image on the harness scene
    r2d2_keypoints: float | None = None  # R2D2 per image at the paper's budget (Strecha)
    retrieval_unique_fraction: float = 1.0  # new pairs / pairs the harness's queries ask for
    notes: list = field(default_factory=list)


# -- the per-unit models -----------------------------------------------------------------------

def _level_pixels(kind: str, params: dict, size: tuple) -> float:
    """Pixels a feature's network or pyramid processes per image of ``size`` (w, h)."""
    width, height = size
    if kind == "r2d2":
        from locbench.local_features.r2d2 import check_params, pyramid_scales

        p = check_params(params)
        return sum((s * width) * (s * height)
                   for s in pyramid_scales(height, width, p["min_size"], p["max_size"]))
    max_side = params.get("max_side") or 0
    scale = min(1.0, max_side / max(width, height)) if max_side else 1.0
    return width * height * scale * scale


def paper_keypoints(name: str, entry: dict, measured: Measured) -> tuple[float, int, str]:
    """(keypoints per image, descriptor dim, why) of a paper feature."""
    kind = entry["kind"]
    if kind == "precomputed":
        return (PRECOMPUTED_KEYPOINTS, PRECOMPUTED_FEATURE_DIM,
                f"{PRECOMPUTED_KEYPOINTS} keypoints/image, D {PRECOMPUTED_FEATURE_DIM} (assumed)")
    budget = entry.get("max_keypoints")
    dim = FEATURE_DIMS.get(kind, 128)
    if kind == "r2d2" and measured.r2d2_keypoints is not None:
        why = (f"{measured.r2d2_keypoints:.0f} keypoints/image (R2D2 at these parameters on "
               f"Strecha; budget {budget})")
        return measured.r2d2_keypoints, dim, why
    if budget is None:
        return 2048.0, dim, "2048 keypoints/image (no budget; assumed)"
    return float(budget), dim, f"{budget} keypoints/image (the budget, taken as reached)"


def _fit_k(per_query: dict, task: str, ks) -> tuple[list[float], str]:
    """Non-negative coefficients of s/query(k) through the measured ks: Task 2b a + b k (k
    images' matches), Task 2a a + b k + c k(k-1)/2 (its local model also triangulates the
    pairs among the k). The least-squares fit over every subset of the terms, the best one
    without a negative coefficient: a noisy negative slope becomes 0, never a cost that
    falls with k."""
    from itertools import combinations

    import numpy as np

    ks = sorted(ks)
    y = np.array([per_query[task, k] for k in ks])
    k = np.array(ks, float)
    terms = [np.ones_like(k), k] + ([k * (k - 1) / 2] if task == "task2a" else [])
    names = ["a", "b k", "c k(k-1)/2"]
    best = None
    for size in range(1, min(len(terms), len(ks)) + 1):
        for chosen in combinations(range(len(terms)), size):
            coef = np.linalg.lstsq(np.stack([terms[i] for i in chosen], axis=1), y,
                                   rcond=None)[0]
            if (coef < 0).any():
                continue
            error = float(np.sum((np.stack([terms[i] for i in chosen], axis=1) @ coef - y) ** 2))
            if best is None or error < best[0] - 1e-18:
                best = (error, chosen, coef)
    _, chosen, coef = best
    full = [0.0] * len(terms)
    for i, c in zip(chosen, coef):
        full[i] = float(c)
    return full, " + ".join(names[i] for i in chosen) + f" fitted at k = {ks}, coefficients >= 0"


def _s_per_query(coef, k) -> float:
    terms = [1.0, k, k * (k - 1) / 2]
    return float(sum(c * t for c, t in zip(coef, terms)))


# What the code holds, per unit (bytes): the memory a stage adds as the paper's sizes grow.
OBSERVATION_BYTES = 48  # one keypoint of a map image in pycolmap's reconstruction (assumed)
FEATURE_CACHE_IMAGES = 256  # LocalFeatureReader's cache (images)
DESCRIPTOR_CACHE_BYTES = 2 ** 30  # match_pairs' descriptor cache bound


def retrieval_bytes(n: float, q: float, dim: float, chunk: float) -> float:
    """Both descriptor sets (float32) and one block of similarities (float32) with its top-k
    selection's int64 indices."""
    return 4.0 * (n + q) * dim + 12.0 * min(chunk, q) * n


def matching_bytes(block: float, images: float, kp: float, dim: float, matches: float) -> float:
    """The similarity block, the descriptor cache, and the shard's matches."""
    cache = min(DESCRIPTOR_CACHE_BYTES, images * kp * dim * 4.0)
    return 4.0 * block + cache + MATCH_BYTES * matches


def held_bytes(matches: float, map_keypoints: float, images: float, kp: float, dim: float,
               copies: int = 1) -> float:
    """Matches held (``copies``: merge_matches builds one array while the shards are alive),
    the map's keypoints, and the features file's cache."""
    cache = min(FEATURE_CACHE_IMAGES, images) * kp * (4.0 * dim + 12.0)
    return copies * MATCH_BYTES * matches + OBSERVATION_BYTES * map_keypoints + cache


def _grown(measured: Measured, stage: str, paper_bytes: float, measured_bytes: float) -> float:
    """Peak of a paper job: baseline + the stage's measured increment + what the code holds
    beyond the measured run (the analytic bytes above, never less than measured)."""
    m = measured.memory.get(stage)
    if m is None:
        return float("nan")
    return measured.memory["baseline"].peak_bytes + m.increment_bytes + max(
        0.0, paper_bytes - measured_bytes)


# -- the projection ------------------------------------------------------------------------------

@dataclass
class Row:
    stage: str
    dataset: str
    jobs: int
    cpu_hours: float
    peak_memory_gb: float
    assumption: str


@dataclass
class _Grid:
    """One dataset of the paper grid, with what every stage's projection needs."""
    paper: dict
    measured: Measured
    dataset: str
    n: int
    q: int
    size: object  # PaperDataset
    descriptors: list
    features: list
    kps: dict  # feature -> (keypoints, dim, why)
    map_pairs: float
    pairs_per_image: float
    shard_pairs: float  # one descriptor's retrieval shard
    query_k: int
    local_k: int
    task2: list
    rows: list

    def add(self, stage, jobs, seconds, peak, assumption):
        self.rows.append(Row(stage, self.dataset, int(jobs), seconds / 3600.0, peak / GB,
                             assumption))

    @property
    def base(self) -> float:
        return self.measured.memory["baseline"].peak_bytes

    @property
    def matched_fraction(self) -> float:
        """Matches per pair / keypoints per image of the harness's frustum pairs."""
        m = self.measured.matching
        return m["matches_per_pair"] / ((m["mean_n0"] + m["mean_n1"]) / 2)


def retrieval_shard_pairs(n_db: int, n_query: int, query_k: int, local_k: int,
                          unique_fraction: float) -> float:
    """One descriptor's new retrieval pairs: each query with its top ``query_k`` (always new:
    the query differs) plus the database pairs among its top ``local_k`` that are new
    (``unique_fraction`` of those asked), capped by the n_db choose 2 database pairs there
    are (Baidu: 689 database images allow 237,016, where 2,292 queries ask 2.8M)."""
    database = min(n_db * (n_db - 1) / 2,
                   n_query * local_k * (local_k - 1) / 2 * unique_fraction)
    return n_query * query_k + database


def project_paper_grid(paper: dict, measured: Measured) -> list[Row]:
    """One row per stage and dataset of the paper's grid."""
    grid = paper["grid"]
    tasks = grid.get("tasks", ["task1", "task2a", "task2b"])
    task2 = [t for t in ("task2a", "task2b") if t in tasks]
    retrieval_pairs = stage_options("retrieval_pairs", paper)
    query_k, local_k = retrieval_pairs["query_k"], retrieval_pairs["local_sfm_k"]
    rows: list[Row] = []
    for dataset in grid["datasets"]:
        size = PAPER_DATASETS[dataset]
        ppi = measured.pairs_per_image[dataset]
        top_n = stage_options("map_pairs", paper, dataset)["options"].top_n_per_image
        if top_n:  # each image's top n pairs: n (all mutual) to 2n (none) per image
            ppi = max(ppi, float(top_n))
        g = _Grid(paper, measured, dataset, size.n_mapping, size.n_query, size,
                  list(grid["descriptors"]), list(grid["features"]),
                  {f: paper_keypoints(f, paper["features"][f], measured)
                   for f in grid["features"]},
                  size.n_mapping * ppi / 2, ppi,
                  retrieval_shard_pairs(size.n_mapping, size.n_query, query_k, local_k,
                                        measured.retrieval_unique_fraction),
                  query_k, local_k, task2, rows)
        _descriptors(g)
        _local_features(g)
        _matching(g)
        _retrieval(g)
        if "task2b" in task2:
            _global_map(g)
        for task in task2:
            _task2(g, task)
        if "task1" in tasks:
            _task1(g)
    return rows


def _dim(name: str) -> int:
    return PRECOMPUTED_DIMS.get(name, DEFAULT_DESCRIPTOR_DIM)


def _descriptors(g: _Grid) -> None:
    """The paper's descriptors are the authors' files: imported, not computed."""
    seconds, peak, why = 0.0, g.base, []
    for d in g.descriptors:
        entry = g.paper["descriptors"][d]
        held = (g.n + g.q) * _dim(d) * 4.0
        if entry["kind"] == "precomputed":
            why.append(f"{d}: precomputed, imported (reading not measured)")
            peak = max(peak, g.base + held)
        elif entry["kind"] in g.measured.descriptors:
            rate = g.measured.descriptors[entry["kind"]]["s_per_image"]
            seconds += (g.n + g.q) * rate
            mem = g.measured.memory.get("descriptors")
            peak = max(peak, g.base + (mem.increment_bytes if mem else 0) + held)
            why.append(f"{d}: {rate:.3g} s/image as measured")
        else:  # left out of the sum, said in the row
            why.append(f"{d}: kind {entry['kind']} not measured by the harness, not included")
    g.add("descriptors", len(g.descriptors), seconds, peak,
          "; ".join(why) + "; memory: imports + (db + queries) x dim x 4 B")


def _local_features(g: _Grid) -> None:
    """Every image's features; the stage holds them all until it writes the file."""
    seconds, peak, why = 0.0, 0.0, []
    for f in g.features:
        entry = g.paper["features"][f]
        kp, dim, _ = g.kps[f]
        held = (g.n + g.q) * kp * (4 * dim + 12)
        if entry["kind"] == "precomputed":
            why.append(f"{f}: precomputed, imported (not measured)")
            peak = max(peak, g.base + held)
            continue
        got = g.measured.features.get(entry["kind"])
        if got is None:  # left out of the sum (no weights here), said in the row
            why.append(f"{f}: kind {entry['kind']} not measured in this run, not included")
            peak = max(peak, g.base + held)
            continue
        params = {k: v for k, v in entry.items() if k != "kind"}
        ref = _level_pixels(got["kind"], got["params"], g.measured.harness_size)
        ratio_m = _level_pixels(got["kind"], params, g.size.mapping_size) / ref
        ratio_q = _level_pixels(got["kind"], params, g.size.query_size) / ref
        seconds += got["s_per_image"] * (g.n * ratio_m + g.q * ratio_q)
        mem = g.measured.memory.get(f"local_features:{entry['kind']}")
        net = 0.0
        if mem is not None:
            held_measured = got["images"] * got["keypoints"] * (4 * got["dim"] + 12)
            net = max(0.0, mem.increment_bytes - held_measured) * max(ratio_m, ratio_q)
        peak = max(peak, g.base + net + held)
        why.append(f"{f}: {got['s_per_image']:.3g} s/image x pixels processed "
                   f"({ratio_m:.2f}x db, {ratio_q:.2f}x query images)")
    g.add("local_features", len(g.features), seconds, peak,
          "; ".join(why) + "; memory: imports + network x pixels + every image's features, "
          "held until written (images x keypoints x (4 D + 12) B)")


def _matching(g: _Grid) -> None:
    """The map's frustum pairs, then each descriptor's retrieval shard."""
    from locbench.matching.mutual_nn import row_chunks, stack_partners

    m = g.measured.matching
    rate = m["matching_gflops"] * 1e9
    measured_bytes = matching_bytes(**g.measured.drivers["matching"])
    for stage, pairs, per_feature, how in (
            ("matching (map pairs)", g.map_pairs, 1,
             (f"{g.pairs_per_image:.1f} frustum pairs/image (the harness scene under this "
              "dataset's map_pairs)")),
            ("matching (retrieval pairs)", g.shard_pairs, len(g.descriptors),
             (f"per descriptor {g.q} queries x ({g.query_k} + {g.local_k}x{g.local_k - 1}/2) "
              f"pairs x {g.measured.retrieval_unique_fraction:.2f}, the share of new pairs "
              "among the harness queries' (the paper's queries, more per place, share more: "
              "likely an upper bound)"))):
        seconds, peak, why = 0.0, 0.0, []
        for f in g.features:
            kp, dim, kp_why = g.kps[f]
            seconds += per_feature * pairs * 2.0 * kp * kp * dim / rate
            n = max(1, round(kp))
            cols = n * next(stack_partners(n, [n] * m["batch_size"], m["batch_size"]))
            block = cols * max(stop - start for start, stop in row_chunks(n, cols))
            paper_bytes = matching_bytes(block, g.n + g.q, kp, dim,
                                         pairs * g.matched_fraction * kp)
            peak = max(peak, _grown(g.measured, "matching", paper_bytes, measured_bytes))
            why.append(f"{f}: {kp_why}")
        g.add(stage, per_feature * len(g.features), seconds, peak,
              f"{pairs:.4g} pairs per job; {how}; 2 N^2 D per pair at the matcher's "
              f"{rate / 1e9:.1f} GFLOP/s; " + "; ".join(why)
              + f"; memory: measured + 4 B x block (BLOCK_ENTRIES, or MIN_CHUNK_ROWS rows of a wider pair) + descriptor cache "
                f"(<= 1 GiB) + the shard's matches ({g.matched_fraction:.2f} x keypoints per "
                f"pair, {MATCH_BYTES} B each); two-view RANSAC of query pairs not included")


def _retrieval(g: _Grid) -> None:
    r = g.measured.retrieval
    rate = r["gflops"] * 1e9
    measured_bytes = retrieval_bytes(r["database"], r["queries"], r["dim"], r["chunk_size"])
    seconds, peak = 0.0, 0.0
    for d in g.descriptors:
        seconds += 2.0 * g.q * g.n * _dim(d) / rate
        peak = max(peak, _grown(g.measured, "retrieval",
                                retrieval_bytes(g.n, g.q, _dim(d), r["chunk_size"]),
                                measured_bytes))
    g.add("retrieval", len(g.descriptors), seconds, peak,
          f"2 Q N D at rank_database's {rate / 1e9:.1f} GFLOP/s (D: "
          + ", ".join(f"{d} {_dim(d)}" for d in g.descriptors)
          + "); memory: measured + 4 B x (N + Q) D + 12 B x chunk x N")


def _global_map(g: _Grid) -> None:
    """Triangulation of the map's matches (their matching is counted above)."""
    mp = g.measured.map
    measured_work = mp["matches"] + mp["images"] * mp["keypoints"]
    measured_bytes = held_bytes(mp["matches"], mp["images"] * mp["keypoints"], mp["images"],
                                mp["keypoints"], 128)
    seconds, peak = 0.0, 0.0
    for f in g.features:
        kp, dim, _ = g.kps[f]
        matches = g.map_pairs * g.matched_fraction * kp
        seconds += mp["triangulation_s"] * (matches + g.n * kp) / measured_work
        peak = max(peak, _grown(g.measured, "map_building",
                                held_bytes(matches, g.n * kp, g.n, kp, dim), measured_bytes))
    g.add("global_map", len(g.features), seconds, peak,
          f"triangulation {mp['triangulation_s']:.3g} s at {mp['images']} images x (map matches "
          f"+ db keypoints) ratio; memory: measured + the map's matches ({MATCH_BYTES} B) + "
          f"{OBSERVATION_BYTES} B per db keypoint (assumed) + the features cache")


def _task2(g: _Grid, task: str) -> None:
    """Every query at each k; one job per descriptor x feature serves every k."""
    measured = g.measured
    coef, fit = _fit_k(measured.per_query, task, [k for t, k in measured.per_query if t == task])
    sift_kp = (measured.matching["mean_n0"] + measured.matching["mean_n1"]) / 2
    jobs = len(g.descriptors) * len(g.features)
    chain = len(g.descriptors)  # the last descriptor's job reads every shard
    d = measured.drivers[task]
    measured_bytes = held_bytes(d["matches"], d["map_keypoints"], d["images"], d["kp"], 128,
                                copies=2)
    peak = 0.0
    for f in g.features:
        kp, dim, _ = g.kps[f]
        matches = (g.map_pairs + chain * g.shard_pairs) * g.matched_fraction * kp
        map_kp = g.n * kp if task == "task2b" else 0.0
        peak = max(peak, _grown(measured, task, held_bytes(matches, map_kp, g.n + g.q, kp, dim,
                                                           copies=2), measured_bytes))
    for k in g.paper["grid"]["k"][task]:
        seconds = sum(g.q * _s_per_query(coef, k) * g.kps[f][0] / sift_kp
                      for f in g.features) * len(g.descriptors)
        g.add(f"{task} k={k}", jobs, seconds, peak,
              f"{g.q} queries x s/query ({fit}) x keypoints / {sift_kp:.0f}, per descriptor x "
              f"feature; memory (one job, every k): measured + 2 x {MATCH_BYTES} B per match "
              f"held (map + {chain} retrieval shards, merged)"
              + (f" + {OBSERVATION_BYTES} B per map keypoint" if task == "task2b" else "")
              + " + the features cache")
    cost = measured.job_cost[task]
    g.add(f"{task} fixed cost", jobs, jobs * cost.fixed_s, peak,
          f"{cost.fixed_s:.2f} s per job (imports {cost.import_s:.2f} s + inputs "
          f"{cost.read_s:.2f} s on the harness scene; a paper job reads far larger inputs); "
          "memory: the same jobs as the k rows")


def _task1(g: _Grid) -> None:
    """One job per descriptor serves every method and k."""
    jobs = len(g.descriptors)
    cost = g.measured.job_cost["task2b"]
    dim = max(_dim(d) for d in g.descriptors)
    g.add("task1", jobs, jobs * cost.import_s, g.base + (g.n + g.q) * dim * 4,
          f"negligible: a process start and imports ({cost.import_s:.2f} s, Task 2b's) per job; "
          "the methods cost milliseconds; memory: imports + descriptors")


# -- output ----------------------------------------------------------------------------------------

def write_projection_csv(rows: list[Row], path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(PROJECTION_COLUMNS)
        for r in rows:
            writer.writerow([r.stage, r.dataset, r.jobs, _num(r.cpu_hours),
                             _num(r.peak_memory_gb), r.assumption])


def _num(value: float) -> str:
    return "" if value is None or math.isnan(value) else f"{value:.6g}"


def stage_group(stage: str) -> str:
    """Task 2's per-k rows gathered into one (the markdown and the summary)."""
    for task in ("task2a", "task2b"):
        if stage.startswith(f"{task} k="):
            return f"{task} (every k)"
    return stage


def _totals(rows: list[Row]):
    datasets = list(dict.fromkeys(r.dataset for r in rows))
    groups: dict[str, dict] = {}
    for r in rows:
        g = groups.setdefault(stage_group(r.stage), {"cpu": {}, "peak": 0.0, "jobs": {}})
        g["cpu"][r.dataset] = g["cpu"].get(r.dataset, 0.0) + r.cpu_hours
        g["peak"] = max(g["peak"], r.peak_memory_gb) if not math.isnan(r.peak_memory_gb) \
            else g["peak"]
        # A Task 2 job serves every k: count its jobs once.
        g["jobs"][r.dataset] = max(g["jobs"].get(r.dataset, 0), r.jobs)
    return datasets, groups


def _fmt_hours(value: float) -> str:
    if math.isnan(value):
        return "n/a"
    return f"{value:,.0f}" if value >= 100 else f"{value:.3g}"


def _fmt_gb(value: float) -> str:
    if math.isnan(value):
        return "n/a"
    return f"{value:,.0f}" if value >= 100 else f"{value:.3g}"


def projection_summary(rows: list[Row]) -> str:
    """Per stage: CPU-hours per dataset and in total, jobs, the largest peak memory."""
    datasets, groups = _totals(rows)
    head = f"{'stage':28s} {'jobs':>6s} " + " ".join(f"{d:>12s}" for d in datasets) + \
        f" {'CPU-hours':>12s} {'peak GB':>9s}"
    lines = [head]
    total, peak = 0.0, 0.0
    for stage, g in groups.items():
        cpu = sum(g["cpu"].values())
        total += cpu if not math.isnan(cpu) else 0.0
        peak = max(peak, g["peak"])
        lines.append(f"{stage[:28]:28s} {sum(g['jobs'].values()):6d} "
                     + " ".join(f"{_fmt_hours(g['cpu'].get(d, 0.0)):>12s}" for d in datasets)
                     + f" {_fmt_hours(cpu):>12s} {_fmt_gb(g['peak']):>9s}")
    lines.append(f"{'total':28s} {'':6s} "
                 + " ".join(f"{_fmt_hours(sum(g['cpu'].get(d, 0.0) for g in groups.values())):>12s}"
                            for d in datasets)
                 + f" {_fmt_hours(total):>12s} {_fmt_gb(peak):>9s}")
    return "\n".join(lines)


def projection_markdown(rows: list[Row], machine_line: str) -> str:
    datasets, groups = _totals(rows)
    intro = (f"Projected cost of the paper's grid (config/paper.yaml) on {machine_line}, from "
             "`python -m tools.perf` (paper_grid_cost.csv has every row and its assumptions). "
             "CPU-hours per dataset; peak memory of the largest job of the stage.")
    lines = [intro, "",
             "| stage | jobs | " + " | ".join(datasets) + " | CPU-hours | peak memory (GB) |",
             "|---|---:|" + "---:|" * len(datasets) + "---:|---:|"]
    total = {d: 0.0 for d in datasets}
    peak = 0.0
    for stage, g in groups.items():
        for d in datasets:
            total[d] += g["cpu"].get(d, 0.0) if not math.isnan(g["cpu"].get(d, 0.0)) else 0.0
        peak = max(peak, g["peak"])
        lines.append(f"| {stage} | {sum(g['jobs'].values())} | "
                     + " | ".join(_fmt_hours(g["cpu"].get(d, 0.0)) for d in datasets)
                     + f" | {_fmt_hours(sum(g['cpu'].values()))} | {_fmt_gb(g['peak'])} |")
    lines.append("| **total** | | " + " | ".join(_fmt_hours(total[d]) for d in datasets)
                 + f" | **{_fmt_hours(sum(total.values()))}** | {_fmt_gb(peak)} |")
    lines += ["", ("Retrieval pairs are shared between queries as much as on the harness's scene "
                   "(likely an upper bound); keypoints per image are the features' budgets "
                   "unless measured (R2D2: on Strecha at the grid's parameters); D2-Net's are "
                   "assumed.")]
    return "\n".join(lines) + "\n"


def write_projection(rows: list[Row], out: Path, machine_line: str) -> dict:
    paths = {"projection_csv": out / "paper_grid_cost.csv",
             "projection_md": out / "paper_grid_cost.md"}
    write_projection_csv(rows, paths["projection_csv"])
    atomic_write_text(paths["projection_md"], projection_markdown(rows, machine_line))
    return paths
