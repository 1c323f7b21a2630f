"""The scale benchmark's fits, and what they say of the paper's jobs and grid.

From scale.json's measured points (tools/perf/scale.py): each stage's time and peak memory
fitted affine in its size (``Fit``), extrapolated to the per-job sizes of config/paper.yaml's
``shards``, and the whole grid's CPU-hours as a low-high range (``GridAssumptions``).
Everything here is arithmetic on the measured numbers: unit-tested without measuring.
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .plan import PAPER_DATASETS
from .scale import GB, TARGET_HOURS, TARGET_MEMORY_GB, TASK2A_KS, TASK2B_KS, Fit

FEATURE_CACHE_IMAGES = 256  # LocalFeatureReader's cache
MATCHSTORE_BYTES_PER_PAIR = 23  # MatchStore's index (features_io.MatchStore docstring)
DESCRIPTOR_CACHE_BYTES = 2 ** 30  # match_pairs' descriptor cache bound
BATCH_IMAGES = 32  # stages.features.IMAGES_PER_BATCH
# Threads the SLURM profile gives each rule (profiles/slurm/config.v8+.yaml set-threads, else
# the rule's own), and the parallel efficiency assumed beyond the one thread measured.
THREADS = {"extract_local_features": (8, 0.7), "match_features": (8, 0.8),
           "match_retrieval_pairs": (8, 0.8), "build_global_map": (8, 1 / 8),
           "localize_local_sfm": (1, 1.0), "localize_global_map": (1, 1.0),
           "retrieval_pairs": (1, 1.0)}
DESCRIPTORS = 4
MATCHED_SHARE = 0.4  # keypoints of an image in a pair's mutual nearest neighbours (assumed)
MATCH_BYTES = 21  # int32 x 2 + float32 score + inlier flag, and the index's share
FEATURES = {  # name: (keypoints low, keypoints high, dim)
    "r2d2": (None, 20000, 128),  # low: measured on Strecha at the paper's setting
    "sift": (8192, 8192, 128),
    "d2net": (10000, 10000, 512),  # assumed (imported, not extracted)
}


@dataclass(frozen=True)
class GridAssumptions:
    """What the range spans. Low: R2D2 at the keypoints it finds on Strecha at the paper's
    setting, the fewest map pairs per image, retrieval pairs shared as a pose oracle's along a
    route, later descriptors adding half the first's pairs. High: R2D2 at its 20k budget, the
    most map pairs, no pair shared between queries (capped by n_db choose 2), every descriptor
    adding as many pairs as the first."""
    pairs_per_image: dict = field(default_factory=lambda: {
        "aachen": (20.0, 100.0), "baidu": (20.0, 100.0),
        # the paper's 50 most overlapping pairs per image: 50 (all mutual) to 100 (none)
        "robotcar": (50.0, 100.0)})
    later_descriptor_share: tuple = (0.5, 1.0)
    # A map part's margin (maps.overlap_m, 25 m) as a share of its core: along RobotCar's route
    # two borders of 25 m at about 2 images per metre add ~100 images to a core of ~1,700;
    # Aachen's parts are areas, their borders longer (assumed, not measured on the real poses).
    map_margin_share: tuple = (0.1, 0.3)
    query_k: int = 50
    local_k: int = 50


def fits_of(points: list[dict]) -> dict:
    """(stage, variant) -> {"seconds": Fit, "peak": Fit, "size_name"} of the measured points."""
    groups: dict = {}
    for p in points:
        groups.setdefault((p["stage"], p["variant"]), []).append(p)
    out = {}
    for key, rows in groups.items():
        x = [r["size"] for r in rows]
        out[key] = {"seconds": Fit.of(x, [r["seconds"] for r in rows]),
                    "peak": Fit.of(x, [r["peak_gb"] for r in rows]),
                    "size_name": rows[0]["size_name"], "notes": [r["note"] for r in rows]}
    return out


def k_fit(per_k: dict) -> list[float]:
    """Non-negative (a, b, c) of s/query(k) = a + b k + c k(k-1)/2 through ``per_k``."""
    from .projection import _fit_k

    coef, _ = _fit_k({("task2a", k): v for k, v in per_k.items()}, "task2a", list(per_k))
    return coef


def s_per_query(coef, k) -> float:
    return float(coef[0] + coef[1] * k + coef[2] * k * (k - 1) / 2)


def oracle_unique_fraction(n_db: int, n_query: int, k: int, seed: int = 0) -> float:
    """Distinct database pairs among each query's top k / pairs asked, when each query's top k
    are k of the 2k + 1 database images around it along a route (the benchmark's rankings: the
    pose oracle's locality, the best case for sharing)."""
    rng = np.random.default_rng(seed)
    position = np.round(rng.uniform(0, n_db, n_query)).astype(np.int64)
    keys = []
    iu = np.triu_indices(k, 1)
    for lo in range(0, n_query, 2000):
        pos = position[lo:lo + 2000]
        offsets = np.argsort(rng.random((len(pos), 2 * k + 1)), axis=1)[:, :k] - k
        rows = np.sort((pos[:, None] + offsets) % n_db, axis=1)
        a, b = rows[:, iu[0]], rows[:, iu[1]]
        keys.append((a * n_db + b).ravel())
    asked = n_query * k * (k - 1) / 2
    return float(len(np.unique(np.concatenate(keys))) / asked) if asked else 1.0


def r2d2_keypoints(points: list[dict]) -> float | None:
    found = [float(m.group(1)) for p in points if p["stage"] == "extract_local_features"
             for m in [re.search(r"([\d.]+) keypoints/image", p["note"])] if m]
    return float(np.mean(found)) if found else None


def _pixel_ratio(size) -> float:
    """R2D2's pyramid pixels of an image of ``size`` over those of a Strecha image."""
    from locbench.local_features.r2d2 import pyramid_scales

    def pixels(w, h):
        return sum((s * w) * (s * h) for s in pyramid_scales(h, w, 256, 1024))

    return pixels(*size) / pixels(3072, 2048)


class Model:
    """The measured fits, as per-job seconds (one thread) and peak GB of each stage."""

    def __init__(self, result: dict):
        self.points = result["points"]
        self.fits = fits_of(self.points)
        self.base = result["baseline_gb"]
        self.plan = result["plan"]
        self.kp_measured = float(self.plan["keypoints"])
        self.r2d2_low = r2d2_keypoints(self.points) or FEATURES["r2d2"][1]

    def has(self, stage, variant):
        return (stage, variant) in self.fits

    def f(self, stage, variant):
        return self.fits[stage, variant]

    # -- per-job models (kp: keypoints per image, dim: descriptor dim) -------------------------

    def extraction(self, images, size):
        f = self.f("extract_local_features", "r2d2-f32")
        seconds = f["seconds"].a + f["seconds"].b * images * _pixel_ratio(size)
        # Streaming: the measured peak (1 image per batch, flat in the shard's size up to
        # noise) plus the features of a batch of 32 held before they are written.
        held = BATCH_IMAGES * FEATURES["r2d2"][1] * (4 * 128 + 12) / GB
        return seconds, max(f["peak"].y) + held

    def match_pair_seconds(self, kp, dim):
        """Seconds per pair: the largest measured keypoint count's, times (kp / it)^2 D/128."""
        f = self.f("match_features", "keypoints")
        kp_ref, t_ref = f["seconds"].x[-1], f["seconds"].y[-1]
        intercept = self.f("match_features", "pairs")["seconds"].a
        pairs = self.plan["match_kp_pairs"]
        return max(0.0, t_ref - intercept) / pairs * (kp / kp_ref) ** 2 * dim / 128

    def matching(self, pairs, images, kp, dim):
        f = self.f("match_features", "pairs")
        seconds = f["seconds"].a + pairs * self.match_pair_seconds(kp, dim)
        # The measured slope per pair is the caches filling (each pair a new image): bounded
        # below; what grows with the part is its matches, held until written (mutual nearest
        # neighbours of MATCHED_SHARE of the keypoints, MATCH_BYTES each).
        held = pairs * MATCHED_SHARE * kp * MATCH_BYTES / GB
        cache = min(DESCRIPTOR_CACHE_BYTES, images * kp * dim * 4) / GB
        reader = min(FEATURE_CACHE_IMAGES, images) * kp * (4 * dim + 12) / GB
        return seconds, f["peak"].a + held + cache + reader

    def ransac(self, query_pairs, kp):
        f = self.f("query_ransac", "pairs")
        return f["seconds"].b * query_pairs * kp / self.kp_measured

    def task2a_per_query(self, kp):
        """{k: seconds per query} of the grid's ks, at ``kp`` keypoints (time ~ matches ~ kp)."""
        at50 = self.f("localize_local_sfm", "k=50")["seconds"].b
        per_k = {int(k): t for k, t in zip(self.f("localize_local_sfm", "per k")["seconds"].x,
                                           self.f("localize_local_sfm", "per k")["seconds"].y)}
        # one query each: its time less the k=50 fit's intercept (the job's fixed cost)
        fixed = self.f("localize_local_sfm", "k=50")["seconds"].a
        per_k = {k: max(0.0, t - fixed) for k, t in per_k.items()}
        per_k[int(self.plan["top_k"])] = at50
        coef = k_fit(per_k)
        scale = kp / self.kp_measured
        return {k: s_per_query(coef, k) * scale for k in TASK2A_KS}, coef

    def task2_peak(self, stage, variant, images_touched, kp, dim, extra_gb=0.0):
        f = self.f(stage, variant)
        measured_touched = self.plan["task2_db"] + max(self.plan["task2a_queries"]
                                                       + self.plan["task2b_queries"])
        per_image = kp * (4 * dim + 12) / GB
        grown = max(0, min(FEATURE_CACHE_IMAGES, images_touched) - measured_touched) * per_image
        return max(f["peak"].y) * kp / self.kp_measured + grown + extra_gb

    def task2b_per_query(self, kp):
        return self.f("localize_global_map", "every k")["seconds"].b * kp / self.kp_measured

    def map_index_gb(self, n_db, kp):
        return self.f("map_index", "read")["peak"].b * n_db * kp / self.kp_measured

    def global_map(self, n_db, ppi, kp):
        """Affine in database images at 50 pairs per image and the measured keypoints; the
        per-image slope scaled by the pairs and the keypoints (matches ~ kp)."""
        f = self.f("build_global_map", "images")
        scale = (ppi / (2 * self.plan["map_per_side"])) * kp / self.kp_measured
        return (max(f["seconds"].y[-1], f["seconds"].a + max(0.0, f["seconds"].b) * n_db * scale),
                max(f["peak"].y[-1], f["peak"].a + max(0.0, f["peak"].b) * n_db * scale))

    def global_map_part(self, n_images, ppi, kp, high: bool):
        """One part of the map (matched keypoints only), affine in the part's images at 50
        pairs per image, the measured keypoints and matched share; its per-image slope scaled
        by the pairs and keypoints (low), and at the high bound the larger of that and the
        slope at the high matched share (measured at one size: its ratio to the fit there)."""
        f = self.f("build_global_map", "part")
        kp_scale = kp / self.kp_measured
        scale = (ppi / (2 * self.plan["map_per_side"])) * kp_scale
        out = []
        for what in ("seconds", "peak"):
            fit = f[what]
            value = fit.a + max(0.0, fit.b) * n_images * scale
            if high and self.has("build_global_map", "part, matched share high"):
                h = self.f("build_global_map", "part, matched share high")[what]
                x, y = h.x[0], h.y[0]
                ratio = max(1.0, (y - fit.a) / max(1e-12, fit(x) - fit.a))
                value = max(value, fit.a + max(0.0, fit.b) * n_images * ratio * kp_scale)
            out.append(value)
        return tuple(out)

    def retrieval_pairs(self, n_query, cap_ratio=1.0):
        f = self.f("retrieval_pairs", "4th descriptor")
        x = n_query * cap_ratio
        return f["seconds"](x), f["peak"](x)


@dataclass
class Job:
    stage: str
    dataset: str
    jobs: int
    size: str
    peak_gb: tuple  # (low, high)
    hours: tuple  # (low, high) wall hours at the profile's threads
    cpu_hours: tuple  # (low, high) of all the stage's jobs on the dataset, one thread
    note: str = ""

    @property
    def meets(self) -> bool:
        return self.peak_gb[1] <= TARGET_MEMORY_GB and self.hours[1] <= TARGET_HOURS


def _wall(stage, seconds):
    threads, efficiency = THREADS[stage]
    return seconds / max(1.0, threads * efficiency) / 3600


def paper_jobs(result: dict, paper: dict, a: GridAssumptions = GridAssumptions(),
               unique_fraction=oracle_unique_fraction) -> list[Job]:
    """Every heavy stage's job on each dataset of the paper's grid: per-job size, peak GB and
    wall hours (low-high), and the stage's CPU-hours on the dataset (``unique_fraction(n_db,
    n_query, k)``: the low bound's share of distinct database pairs)."""
    m = Model(result)
    features = list(paper["grid"]["features"])
    kp_range = {f: ((m.r2d2_low if f == "r2d2" else FEATURES[f][0]), FEATURES[f][1])
                for f in features}
    dims = {f: FEATURES[f][2] for f in features}
    jobs: list[Job] = []
    k, kq = a.local_k, a.query_k
    for dataset in paper["grid"]["datasets"]:
        size = PAPER_DATASETS[dataset]
        n, q = size.n_mapping, size.n_query
        shards = paper["datasets"][dataset].get("shards", {})
        F, M, L = (int(shards.get(s, 1)) for s in ("features", "matching", "localization"))
        ppi = a.pairs_per_image[dataset]

        def add(stage, count, size_text, per_job, note=""):
            """per_job: [(seconds, peak_gb, jobs)] at low and high."""
            lo, hi = per_job
            jobs.append(Job(stage, dataset, count, size_text, (lo[1], hi[1]),
                            (_wall(stage.split(" ")[0], lo[0]), _wall(stage.split(" ")[0], hi[0])),
                            (lo[0] * lo[2] / 3600, hi[0] * hi[2] / 3600), note))

        # extraction (R2D2; SIFT is cheaper, D2-Net imported): one shard
        images = math.ceil((n + q) / F)
        s, p = m.extraction(images, size.mapping_size)
        add("extract_local_features", F, f"{images} images", [(s, p, F)] * 2,
            "R2D2 float32 full pyramid; SIFT and D2-Net not included")
        # map matching, one part, per feature (the job of the stage is the costliest feature)
        per = []
        for i in (0, 1):
            pairs = n * ppi[i] / 2 / M
            rows = [m.matching(pairs, n / M + ppi[i], kp_range[f][i], dims[f]) for f in features]
            per.append((max(r[0] for r in rows), max(r[1] for r in rows),
                        sum(r[0] for r in rows) / max(r[0] for r in rows) * M))
        add("match_features (map)", M * len(features),
            f"{n * ppi[0] / 2 / M:,.0f}-{n * ppi[1] / 2 / M:,.0f} pairs", per,
            f"{ppi[0]:.0f}-{ppi[1]:.0f} pairs/image")
        if dataset == "baidu" or paper["datasets"][dataset].get("query_ground_truth"):
            per = []
            for i in (0, 1):
                pairs = (n + q) * ppi[i] / 2 / M
                s, p = m.matching(pairs, (n + q) / M + ppi[i], kp_range["r2d2"][i], 128)
                per.append((s, p, M))
            add("match_features (ground truth)", M, f"{(n + q) * ppi[1] / 2 / M:,.0f} pairs",
                per, "R2D2, database and query images")
        # retrieval pairs: per descriptor, new query and database pairs
        cap = n * (n - 1) / 2
        u_low = unique_fraction(n, q, k)
        per_desc = []
        for i, u in ((0, u_low), (1, 1.0)):
            first_db = min(cap, q * k * (k - 1) / 2 * u)
            share = a.later_descriptor_share[i]
            total_db = min(cap, first_db * (1 + share * (DESCRIPTORS - 1)))
            total_q = q * kq * (1 + share * (DESCRIPTORS - 1))
            per_desc.append((first_db, total_db, total_q))
        s_lo, p_lo = m.retrieval_pairs(q, min(1.0, cap / (q * k * (k - 1) / 2)) * u_low)
        s_hi, p_hi = m.retrieval_pairs(q, min(1.0, cap / (q * k * (k - 1) / 2)))
        add("retrieval_pairs", DESCRIPTORS, f"{q} queries x {DESCRIPTORS} rankings",
            [(s_lo, p_lo, DESCRIPTORS), (s_hi, p_hi, DESCRIPTORS)],
            "the 4th descriptor's job; sets of name tuples (~100 B a pair)")
        per = []
        for i in (0, 1):
            first_db, total_db, total_q = per_desc[i]
            q_pairs, db_pairs = q / L * kq, first_db / L  # the first descriptor's (largest)
            rows = []
            for f in features:
                kp = kp_range[f][i]
                t_q, p_q = m.matching(q_pairs, q / L + kq, kp, dims[f])
                t_d, p_d = m.matching(db_pairs, k * 4, kp, dims[f])
                rows.append((t_q + t_d + m.ransac(q_pairs, kp), max(p_q, p_d)))
            jobs_all = DESCRIPTORS * len(features) * L
            work = (total_q + total_db) / (q_pairs * L + db_pairs * L)  # chain's / first's
            per.append((max(r[0] for r in rows), max(r[1] for r in rows),
                        sum(r[0] for r in rows) / max(r[0] for r in rows) * L * work))
        add("match_retrieval_pairs", DESCRIPTORS * len(features) * L,
            f"{q / L:.0f} queries: {q / L * kq:,.0f} query + "
            f"{per_desc[0][0] / L:,.0f}-{per_desc[1][0] / L:,.0f} database pairs", per,
            f"database pairs unique {u_low:.3f}-1 (cap n_db choose 2 = {cap:,.0f}); query "
            "pairs' two-view RANSAC included")
        # global map: one job per feature, or one per part and feature
        parts = int((paper["datasets"][dataset].get("maps") or {}).get("parts", 1))
        part_images = [n if parts == 1 else math.ceil(n / parts) * (1 + a.map_margin_share[i])
                       for i in (0, 1)]
        per = []
        for i in (0, 1):
            if parts == 1:
                rows = [m.global_map(n, ppi[i], kp_range[f][i]) for f in features]
            else:
                rows = [m.global_map_part(part_images[i], ppi[i], kp_range[f][i], i == 1)
                        for f in features]
            per.append((max(r[0] for r in rows), max(r[1] for r in rows),
                        sum(r[0] for r in rows) / max(r[0] for r in rows) * parts))
        if parts == 1:
            add("build_global_map", len(features), f"{n} images, {n * ppi[1] / 2:,.0f} pairs",
                per, "one job per feature; triangulation threads assumed not to speed it up")
        else:
            add("build_global_map", len(features) * parts,
                f"1 of {parts} parts: {part_images[0]:,.0f}-{part_images[1]:,.0f} images, "
                f"{part_images[1] * ppi[1] / 2:,.0f} pairs", per,
                f"a part's core + {100 * a.map_margin_share[0]:.0f}-"
                f"{100 * a.map_margin_share[1]:.0f}% margin, matched keypoints only; one job "
                "per part and feature")
        # Task 2a, Task 2b: one query shard at every k
        touched = FEATURE_CACHE_IMAGES
        per_a, per_b = [], []
        for i in (0, 1):
            first_db, total_db, _ = per_desc[i]
            index_gb = MATCHSTORE_BYTES_PER_PAIR * (n * ppi[i] / 2 + total_db) / GB
            rows_a, rows_b = [], []
            for f in features:
                kp = kp_range[f][i]
                per_k, _ = m.task2a_per_query(kp)
                rows_a.append((m.f("localize_local_sfm", "k=50")["seconds"].a
                               + q / L * sum(per_k.values()),
                               m.task2_peak("localize_local_sfm", "k=50", touched, kp, dims[f],
                                            index_gb)))
                # A map in parts: one part's index held at a time, each query localized in
                # every part it touches (at most 2 assumed at the high bound).
                tries = 1 if parts == 1 else (1, 2)[i]
                rows_b.append((m.f("localize_global_map", "every k")["seconds"].a
                               + q / L * m.task2b_per_query(kp) * tries,
                               m.task2_peak("localize_global_map", "every k", touched, kp,
                                            dims[f], m.map_index_gb(part_images[i], kp))))
            for rows, per in ((rows_a, per_a), (rows_b, per_b)):
                per.append((max(r[0] for r in rows), max(r[1] for r in rows),
                            sum(r[0] for r in rows) / max(r[0] for r in rows)
                            * L * DESCRIPTORS))
        add("localize_local_sfm", DESCRIPTORS * len(features) * L,
            f"{q / L:.0f} queries, k = {list(TASK2A_KS)}", per_a,
            "MatchStore index of every database pair + 256 images' features")
        add("localize_global_map", DESCRIPTORS * len(features) * L,
            f"{q / L:.0f} queries, k = {list(TASK2B_KS)}", per_b,
            "the map's index (int64 per database keypoint) + 256 images' features")
    return jobs


def task2a_k_shares(result: dict, paper: dict, a: GridAssumptions = GridAssumptions()) -> list:
    """Per k of Task 2a: its local models' database pairs (k(k-1)/2 per query) beyond those of
    the next smaller k, as a share of all retrieval pairs matched at the high assumption (no
    sharing), and its localization seconds per query at 20k keypoints."""
    m = Model(result)
    per_k, _ = m.task2a_per_query(FEATURES["r2d2"][1])
    ks = sorted(TASK2A_KS)
    total = a.query_k + a.local_k * (a.local_k - 1) / 2
    out, prev = [], 0.0
    for k in ks:
        pairs = k * (k - 1) / 2
        out.append({"k": k, "database_pairs_per_query": pairs,
                    "marginal_share_of_retrieval_pairs": (pairs - prev) / total,
                    "cumulative_share": pairs / total, "localization_s_per_query": per_k[k]})
        prev = pairs
    return out


def grid_totals(jobs: list[Job]) -> tuple[float, float]:
    return (sum(j.cpu_hours[0] for j in jobs), sum(j.cpu_hours[1] for j in jobs))


def _r(lo, hi, fmt="{:.3g}"):
    return fmt.format(lo) if abs(hi - lo) <= 0.005 * max(abs(hi), 1e-12) else \
        f"{fmt.format(lo)}–{fmt.format(hi)}"


def jobs_markdown(jobs: list[Job], shares: list, result: dict) -> str:
    lines = ["| stage | dataset | jobs | per-job size | peak GB | hours at profile threads | "
             "CPU-hours (all jobs) | ≤ 16 GB, 12 h |",
             "|---|---|---:|---|---:|---:|---:|:---:|"]
    for j in jobs:
        lines.append(f"| {j.stage} | {j.dataset} | {j.jobs} | {j.size} | "
                     f"{_r(*j.peak_gb)} | {_r(*j.hours)} | {_r(*j.cpu_hours, '{:,.0f}')} | "
                     f"{'yes' if j.meets else '**no**'} |")
    lo, hi = grid_totals(jobs)
    lines += ["", f"Grid total: {lo:,.0f}–{hi:,.0f} CPU-hours.", "",
              "| Task 2a k | database pairs per query | marginal share of retrieval pairs | "
              "cumulative | localization s/query (20k kp) |", "|---:|---:|---:|---:|---:|"]
    for s in shares:
        lines.append(f"| {s['k']} | {s['database_pairs_per_query']:.0f} | "
                     f"{100 * s['marginal_share_of_retrieval_pairs']:.1f}% | "
                     f"{100 * s['cumulative_share']:.1f}% | {s['localization_s_per_query']:.2f} |")
    return "\n".join(lines) + "\n"


def fits_rows(result: dict) -> list[list]:
    rows = []
    for (stage, variant), f in fits_of(result["points"]).items():
        for what in ("seconds", "peak"):
            fit = f[what]
            rows.append([stage, variant, f["size_name"], what, f"{fit.a:.6g}", f"{fit.b:.6g}",
                         " ".join(f"{x:g}" for x in fit.x), " ".join(f"{y:.4g}" for y in fit.y),
                         " ".join(f"{100 * r:+.1f}%" for r in fit.residuals)])
    return rows


def write_model_outputs(result: dict, out) -> dict:
    """scale_fits.csv, scale_jobs.csv and scale_jobs.md under ``out``; returns the markdown
    and the range (nothing written of the paper's jobs when a stage was not measured)."""
    out = Path(out)
    with open(out / "scale_fits.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["stage", "variant", "size_name", "quantity", "a", "b", "x", "y",
                         "residuals"])
        writer.writerows(fits_rows(result))
    needed = {("extract_local_features", "r2d2-f32"), ("match_features", "pairs"),
              ("match_features", "keypoints"), ("query_ransac", "pairs"),
              ("localize_local_sfm", "k=50"), ("localize_local_sfm", "per k"),
              ("localize_global_map", "every k"), ("map_index", "read"),
              ("build_global_map", "images"), ("build_global_map", "part"),
              ("retrieval_pairs", "4th descriptor")}
    if not needed <= set(fits_of(result["points"])):
        return {"jobs_markdown": "(not every stage measured: no per-job table)"}
    from .projection import load_paper_config
    from .timings import load_config
    from . import REPO

    paper = load_paper_config(REPO, load_config(REPO))
    jobs = paper_jobs(result, paper)
    shares = task2a_k_shares(result, paper)
    with open(out / "scale_jobs.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["stage", "dataset", "jobs", "per_job_size", "peak_gb_low",
                         "peak_gb_high", "hours_low", "hours_high", "cpu_hours_low",
                         "cpu_hours_high", "meets_target", "note"])
        for j in jobs:
            writer.writerow([j.stage, j.dataset, j.jobs, j.size, *(f"{v:.4g}" for v in
                                                                  (*j.peak_gb, *j.hours,
                                                                   *j.cpu_hours)),
                             j.meets, j.note])
    md = jobs_markdown(jobs, shares, result)
    (out / "scale_jobs.md").write_text(md)
    return {"jobs_markdown": md, "cpu_hours_range": grid_totals(jobs), "task2a_k": shares}
