"""The global map in spatial parts (locbench.geometry.sfm.map_parts, stages.map_partition,
build_global_map_part, localize_global_map over parts): the partition on real poses, the
compact triangulation against the exact one, and Task 2b with one map and with two parts."""
import json

import numpy as np
import pandas as pd
import pytest

from locbench.geometry.sfm import MapPartition, partition_centers, partition_dataset


def _centers(dataset, names):
    return {n: dataset.image(n).center for n in names}


# -- the partition, on Strecha's real poses --------------------------------------------------

@pytest.mark.parametrize("parts", [2, 3, 5])
def test_cores_cover_every_posed_database_image_once_and_are_balanced(strecha, parts):
    split = partition_dataset(strecha, parts, overlap_m=0.0)
    posed = [im.name for im in strecha.mapping if im.pose is not None]
    assert split.count == parts
    flat = [n for core in split.cores for n in core]
    assert sorted(flat) == sorted(posed) and len(flat) == len(set(flat))
    sizes = [len(c) for c in split.cores]
    assert max(sizes) - min(sizes) <= 1, sizes
    # In dataset order within each core; no margin: members are the cores.
    order = {n: i for i, n in enumerate(posed)}
    for core, members in zip(split.cores, split.members):
        assert [order[n] for n in core] == sorted(order[n] for n in core)
        assert members == core


@pytest.mark.parametrize("parts", [2, 3])
def test_cores_are_spatially_compact(strecha, parts):
    """Herz-Jesus-P25's 19 real poses (one continuous place: the cores are equal in size, so
    on places a kilometre apart, as Strecha's three scenes, a core spans two when the counts
    ask for it): a core's images are much closer to each other than to the others', and no
    image of a core is nearer another core's centroid than its own."""
    posed = [im for im in strecha.mapping if im.name.startswith("Herz-Jesus")]
    c = strecha.centers(posed)
    split = partition_centers([im.name for im in posed], c, parts, 0.0)
    everything = np.mean(np.linalg.norm(c[:, None] - c[None], axis=2))
    cores = [np.array([strecha.image(n).center for n in core]) for core in split.cores]
    for x in cores:
        within = np.mean(np.linalg.norm(x[:, None] - x[None], axis=2))
        assert within < 0.75 * everything, (within, everything)
    centroids = np.array([x.mean(axis=0) for x in cores])
    for i, x in enumerate(cores):
        nearest = np.argmin(np.linalg.norm(x[:, None] - centroids[None], axis=2), axis=1)
        assert np.mean(nearest == i) >= 0.8, (i, nearest)


def test_the_overlap_adds_exactly_the_images_within_the_margin(strecha):
    margin = 3.0
    split = partition_dataset(strecha, 3, overlap_m=margin)
    posed = [im.name for im in strecha.mapping if im.pose is not None]
    centers = _centers(strecha, posed)
    for core, members in zip(split.cores, split.members):
        assert set(core) <= set(members)
        core_xyz = np.array([centers[n] for n in core])
        for name in posed:
            near = np.min(np.linalg.norm(core_xyz - centers[name], axis=1)) <= margin
            assert (name in members) == near, name
    # The margin is real here: some part gains images, and no part is everything.
    assert any(len(m) > len(c) for c, m in zip(split.cores, split.members))
    assert all(len(m) < len(posed) for m in split.members)
    # A larger margin only adds.
    wider = partition_dataset(strecha, 3, overlap_m=2 * margin)
    assert wider.cores == split.cores
    assert all(set(a) <= set(b) for a, b in zip(split.members, wider.members))


def test_the_partition_is_deterministic_and_round_trips(strecha, tmp_path):
    a = partition_dataset(strecha, 4, overlap_m=2.0)
    b = partition_dataset(strecha, 4, overlap_m=2.0)
    assert a == b
    a.write(tmp_path / "partition.json")
    assert MapPartition.read(tmp_path / "partition.json") == a
    # The same poses given in another order make the same parts (as sets).
    posed = [im for im in strecha.mapping if im.pose is not None][::-1]
    c = partition_centers([im.name for im in posed], strecha.centers(posed), 4, 2.0)
    assert [set(x) for x in c.cores] == [set(x) for x in a.cores]


def test_a_route_is_cut_across_into_contiguous_stretches():
    """RobotCar-like: cameras along a bent route; each core is one stretch of it."""
    t = np.linspace(0, 1, 300)
    route = np.stack([400 * t, 80 * np.sin(3 * t), np.zeros_like(t)], axis=1)
    names = [f"db/{i:04d}.jpg" for i in range(len(t))]
    split = partition_centers(names, route, 6, overlap_m=10.0)
    for core in split.cores:
        ids = sorted(int(n[3:7]) for n in core)
        assert ids == list(range(ids[0], ids[-1] + 1)), ids
        assert len(ids) == 50


def test_pairs_and_parts_to_try():
    split = MapPartition((("a", "b"), ("c", "d")), (("a", "b", "c"), ("b", "c", "d")), 1.0)
    assert split.names == ["1of2", "2of2"]
    assert split.pairs_of("1of2", [("a", "b"), ("a", "d"), ("b", "c"), ("c", "d")]) == \
        [("a", "b"), ("b", "c")]
    assert split.parts_to_try(["d", "c"]) == ["2of2", "1of2"]  # 2 of 2 held, then 1
    assert split.parts_to_try(["b", "c"]) == ["1of2", "2of2"]  # a tie: the lowest part first
    assert split.parts_to_try(["x"]) == []


@pytest.mark.parametrize("args, message", [
    ((["a", "b", "c"], np.zeros((3, 3)), 2, 1.0), "cannot make 2 map parts"),
    ((["a", "b"], np.zeros((3, 3)), 1, 1.0), "2 names but 3"),
    ((["a", "b"], np.zeros((2, 3)), 0, 1.0), "parts must be >= 1"),
    ((["a", "b"], np.zeros((2, 3)), 1, -1.0), "overlap_m must be >= 0"),
])
def test_bad_partitions_are_refused_with_the_reason(args, message):
    with pytest.raises(ValueError, match=message):
        partition_centers(*args)


# -- the configuration ------------------------------------------------------------------------

def _validated(maps=None):
    import yaml
    from snakemake.utils import validate

    from conftest import REPO

    with open(REPO / "config" / "config.yaml") as f:
        config = yaml.safe_load(f)
    if maps is not None:
        config["datasets"]["synthetic-driving"]["maps"] = maps
    validate(config, str(REPO / "config" / "schema.yaml"))
    return config


def test_the_schema_fills_one_part_and_a_25_m_margin():
    from locbench.wiring.stage_options import stage_options

    config = _validated()
    assert config["datasets"]["synthetic-driving"]["maps"] == {"parts": 1, "overlap_m": 25}
    assert stage_options("map_partition", _validated({"parts": 3}), "synthetic-driving") == \
        {"parts": 3, "overlap_m": 25}


@pytest.mark.parametrize("maps, message", [
    ({"parts": 0}, "less than the minimum of 1"),
    ({"parts": 2.5}, "is not of type 'integer'"),
    ({"overlap_m": -1}, "less than the minimum of 0"),
    ({"part": 2}, "Additional properties are not allowed"),
])
def test_bad_map_parts_are_refused_by_the_schema(maps, message):
    with pytest.raises(Exception, match=message):
        _validated(maps)


def test_more_parts_than_a_synthetic_scene_affords_are_named():
    from locbench.infra.config import ConfigError, resolve_grid

    config = _validated({"parts": 60})  # the driving scene has 100 database images
    with pytest.raises(ConfigError, match=r"synthetic-driving.maps.parts is 60.*100 database"):
        resolve_grid(config)


# -- the compact triangulation is the exact one ----------------------------------------------

def test_matched_keypoints_only_give_the_same_map_as_every_keypoint(strecha_root):
    """Strecha's map pairs with SIFT: COLMAP given only the keypoints some verified match uses
    triangulates the same points with the same tracks (the index keyed by feature keypoints),
    and its model holds fewer keypoints."""
    from helpers import strecha_sfm as h

    from locbench.geometry.sfm import (MapIndex, model_statistics, triangulate_known_poses,
                                       triangulate_known_poses_compact)
    from tools.harness import defaults

    root = h.root_of(strecha_root)
    args = (h.dataset(root), None, h.features(root), h.global_matches(root),
            h.global_pairs(root), defaults.triangulation())
    full = triangulate_known_poses(*args, seed=0)
    compact, kept = triangulate_known_poses_compact(*args, seed=0)
    a, b = MapIndex.from_reconstruction(full), MapIndex.from_reconstruction(compact, kept)
    assert full.num_points3D() > 100
    assert sorted(a.point_of_keypoint) == sorted(b.point_of_keypoint)
    for name in a.point_of_keypoint:
        np.testing.assert_array_equal(a.point_of_keypoint[name], b.point_of_keypoint[name])
    np.testing.assert_array_equal(a.point_ids, b.point_ids)
    np.testing.assert_allclose(a.xyz, b.xyz, atol=1e-9)
    assert model_statistics(full) == model_statistics(compact)
    kept_total = sum(len(k.ids) for k in kept.values())
    assert kept_total < 0.9 * sum(k.num_features for k in kept.values())
    assert sum(im.num_points2D() for im in compact.images.values()) == kept_total


# -- Task 2b with one map and with two parts, on a synthetic scene -----------------------------

TASK2B_KS = [1, 3, 5]


def _task2b_runs(tmp_path):
    """The acceptance harness's handheld scene (60 database images, 20 day and night queries,
    SIFT, GeM retrieval): Task 2b against the one map, and against two parts of it (the
    workflow's stages: map_partition, build_global_map_part, localize_global_map)."""
    from locbench import stages
    from tools.harness import acceptance as wf

    run = wf.scene_run("handheld")
    feature, descriptor = "sift", "gem"
    features = run.features_path(feature)
    ranking = run.retrieval_path(descriptor)
    query_matches = run.retrieval_shard(descriptor, max(TASK2B_KS), feature)[:1]
    common = dict(dataset=str(run.dataset_path), features=features, ranking=ranking,
                  matches=query_matches, descriptor=descriptor, feature=feature,
                  **{**run.options("localize_global_map"), "ks": TASK2B_KS})
    one = {"poses": str(tmp_path / "one.csv"), "map_parts": str(tmp_path / "one_parts.csv")}
    stages.localize_global_map(index=[run.map_index_path(feature)], partition=[], **common,
                               **one)
    partition = tmp_path / "partition.json"
    stages.map_partition(dataset=str(run.dataset_path), partition=str(partition), parts=2,
                         overlap_m=OVERLAP_M)
    indexes, part_stats = [], []
    for part in ("1of2", "2of2"):
        folder = tmp_path / part
        stages.build_global_map_part(
            dataset=str(run.dataset_path), features=features, pairs=run.pairs_path("map"),
            matches=run.matches_path("map", feature), partition=str(partition), part=part,
            model=str(folder / "model"), stats=str(folder / "stats.json"),
            index=str(folder / "index.npz"), feature=feature, threads=wf.THREADS,
            **run.options("build_global_map_part"))
        indexes.append(str(folder / "index.npz"))
        part_stats.append(json.loads((folder / "stats.json").read_text()))
    two = {"poses": str(tmp_path / "two.csv"), "map_parts": str(tmp_path / "two_parts.csv")}
    stages.localize_global_map(index=indexes, partition=[str(partition)], **common, **two)
    return run, one, two, MapPartition.read(partition), part_stats


# The handheld scene's squares are tens of metres across: a 25 m margin (the default) would
# put nearly every image in both parts; 8 m keeps the parts apart and still covers a query's
# neighbourhood.
OVERLAP_M = 8.0


@pytest.mark.slow
def test_task2b_in_two_parts_localizes_as_the_one_map(tmp_path):
    """Every query gets a row at every k in both runs (failures counted, never dropped); each
    query's kept part is one that holds some of its top k; and the two-part run localizes
    nearly the same queries as the one map, at nearly the same errors.

    Tolerance: at most 2 of the 20 queries at each k may change status between the runs, and
    the median position error of the queries both localize may differ by at most 5 cm. Why not
    identical: a part holds only its own images' tracks, so a query whose top k straddle the
    border sees, in the part it keeps, fewer correspondences than in the one map (the margin
    makes this rare, not impossible), and a point seen from both sides of a border is
    triangulated from one side's images only."""
    from locbench.geometry.rigid import camera_center
    from locbench.localization.query_results import read_query_poses

    run, one, two, split, part_stats = _task2b_runs(tmp_path)
    n_db = len(run.dataset.mapping)
    # Two real parts: each is a proper subset, together they cover the database.
    assert all(len(m) < n_db for m in split.members)
    assert set().union(*map(set, split.members)) == {im.name for im in run.dataset.mapping}
    assert all(s["num_points"] > 100 and s["kept_keypoints"] < s["feature_keypoints"]
               for s in part_stats)
    queries = [q.name for q in run.dataset.queries]
    choices = pd.read_csv(two["map_parts"], keep_default_na=False)
    assert len(choices) == len(queries) * len(TASK2B_KS)
    ranked = run.retrieval(descriptor="gem")
    for row in choices.itertuples():
        top = ranked.retrieved_names(row.query, int(row.k))
        tried = split.parts_to_try(top)
        assert row.parts_tried.split(";") == tried
        assert row.map_part in tried
    # A part of its own for some queries, and a border crossed by others.
    assert {p for p in choices.map_part} == {"1of2", "2of2"}
    assert (choices.parts_tried.str.count(";") > 0).any()
    single = pd.read_csv(one["map_parts"], keep_default_na=False)
    assert set(single.map_part) <= {"1of1", ""}
    summary = []
    for k in TASK2B_KS:  # the summary is printed before the checks (run with -s)
        a = {r.name: r for r in read_query_poses(one["poses"], "global-sfm", k)}
        b = {r.name: r for r in read_query_poses(two["poses"], "global-sfm", k)}
        assert sorted(a) == sorted(b) == sorted(queries)
        both = [q for q in queries if a[q].localized and b[q].localized]
        gt = {q: run.dataset.image(q).center for q in queries}
        err = [[np.linalg.norm(camera_center(r[q].qvec, r[q].tvec) - gt[q]) for q in both]
               for r in (a, b)]
        summary.append({"k": k, "one": sum(a[q].localized for q in queries),
                        "two": sum(b[q].localized for q in queries),
                        "changed": sum(a[q].localized != b[q].localized for q in queries),
                        "both": len(both),
                        "median_m": (float(np.median(err[0])) if both else None,
                                     float(np.median(err[1])) if both else None)})
    print("Task 2b, one map against two parts:", summary)
    for row in summary:
        assert row["changed"] <= 2, row
        assert row["both"] >= 5, row  # enough to compare errors
        assert abs(row["median_m"][0] - row["median_m"][1]) <= 0.05, row


# -- the workflow's plan -----------------------------------------------------------------------

@pytest.mark.slow
def test_one_part_plans_the_one_map_and_two_parts_plan_a_job_per_part(tmp_path):
    """The tiny scene of tests/test_workflow.py, dry runs: with the default (one part) the plan
    is the one map's, at its old paths, with no partition (the outputs are those of before the
    parts: the same bytes, checked against the commit before them on 2026-12-25); with two
    parts, a partition, a job per part, and Task 2b reading every part's index."""
    import copy
    import re

    from test_workflow import TINY, snakemake

    def plan(config, workdir):
        out = snakemake(workdir, "all", "-n", config=config)
        jobs = {}
        for block in re.split(r"\n(?=rule |localrule )", out):
            match = re.match(r"(?:local)?rule (\S+):", block)
            if match:
                jobs.setdefault(match.group(1), []).append(block)
        return jobs

    (tmp_path / "one").mkdir()
    one = plan(TINY, tmp_path / "one")
    assert "map_partition" not in one and "build_global_map_part" not in one
    assert len(one["build_global_map"]) == 1
    assert "output: results/tiny/maps/sift512/model, results/tiny/maps/sift512/stats.json, " \
           "results/tiny/maps/sift512/index.npz" in one["build_global_map"][0]
    assert all("results/tiny/maps/sift512/index.npz" in b for b in one["localize_global_map"])
    config = copy.deepcopy(TINY)
    config["datasets"]["tiny"]["maps"] = {"parts": 2, "overlap_m": 5}
    (tmp_path / "two").mkdir()
    two = plan(config, tmp_path / "two")
    assert "build_global_map" not in two and len(two["map_partition"]) == 1
    assert sorted(re.search(r"part=(\S+)", b).group(1) for b in two["build_global_map_part"]) \
        == ["1of2", "2of2"]
    for block in two["localize_global_map"]:
        assert "results/tiny/maps/partition.json" in block
        assert all(f"results/tiny/maps/sift512/parts/{p}/index.npz" in block
                   for p in ("1of2", "2of2"))
        assert re.search(r"results/tiny/task2b/\S+/sift512/shards/\S+_map_parts\.csv", block)
