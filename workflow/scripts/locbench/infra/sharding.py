"""How a dataset's work is split into jobs: image shards of the local features, parts of the
database pairs' matches, and query shards of localization (with the query pairs' matches).

The split is fixed by the config before any job runs (the DAG stays static): a dataset entry's
``shards`` section gives the counts; a count it leaves out is derived from the dataset's size
where the config knows it (synthetic scenes) and the ``sharding`` section's capacities, else 1
(a real dataset's size is known only after its import).

A shard or part is named ``<i>of<n>`` (1-based), so that a file of one split is never mistaken
for a file of another. Shard i of n holds the items ``[(i-1) * N // n, i * N // n)`` of an ordered
list of N: contiguous, balanced within one item, and the same for every job that asks.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping, Sequence, TypeVar

T = TypeVar("T")

PART_PATTERN = r"[1-9]\d*of[1-9]\d*"


@dataclass(frozen=True)
class ShardCounts:
    """How many jobs each stage of one dataset is split into."""

    features: int = 1  # image shards of local-feature extraction
    matching: int = 1  # parts of the database-database pairs (map and Task 2a's local models)
    localization: int = 1  # query shards of Tasks 2a and 2b, and of the query pairs' matching

    @classmethod
    def for_dataset(cls, entry: Mapping, sharding: Mapping) -> "ShardCounts":
        """The counts of a validated dataset entry: its `shards` section, else derived from its
        size and the capacities of the config's validated `sharding` section."""
        capacities = sharding
        given = entry.get("shards") or {}
        n_mapping = n_query = None
        if entry["format"] == "synthetic" or entry.get("base_format") == "synthetic":
            # A sweep level of a synthetic scene: its base's sizes (a density or viewpoint-gap
            # level has fewer database images; the counts stay the base's).
            n_mapping, n_query = int(entry["n_mapping"]), int(entry["n_query"])

        def derived(n, capacity):
            return 1 if n is None else max(1, math.ceil(n / int(capacity)))

        return cls(
            features=int(given.get("features") or derived(
                None if n_mapping is None else n_mapping + n_query,
                capacities["images_per_feature_shard"])),
            matching=int(given.get("matching") or derived(
                n_mapping, capacities["database_images_per_match_part"])),
            localization=int(given.get("localization") or derived(
                n_query, capacities["queries_per_localization_shard"])))


def part_names(count: int) -> list[str]:
    """The names of the parts of a split in ``count``: ``1of3``, ``2of3``, ``3of3``."""
    if count < 1:
        raise ValueError(f"a split needs at least one part, got {count}")
    return [f"{i}of{count}" for i in range(1, count + 1)]


def parse_part(name: str) -> tuple[int, int]:
    """``"2of3"`` -> (2, 3); anything else is a ValueError naming it."""
    match = re.fullmatch(r"([1-9]\d*)of([1-9]\d*)", str(name))
    if not match or int(match.group(1)) > int(match.group(2)):
        raise ValueError(f"not a part name (<i>of<n>, 1 <= i <= n): {name!r}")
    return int(match.group(1)), int(match.group(2))


def part_bounds(n_items: int, part: str) -> tuple[int, int]:
    """[start, stop) of the items of ``part`` in an ordered list of ``n_items``."""
    i, n = parse_part(part)
    return (i - 1) * n_items // n, i * n_items // n


def part_of(items: Sequence[T], part: str) -> list[T]:
    """The items of ``part`` (``"<i>of<n>"``) of an ordered list."""
    start, stop = part_bounds(len(items), part)
    return list(items[start:stop])


def split(items: Sequence[T], count: int) -> list[list[T]]:
    """Every part of a list split in ``count``, in order (their concatenation is the list)."""
    return [part_of(items, name) for name in part_names(count)]
