"""Where every file of the workflow lives, each path pattern written once.

Each method returns one file target and takes the values of its wildcards as arguments. The
rules pass the wildcards themselves (``layout.features("{dataset}", "{feature}")`` is the
pattern of a rule's output), their input functions and target lists pass values
(``layout.features("synthetic-indoor", "sift")`` is the file), and the acceptance tests and the
performance harness build a ``Layout`` on a temporary root, so that all of them write and read
the same names.

Paths are joined with ``/`` as text, not through ``os.path`` or ``pathlib``: a pattern must
reach Snakemake exactly as written (``{dataset}`` and all), and the same call must give the
same string whether it names a pattern or a file.
"""
from __future__ import annotations

import os

# The files of one localization job, every cell's rows keyed by method and k: one file per job,
# not per cell, since Snakemake's planning time grows with the files it tracks.
JOB_FILES = ("poses", "errors", "accuracy")
# The loss curves a training or a fine-tuning writes beside its model.
LOSS_FILES = ("csv", "pdf", "png")
# The matches a descriptor's retrieval adds live under matches/<feature>/retrieval-<descriptor>/;
# the list of its database parts is named by that folder and `database`.
_RETRIEVAL_LIST_PREFIX = "retrieval-"
_DATABASE_LIST_SUFFIX = "/database"


class Layout:
    """The file layout of one workflow run.

    ``results`` holds everything computed per dataset (shared by every run of the folder) and,
    under ``runs/<run>/``, what summarises one run (tables, figures, galleries); ``logs`` holds
    one log per job, ``costs`` the benchmark file of each heavy job (locbench.wiring.jobs).
    """

    def __init__(self, results: str | os.PathLike = "results", logs: str | os.PathLike = "logs",
                 costs: str | os.PathLike = "costs", run: str = "default"):
        self.results = os.fspath(results)
        self.logs = os.fspath(logs)
        self.costs = os.fspath(costs)
        self.run = run

    def __repr__(self) -> str:
        return (f"Layout(results={self.results!r}, logs={self.logs!r}, costs={self.costs!r}, "
                f"run={self.run!r})")

    # -- datasets -------------------------------------------------------------------------------

    def dataset_folder(self, dataset: str) -> str:
        return f"{self.results}/{dataset}"

    def dataset_json(self, dataset: str) -> str:
        """The canonical dataset file import_dataset writes and every later rule reads."""
        return f"{self.dataset_folder(dataset)}/dataset.json"

    def synthetic_kapture(self, dataset: str) -> str:
        """The kapture folder a synthetic scene is generated into (with its exact visibility)."""
        return f"{self.dataset_folder(dataset)}/kapture"

    def sweep_images(self, dataset: str) -> str:
        """The folder of a sweep level's own images (degraded or relit queries; empty for a
        level that only withholds database images, whose files stay its base's)."""
        return f"{self.dataset_folder(dataset)}/images"

    def sweep_stats(self, dataset: str) -> str:
        """What a sweep level changed of its base (rule derive_sweep_level)."""
        return f"{self.dataset_folder(dataset)}/sweep.json"

    # -- training and global descriptors --------------------------------------------------------

    def backbone_maps(self, dataset: str, side) -> str:
        """A dataset's frozen-backbone maps at one input size (rule describe_images). Not
        under training/: evaluated datasets have them too, for their encodings."""
        return f"{self.dataset_folder(dataset)}/backbone_maps_{side}.npz"

    def training_folder(self, descriptor: str, dataset: str | None = None) -> str:
        """Where a trained descriptor keeps its model and loss curves: trained on the training
        split (``dataset`` None), or fine-tuned on one evaluated dataset."""
        base = self.results if dataset is None else self.dataset_folder(dataset)
        return f"{base}/training/{descriptor}"

    def trained_model(self, descriptor: str, dataset: str | None = None) -> str:
        return f"{self.training_folder(descriptor, dataset)}/model.npz"

    def loss_curve(self, descriptor: str, extension: str, dataset: str | None = None) -> str:
        """The loss per epoch (``csv``) or its plot (``pdf``, ``png``) of a training."""
        if extension not in LOSS_FILES:
            raise ValueError(f"a loss curve is one of {', '.join(LOSS_FILES)}, not {extension!r}")
        return f"{self.training_folder(descriptor, dataset)}/loss.{extension}"

    def fitted_model(self, descriptor: str) -> str:
        """What a descriptor learns on the training split (vocabulary, clusters, PCA)."""
        return f"{self.results}/training/global/{descriptor}/model.npz"

    def global_descriptors(self, dataset: str, descriptor: str) -> str:
        return f"{self.dataset_folder(dataset)}/global/{descriptor}/descriptors.h5"

    # -- retrieval and ground truth -------------------------------------------------------------

    def _retrieval(self, dataset: str, descriptor: str, for_task1: bool) -> str:
        # Task 1's oracle ranking sits beside the oracle's own under the name <oracle>@task1.
        suffix = "@task1" if for_task1 else ""
        return f"{self.dataset_folder(dataset)}/retrieval/{descriptor}{suffix}"

    def ranking(self, dataset: str, descriptor: str, for_task1: bool = False) -> str:
        """A descriptor's ranked top-K database images per query (``for_task1``: the ranking of
        an oracle that ranks by Task 1's own success, rule retrieve_for_task1)."""
        return f"{self._retrieval(dataset, descriptor, for_task1)}.h5"

    def ranking_pairs(self, dataset: str, descriptor: str, for_task1: bool = False) -> str:
        """The same ranking as a text list of (query, database image) pairs."""
        return f"{self._retrieval(dataset, descriptor, for_task1)}_pairs.txt"

    def query_k(self, dataset: str, descriptor: str) -> str:
        """An adaptive ranking's per-query k, one row per query (rule adaptive_k): the record
        of what its ranking file stores and every task reads."""
        return f"{self._retrieval(dataset, descriptor, False)}_query_k.csv"

    def retrieval_metrics(self, dataset: str, descriptor: str) -> str:
        return f"{self._retrieval(dataset, descriptor, False)}_metrics.csv"

    def relevance(self, dataset: str, kind: str) -> str:
        """Ground-truth relevance of database images to queries (``pose`` or ``covisibility``)."""
        return f"{self.dataset_folder(dataset)}/ground_truth/{kind}.h5"

    def ground_truth_model(self, dataset: str, feature: str) -> str:
        """The known-pose triangulation of database and query images (covisibility GT)."""
        return f"{self.dataset_folder(dataset)}/ground_truth/model_{feature}"

    def ground_truth_model_stats(self, dataset: str, feature: str) -> str:
        return f"{self.ground_truth_model(dataset, feature)}_stats.json"

    # -- pairs, local features, matches, maps ---------------------------------------------------

    def pairs(self, dataset: str, name: str) -> str:
        """A list of image pairs: ``map`` (the global map's), ``groundtruth`` (the GT model's)."""
        return f"{self.dataset_folder(dataset)}/pairs/{name}.txt"

    def retrieval_pairs(self, dataset: str, descriptor: str, side: str) -> str:
        """The ``query`` or ``database`` pairs a descriptor's retrieval adds to earlier ones."""
        return self.pairs(dataset, f"retrieval-{descriptor}-{side}")

    def features(self, dataset: str, feature: str) -> str:
        """The one features file every stage reads (an index of the shards' files)."""
        return f"{self.dataset_folder(dataset)}/features/{feature}.h5"

    def feature_shard(self, dataset: str, feature: str, part: str) -> str:
        """The local features of one image shard (``part``: ``1of3`` ...)."""
        return f"{self.dataset_folder(dataset)}/features/{feature}/{part}.h5"

    @staticmethod
    def retrieval_database_list(descriptor: str) -> str:
        """The name of the list of database pairs' match parts a descriptor's retrieval added
        (one per query shard), as the match index methods take it beside ``map`` and
        ``groundtruth``."""
        return f"{_RETRIEVAL_LIST_PREFIX}{descriptor}{_DATABASE_LIST_SUFFIX}"

    @staticmethod
    def descriptor_of_database_list(pairs: str) -> str | None:
        """The descriptor of a ``retrieval_database_list`` name; None for any other list."""
        if pairs.startswith(_RETRIEVAL_LIST_PREFIX) and pairs.endswith(_DATABASE_LIST_SUFFIX):
            return pairs[len(_RETRIEVAL_LIST_PREFIX):-len(_DATABASE_LIST_SUFFIX)]
        return None

    def match_part(self, dataset: str, feature: str, pairs: str, part: str) -> str:
        """The matches of one part of the map's or the ground truth's pairs."""
        return f"{self.dataset_folder(dataset)}/matches/{feature}/{pairs}/{part}.h5"

    def retrieval_matches(self, dataset: str, feature: str, descriptor: str, side: str,
                          part: str) -> str:
        """The matches a descriptor's retrieval added in one query shard: its queries' pairs
        (``side`` query) or that shard's part of the new database pairs (``side`` database)."""
        return self.match_part(dataset, feature, f"{_RETRIEVAL_LIST_PREFIX}{descriptor}",
                               f"{side}-{part}")

    def match_index(self, dataset: str, feature: str, pairs: str) -> str:
        """The one file that links a list of match parts (``map``, ``groundtruth`` or a
        ``retrieval_database_list``)."""
        return f"{self.dataset_folder(dataset)}/matches/{feature}/{pairs}.h5"

    def map_folder(self, dataset: str, feature: str) -> str:
        return f"{self.dataset_folder(dataset)}/maps/{feature}"

    def map_model(self, dataset: str, feature: str) -> str:
        """Task 2b's global map, a COLMAP model folder."""
        return f"{self.map_folder(dataset, feature)}/model"

    def map_stats(self, dataset: str, feature: str) -> str:
        return f"{self.map_folder(dataset, feature)}/stats.json"

    def map_index(self, dataset: str, feature: str) -> str:
        """The map's tracks indexed by (image, keypoint), what Task 2b's jobs read."""
        return f"{self.map_folder(dataset, feature)}/index.npz"

    def map_partition(self, dataset: str) -> str:
        """The spatial parts of a dataset's global map (which database images each part holds),
        made where the dataset's ``maps.parts`` is above 1; shared by every feature."""
        return f"{self.dataset_folder(dataset)}/maps/partition.json"

    def map_part_folder(self, dataset: str, feature: str, part: str) -> str:
        return f"{self.map_folder(dataset, feature)}/parts/{part}"

    def map_part_model(self, dataset: str, feature: str, part: str) -> str:
        """One spatial part of the global map (``part``: ``2of4``), a COLMAP model folder."""
        return f"{self.map_part_folder(dataset, feature, part)}/model"

    def map_part_stats(self, dataset: str, feature: str, part: str) -> str:
        return f"{self.map_part_folder(dataset, feature, part)}/stats.json"

    def map_part_index(self, dataset: str, feature: str, part: str) -> str:
        return f"{self.map_part_folder(dataset, feature, part)}/index.npz"

    # -- localization ---------------------------------------------------------------------------

    def job_folder(self, dataset: str, task: str, descriptor: str, variant: str) -> str:
        """The folder of the localization job that serves a cell: Task 1's one job per
        descriptor (every method and k; ``variant`` unused), Task 2's one per descriptor and
        local feature (``variant``; every k)."""
        base = f"{self.dataset_folder(dataset)}/{task}/{descriptor}"
        return base if task == "task1" else f"{base}/{variant}"

    def job_file(self, dataset: str, task: str, descriptor: str, variant: str,
                 name: str) -> str:
        """One of a localization job's JOB_FILES (``poses``, ``errors``, ``accuracy``)."""
        if name not in JOB_FILES:
            raise ValueError(f"a localization job writes {', '.join(JOB_FILES)}, not {name!r}")
        return f"{self.job_folder(dataset, task, descriptor, variant)}/{name}.csv"

    def job_files(self, dataset: str, task: str, descriptor: str, variant: str) -> dict:
        """name -> file of every one of a localization job's JOB_FILES."""
        return {name: self.job_file(dataset, task, descriptor, variant, name)
                for name in JOB_FILES}

    def localization_shard(self, dataset: str, task: str, descriptor: str, feature: str,
                           part: str) -> str:
        """The poses of one query shard of a Task 2 job, gathered into the job's files."""
        return f"{self.job_folder(dataset, task, descriptor, feature)}/shards/{part}.csv"

    def map_part_choices(self, dataset: str, descriptor: str, feature: str, part: str) -> str:
        """Which map part each query of a Task 2b query shard was localized in, at every k."""
        return (f"{self.job_folder(dataset, 'task2b', descriptor, feature)}/shards/"
                f"{part}_map_parts.csv")

    def cell_folder(self, dataset: str, task: str, descriptor: str, variant: str, k) -> str:
        """The folder of one cell of the grid (task, descriptor, method or feature, k)."""
        return f"{self.dataset_folder(dataset)}/{task}/{descriptor}/{variant}/k{k}"

    def submission(self, dataset: str, task: str, descriptor: str, variant: str, k) -> str:
        """One cell's visuallocalization.net submission file."""
        return f"{self.cell_folder(dataset, task, descriptor, variant, k)}/submission.txt"

    # -- what summarises a run ------------------------------------------------------------------

    @property
    def run_summary(self) -> str:
        """The folder of this run's tables, figures and galleries: a run with another config
        never replaces another's (per-dataset results are shared)."""
        return f"{self.results}/runs/{self.run}"

    def table(self, name: str) -> str:
        return f"{self.run_summary}/tables/{name}.csv"

    def figure(self, stem: str, extension: str = "pdf") -> str:
        return f"{self.run_summary}/figures/{stem}.{extension}"

    def gallery(self, dataset: str, k) -> str:
        """The folder of a dataset's gallery of worst queries at k."""
        return f"{self.run_summary}/gallery/{dataset}/k{k}"

    # -- logs and costs -------------------------------------------------------------------------

    def log(self, scope: str, name: str) -> str:
        """A job's log: ``scope`` is its dataset, or ``training``, ``tables``, ``figures``."""
        return f"{self.logs}/{scope}/{name}.log"

    def benchmark(self, scope: str, name: str) -> str:
        """A heavy job's run time and memory (Snakemake's benchmark file), named as its log."""
        return f"{self.costs}/{scope}/{name}.tsv"
