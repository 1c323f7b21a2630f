"""Configuration: the schema fills defaults and rejects bad values; the grid must be defined."""
import copy
import subprocess
import sys

import pytest
import yaml
from snakemake.utils import validate

from conftest import REPO
from helpers.configs import default_config
from locbench.infra.config import ConfigError, check_renamed_keys, resolve_grid

SCHEMA = str(REPO / "config" / "schema.yaml")




def test_defaults_are_filled_in():
    config = default_config()
    assert config["relevance"]["max_distance_m"] == 25.0
    assert config["task1"]["alpha"] == 8.0
    assert config["task2a"]["min_model_points"] == 30
    assert config["task2b"]["min_inliers"] == 30
    assert config["evaluation"]["thresholds"] == [[0.25, 2.0], [0.5, 5.0], [5.0, 10.0]]
    assert config["datasets"]["synthetic-driving"]["n_mapping"] == 100   # the schema's
    assert config["datasets"]["synthetic-handheld"]["n_mapping"] == 120  # config.yaml's own
    grid = resolve_grid(config)
    assert grid.k["task1"] == [1, 2, 3, 5, 10, 20]


def test_every_key_is_documented():
    with open(SCHEMA) as f:
        schema = yaml.safe_load(f)

    def walk(node, where):
        for name, sub in node.get("properties", {}).items():
            assert "description" in sub, f"{where}.{name} has no description"
            walk(sub, f"{where}.{name}")
        if isinstance(node.get("additionalProperties"), dict):
            walk(node["additionalProperties"], f"{where}.*")

    walk(schema, "config")


def test_unknown_descriptor_kind_is_named():
    config = default_config()
    config["descriptors"]["mine"] = {"kind": "superglobal"}
    with pytest.raises(Exception, match="superglobal"):
        validate(config, SCHEMA)


def test_grid_name_not_defined_is_named():
    config = default_config()
    config["grid"]["descriptors"] = ["densevlad", "delg"]
    with pytest.raises(ConfigError, match=r"grid.descriptors names 'delg'"):
        resolve_grid(config)


def test_k_above_stored_ranking_is_rejected():
    config = default_config()
    config["grid"]["k"]["task2b"] = [5, 80]
    with pytest.raises(ConfigError, match=r"k = 80.*top_k = 50"):
        resolve_grid(config)


def test_learned_feature_without_weights_is_left_out(tmp_path):
    config = default_config()
    config = copy.deepcopy(config)
    config["features"]["r2d2"]["weights"] = str(tmp_path / "absent.pt")
    grid = resolve_grid(config)
    assert "r2d2" not in grid.features and "sift" in grid.features
    assert "absent.pt" in grid.skipped_features["r2d2"]
    assert "naver/r2d2" in grid.skipped_features["r2d2"]


def snakemake_dry_run(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "snakemake", "-n", "--quiet", "all", *args],
                          cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_workflow_rejects_bad_configfile(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("descriptors:\n  mine: {kind: superglobal}\n")
    run = snakemake_dry_run("--configfile", str(bad))
    assert run.returncode != 0
    assert "superglobal" in run.stderr + run.stdout
    undefined = tmp_path / "undefined.yaml"
    undefined.write_text("grid:\n  datasets: [nowhere]\n")
    run = snakemake_dry_run("--configfile", str(undefined))
    assert run.returncode != 0
    assert "grid.datasets names 'nowhere'" in run.stderr + run.stdout


def test_a_dataset_path_that_does_not_exist_names_the_entry_and_the_path(tmp_path):
    config = default_config()
    config["datasets"]["mine"] = {"format": "kapture", "path": str(tmp_path / "nowhere")}
    validate(config, SCHEMA)
    config["grid"]["datasets"] = ["mine"]
    with pytest.raises(ConfigError, match=r"datasets\.mine\.path: .*nowhere does not exist"):
        resolve_grid(config)
    (tmp_path / "nowhere" / "mapping").mkdir(parents=True)
    with pytest.raises(ConfigError, match=r"mapping/sensors/records_camera.txt is missing"):
        resolve_grid(config)
    # A dataset that is defined but not in the grid is never looked at.
    config["grid"]["datasets"] = ["synthetic-indoor"]
    resolve_grid(config)


def test_a_missing_dataset_path_stops_snakemake_with_that_message(tmp_path):
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({
        "datasets": {"mine": {"format": "kapture", "path": "no/such/folder"}},
        "grid": {"datasets": ["mine"]}}))
    run = subprocess.run([sys.executable, "-m", "snakemake", "-n", "all", "--snakefile",
                          str(REPO / "Snakefile"), "--directory", str(tmp_path),
                          "--configfile", str(tmp_path / "bad.yaml")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode != 0
    out = run.stdout + run.stderr
    assert "datasets.mine.path: no/such/folder does not exist" in out
    assert "records_camera.txt" not in out.replace("sensors/records_camera.txt is missing", "")


def test_the_old_global_map_section_names_its_new_keys():
    config = default_config()
    check_renamed_keys(config)  # the embedded default uses the new names
    config["global_map"] = {"far_m": 30.0, "ignore_two_view_tracks": True}
    with pytest.raises(ConfigError) as raised:
        check_renamed_keys(config)
    message = str(raised.value)
    assert message.startswith("global_map is no longer a section")
    assert "global_map.far_m -> map_pairs.far_m" in message
    assert "global_map.ignore_two_view_tracks -> triangulation.ignore_two_view_tracks" in message
    # In a dataset entry (RobotCar's override in the paper's config), with the entry's path.
    del config["global_map"]
    config["datasets"]["synthetic-driving"]["global_map"] = {"top_n_per_image": 50}
    moved = (r"datasets\.synthetic-driving\.global_map\.top_n_per_image -> "
             r"datasets\.synthetic-driving\.map_pairs\.top_n_per_image")
    with pytest.raises(ConfigError, match=moved):
        check_renamed_keys(config)


def test_an_old_section_stops_snakemake_before_the_schema(tmp_path):
    # Before validate(): the schema alone would say only that global_map is unexpected.
    (tmp_path / "old.yaml").write_text("global_map: {min_radius_m: 10.0}\n")
    run = snakemake_dry_run("--configfile", str(tmp_path / "old.yaml"))
    assert run.returncode != 0
    assert ("Invalid configuration: global_map is no longer a section: its keys moved to "
            "map_pairs (far_m, min_radius_m, top_n_per_image) and triangulation "
            "(min_triangulation_angle_deg, max_reprojection_error_px, ignore_two_view_tracks); "
            "rename global_map.min_radius_m -> map_pairs.min_radius_m") in run.stdout + run.stderr


def test_the_figures_threshold_must_be_an_evaluated_one():
    config = default_config()
    assert config["figures"]["threshold"] == [5.0, 10.0]  # the schema's default
    resolve_grid(config)
    config["figures"]["threshold"] = [1, 5]
    with pytest.raises(ConfigError, match=r"figures\.threshold is \[1, 5\], not one of "
                                          r"evaluation\.thresholds"):
        resolve_grid(config)
    # Integers and floats of the same value are the same threshold.
    config["figures"]["threshold"] = [5, 10]
    resolve_grid(config)
    config["figures"]["task2_thresholds"] = [[0.25, 2.0], [2.0, 10.0]]
    with pytest.raises(ConfigError, match=r"figures\.task2_thresholds\[1\] is \[2\.0, 10\.0\]"):
        resolve_grid(config)


def postprocessed_config(**entries):
    return default_config(**entries)


def test_postprocessed_defaults_fill_only_their_kind():
    config = postprocessed_config(fused={"kind": "fusion", "of": ["netvlad", "densevlad"]},
                                  spread={"kind": "diverse", "of": ["netvlad"]})
    assert config["descriptors"]["fused"]["operator"] == "rrf"
    assert config["descriptors"]["fused"]["rrf_k"] == 60
    assert config["descriptors"]["spread"]["lambda"] == 0.5
    assert config["descriptors"]["spread"]["candidates"] == 50
    assert "operator" not in config["descriptors"]["spread"]
    assert "lambda" not in config["descriptors"]["netvlad"]
    resolve_grid(config)


def test_fusion_of_one_base_or_unknown_operator_is_rejected_by_the_schema():
    config = default_config()
    config["descriptors"]["fused"] = {"kind": "fusion", "of": ["netvlad"]}
    with pytest.raises(Exception, match=r"\['netvlad'\] is too short"):
        validate(config, SCHEMA)
    config["descriptors"]["fused"] = {"kind": "fusion", "of": ["netvlad", "gem"],
                                      "operator": "median"}
    with pytest.raises(Exception, match="'median' is not one of"):
        validate(config, SCHEMA)


def test_postprocessed_base_not_defined_is_named():
    config = postprocessed_config(fused={"kind": "fusion", "of": ["netvlad", "delg"]})
    with pytest.raises(ConfigError, match=r"descriptors\.fused\.of names 'delg', which is not "
                                          r"defined under 'descriptors:'"):
        resolve_grid(config)


def test_postprocessed_base_may_not_be_a_bound():
    config = postprocessed_config(spread={"kind": "diverse", "of": ["oracle"]})
    with pytest.raises(ConfigError, match=r"descriptors\.spread\.of names 'oracle', a bound"):
        resolve_grid(config)


def test_postprocessed_cycle_is_named():
    config = postprocessed_config(f1={"kind": "fusion", "of": ["netvlad", "f2"]},
                                  f2={"kind": "fusion", "of": ["gem", "f1"]})
    with pytest.raises(ConfigError, match=r"descriptors\.f1: reads its own ranking through "
                                          r"f1 -> f2 -> f1"):
        resolve_grid(config)


def test_diverse_candidates_must_fit_the_stored_ranking_and_the_grid():
    config = postprocessed_config(spread={"kind": "diverse", "of": ["netvlad"],
                                          "candidates": 60})
    config["grid"]["descriptors"].append("spread")
    with pytest.raises(ConfigError, match=r"spread\.candidates is 60, more than "
                                          r"retrieval\.top_k = 50"):
        resolve_grid(config)
    config["descriptors"]["spread"]["candidates"] = 10
    with pytest.raises(ConfigError, match=r"spread\.candidates is 10, less than the grid's "
                                          r"largest k = 20"):
        resolve_grid(config)


def test_only_the_post_processed_entries_the_grid_builds_are_checked():
    """A config that selects its own grid may keep the default's definitions: a rerank or a
    diverse entry outside the grid (and read by none of it) reads nothing and is not checked."""
    config = postprocessed_config(spread={"kind": "diverse", "of": ["netvlad"],
                                          "candidates": 60})
    config["grid"]["descriptors"] = ["gem", "oracle"]
    config["grid"]["tasks"] = ["task1"]
    resolve_grid(config)   # netvlad-rerank (no Task 2 here) and spread (60 > top_k) ignored
    config["grid"]["descriptors"].append("netvlad-rerank")
    with pytest.raises(ConfigError, match=r"descriptors\.netvlad-rerank: a rerank counts"):
        resolve_grid(config)
    config["grid"]["descriptors"] = ["gem", "spread"]
    with pytest.raises(ConfigError, match=r"spread\.candidates is 60"):
        resolve_grid(config)


def test_a_fusion_in_the_grid_needs_the_training_split_of_its_bases():
    config = postprocessed_config(fused={"kind": "fusion", "of": ["netvlad", "gem"]})
    config["grid"]["descriptors"] = ["fused"]
    config["grid"]["training"] = []
    with pytest.raises(ConfigError, match=r"\[.netvlad.\] \(or their bases\) learn on the "
                                          r"training split"):
        resolve_grid(config)


def test_the_held_out_training_scene_is_checked():
    from locbench.wiring.stage_options import stage_options

    config = default_config()
    assert config["grid"]["heldout"] == ["train-handheld-b"]
    options = stage_options("train_global_descriptor", config, descriptor="netvlad-loc")
    assert options["heldout"] == ["train-handheld-b"]
    # Another split: the name holds nothing out, and is no error.
    config["grid"]["training"] = ["train-handheld", "train-driving"]
    resolve_grid(config)
    assert stage_options("train_global_descriptor", config,
                         descriptor="netvlad-loc")["heldout"] == []
    config["grid"]["heldout"] = ["synthetic-driving"]
    with pytest.raises(ConfigError, match="grid.heldout names 'synthetic-driving', which is "
                                          "not a dataset with role training"):
        resolve_grid(config)
    config["grid"]["heldout"] = ["train-handheld", "train-driving"]
    with pytest.raises(ConfigError, match="holds out the whole training split"):
        resolve_grid(config)
