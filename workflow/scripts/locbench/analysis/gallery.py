"""A gallery of the worst queries: what retrieval gave the queries that localization lost.

One self-contained HTML page per localization cell (task, method, feature, descriptor, k): the
N worst queries, i.e. those not localized first (with their failure cause from
``failures.attribute_causes``), then the localized ones by decreasing position error. For each
query: its image, the top k database images of the descriptor's ranking, each framed green
with "✓ relevant" or red with "✗ not relevant" (and saying so in its alt text), and the
outcome of every cell of the same descriptor for that query (localized or not, position
and rotation error, cause), so that a Task 2b failure can be seen beside the same query's
Task 1 and Task 2a results.

Thumbnails are small JPEGs embedded as base64 ``data:`` URIs and the style sheet is inline:
the page references no other file, so it still works when moved or mailed. Pages and the
index are written through ``io_utils.atomic_path``. The same inputs give the same bytes (no
timestamps; OpenCV's JPEG encoder is deterministic).
"""
from __future__ import annotations

import base64
import html
import math
import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from ..localization.evaluation import format_threshold, parse_threshold
from .failures import CAUSES, DEFAULT_RELEVANCE, attribute_causes
from ..infra.io_utils import atomic_path
from .query_outcomes import Cell, QuerySet, _bool_column
from ..retrieval.ranking import NOT_RETRIEVED

DEFAULT_N = 20
# Small thumbnails: a page of 20 queries at k = 20 holds 420 of them (about 4 kB each here).
THUMB_PX = 128  # longest side of a retrieved image's thumbnail
QUERY_PX = 200  # longest side of the query's thumbnail
JPEG_QUALITY = 75
RELEVANT_COLOUR = "#1a9850"
IRRELEVANT_COLOUR = "#d73027"
INDEX_NAME = "index.html"
TASK_LABELS = {"task1": "Task 1", "task2a": "Task 2a", "task2b": "Task 2b"}

_STYLE = f"""
body {{ font-family: sans-serif; margin: 1.5em; color: #222; }}
h1 {{ font-size: 1.4em; }} h2 {{ font-size: 1.1em; margin: 0 0 .4em 0; }}
.summary {{ color: #444; }}
section.query {{ border-top: 1px solid #ccc; padding: .8em 0; }}
.top {{ display: flex; gap: 1.2em; align-items: flex-start; flex-wrap: wrap; }}
figure {{ margin: 0; }}
figcaption {{ font-size: .8em; color: #444; max-width: {THUMB_PX + 8}px; overflow-wrap: anywhere; }}
table.outcomes {{ border-collapse: collapse; font-size: .85em; }}
table.outcomes th, table.outcomes td {{ border: 1px solid #ddd; padding: .2em .5em; text-align: left; }}
tr.this-run {{ font-weight: bold; }}
.cause {{ background: #444; color: #fff; border-radius: 3px; padding: 0 .4em; font-size: .85em; }}
ol.retrieved {{ list-style: none; display: flex; flex-wrap: wrap; gap: .6em; padding: 0; margin: .6em 0 0 0; }}
ol.retrieved img {{ border: 4px solid; display: block; }}
li.relevant img {{ border-color: {RELEVANT_COLOUR}; }}
li.irrelevant img {{ border-color: {IRRELEVANT_COLOUR}; }}
.mark {{ display: inline-block; color: #fff; font-weight: bold; padding: 0 .3em; border-radius: 3px; }}
li.relevant .mark {{ background-color: {RELEVANT_COLOUR}; }}
li.irrelevant .mark {{ background-color: {IRRELEVANT_COLOUR}; }}
table.index td, table.index th {{ padding: .2em .8em; text-align: left; }}
"""


class GalleryError(ValueError):
    """Bad gallery input (missing image, unknown query); the message names it."""


# ----------------------------------------------------------------------------- selection

def worst_queries(errors: pd.DataFrame, n: int, where: str = "errors") -> list[str]:
    """Names of the ``n`` worst queries with ground truth: not localized first (by name), then
    localized by decreasing position error (ties: larger rotation error, then name).

    ``errors``: a cell's errors table (columns query, localized, has_ground_truth,
    position_error_m, rotation_error_deg).
    """
    if int(n) < 0:
        raise GalleryError(f"{where}: the number of queries must be >= 0, got {n}")
    for column in ("query", "localized", "has_ground_truth", "position_error_m"):
        if column not in errors.columns:
            raise GalleryError(f"{where}: missing column {column!r} (it has {list(errors.columns)})")
    names = errors["query"].astype(str).to_numpy()
    gt = _bool_column(errors, "has_ground_truth", where)
    localized = _bool_column(errors, "localized", where)
    position = pd.to_numeric(errors["position_error_m"], errors="coerce").to_numpy(np.float64)
    rotation = (pd.to_numeric(errors["rotation_error_deg"], errors="coerce").to_numpy(np.float64)
                if "rotation_error_deg" in errors.columns else np.zeros(len(names)))
    # A localized query's errors are finite; NaN would sort arbitrarily: treat it as an error.
    bad = gt & localized & ~np.isfinite(position)
    if bad.any():
        raise GalleryError(f"{where}: localized query {names[bad][0]!r} has no finite "
                           "position_error_m")
    keys = [(bool(localized[i]), -position[i] if localized[i] else 0.0,
             -(rotation[i] if np.isfinite(rotation[i]) else 0.0) if localized[i] else 0.0,
             names[i]) for i in np.nonzero(gt)[0]]
    keys.sort()
    return [key[3] for key in keys[:int(n)]]


def companion_cells(cell: Cell, cells: Iterable[Cell]) -> list[Cell]:
    """The cells whose outcome is shown beside ``cell``'s: the same dataset and descriptor, one
    per (task, method, feature), at the k closest to ``cell.k`` (ties: the smaller k);
    ``cell`` itself first, then by task, method, feature."""
    best: dict[tuple, Cell] = {}
    for other in cells:
        if other.dataset != cell.dataset or other.descriptor != cell.descriptor:
            continue
        key = (other.task, other.method, other.feature)
        current = best.get(key)
        if current is None or ((abs(other.k - cell.k), other.k)
                               < (abs(current.k - cell.k), current.k)):
            best[key] = other
    own = (cell.task, cell.method, cell.feature)
    best[own] = cell
    return [cell] + [best[key] for key in sorted(best) if key != own]


# ----------------------------------------------------------------------------- images

class Thumbnails:
    """JPEG thumbnails as data URIs, made once per (image file, size)."""

    def __init__(self, quality: int = JPEG_QUALITY):
        self.quality = int(quality)
        self._cache: dict[tuple[str, int], tuple[str, int, int]] = {}

    def get(self, path: str, max_side: int, what: str) -> tuple[str, int, int]:
        """(data URI, width, height) of the image at ``path`` scaled to ``max_side``."""
        key = (str(path), int(max_side))
        if key not in self._cache:
            import cv2

            if not Path(path).is_file():
                raise GalleryError(f"{path}: image file of {what} is missing")
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise GalleryError(f"{path}: image of {what} cannot be decoded")
            height, width = image.shape[:2]
            scale = min(1.0, max_side / max(height, width))
            size = (max(1, round(width * scale)), max(1, round(height * scale)))
            if scale < 1.0:
                image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
            ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
            if not ok:
                raise GalleryError(f"{path}: cannot encode a thumbnail of {what}")
            uri = "data:image/jpeg;base64," + base64.b64encode(data.tobytes()).decode("ascii")
            self._cache[key] = (uri, size[0], size[1])
        return self._cache[key]


def _image_path(query_set: QuerySet, name: str) -> str:
    if name not in query_set.image_paths:
        raise GalleryError(f"dataset {query_set.dataset!r}: no image path for {name!r} "
                           "(QuerySet.image_paths)")
    return query_set.image_paths[name]


# ----------------------------------------------------------------------------- html

def _e(text) -> str:
    return html.escape(str(text), quote=True)


def task_title(cell: Cell) -> str:
    label = TASK_LABELS.get(cell.task, cell.task)
    variant = cell.method if cell.task == "task1" else cell.feature
    return f"{label} ({variant})"


def threshold_text(threshold: str) -> str:
    m, deg = parse_threshold(threshold)
    return f"({m:g} m, {deg:g}\u00b0)"


def _error_text(value: float, unit: str) -> str:
    if not math.isfinite(value):
        return "\u2014"
    return f"{value:.2f} {unit}" if unit == "m" else f"{value:.2f}\u00b0"


def page_name(cell: Cell) -> str:
    stem = f"{cell.task}_{cell.method}_{cell.feature}_{cell.descriptor}_k{cell.k}"
    return re.sub(r"[^A-Za-z0-9._-]", "_", stem) + ".html"


def _outcomes(cells: Sequence[Cell], query_set: QuerySet, threshold: str, relevance: str) -> dict:
    """cell index -> (aligned errors, causes, within) for the outcome tables."""
    out = {}
    for i, cell in enumerate(cells):
        out[i] = (cell.aligned(query_set.query_names),
                  attribute_causes(cell, query_set, threshold, relevance),
                  cell.within(query_set.query_names, threshold))
    return out


def gallery_page(query_set: QuerySet, cell: Cell, companions: Sequence[Cell] = (),
                 n: int = DEFAULT_N, *, threshold: str,
                 relevance: str = DEFAULT_RELEVANCE, thumb_px: int = THUMB_PX,
                 query_px: int = QUERY_PX, max_retrieved: int | None = None,
                 thumbnails: Thumbnails | None = None, index_link: str | None = None) -> str:
    """The HTML of one cell's page (see the module docstring).

    ``companions``: cells whose outcomes are shown too (:func:`companion_cells`; ``cell`` is
    added first if absent). ``max_retrieved``: thumbnails per query (default the cell's k,
    limited by the ranking's length). ``index_link``: href of the index page, or None for no link.
    """
    threshold = format_threshold(*parse_threshold(threshold))
    if cell.dataset != query_set.dataset:
        raise GalleryError(f"{cell.where}: cell of dataset {cell.dataset!r}, query set of "
                           f"{query_set.dataset!r}")
    shown = [cell] + [c for c in companions if c is not cell]
    thumbnails = thumbnails or Thumbnails()
    names = query_set.query_names
    row_of = {name: i for i, name in enumerate(names)}
    ranking = query_set.ranking(cell.descriptor, cell.task)
    relevant = query_set.relevant(relevance)
    n_show = min(cell.k if max_retrieved is None else int(max_retrieved), ranking.shape[1])
    outcomes = _outcomes(shown, query_set, threshold, relevance)
    _, causes, within = outcomes[0]
    worst = worst_queries(cell.aligned(names).reset_index(drop=True), n, cell.where)

    has_gt = np.isfinite(within)
    n_gt = int(has_gt.sum())
    n_within = int(np.nansum(within))
    cause_counts = ", ".join(f"{c} {int((causes == c).sum())}" for c in CAUSES
                             if (causes == c).any()) or "none"
    title = (f"Worst queries: {task_title(cell)}, {cell.descriptor}, k = {cell.k} "
             f"({query_set.dataset})")
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             f"<title>{_e(title)}</title>", f"<style>{_STYLE}</style>", "</head>", "<body>",
             f"<h1>{_e(title)}</h1>"]
    if index_link:
        parts.append(f'<p><a href="{_e(index_link)}">all gallery pages</a></p>')
    parts.append(f'<p class="summary">{n_within} of {n_gt} queries with ground truth localized '
                 f"within {_e(threshold_text(threshold))}; causes of the others: "
                 f"{_e(cause_counts)}. Retrieved images are marked by {_e(relevance)} relevance. "
                 f"Showing the {len(worst)} worst queries: not localized first, then by "
                 "decreasing position error.</p>")
    for rank, name in enumerate(worst, 1):
        q = row_of[name]
        cause = causes[q]
        heading = f"{rank}. {_e(name)}"
        if cause:
            heading += f' <span class="cause">{_e(cause)}</span>'
        uri, w, h = thumbnails.get(_image_path(query_set, name), query_px, f"query {name!r}")
        own = [x for x in query_set.query_subsets[q] if x != "all"]
        subsets = f" ({', '.join(own)})" if own else ""
        parts += [f'<section class="query" id="query-{rank}" data-query="{_e(name)}">',
                  f"<h2>{heading}</h2>", '<div class="top">',
                  (f'<figure class="query-image"><img src="{uri}" width="{w}" height="{h}" '
                   f'alt="query image {_e(name)}"><figcaption>query{_e(subsets)}'
                   "</figcaption></figure>"),
                  ('<table class="outcomes"><tr><th>task</th><th>k</th><th>outcome</th>'
                   "<th>position error</th><th>rotation error</th><th>cause</th></tr>")]
        for i, other in enumerate(shown):
            frame, other_causes, other_within = outcomes[i]
            localized = bool(_bool_column(frame.iloc[[q]], "localized", other.where)[0])
            if not np.isfinite(other_within[q]):
                outcome = "no ground truth"
            elif other_within[q] > 0.5:
                outcome = f"localized within {threshold_text(threshold)}"
            elif localized:
                outcome = "localized, outside the threshold"
            else:
                reason = str(frame["reason"].iloc[q]) if "reason" in frame.columns else ""
                outcome = f"failed: {reason}" if reason else "failed"
            position = float(pd.to_numeric(frame["position_error_m"].iloc[q], errors="coerce"))
            rotation = (float(pd.to_numeric(frame["rotation_error_deg"].iloc[q], errors="coerce"))
                        if "rotation_error_deg" in frame.columns else math.nan)
            css = ' class="this-run"' if i == 0 else ""
            parts.append(f"<tr{css}><td>{_e(task_title(other))}</td><td>{other.k}</td>"
                         f"<td>{_e(outcome)}</td><td>{_e(_error_text(position, 'm'))}</td>"
                         f"<td>{_e(_error_text(rotation, 'deg'))}</td>"
                         f"<td>{_e(other_causes[q] or chr(0x2014))}</td></tr>")
        parts += ["</table>", "</div>", (f'<ol class="retrieved" aria-label="top {n_show} '
                                         f'retrieved by {_e(cell.descriptor)}">')]
        # An adaptive ranking's query shows only the images it retrieved.
        for r, db in enumerate((d for d in ranking[q, :n_show] if d != NOT_RETRIEVED), 1):
            db_name = (query_set.db_names[db] if query_set.db_names is not None else str(db))
            ok = bool(relevant[q, db])
            uri, w, h = thumbnails.get(_image_path(query_set, db_name), thumb_px,
                                       f"database image {db_name!r}")
            distance = float(np.linalg.norm(query_set.db_centers[db] - query_set.query_centers[q]))
            state = "relevant" if ok else "not relevant"
            mark = "\u2713 relevant" if ok else "\u2717 not relevant"
            parts.append(
                f'<li class="{"relevant" if ok else "irrelevant"}" data-relevant="{int(ok)}">'
                f'<figure><img src="{uri}" width="{w}" height="{h}" '
                f'alt="rank {r}: {_e(db_name)}, {state} ({_e(relevance)})">'
                f'<figcaption><span class="mark">{mark}</span> #{r} {_e(db_name)}'
                f"<br>{_e(_error_text(distance, 'm'))} from the query</figcaption></figure></li>")
        parts += ["</ol>", "</section>"]
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def write_gallery(out_dir: str | os.PathLike, query_set: QuerySet, cells: Iterable[Cell],
                  pages: Iterable[Cell] | None = None, n: int = DEFAULT_N, *,
                  threshold: str, relevance: str = DEFAULT_RELEVANCE,
                  thumb_px: int = THUMB_PX, query_px: int = QUERY_PX,
                  max_retrieved: int | None = None) -> list[Path]:
    """Write one page per cell of ``pages`` (default: every cell) into ``out_dir``, named
    :func:`page_name`, and ``index.html`` linking them; returns the paths, index last.

    ``cells``: all cells of the dataset (the companions' outcomes come from them).
    """
    cells = list(cells)
    pages = cells if pages is None else list(pages)
    for cell in cells + pages:
        if cell.dataset != query_set.dataset:
            raise GalleryError(f"{cell.where}: cell of dataset {cell.dataset!r}, gallery of "
                               f"{query_set.dataset!r}")
    out_dir = Path(out_dir)
    thumbnails = Thumbnails()
    order = sorted(pages, key=lambda r: (r.task, r.method, r.feature, r.descriptor, r.k))
    written, entries = [], []
    threshold = format_threshold(*parse_threshold(threshold))
    for cell in order:
        text = gallery_page(query_set, cell, companion_cells(cell, cells), n, threshold=threshold,
                            relevance=relevance, thumb_px=thumb_px, query_px=query_px,
                            max_retrieved=max_retrieved, thumbnails=thumbnails,
                            index_link=INDEX_NAME)
        path = out_dir / page_name(cell)
        with atomic_path(path) as tmp:
            tmp.write_text(text, encoding="utf-8")
        written.append(path)
        within = cell.within(query_set.query_names, threshold)
        entries.append((cell, path.name, int(np.nansum(within)), int(np.isfinite(within).sum())))
    lines = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             f"<title>Worst-query gallery ({_e(query_set.dataset)})</title>",
             f"<style>{_STYLE}</style>", "</head>", "<body>",
             f"<h1>Worst-query gallery: {_e(query_set.dataset)}</h1>",
             (f'<p class="summary">Accuracy within {_e(threshold_text(threshold))}; each page '
              f"shows the {int(n)} worst queries of one run.</p>"),
             ('<table class="index"><tr><th>task</th><th>descriptor</th><th>k</th>'
              "<th>localized within</th></tr>")]
    for cell, name, n_within, n_gt in entries:
        lines.append(f'<tr><td>{_e(task_title(cell))}</td><td><a href="{_e(name)}">'
                     f"{_e(cell.descriptor)}</a></td><td>{cell.k}</td>"
                     f"<td>{n_within} / {n_gt}</td></tr>")
    lines += ["</table>", "</body>", "</html>", ""]
    index = out_dir / INDEX_NAME
    with atomic_path(index) as tmp:
        tmp.write_text("\n".join(lines), encoding="utf-8")
    return written + [index]
