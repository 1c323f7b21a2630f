"""The sizes of one run of the harness, and the project's targets."""
from __future__ import annotations

from dataclasses import dataclass, field

CSV_COLUMNS = ("stage", "variant", "size_name", "size", "metric", "value", "unit", "repeats",
               "spread", "load", "note")
DESCRIPTOR_KINDS = ("densevlad", "densevlad-mono", "gem", "netvlad")
FEATURE_NAMES = ("sift", "r2d2", "r2d2-float32", "aliked")
# A measured variant of a config feature: (config entry, parameters over the entry's). R2D2 in
# float32 beside the default's bfloat16: the default's precision is a measured choice.
FEATURE_VARIANTS = {"r2d2-float32": ("r2d2", {"precision": "float32"})}
TARGET_MATCHING_RATIO = 0.5
TARGET_TASK2_RATIO = 3.0
TARGET_SNAKEMAKE_S = 2.0
TARGET_R2D2_SPEEDUP = 2.0  # bfloat16 images/s over float32's, default parameters
TARGET_R2D2_PRECISION_DELTA = 0.01  # |precision(bf16) - precision(f32)| of the Strecha matches
TARGET_RETRIEVAL_RATIO = 0.5  # rank_database over numpy's float32 product of the same shapes
TARGET_JOB_FIXED_S = 0.5  # imports + input reading of one Task 2 job
OUTPUT_FILES = ("performance.csv", "performance.png", "performance.pdf", "machine.json",
                "paper_grid_cost.csv", "paper_grid_cost.md")
PAPER_CONFIG = "config/paper.yaml"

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


class PerfError(RuntimeError):
    """The harness cannot run as asked; the message names the parameter or file."""


@dataclass(frozen=True)
class PaperDataset:
    """Sizes of one dataset of the paper's grid (config/paper.yaml names it). Image counts are
    those of tests/helpers/placeholder.py PAPER_DATASETS (a test checks they agree); image
    sizes are the placeholders' cameras (the most common one of each role)."""
    n_mapping: int
    n_query: int
    mapping_size: tuple  # (width, height) pixels
    query_size: tuple


PAPER_DATASETS = {
    "aachen": PaperDataset(6697, 824 + 191, (1600, 1200), (1600, 1200)),
    "robotcar": PaperDataset(20862, 9282 + 2652, (1024, 1024), (1024, 1024)),
    "baidu": PaperDataset(689, 2292, (1824, 1216), (1280, 960)),
}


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
                                                          "r2d2": (1, 2), "r2d2-float32": (1, 2)})
    # Per config feature (a variant gets its entry's): parameters over the config's.
    feature_overrides: dict = field(default_factory=dict)
    # Match precision of R2D2 in both precisions on the real dataset (config datasets.strecha):
    # its first strecha_images mapping images (0: all of them).
    strecha_images: int = 0
    job_repeats: int = 3  # fresh interpreters timed per Task 2 job's imports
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
            raise PerfError(f"plan {self.name}: repeats must be >= 1 and warmup >= 0")
        if self.map_sizes[-1] != self.n_mapping:
            raise PerfError(f"plan {self.name}: the largest map size {self.map_sizes[-1]} "
                                 f"must be n_mapping = {self.n_mapping} (Task 2b uses that map)")
        if max(self.loc_ks + (self.loc_queries_k,)) > self.n_mapping:
            raise PerfError(f"plan {self.name}: k up to {max(self.loc_ks)} needs at least as "
                                 f"many database images, got n_mapping = {self.n_mapping}")
        if max(self.loc_queries + (self.loc_k_queries,)) > self.n_query:
            raise PerfError(f"plan {self.name}: {max(self.loc_queries)} queries asked, the "
                                 f"scene has n_query = {self.n_query}")
        if self.descriptor_fit_images > self.n_mapping:
            raise PerfError(f"plan {self.name}: descriptor_fit_images > n_mapping")
        if self.strecha_images < 0 or self.strecha_images == 1:
            raise PerfError(f"plan {self.name}: strecha_images must be 0 (all) or >= 2 (a pair "
                            f"needs two), got {self.strecha_images}")
        if self.job_repeats < 1:
            raise PerfError(f"plan {self.name}: job_repeats must be >= 1")
        unknown = set(self.feature_images) - set(FEATURE_NAMES)
        if unknown:
            raise PerfError(f"plan {self.name}: feature_images names {sorted(unknown)}, not "
                            f"among {FEATURE_NAMES}")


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
    feature_images={"sift": (1, 2, 4), "aliked": (1, 2), "r2d2": (1,), "r2d2-float32": (1,)},
    feature_overrides={"r2d2": {"min_size": 128, "max_size": 160, "max_keypoints": 1000},
                       "aliked": {"max_keypoints": 1000}},
    match_pairs=(5, 10, 20), retrieval_dim=4096, retrieval_db_sizes=(250, 500, 1000),
    retrieval_queries=20, map_sizes=(8, 16, 24), loc_ks=(2, 3, 5), loc_k_queries=2,
    loc_queries=(1, 2, 4), loc_queries_k=3, snakemake_repeats=1, snakemake_warmup=0,
    strecha_images=4)
