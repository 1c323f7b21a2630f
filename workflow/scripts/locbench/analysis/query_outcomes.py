"""The per-query inputs of the analyses (predictiveness, failure attribution, the gallery):
each dataset's queries with their relevance and rankings (QuerySet), and each localization
cell's per-query outcome (Cell, from its errors.csv)."""
from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..localization.evaluation import ALL_SUBSET
from ..localization.evaluation import cell_labels as evaluation_cell_labels
from ..retrieval.ranking import NOT_RETRIEVED

WITHIN_PREFIX = "within_"
ERRORS_COLUMNS = ("query", "localized", "has_ground_truth", "position_error_m")


class PredictivenessError(ValueError):
    """Bad input to the per-query analyses; the message names the cell / file and column."""


@dataclass
class QuerySet:
    """Everything per dataset that the per-query analyses need, in the dataset's query order.

    ``query_centers`` (Q, 3) may hold NaN rows for queries without ground truth;
    ``relevance``: kind ("covisibility", "pose") -> bool (Q, N); ``rankings``: descriptor ->
    database indices (Q, K), best first (``Retrieval.cut_indices()``: an adaptive ranking's
    positions beyond a query's own k are NOT_RETRIEVED, -1). ``image_paths`` (image name ->
    file) is only needed by the gallery.
    """
    dataset: str
    query_names: list[str]
    query_subsets: list[tuple[str, ...]]
    subsets: list[str]
    query_centers: np.ndarray
    db_centers: np.ndarray
    relevance: dict[str, np.ndarray]
    rankings: dict[str, np.ndarray]
    db_names: list[str] | None = None
    image_paths: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        where = f"query set of dataset {self.dataset!r}"
        self.query_names = [str(n) for n in self.query_names]
        q = len(self.query_names)
        if len(set(self.query_names)) != q:
            raise PredictivenessError(f"{where}: query names are not unique")
        self.query_subsets = [tuple(s) for s in self.query_subsets]
        if len(self.query_subsets) != q:
            raise PredictivenessError(f"{where}: {len(self.query_subsets)} subset lists for {q} queries")
        self.query_centers = np.asarray(self.query_centers, np.float64).reshape(-1, 3)
        self.db_centers = np.asarray(self.db_centers, np.float64).reshape(-1, 3)
        if len(self.query_centers) != q:
            raise PredictivenessError(f"{where}: {len(self.query_centers)} query centres for {q} queries")
        n = len(self.db_centers)
        if self.db_names is not None and len(self.db_names) != n:
            raise PredictivenessError(f"{where}: {len(self.db_names)} database names for {n} centres")
        relevance = {}
        for kind, matrix in self.relevance.items():
            matrix = np.asarray(getattr(matrix, "relevant", matrix), bool)
            if matrix.shape != (q, n):
                raise PredictivenessError(f"{where}: {kind} relevance has shape {matrix.shape}, "
                                          f"expected (queries, database) = ({q}, {n})")
            relevance[str(kind)] = matrix
        self.relevance = relevance
        rankings = {}
        for descriptor, ranking in self.rankings.items():
            indices = np.asarray(ranking.cut_indices() if hasattr(ranking, "cut_indices")
                                 else ranking)
            if indices.ndim != 2 or len(indices) != q:
                raise PredictivenessError(f"{where}: the ranking of {descriptor!r} has shape "
                                          f"{indices.shape}, expected ({q}, K)")
            if indices.size and (indices.min() < NOT_RETRIEVED or indices.max() >= n
                                 or (indices[:, 0] == NOT_RETRIEVED).any()):
                raise PredictivenessError(f"{where}: the ranking of {descriptor!r} has database "
                                          f"indices outside [0, {n}) (or a query that "
                                          "retrieved nothing)")
            rankings[str(descriptor)] = indices.astype(np.intp)
        self.rankings = rankings

    def subset_mask(self, subset: str) -> np.ndarray:
        if subset == ALL_SUBSET:
            return np.ones(len(self.query_names), bool)
        if subset not in self.subsets:
            raise PredictivenessError(f"dataset {self.dataset!r} has no query subset {subset!r} "
                                      f"(it has {self.subsets})")
        return np.array([subset in s for s in self.query_subsets], bool)

    def analysis_subsets(self, include_all: bool = True) -> list[str]:
        """The dataset's subsets, plus "all" over every query when there are several (as the
        evaluation's summary has it)."""
        subsets = list(self.subsets)
        if include_all and ALL_SUBSET not in subsets:
            subsets.append(ALL_SUBSET)
        return subsets

    def descriptors(self) -> list[str]:
        """The descriptors ranked (not the task-specific rankings ``<descriptor>@<task>``)."""
        return [name for name in self.rankings if "@" not in name]

    def ranking(self, descriptor: str, task: str | None = None) -> np.ndarray:
        """The ranking a task read of a descriptor: ``<descriptor>@<task>`` where the descriptor
        has one of its own for that task (the oracle's Task 1, retrieve_for_task1), else the
        descriptor's one ranking."""
        if task is not None and f"{descriptor}@{task}" in self.rankings:
            return self.rankings[f"{descriptor}@{task}"]
        if descriptor not in self.rankings:
            raise PredictivenessError(f"dataset {self.dataset!r}: no ranking of descriptor "
                                      f"{descriptor!r} (have {sorted(self.rankings)})")
        return self.rankings[descriptor]

    def relevant(self, kind: str) -> np.ndarray:
        if kind not in self.relevance:
            raise PredictivenessError(f"dataset {self.dataset!r}: no {kind!r} relevance "
                                      f"(have {sorted(self.relevance)})")
        return self.relevance[kind]


def check_names(obj, dataset, where: str) -> None:
    """A Relevance / Retrieval must be over the dataset's queries and database, in its order
    (the files are written that way; a mismatch means a stale file)."""
    expected = {"query_names": [q.name for q in dataset.queries],
                "db_names": [im.name for im in dataset.mapping]}
    for attr, names in expected.items():
        got = getattr(obj, attr, None)
        if got is not None and list(got) != names:
            raise PredictivenessError(f"{where} is over other {attr} than the dataset "
                                      "(stale file? rerun the rule that wrote it)")


def query_set_from_dataset(dataset, relevance: Mapping, rankings: Mapping) -> QuerySet:
    """A QuerySet from a ``locbench.formats.dataset.Dataset``, relevance (kind -> Relevance or bool
    array) and rankings (descriptor -> Retrieval or index array).

    Relevance and Retrieval objects carry their query / database names; they must be the
    dataset's, in its order (the files are written that way; a mismatch means a stale file).
    """
    queries, mapping = dataset.queries, dataset.mapping
    for what, objects in (("relevance", relevance), ("retrieval", rankings)):
        for key, obj in objects.items():
            check_names(obj, dataset, f"dataset {dataset.name!r}: the {what} of {key!r}")
    centers = np.array([q.center if q.pose is not None else np.full(3, np.nan) for q in queries],
                       np.float64).reshape(-1, 3)
    return QuerySet(dataset.name, [q.name for q in queries], [tuple(q.subsets) for q in queries],
                    list(dataset.subsets), centers, dataset.centers(mapping), dict(relevance),
                    dict(rankings), [im.name for im in mapping],
                    {im.name: im.path for im in dataset.images})


def load_query_set(dataset: str | os.PathLike, relevance: Mapping[str, str | os.PathLike],
                   rankings: Mapping[str, str | os.PathLike]) -> QuerySet:
    """The QuerySet of a dataset file with its relevance files (kind -> path) and retrieval
    files (descriptor -> path); a file over other queries or database images than the
    dataset's is named as stale."""
    from ..formats.dataset import Dataset
    from ..retrieval.relevance import read_relevance
    from ..retrieval.ranking import read_retrieval

    data = Dataset.read(dataset)
    loaded = {}
    for what, paths, reader in (("relevance", relevance, read_relevance),
                                ("retrieval", rankings, read_retrieval)):
        loaded[what] = {}
        for key, path in paths.items():
            loaded[what][key] = reader(path)
            check_names(loaded[what][key], data, str(path))
    return query_set_from_dataset(data, loaded["relevance"], loaded["retrieval"])


@dataclass
class Cell:
    """One localization cell: its labels and its per-query ``errors.csv`` (a DataFrame with the
    columns query, localized, has_ground_truth, position_error_m, rotation_error_deg,
    within_<threshold>..., reason, as ``query_results.write_job`` writes it)."""
    dataset: str
    task: str
    method: str
    feature: str
    descriptor: str
    k: int
    errors: pd.DataFrame
    source: str = ""

    def __post_init__(self):
        self.k = int(self.k)
        if self.k < 1:
            raise PredictivenessError(f"{self.where}: k must be >= 1, got {self.k}")
        missing = [c for c in ERRORS_COLUMNS if c not in self.errors.columns]
        if missing:
            raise PredictivenessError(f"{self.where}: missing column(s) {missing} "
                                      f"(it has {list(self.errors.columns)})")

    @property
    def where(self) -> str:
        return self.source or (f"cell {self.dataset}/{self.task}/{self.method}/{self.feature}/"
                               f"{self.descriptor}/k{self.k}")

    @property
    def group(self) -> tuple:
        return (self.dataset, self.task, self.method, self.feature, self.k)

    def thresholds(self) -> list[str]:
        return [c[len(WITHIN_PREFIX):] for c in self.errors.columns if c.startswith(WITHIN_PREFIX)]

    def aligned(self, query_names: Sequence[str]) -> pd.DataFrame:
        """errors indexed by query in the given order; every query exactly once."""
        frame = self.errors
        names = frame["query"].astype(str)
        if names.duplicated().any():
            raise PredictivenessError(f"{self.where}: query {names[names.duplicated()].iloc[0]!r} "
                                      "appears twice in column 'query'")
        frame = frame.set_index(names)
        missing = [n for n in query_names if n not in frame.index]
        extra = sorted(set(frame.index) - set(query_names))
        if missing or extra:
            raise PredictivenessError(f"{self.where}: column 'query' does not list the dataset's "
                                      f"queries exactly (missing {missing[:3]}, extra {extra[:3]})")
        return frame.loc[list(query_names)]

    def within(self, query_names: Sequence[str], threshold: str) -> np.ndarray:
        """float (Q,): 1 localized within, 0 not, NaN without ground truth."""
        column = WITHIN_PREFIX + threshold
        frame = self.aligned(query_names)
        if column not in frame.columns:
            raise PredictivenessError(f"{self.where}: no column {column!r} (thresholds in the file: "
                                      f"{self.thresholds()})")
        gt = _bool_column(frame, "has_ground_truth", self.where)
        value = _bool_column(frame, column, self.where).astype(np.float64)
        return np.where(gt, value, np.nan)


def _bool_column(frame: pd.DataFrame, column: str, where: str) -> np.ndarray:
    values = frame[column]
    if values.dtype == bool:
        return values.to_numpy(bool)
    text = values.astype(str).str.strip().str.lower()
    known = text.isin(["true", "false", "1", "0", "1.0", "0.0"])
    if not known.all():
        raise PredictivenessError(f"{where}: column {column!r} must be boolean, found "
                                  f"{values[~known].iloc[0]!r}")
    return text.isin(["true", "1", "1.0"]).to_numpy(bool)


def cell_labels(task: str, variant: str) -> tuple[str, str]:
    """evaluation.cell_labels, its error a PredictivenessError."""
    try:
        return evaluation_cell_labels(task, variant)
    except ValueError as error:
        raise PredictivenessError(str(error)) from None


_READ_OPTIONS = {"keep_default_na": False,
                 "na_values": {"position_error_m": ["", "nan"],
                               "rotation_error_deg": ["", "nan"]}}


def read_errors_file(path: str | os.PathLike) -> pd.DataFrame:
    """A localization job's ``errors.csv`` as written (every cell's rows; see read_cell)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: the cell's errors file does not exist")
    try:
        errors = pd.read_csv(path, dtype={"query": str, "subsets": str, "reason": str,
                                          "method": str}, **_READ_OPTIONS)
    except pd.errors.EmptyDataError as error:
        raise PredictivenessError(f"{path}: empty errors file") from error
    for column in ("position_error_m", "rotation_error_deg"):
        if column in errors.columns:
            errors[column] = pd.to_numeric(errors[column], errors="raise")
    return errors


def cell_of_errors(errors: pd.DataFrame, path, dataset: str, task: str, descriptor: str,
                   variant: str, k: int) -> Cell:
    """The Cell of one (task, variant, k) among the rows of an errors file read by
    read_errors_file: a job's file keys its cells by its ``method`` and ``k`` columns; a file
    without them holds one cell."""
    method, feature = cell_labels(task, variant)
    if "method" in errors.columns and "k" in errors.columns:
        rows = errors[(errors["method"] == method) & (errors["k"] == int(k))]
        if rows.empty:
            raise PredictivenessError(f"{path}: no rows of cell method={method!r}, k={k} (it has "
                                      f"{sorted(set(zip(errors['method'], errors['k'])))})")
        errors = rows.drop(columns=["method", "k"]).reset_index(drop=True)
    return Cell(dataset, task, method, feature, descriptor, int(k), errors, str(path))


def read_cell(path: str | os.PathLike, dataset: str, task: str, descriptor: str, variant: str,
              k: int) -> Cell:
    """The Cell of one (task, variant, k) in an ``errors.csv`` with the labels its rule gives it
    (``variant``: Task 1's method or Task 2's local feature)."""
    return cell_of_errors(read_errors_file(path), path, dataset, task, descriptor, variant, k)


def group_cells(cells: Iterable[Cell]) -> dict[tuple, dict[str, Cell]]:
    """(dataset, task, method, feature, k) -> {descriptor: cell}, keys sorted."""
    groups: dict[tuple, dict[str, Cell]] = {}
    for cell in cells:
        by_descriptor = groups.setdefault(cell.group, {})
        if cell.descriptor in by_descriptor:
            raise PredictivenessError(f"{cell.where}: a second cell of descriptor "
                                      f"{cell.descriptor!r} for {cell.group} "
                                      f"(first: {by_descriptor[cell.descriptor].where})")
        by_descriptor[cell.descriptor] = cell
    return {key: groups[key] for key in sorted(groups, key=lambda g: tuple(map(str, g)))}


def common_thresholds(cells: Iterable[Cell], thresholds=None) -> list[str]:
    """The thresholds to analyse: those given (checked present in every cell), else the
    ``within_*`` columns that every cell has, in the first cell's order."""
    cells = list(cells)
    if thresholds is not None:
        wanted = [str(t) for t in thresholds]
        for cell in cells:
            have = cell.thresholds()
            missing = [t for t in wanted if t not in have]
            if missing:
                raise PredictivenessError(f"{cell.where}: no column(s) "
                                          f"{[WITHIN_PREFIX + t for t in missing]} (has {have})")
        return wanted
    if not cells:
        return []
    common = cells[0].thresholds()
    for cell in cells[1:]:
        common = [t for t in common if t in cell.thresholds()]
    return common


# -- every cell's per-query outcomes in one table ---------------------------------------------
# The per-query analyses (correlation, predictiveness, failures, comparisons, galleries) each
# read every cell; one gathered table is one input for each of them instead of hundreds of
# errors files (fewer files for Snakemake to track, one read per analysis).

CELL_LABELS = ("dataset", "task", "descriptor", "variant", "k")


def write_outcomes_table(cells: Sequence[Mapping], path: str | os.PathLike) -> int:
    """Gather the errors.csv of every cell record ({dataset, task, descriptor, variant, k,
    errors}) into one CSV under the cell's labels; returns the number of rows."""
    from ..infra.io_utils import atomic_path

    frames, files = [], {}
    for record in cells:
        source = record["errors"]
        if source not in files:  # a job's file holds several cells: read once
            files[source] = read_errors_file(source)
        cell = cell_of_errors(files[source], source, record["dataset"], record["task"],
                              record["descriptor"], record["variant"], record["k"])
        labels = pd.DataFrame({c: [record[c]] * len(cell.errors) for c in CELL_LABELS})
        frames.append(pd.concat([labels, cell.errors], axis=1))
    table = (pd.concat(frames, ignore_index=True) if frames
             else pd.DataFrame(columns=[*CELL_LABELS, *ERRORS_COLUMNS]))
    with atomic_path(path) as tmp:
        table.to_csv(tmp, index=False)  # full precision: the analyses read the same floats
    return len(table)


class OutcomesTable:
    """The gathered table, read once; ``cell(record)`` is the Cell of one record, exactly as
    ``read_cell`` reads that cell's own errors.csv."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: the gathered per-query outcomes do not exist")
        dtypes = {c: str for c in ("query", "subsets", "reason", "dataset", "task",
                                   "descriptor", "variant")}
        try:
            table = pd.read_csv(self.path, dtype=dtypes, **_READ_OPTIONS)
        except pd.errors.EmptyDataError as error:
            raise PredictivenessError(f"{self.path}: empty outcomes table") from error
        missing = [c for c in (*CELL_LABELS, *ERRORS_COLUMNS) if c not in table.columns]
        if missing:
            raise PredictivenessError(f"{self.path}: missing column(s) {missing}")
        for column in ("position_error_m", "rotation_error_deg"):
            if column in table.columns:
                table[column] = pd.to_numeric(table[column], errors="raise")
        self.frames = {}
        for key, frame in table.groupby(list(CELL_LABELS), sort=False):
            dataset, task, descriptor, variant, k = key
            self.frames[(dataset, task, descriptor, variant, int(k))] = (
                frame.drop(columns=list(CELL_LABELS)).reset_index(drop=True))

    def cell(self, record: Mapping) -> Cell:
        key = (record["dataset"], record["task"], record["descriptor"], record["variant"],
               int(record["k"]))
        if key not in self.frames:
            raise PredictivenessError(f"{self.path}: no rows of cell {dict(zip(CELL_LABELS, key))} "
                                      "(stale table? rerun query_outcomes_table)")
        method, feature = cell_labels(key[1], key[3])
        return Cell(key[0], key[1], method, feature, key[2], key[4], self.frames[key],
                    f"{self.path} cell {'/'.join(map(str, key))}")
