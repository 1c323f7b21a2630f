"""The sweep kinds, their levels and labels, and the expansion of sweep entries into datasets.

A sweep entry of ``datasets:`` (format ``sweep``) names its base dataset (``of``), its kind
(``sweep``) and its levels, listed from the easiest to the hardest (the order is checked: the
difficulty table compares every level with the first):

- ``viewpoint_gap``: levels in metres ``d`` (0: the base's database). A database image is
  withheld from the level's database when it lies within ``d`` metres of *any* query (and,
  with ``angle_deg``, also looks within that many degrees of the query's viewing direction).
  One database per level, not one per query: Task 2b's global map is built once per dataset
  and must not contain what a query may not see, and Task 2a's local models, the rankings and
  the retrieval metrics then all read the same database without a per-query exclusion list.
  The price is that a query loses the images near other queries too; the level's log and its
  dataset say how many database images remain and how far each query is from its nearest one.
- ``density``: levels ``n`` (1: every image): every n-th database image in capture order
  (dataset order), the first kept.
- ``illumination`` (synthetic bases only): levels of darkness in [0, 1]: 0 the scene's day
  lighting, 1 its night; in between the lighting is blended (locbench.synthetic.illumination).
  Every query is rendered again from the same pose at that light; the database stays day.
- ``quality``: the query images degraded by ``degradation``: ``blur`` (Gaussian sigma in
  pixels), ``noise`` (Gaussian standard deviation in grey levels), ``jpeg`` (JPEG quality,
  100 down to 1) or ``resolution`` (scale factor in (0, 1]: the query camera's intrinsics scale
  with it).

``expand_sweeps(config)`` replaces every sweep entry by its level datasets (each a copy of its
base's entry with the sweep's keys, format ``sweep``) and every mention of the sweep in
``grid.datasets`` by its levels in order. Plain Python, no images.
"""
from __future__ import annotations

import copy
import math
from collections.abc import Mapping

from ..infra.config import ConfigError

SWEEP_KINDS = ("viewpoint_gap", "density", "illumination", "quality")
DEGRADATIONS = ("blur", "noise", "jpeg", "resolution")
LEVEL_SEPARATOR = "@"
# Synthetic scene kinds with a day and a night lighting: what an illumination sweep darkens.
LIT_KINDS = ("handheld", "driving")
# The keys a sweep entry gives its levels (the rest of a level's entry is its base's).
SWEEP_KEYS = ("sweep", "degradation", "angle_deg")


def _number(value: float) -> str:
    """A level as the shortest text that reads back as it (2.0 -> "2", 0.25 -> "0.25")."""
    value = float(value)
    return str(int(value)) if value.is_integer() else repr(value)


def level_label(sweep: str, level, degradation: str | None = None) -> str:
    """The label of a level in its dataset's name: ``gap4`` (metres), ``every3``, ``dark50``
    (per cent of the night), ``blur2``, ``noise8``, ``jpeg20``, ``res50`` (per cent of the
    base's width)."""
    if sweep == "viewpoint_gap":
        return f"gap{_number(level)}"
    if sweep == "density":
        return f"every{int(level)}"
    if sweep == "illumination":
        return f"dark{_number(round(100 * float(level), 6))}"
    if sweep == "quality":
        if degradation == "resolution":
            return f"res{_number(round(100 * float(level), 6))}"
        return f"{degradation}{_number(level)}"
    raise ValueError(f"unknown sweep kind {sweep!r}; expected one of {', '.join(SWEEP_KINDS)}")


def level_name(base: str, sweep: str, level, degradation: str | None = None) -> str:
    return f"{base}{LEVEL_SEPARATOR}{level_label(sweep, level, degradation)}"


def _harder(sweep: str, degradation: str | None) -> int:
    """+1 where a larger level is harder, -1 where a smaller one is (JPEG quality, resolution)."""
    return -1 if sweep == "quality" and degradation in ("jpeg", "resolution") else 1


def _check_level(where: str, sweep: str, degradation: str | None, level) -> None:
    if isinstance(level, bool) or not isinstance(level, (int, float)) or not math.isfinite(level):
        raise ConfigError(f"{where}: {level!r} is not a number")
    if sweep == "density" and (not float(level).is_integer() or level < 1):
        raise ConfigError(f"{where}: {level!r} is no density level; keep every n-th database "
                          "image, n an integer >= 1")
    if sweep == "viewpoint_gap" and level < 0:
        raise ConfigError(f"{where}: {level!r} metres; a viewpoint gap is >= 0")
    if sweep == "illumination" and not 0 <= level <= 1:
        raise ConfigError(f"{where}: darkness {level!r} is outside [0, 1] (0 day, 1 night)")
    if sweep == "quality":
        if degradation in ("blur", "noise") and level < 0:
            raise ConfigError(f"{where}: {degradation} {level!r} is negative")
        if degradation == "jpeg" and (not float(level).is_integer() or not 1 <= level <= 100):
            raise ConfigError(f"{where}: JPEG quality {level!r} is not an integer in 1..100")
        if degradation == "resolution" and not 0 < level <= 1:
            raise ConfigError(f"{where}: resolution scale {level!r} is outside (0, 1]")


def check_sweep(name: str, entry: Mapping, datasets: Mapping) -> None:
    """Raise ConfigError naming ``datasets.<name>`` and its key where the sweep entry is wrong."""
    where = f"datasets.{name}"
    for key in ("of", "sweep", "levels"):
        if key not in entry:
            raise ConfigError(f"{where}: a sweep needs the key {key!r}")
    base, sweep = entry["of"], entry["sweep"]
    if base not in datasets:
        raise ConfigError(f"{where}.of names {base!r}, which is not defined under 'datasets:' "
                          f"(defined: {', '.join(sorted(datasets))})")
    base_entry = datasets[base]
    if base_entry["format"] == "sweep":
        raise ConfigError(f"{where}.of names {base!r}, itself a sweep: a sweep derives from a "
                          "dataset with images")
    if base_entry.get("role", "evaluation") != "evaluation" or entry.get("role",
                                                                       "evaluation") != "evaluation":
        raise ConfigError(f"{where}: a sweep and its base are evaluated datasets; the training "
                          "split stays as it is (role training is refused)")
    if base_entry["format"] != "synthetic" and not base_entry.get("query_ground_truth", True):
        raise ConfigError(f"{where}.of names {base!r}, whose queries have no ground truth: a "
                          "sweep measures how accuracy falls, which needs query poses")
    if sweep not in SWEEP_KINDS:
        raise ConfigError(f"{where}.sweep is {sweep!r}; expected one of {', '.join(SWEEP_KINDS)}")
    if sweep == "illumination" and base_entry["format"] != "synthetic":
        raise ConfigError(f"{where}: an illumination sweep renders the queries again at other "
                          f"light, which only a synthetic base can; {base!r} is "
                          f"{base_entry['format']}")
    if sweep == "illumination" and base_entry.get("scene") not in LIT_KINDS:
        raise ConfigError(f"{where}: the {base_entry.get('scene')} scene {base!r} has one "
                          "lighting; an illumination sweep darkens a scene with a day and a "
                          f"night ({', '.join(LIT_KINDS)})")
    degradation = entry.get("degradation")
    if sweep == "quality" and degradation not in DEGRADATIONS:
        raise ConfigError(f"{where}.degradation is {degradation!r}; a quality sweep needs one of "
                          f"{', '.join(DEGRADATIONS)}")
    if sweep != "quality" and degradation is not None:
        raise ConfigError(f"{where}.degradation is for quality sweeps, not {sweep}")
    if entry.get("angle_deg") is not None and sweep != "viewpoint_gap":
        raise ConfigError(f"{where}.angle_deg is for viewpoint_gap sweeps, not {sweep}")
    levels = list(entry["levels"])
    if not levels:
        raise ConfigError(f"{where}.levels is empty")
    for i, level in enumerate(levels):
        _check_level(f"{where}.levels[{i}]", sweep, degradation, level)
    direction = _harder(sweep, degradation)
    for i in range(1, len(levels)):
        if direction * (levels[i] - levels[i - 1]) <= 0:
            order = "increasing" if direction > 0 else "decreasing"
            raise ConfigError(f"{where}.levels {levels} are not strictly {order}: list them from "
                              "the easiest to the hardest (the difficulty table compares each "
                              "level with the first)")
    for level in levels:
        derived = level_name(base, sweep, level, degradation)
        if derived in datasets:
            raise ConfigError(f"{where}: its level {level!r} is the dataset {derived!r}, which "
                              "'datasets:' defines already; rename that entry")


def level_entries(name: str, entry: Mapping, datasets: Mapping) -> dict[str, dict]:
    """The level datasets of a checked sweep entry: name -> entry (the base's, with the sweep's
    keys, ``level``, ``level_index`` and ``family``, the sweep entry's name)."""
    base = entry["of"]
    base_entry = datasets[base]
    out = {}
    for index, level in enumerate(entry["levels"]):
        level_entry = copy.deepcopy(dict(base_entry))
        level_entry.update({"format": "sweep", "of": base, "base_format": base_entry["format"],
                            "family": name, "level": level, "level_index": index,
                            "label": level_label(entry["sweep"], level, entry.get("degradation"))})
        for key in SWEEP_KEYS:
            level_entry[key] = entry.get(key)
        out[level_name(base, entry["sweep"], level, entry.get("degradation"))] = level_entry
    return out


def is_sweep_definition(entry: Mapping) -> bool:
    """A sweep entry as written (with ``levels``), not one of its expanded levels."""
    return entry.get("format") == "sweep" and "levels" in entry


def expand_sweeps(config: Mapping) -> dict:
    """``config`` with every sweep entry replaced by its level datasets, and every sweep named
    in ``grid.datasets`` by its levels in order (a level may be named on its own too). The
    other datasets keep their order; idempotent."""
    datasets = config["datasets"]
    expanded, families = {}, {}
    for name, entry in datasets.items():
        if not is_sweep_definition(entry):
            expanded[name] = entry
            continue
        check_sweep(name, entry, datasets)
        levels = level_entries(name, entry, datasets)
        expanded.update(levels)
        families[name] = list(levels)
    grid_datasets = []
    for name in config["grid"]["datasets"]:
        grid_datasets += families.get(name, [name])
    out = dict(config)
    out["datasets"] = expanded
    out["grid"] = {**config["grid"], "datasets": list(dict.fromkeys(grid_datasets))}
    return out


def sweep_levels(datasets: Mapping, names=None) -> list[dict]:
    """One record per level dataset (of ``names``, default every dataset): its family (the
    sweep entry's name), base, kind, degradation, level, its index and label, and the dataset,
    in family order then level order: what the difficulty table and figure draw."""
    rows = []
    for name in (datasets if names is None else names):
        entry = datasets[name]
        if entry.get("format") != "sweep" or "level" not in entry:
            continue
        rows.append({"family": entry["family"], "base": entry["of"], "sweep": entry["sweep"],
                     "degradation": entry.get("degradation"), "level": entry["level"],
                     "level_index": entry["level_index"], "label": entry["label"],
                     "dataset": name})
    order = list(dict.fromkeys(r["family"] for r in rows))
    return sorted(rows, key=lambda r: (order.index(r["family"]), r["level_index"]))
