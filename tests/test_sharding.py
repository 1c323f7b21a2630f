"""How a dataset's work is split into shards: names, bounds, and counts from the config."""
import pytest

from locbench.infra.sharding import ShardCounts, parse_part, part_bounds, part_names, part_of, split

CAPACITIES = {"images_per_feature_shard": 2000, "database_images_per_match_part": 500,
              "queries_per_localization_shard": 250}


def test_parts_cover_the_list_once_in_order_and_balanced():
    items = list(range(10))
    parts = split(items, 3)
    assert parts == [[0, 1, 2], [3, 4, 5], [6, 7, 8, 9]]
    assert [x for part in parts for x in part] == items
    for n in (1, 2, 3, 7, 10, 13):
        sizes = [len(p) for p in split(items, n)]
        assert sum(sizes) == 10 and max(sizes) - min(sizes) <= 1
    # More parts than items: some parts are empty, none is lost.
    assert split([1, 2], 3) == [[], [1], [2]]


def test_part_names_and_their_bounds():
    assert part_names(3) == ["1of3", "2of3", "3of3"]
    assert parse_part("2of3") == (2, 3)
    assert part_bounds(6, "2of3") == (2, 4)
    assert part_of("abcdef", "3of3") == ["e", "f"]
    for bad in ("0of3", "4of3", "1of0", "of3", "2/3", "1of3.h5"):
        with pytest.raises(ValueError, match="not a part name"):
            parse_part(bad)
    with pytest.raises(ValueError, match="at least one part"):
        part_names(0)


def test_counts_come_from_the_entry_then_from_the_size():
    synthetic = {"format": "synthetic", "n_mapping": 100, "n_query": 40}
    assert ShardCounts.for_dataset(synthetic, CAPACITIES) == ShardCounts(1, 1, 1)
    big = {"format": "synthetic", "n_mapping": 20862, "n_query": 11934}
    # RobotCar's sizes: 32,796 images / 2,000; 20,862 database images / 500; 11,934 / 250.
    assert ShardCounts.for_dataset(big, CAPACITIES) == ShardCounts(17, 42, 48)
    given = dict(synthetic, shards={"localization": 3})
    assert ShardCounts.for_dataset(given, CAPACITIES) == ShardCounts(1, 1, 3)
    # A real dataset's size is known only after its import: one shard unless the entry says.
    kapture = {"format": "kapture", "path": "x"}
    assert ShardCounts.for_dataset(kapture, CAPACITIES) == ShardCounts(1, 1, 1)
    kapture["shards"] = {"features": 4, "matching": 14, "localization": 5}
    assert ShardCounts.for_dataset(kapture, CAPACITIES) == ShardCounts(4, 14, 5)
