"""locbench.wiring.stage_options: the one place where a rule's stage options are built from the
configuration. Every script rule whose stage takes something from the configuration passes
``stage_options`` of its own name, its adapter hands that to the stage, the stage accepts every
key of it, and a dataset's overrides reach the options of every rule that reads them."""
from __future__ import annotations

import inspect
import pickle
import re
from pathlib import Path

import pytest
import yaml

from tools.harness.defaults import config as default_config
from locbench import stages
from locbench.infra.options import FrustumOptions, TriangulationOptions
from locbench.wiring.stage_options import (MissingWildcard, UnknownRule, rules_with_options,
                                     stage_options, with_dataset)
from test_stage_table import RULES, SCRIPTS, script_rules

REPO = Path(__file__).resolve().parents[1]


def paper_config() -> dict:
    """config/paper.yaml over config/config.yaml, merged and validated as Snakemake does."""
    from snakemake.utils import update_config, validate

    config = {}
    for name in ("config.yaml", "paper.yaml"):
        with open(REPO / "config" / name, encoding="utf-8") as f:
            update_config(config, yaml.safe_load(f))
    validate(config, str(REPO / "config" / "schema.yaml"))
    return config


def rule_blocks() -> dict[str, tuple[str, str]]:
    """Rule name -> (its adapter's stem, the text of its rule block), for every script rule (a
    rule made in a loop under its name template, figure_{_task}_{_feature})."""
    blocks = {}
    for path in sorted(RULES.glob("*.smk")):
        for block in re.split(r"^(?=[ \t]*rule(?: \w+)?:)", path.read_text(), flags=re.M)[1:]:
            script = re.search(r'script:\s*\n\s*"\.\./scripts/(\w+)\.py"', block)
            named = (re.match(r"\s*rule (\w+):", block)
                     or re.match(r'\s*rule:\s*\n\s*name:\s*\n\s*f?"([^"]+)"', block))
            if script is not None:
                blocks[named.group(1)] = (script.group(1), block)
    return blocks


def test_rule_blocks_finds_every_script_rule():
    names = {name for path in RULES.glob("*.smk") for name, _ in script_rules(path)}
    assert set(rule_blocks()) >= {name for name in names if "<" not in name}


def options_of(rule: str, config: dict) -> dict:
    """The options of one job of ``rule`` in ``config``: its first dataset, descriptor and the
    feature sift (the wildcards a rule's options may depend on); a scene to generate is a
    synthetic dataset's (the paper's training split)."""
    dataset = config["grid"]["datasets"][0]
    if rule == "generate_synthetic_scene":
        dataset = next(name for name, entry in config["datasets"].items()
                       if entry["format"] == "synthetic")
    return stage_options(rule, config, dataset,
                         descriptor=config["grid"]["descriptors"][0], feature="sift")


def test_every_rule_with_options_is_a_script_rule_that_passes_them_to_its_stage():
    blocks = rule_blocks()
    # The loops below check each rule of the table: a table found empty would pass them all.
    assert len(rules_with_options()) >= 30 and len(blocks) >= 30
    for rule in rules_with_options():
        assert rule in blocks, f"stage_options builds options for {rule}, which is no script rule"
        script, block = blocks[rule]
        assert re.search(rf'options=(lambda w: )?stage_options\("{rule}", config', block), \
            f"rule {rule} does not pass stage_options({rule!r}, config, ...) as params.options"
        adapter = (SCRIPTS / f"{script}.py").read_text()
        assert re.search(r"\*\*(snakemake\.params|p)\.options\b", adapter), \
            f"workflow/scripts/{script}.py does not hand params.options to its stage"
        assert "locbench.infra.options" not in adapter and "from_config" not in adapter, \
            f"workflow/scripts/{script}.py builds options itself"


def test_rules_read_the_configuration_only_through_stage_options():
    """No rule's params hand a configuration section (or a dataset, descriptor or feature
    entry) to its adapter: what a stage reads of them comes from stage_options."""
    for rule, (_, block) in rule_blocks().items():
        params = re.search(r"^\s*params:\n(.*?)^\s*(log|benchmark|threads|resources|script):",
                           block, re.M | re.S)
        if params is None:
            assert rule not in rules_with_options()
            continue
        text = params.group(1).replace('stage_options(', '')
        for read in ('config[', 'DATASETS[', 'DESCRIPTORS[', 'FEATURES['):
            assert read not in text, f"rule {rule}'s params read {read}...] themselves"


@pytest.mark.parametrize("config", [default_config(), paper_config()], ids=["default", "paper"])
def test_the_stage_of_every_rule_accepts_its_options(config):
    blocks = rule_blocks()
    for rule in rules_with_options():
        parameters = inspect.signature(getattr(stages, blocks[rule][0])).parameters
        options = options_of(rule, config)
        assert options, f"stage_options({rule!r}) is empty"
        unknown = set(options) - set(parameters)
        assert not unknown, f"stage {blocks[rule][0]} takes no {sorted(unknown)} ({rule})"


def test_options_pickle_and_have_a_stable_repr_for_the_params_rerun_trigger():
    """Snakemake pickles params into the job's script and compares their repr with the one it
    recorded: a repr without object addresses, equal for equal configurations."""
    for rule in rules_with_options():
        options = options_of(rule, default_config())
        assert pickle.loads(pickle.dumps(options, protocol=4)) == options
        assert repr(options) == repr(options_of(rule, default_config()))
        assert " at 0x" not in repr(options), rule


def test_a_datasets_overrides_reach_every_rule_that_reads_the_section():
    config = paper_config()
    section = config["map_pairs"]
    assert config["datasets"]["robotcar"]["map_pairs"] == {"min_radius_m": None,
                                                          "top_n_per_image": 50}
    for rule in ("map_pairs", "ground_truth_pairs"):
        robotcar = stage_options(rule, config, "robotcar")["options"]
        assert (robotcar.min_radius_m, robotcar.top_n_per_image) == (None, 50)
        assert robotcar.far_m == section["far_m"]
        aachen = stage_options(rule, config, "aachen")["options"]
        assert aachen == FrustumOptions.from_config(section)
    # A triangulation key overridden by a dataset reaches the map, the GT model and Task 2a.
    triangulation = config["triangulation"]
    changed = not triangulation["ignore_two_view_tracks"]
    robotcar = dict(config["datasets"]["robotcar"],
                    triangulation={"ignore_two_view_tracks": changed})
    overridden = with_dataset(config, "robotcar", robotcar)
    for rule, key in (("build_global_map", "options"), ("ground_truth_model", "options"),
                      ("localize_local_sfm", "triangulation")):
        options = stage_options(rule, overridden, "robotcar")[key]
        assert options == TriangulationOptions.from_config(
            {**triangulation, "ignore_two_view_tracks": changed}), rule
        assert stage_options(rule, overridden, "aachen")[key].ignore_two_view_tracks != changed


def test_without_a_dataset_the_options_are_the_configured_sections():
    """A harness's own scene, which the configuration does not define, has no overrides."""
    config = paper_config()
    assert stage_options("map_pairs", config)["options"] == \
        FrustumOptions.from_config(config["map_pairs"])
    assert stage_options("localize_local_sfm", config)["triangulation"] == \
        TriangulationOptions.from_config(config["triangulation"])


def test_options_follow_the_configuration():
    config = default_config()
    config["task2a"]["min_inliers"] = 123
    config["grid"]["k"]["task2a"] = [7, 3]
    options = stage_options("localize_local_sfm", config, "synthetic-handheld")
    assert options["pose"].min_inliers == 123 and options["ks"] == [3, 7]
    assert options["pose"].seed == config["seed"]
    # Task 2b's own section is not Task 2a's.
    assert stage_options("localize_global_map", config)["options"].min_inliers != 123
    assert stage_options("approximate_poses_of_bound", config)["methods"] == ["ewb"]


def test_an_unknown_rule_or_a_missing_wildcard_is_named():
    with pytest.raises(UnknownRule, match=r"no options are built for rule 'localise_local_sfm'.*"
                                          r"localize_local_sfm"):
        stage_options("localise_local_sfm", default_config())
    with pytest.raises(MissingWildcard, match=r"'retrieve'.*descriptor"):
        stage_options("retrieve", default_config(), "synthetic-handheld")
    with pytest.raises(MissingWildcard, match=r"'write_submission'.*dataset"):
        stage_options("write_submission", default_config())
    with pytest.raises(KeyError, match="no dataset 'nowhere'"):
        stage_options("write_submission", default_config(), "nowhere")
