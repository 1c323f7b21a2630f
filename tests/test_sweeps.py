"""Difficulty sweeps: the levels a sweep entry derives, what each level withholds or degrades
on real generated scenes, the schema's and the expansion's errors naming the entry, the
difficulty table, and the plan: every level is a dataset of the DAG."""
from __future__ import annotations

import copy
import math
import re
import subprocess
import sys

import cv2
import numpy as np
import pandas as pd
import pytest
import yaml
from snakemake.utils import validate

from conftest import REPO
from helpers.configs import default_config
from locbench.analysis.difficulty import curve_k, half_levels, loosest_threshold
from locbench.formats.dataset import Dataset
from locbench.formats.kapture import read_kapture_dataset
from locbench.infra.config import ConfigError, resolve_grid
from locbench.stages import covisibility_relevance, derive_sweep_level
from locbench.sweeps.derive import (density_kept, derive_level, gap_withheld,
                                    nearest_database_distances, restricted_relevance,
                                    scaled_camera)
from locbench.sweeps.levels import expand_sweeps, level_name, sweep_levels
from locbench.synthetic import build_scene, generate_scene
from locbench.synthetic.illumination import lighting_at
from locbench.retrieval.relevance import read_relevance

SCHEMA = str(REPO / "config" / "schema.yaml")
# A small handheld scene (its entry as the schema fills it): day and night queries.
SCENE = {"format": "synthetic", "scene": "handheld", "seed": 7, "n_mapping": 30, "n_query": 6,
         "width": 160, "height": 120}




def with_sweep(**sweep):
    config = default_config()
    config["datasets"]["mine"] = {"format": "sweep", **sweep}
    validate(config, SCHEMA)
    return config


# ----------------------------------------------------------------------------- the levels

def test_a_sweep_becomes_one_dataset_per_level_named_after_its_base():
    config = with_sweep(of="synthetic-handheld", sweep="viewpoint_gap", levels=[0, 2.5, 10])
    config["grid"]["datasets"] = ["synthetic-driving", "mine"]
    expanded = expand_sweeps(config)
    names = ["synthetic-handheld@gap0", "synthetic-handheld@gap2.5", "synthetic-handheld@gap10"]
    assert expanded["grid"]["datasets"] == ["synthetic-driving", *names]
    assert "mine" not in expanded["datasets"]
    level = expanded["datasets"]["synthetic-handheld@gap2.5"]
    # The base's entry (its scene, sizes, shards) with the sweep's keys.
    base = config["datasets"]["synthetic-handheld"]
    assert {k: level[k] for k in ("scene", "seed", "n_mapping", "shards")} == \
        {k: base[k] for k in ("scene", "seed", "n_mapping", "shards")}
    assert (level["format"], level["of"], level["sweep"], level["level"], level["level_index"],
            level["family"], level["base_format"]) == \
        ("sweep", "synthetic-handheld", "viewpoint_gap", 2.5, 1, "mine", "synthetic")
    assert expand_sweeps(expanded) == expanded   # idempotent
    assert [r["dataset"] for r in sweep_levels(expanded["datasets"])] == names
    grid = resolve_grid(expanded)
    assert grid.datasets == ["synthetic-driving", *names]


@pytest.mark.parametrize("sweep, degradation, level, label", [
    ("density", None, 3, "every3"), ("illumination", None, 0.5, "dark50"),
    ("quality", "blur", 1.5, "blur1.5"), ("quality", "noise", 8, "noise8"),
    ("quality", "jpeg", 20, "jpeg20"), ("quality", "resolution", 0.25, "res25")])
def test_each_kind_labels_its_levels(sweep, degradation, level, label):
    assert level_name("synthetic-driving", sweep, level, degradation) == \
        f"synthetic-driving@{label}"


@pytest.mark.parametrize("sweep, message", [
    ({"of": "nowhere", "sweep": "density", "levels": [1, 2]},
     r"datasets\.mine\.of names 'nowhere', which is not defined"),
    ({"of": "strecha", "sweep": "illumination", "levels": [0, 1]},
     r"datasets\.mine: an illumination sweep .* only a synthetic base"),
    ({"of": "synthetic-indoor", "sweep": "illumination", "levels": [0, 1]},
     r"datasets\.mine: the indoor scene 'synthetic-indoor' has one lighting"),
    ({"of": "synthetic-handheld", "sweep": "viewpoint_gap", "levels": [4, 2]},
     r"datasets\.mine\.levels \[4, 2\] are not strictly increasing"),
    ({"of": "synthetic-handheld", "sweep": "quality", "degradation": "jpeg",
      "levels": [30, 90]}, r"datasets\.mine\.levels \[30, 90\] are not strictly decreasing"),
    ({"of": "synthetic-handheld", "sweep": "quality", "degradation": "jpeg",
      "levels": [90, 0]}, r"datasets\.mine\.levels\[1\]: JPEG quality 0 is not an integer"),
    ({"of": "synthetic-handheld", "sweep": "quality", "levels": [0, 1]},
     r"datasets\.mine\.degradation is None; a quality sweep needs one of blur"),
    ({"of": "synthetic-handheld", "sweep": "density", "levels": [1, 2.5]},
     r"datasets\.mine\.levels\[1\]: 2\.5 is no density level"),
    ({"of": "synthetic-handheld", "sweep": "density", "levels": [1], "angle_deg": 30},
     r"datasets\.mine\.angle_deg is for viewpoint_gap sweeps"),
    ({"of": "train-handheld", "sweep": "density", "levels": [1, 2]},
     r"datasets\.mine: a sweep and its base are evaluated datasets"),
])
def test_a_wrong_sweep_is_refused_naming_the_entry(sweep, message):
    config = with_sweep(**sweep)
    with pytest.raises(ConfigError, match=message):
        expand_sweeps(config)


def test_a_level_that_collides_with_a_dataset_is_refused():
    config = with_sweep(of="synthetic-handheld", sweep="density", levels=[1, 2])
    config["datasets"]["synthetic-handheld@every2"] = copy.deepcopy(
        config["datasets"]["synthetic-handheld"])
    with pytest.raises(ConfigError, match=r"datasets\.mine: its level 2 is the dataset "
                                          r"'synthetic-handheld@every2'"):
        expand_sweeps(config)


def test_the_schema_refuses_an_unknown_sweep_kind_and_empty_levels():
    from snakemake.exceptions import WorkflowError

    for bad in ({"of": "synthetic-handheld", "sweep": "fog", "levels": [1]},
                {"of": "synthetic-handheld", "sweep": "density", "levels": []}):
        config = default_config()
        config["datasets"]["mine"] = {"format": "sweep", **bad}
        with pytest.raises(WorkflowError, match="mine"):
            validate(config, SCHEMA)


# ----------------------------------------------------------------------------- derivations

# A whole scene generated, and rendered again: seconds to a minute, the slow tier (README, Tests).
@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A generated handheld scene, imported as the workflow imports it."""
    root = tmp_path_factory.mktemp("sweep-scene")
    generate_scene("handheld", root / "kapture", seed=SCENE["seed"],
                   n_mapping=SCENE["n_mapping"], n_query=SCENE["n_query"],
                   width=SCENE["width"], height=SCENE["height"])
    data = read_kapture_dataset("base", root / "kapture",
                                {s: f"subsets/{s}.txt" for s in ("day", "night")})
    data.write(root / "dataset.json")
    return root, data


def level_entry(sweep, level, **keys):
    return {**SCENE, "layout": {}, "format": "sweep", "of": "base", "base_format": "synthetic",
            "sweep": sweep, "level": level, "degradation": keys.get("degradation"),
            "angle_deg": keys.get("angle_deg")}


@pytest.mark.slow
def test_the_viewpoint_gap_withholds_exactly_the_database_images_near_a_query(scene, tmp_path):
    _, data = scene
    db = data.centers(data.mapping)
    queries = data.centers(data.queries)
    distance = np.linalg.norm(queries[:, None] - db[None], axis=2)
    gap = float(np.median(distance.min(axis=0)))   # withholds about half of the database
    level, summary = derive_level(data, "base@gap", level_entry("viewpoint_gap", gap),
                                  tmp_path, seed=0)
    near = (distance < gap).any(axis=0)
    assert 0 < near.sum() < len(db)
    assert [d.name for d in level.mapping] == [d.name for d, n in zip(data.mapping, near) if not n]
    assert [q.name for q in level.queries] == [q.name for q in data.queries]
    assert all(q.path == b.path for q, b in zip(level.queries, data.queries))   # unchanged
    # No query keeps a database image within the gap; the summary says how far they are.
    assert nearest_database_distances(level).min() >= gap
    assert summary["n_withheld"] == near.sum()
    assert summary["nearest_database_m_min"] == pytest.approx(nearest_database_distances(level).min())
    assert not gap_withheld(data, 0.0).any()
    # With an angle, only the images that also look the query's way: a subset of the above.
    angled = gap_withheld(data, gap, angle_deg=20.0)
    assert angled.sum() < near.sum() and not (angled & ~near).any()


@pytest.mark.slow
def test_density_keeps_every_nth_database_image_in_capture_order(scene, tmp_path):
    _, data = scene
    level, summary = derive_level(data, "base@every3", level_entry("density", 3), tmp_path, 0)
    assert [d.name for d in level.mapping] == [d.name for d in data.mapping[::3]]
    assert summary["n_database"] == math.ceil(len(data.mapping) / 3)
    assert density_kept(5, 1).all() and list(density_kept(5, 2)) == [True, False, True, False,
                                                                       True]
    with pytest.raises(ValueError, match="withholds every one of the 30 database images"):
        derive_level(data, "base@gap1000", level_entry("viewpoint_gap", 1000.0), tmp_path, 0)


def _queries(dataset):
    return [cv2.imread(q.path, cv2.IMREAD_COLOR).astype(np.float64) for q in dataset.queries]


@pytest.mark.slow
def test_blur_noise_and_jpeg_degrade_only_the_queries_as_asked(scene, tmp_path):
    _, data = scene
    base = _queries(data)
    blurred, _ = derive_level(data, "b", level_entry("quality", 2.0, degradation="blur"),
                              tmp_path / "blur", 0)
    assert all(b.path == d.path for b, d in zip(blurred.mapping, data.mapping))
    for before, after in zip(base, _queries(blurred)):
        sharp = cv2.Laplacian(before, cv2.CV_64F).var()
        assert cv2.Laplacian(after, cv2.CV_64F).var() < 0.5 * sharp
    noisy, _ = derive_level(data, "n", level_entry("quality", 10, degradation="noise"),
                            tmp_path / "noise", 0)
    again, _ = derive_level(data, "n", level_entry("quality", 10, degradation="noise"),
                            tmp_path / "again", 0)
    for before, after, repeat in zip(base, _queries(noisy), _queries(again)):
        residual = (after - before)[(before > 30) & (before < 225)]   # not clipped
        assert residual.std() == pytest.approx(10.0, rel=0.1)
        assert (after == repeat).all()   # seeded
    jpeg, _ = derive_level(data, "j", level_entry("quality", 10, degradation="jpeg"),
                           tmp_path / "jpeg", 0)
    for q, before, after in zip(jpeg.queries, base, _queries(jpeg)):
        assert q.path.endswith(".jpg") and open(q.path, "rb").read(2) == b"\xff\xd8"
        assert 0 < np.abs(after - before).mean()
    # A level that changes nothing keeps the base's files.
    unchanged, _ = derive_level(data, "u", level_entry("quality", 0, degradation="blur"),
                                tmp_path / "none", 0)
    assert [q.path for q in unchanged.queries] == [q.path for q in data.queries]


@pytest.mark.slow
def test_a_lower_resolution_scales_the_query_camera_so_points_project_alike(scene, tmp_path):
    _, data = scene
    level, _ = derive_level(data, "r", level_entry("quality", 0.5, degradation="resolution"),
                            tmp_path, 0)
    query, base_query = level.queries[0], data.queries[0]
    camera, base_camera = level.camera_of(query), data.camera_of(base_query)
    assert (camera.width, camera.height) == (80, 60)
    assert cv2.imread(query.path).shape[:2] == (60, 80)
    assert level.camera_of(level.mapping[0]) == base_camera   # the database's camera stays
    # A point in front of the camera lands at half the pixel coordinates (COLMAP convention).
    point = base_query.center + 5.0 * base_query.rotation.T @ np.array([0.1, -0.05, 1.0])
    def project(cam, im):
        x = cam.calibration_matrix() @ (im.rotation @ point + im.tvec)
        return x[:2] / x[2]
    assert project(camera, query) == pytest.approx(project(base_camera, base_query) * 0.5)
    with pytest.raises(ValueError, match="not uniform"):
        scaled_camera(type(camera)("SIMPLE_PINHOLE", 100, 100, (50.0, 50.0, 50.0)), 50, 40)


@pytest.mark.slow
def test_illumination_renders_the_queries_again_between_day_and_night(scene, tmp_path):
    root, data = scene
    day, _ = derive_level(data, "d0", level_entry("illumination", 0.0), tmp_path / "d0", 0)
    night, _ = derive_level(data, "d1", level_entry("illumination", 1.0), tmp_path / "d1", 0)
    dusk, _ = derive_level(data, "d75", level_entry("illumination", 0.75), tmp_path / "d75", 0)
    in_day = [q.name for q in data.queries_in("day")]
    in_night = [q.name for q in data.queries_in("night")]
    # Darkness 0 is the scene's day, 1 its night: the generated queries of that subset, byte
    # for byte (the same poses and per-image draws).
    for level, subset in ((day, in_day), (night, in_night)):
        for q in level.queries:
            if q.name in subset:
                assert open(q.path, "rb").read() == open(data.image(q.name).path, "rb").read()
    brightness = {name: np.mean([cv2.imread(q.path).mean() for q in level.queries])
                  for name, level in (("day", day), ("dusk", dusk), ("night", night))}
    assert brightness["day"] > brightness["dusk"] > brightness["night"]
    assert [d.path for d in dusk.mapping] == [d.path for d in data.mapping]   # database stays
    lit = build_scene("handheld", SCENE["seed"]).lighting
    half = lighting_at(lit["day"], lit["night"], 0.5)
    assert half.lights == lit["night"].lights and half.exposure == pytest.approx(
        math.sqrt(lit["day"].exposure * lit["night"].exposure))
    assert lighting_at(lit["day"], lit["night"], 0.25).lights == []


@pytest.mark.slow
def test_a_level_takes_its_bases_covisibility_on_its_own_database(scene, tmp_path):
    root, data = scene
    base_file = tmp_path / "base.h5"
    covisibility_relevance(dataset=str(root / "dataset.json"), relevance=str(base_file),
                           kapture=str(root / "kapture"))
    level_json = tmp_path / "level" / "dataset.json"
    derive_sweep_level(base=str(root / "dataset.json"), dataset=str(level_json),
                       images=str(tmp_path / "level" / "images"),
                       stats=str(tmp_path / "level" / "sweep.json"), name="base@every2",
                       entry=level_entry("density", 2), seed=0)
    level_file = tmp_path / "level.h5"
    covisibility_relevance(dataset=str(level_json), relevance=str(level_file),
                           base_relevance=str(base_file))
    base, level = read_relevance(base_file), read_relevance(level_file)
    assert level.db_names == base.db_names[::2]
    assert (level.relevant == base.relevant[:, ::2]).all()
    assert level.extra["iou"].shape == level.relevant.shape
    with pytest.raises(ValueError, match="not in its base's relevance"):
        restricted_relevance(["x"], ["y"], [[True]], Dataset.read(level_json))


# ----------------------------------------------------------------------------- the table

def _curve(accuracies, bound=False, descriptor="d", low=None):
    return [{"family": "f", "base": "b", "sweep": "density", "degradation": None,
             "level": level, "level_index": i, "label": f"every{level}", "dataset": f"b@{level}",
             "task": "task2b", "method": "global-sfm", "feature": "sift", "k": 5,
             "threshold": "5m,10deg", "descriptor": descriptor, "is_bound": bound,
             "accuracy": a, "ci_low": a - 0.1, "ci_high": a + 0.1, "n_queries": 20}
            for i, (level, a) in enumerate(zip((1, 2, 4, 8), accuracies))]


def test_the_half_level_is_the_first_level_below_half_of_the_easiest():
    curves = pd.DataFrame(_curve([0.8, 0.5, 0.35, 0.1]) + _curve([0.6, 0.55, 0.5, 0.4],
                                                                 descriptor="e")
                          + _curve([0.0, 0.0, 0.0, 0.0], descriptor="random", bound=True))
    table = half_levels(curves).set_index("descriptor")
    assert table.loc["d", "half_level"] == 4 and table.loc["d", "half_level_accuracy"] == 0.35
    assert (table.loc["d", "easiest_accuracy"], table.loc["d", "hardest_accuracy"]) == (0.8, 0.1)
    assert pd.isna(table.loc["e", "half_level"])        # never halves within the levels
    assert pd.isna(table.loc["random", "half_level"])   # nothing to halve
    assert loosest_threshold([[0.25, 2.0], [5.0, 10.0], [0.5, 5.0]]) == "5m,10deg"
    assert curve_k([1, 2, 3, 10], 5) == 3 and curve_k([5, 10, 20], 5) == 5


# ----------------------------------------------------------------------------- the plan

@pytest.mark.slow
def test_every_level_of_a_sweep_is_a_dataset_of_the_dag(tmp_path):
    config = {"run": "sweep-plan",
              "datasets": {"tiny": {**{k: v for k, v in SCENE.items()}},
                           "tiny-blur": {"format": "sweep", "of": "tiny", "sweep": "quality",
                                         "degradation": "blur", "levels": [0, 2]}},
              "grid": {"datasets": ["tiny-blur"], "descriptors": ["gem", "oracle"],
                       "features": ["sift"], "training": [],
                       "k": {"retrieval": [1, 2], "task1": [1, 2], "task2a": [2],
                             "task2b": [2]}}}
    (tmp_path / "plan.yaml").write_text(yaml.safe_dump(config))
    run = subprocess.run([sys.executable, "-m", "snakemake", "-n", "all", "--snakefile",
                          str(REPO / "Snakefile"), "--directory", str(tmp_path),
                          "--configfile", str(tmp_path / "plan.yaml")],
                         capture_output=True, text=True, timeout=300)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-3000:]
    jobs = {}
    for block in re.split(r"\n(?=rule |localrule )", out):
        match = re.match(r"(?:local)?rule (\S+):", block)
        wildcards = re.search(r"wildcards: (.*)", block)
        if match:
            jobs.setdefault(match.group(1), []).append(wildcards.group(1) if wildcards else "")
    levels = ["tiny@blur0", "tiny@blur2"]
    assert sorted(jobs["derive_sweep_level"]) == [f"dataset={d}" for d in levels]
    assert jobs["import_dataset"] == ["dataset=tiny"]   # the base, imported once
    for rule in ("extract_local_features", "build_global_map", "retrieve", "pose_relevance",
                 "covisibility_relevance", "localize_global_map", "localize_local_sfm"):
        for level in levels:
            assert any(f"dataset={level}" in w for w in jobs[rule]), (rule, level)
    # The base's covisibility is made for the levels to read; its own tasks are not run.
    assert "dataset=tiny" in jobs["covisibility_relevance"]
    assert not any("dataset=tiny," in w for w in jobs["localize_global_map"])
    assert {"difficulty_table", "figure_difficulty"} <= set(jobs)


def test_the_difficulty_figure_draws_each_descriptor_with_its_band_per_sweep_and_task(tmp_path):
    from helpers.figure_tables import SWEEPS, difficulty_curves_table
    from locbench.analysis.figures_difficulty import plot_difficulty
    from matplotlib.colors import to_hex

    descriptors = ["gem", "oracle", "random"]
    curves = difficulty_curves_table(descriptors, ["sift"], {"task1": [1, 5], "task2a": [5],
                                                             "task2b": [5]}, "5m,10deg")
    png = tmp_path / "difficulty.png"
    fig = plot_difficulty(curves, None, png, descriptors=descriptors)
    assert png.read_bytes()[:4] == b"\x89PNG"
    axes = np.array(fig.axes).reshape(3, len(SWEEPS))   # rows: Task 1, 2a, 2b; a column a sweep
    assert "within (5 m, 10\u00b0)" in fig.get_suptitle()
    for column, (family, base, kind, degradation, levels) in enumerate(SWEEPS):
        for row, task in enumerate(("task1", "task2a", "task2b")):
            ax = axes[row, column]
            assert ax.get_title() == f"{family} ({base})"
            assert [t.get_text() for t in ax.get_xticklabels()] == [f"{v:g}" for v in levels]
            lines = {line.get_label(): line for line in ax.get_lines()}
            assert set(lines) == {"GeM", "oracle", "random"}
            here = curves[(curves.family == family) & (curves.task == task)]
            for descriptor, label in (("gem", "GeM"), ("oracle", "oracle"),
                                      ("random", "random")):
                expected = here[here.descriptor == descriptor].sort_values("level_index")
                assert lines[label].get_ydata() == pytest.approx(100 * expected.accuracy)
            assert to_hex(lines["oracle"].get_color()) == "#000000"
            assert lines["oracle"].get_linestyle() == "--"
            assert len(ax.collections) == 3   # one band per line
        assert axes[2, column].get_xlabel()   # the level's unit under each sweep
