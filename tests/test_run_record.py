"""Run folders: the name a config without `run` gets, the record of the config files that made
a folder, and the refusal of a run whose config files differ from the recorded ones."""
import json
import os
from types import SimpleNamespace

import pytest
import yaml

from conftest import REPO
from locbench.infra import run_record
from locbench.infra.run_record import RunFolderTaken, claim, derived_name, sanitise

DEFAULT = str(REPO / "config" / "config.yaml")


def configfiles(*given):
    """workflow.configfiles as Snakemake 9 builds it: the --configfile files (absolute), then
    the Snakefile's `configfile:` appended."""
    return [os.path.abspath(path) for path in given] + [DEFAULT]


def test_without_extra_config_files_the_run_is_default():
    assert derived_name(configfiles(), DEFAULT) == "default"
    # The default named again with --configfile changes nothing.
    assert derived_name(configfiles(DEFAULT), DEFAULT) == "default"
    assert run_record.applied_configfiles(configfiles(DEFAULT), DEFAULT) == [DEFAULT]


def test_the_run_is_named_after_the_extra_config_files_in_order(tmp_path):
    assert derived_name(configfiles("my.yaml"), DEFAULT) == "my"
    assert derived_name(configfiles("conf/strecha.yaml", "b.yml"), DEFAULT) == "strecha+b"
    assert derived_name(configfiles("b.yml", "conf/strecha.yaml"), DEFAULT) == "b+strecha"
    assert derived_name(configfiles(tmp_path / "x.json"), DEFAULT) == "x"
    # Only the file name counts: a job process that gets the files by relative paths (a
    # cluster node without a shared file system) derives the same name.
    assert derived_name(["my.yaml", DEFAULT], DEFAULT) == derived_name(
        ["/elsewhere/my.yaml", DEFAULT], DEFAULT)
    # The default applies first, whatever Snakemake's list says.
    assert run_record.applied_configfiles(configfiles("a.yaml", "b.yaml"), DEFAULT) == [
        DEFAULT, os.path.abspath("a.yaml"), os.path.abspath("b.yaml")]


def test_names_are_sanitised_to_the_schema_pattern():
    schema = yaml.safe_load((REPO / "config" / "schema.yaml").read_text())
    assert run_record.NAME.pattern == schema["properties"]["run"]["pattern"]
    cases = {"my config (v2)": "my_config_v2", ".hidden": "hidden", "-x": "x",
             "ab+c.d-e_f": "ab+c.d-e_f", "été 2020": "t_2020", "a/b": "a_b"}
    for stem, name in cases.items():
        assert sanitise(stem) == name, stem
        assert run_record.NAME.match(name), name
    assert derived_name(configfiles("my config (v2).yaml", ".hidden.yaml"),
                        DEFAULT) == "my_config_v2+hidden"
    with pytest.raises(ValueError, match=r"ßé\.yaml: no run name can be made .*`run: <name>`"):
        derived_name(configfiles("ßé.yaml"), DEFAULT)


def test_paths_are_recorded_relative_to_the_working_folder_where_inside(tmp_path):
    work = tmp_path / "work"
    (work / "conf").mkdir(parents=True)
    assert run_record.shown_path(work / "conf" / "my.yaml", work) == os.path.join("conf",
                                                                                  "my.yaml")
    assert run_record.shown_path(tmp_path / "my.yaml", work) == str(tmp_path / "my.yaml")
    # A folder reached through a symbolic link is still inside.
    (tmp_path / "link").symlink_to(work)
    assert run_record.shown_path(tmp_path / "link" / "conf" / "my.yaml", work) == \
        os.path.join("conf", "my.yaml")


def config_of(run, **values):
    return {"run": run, "seed": 0, **values}


def claim_in(work, config, named, given, overrides=None, write=True):
    return claim(work / "results", config, named, configfiles(*given), DEFAULT,
                 overrides or {}, write_record=write, workdir=work)


def test_a_run_records_its_config_files_and_reruns_of_edited_files_are_allowed(tmp_path):
    (tmp_path / "my.yaml").write_text("seed: 0\n")
    folder = claim_in(tmp_path, config_of("my"), False, [tmp_path / "my.yaml"],
                      overrides={"seed": 0})
    assert folder == tmp_path / "results" / "runs" / "my"
    record = json.loads((folder / "run.json").read_text())
    assert record == {"run": "my", "name": "derived from the config files",
                      "configfiles": [DEFAULT, "my.yaml"], "config_overrides": {"seed": 0},
                      "config_sha256": run_record.config_digest(config_of("my"))}
    # The same files again: nothing to write, the file is left as it is.
    before = os.stat(folder / "run.json")
    claim_in(tmp_path, config_of("my"), False, [tmp_path / "my.yaml"], overrides={"seed": 0})
    assert os.stat(folder / "run.json").st_ino == before.st_ino
    # The same files with other contents (the incremental rebuild): allowed, the hash follows.
    claim_in(tmp_path, config_of("my", seed=3), False, [tmp_path / "my.yaml"])
    record = json.loads((folder / "run.json").read_text())
    assert record["config_sha256"] == run_record.config_digest(config_of("my", seed=3))
    assert record["config_sha256"] != run_record.config_digest(config_of("my"))
    assert not list(folder.glob(".*.part"))


def test_the_digest_ignores_key_order_only():
    assert run_record.config_digest({"a": 1, "b": {"c": [1, 2]}}) == \
        run_record.config_digest({"b": {"c": [1, 2]}, "a": 1})
    assert run_record.config_digest({"a": 1}) != run_record.config_digest({"a": 2})


def test_a_dry_run_checks_but_writes_nothing(tmp_path):
    claim_in(tmp_path, config_of("my"), False, [tmp_path / "my.yaml"], write=False)
    assert not (tmp_path / "results").exists()
    claim_in(tmp_path, config_of("my"), False, [tmp_path / "my.yaml"])
    with pytest.raises(RunFolderTaken):
        claim_in(tmp_path, config_of("my"), True, [tmp_path / "other.yaml"], write=False)


def test_another_config_naming_a_recorded_folder_is_refused(tmp_path):
    """`run: default` in my.yaml, where the default run was made by config.yaml alone."""
    claim_in(tmp_path, config_of("default"), False, [])
    record = tmp_path / "results" / "runs" / "default" / "run.json"
    before = record.read_bytes()
    (tmp_path / "my.yaml").write_text("run: default\n")
    with pytest.raises(RunFolderTaken) as refused:
        claim_in(tmp_path, config_of("default"), True, [tmp_path / "my.yaml"])
    message = str(refused.value)
    folder = tmp_path / "results" / "runs" / "default"
    assert f"The run folder {folder}/ belongs to another configuration" in message
    assert "This run stopped before running any job" in message
    assert f"recorded in {record}: config files {DEFAULT}\n" in message
    assert f"this run (run `default`, set in my.yaml): config files {DEFAULT} my.yaml" in message
    # The key to set, in the file that sets it; the name it would get without it is free.
    assert "set `run: my` in my.yaml or pass --config run=my" in message
    assert f"delete {folder}/ first" in message
    assert record.read_bytes() == before


def test_the_refusal_names_the_fix_of_each_case(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    claim_in(tmp_path, config_of("my"), False, [tmp_path / "a" / "my.yaml"])
    # Two files of the same name: the same derived name, other files.
    with pytest.raises(RunFolderTaken) as refused:
        claim_in(tmp_path, config_of("my"), False, [tmp_path / "b" / "my.yaml"])
    message = str(refused.value)
    assert f"recorded in {tmp_path}/results/runs/my/run.json: config files {DEFAULT} " \
           f"{os.path.join('a', 'my.yaml')}" in message
    assert "(run `my`, derived from the config files)" in message
    assert f"set `run: <name>` in {os.path.join('b', 'my.yaml')} or pass --config " \
           "run=<name>" in message
    # --config run=my from the plain default (its own name, default, is free).
    with pytest.raises(RunFolderTaken) as refused:
        claim_in(tmp_path, config_of("my"), True, [], overrides={"run": "my"})
    message = str(refused.value)
    assert "(run `my`, set with --config)" in message
    assert "pass another name: --config run=default" in message
    # The plain default, its folder taken by a config that set `run: default`: no file of its
    # own to edit.
    (tmp_path / "c.yaml").write_text("run: default\n")
    claim_in(tmp_path, config_of("default"), True, [tmp_path / "c.yaml"])
    with pytest.raises(RunFolderTaken) as refused:
        claim_in(tmp_path, config_of("default"), False, [])
    message = str(refused.value)
    assert f"config files {DEFAULT} c.yaml\n" in message
    assert "To give this run a folder of its own, pass --config run=<name>." in message


def test_the_order_of_the_files_counts(tmp_path):
    """The later file's values win: a swapped order is another configuration."""
    given = [tmp_path / "a.yaml", tmp_path / "b.yaml"]
    claim_in(tmp_path, config_of("ab"), True, given)
    with pytest.raises(RunFolderTaken, match=r"config files \S+ a\.yaml b\.yaml\n.*"
                                             r"config files \S+ b\.yaml a\.yaml"):
        claim_in(tmp_path, config_of("ab"), True, given[::-1])


def test_an_unreadable_record_is_named_not_guessed(tmp_path):
    folder = tmp_path / "results" / "runs" / "my"
    folder.mkdir(parents=True)
    (folder / "run.json").write_text("{half")
    with pytest.raises(RunFolderTaken, match=r"my/run\.json: cannot be read .*Repair or delete"):
        claim_in(tmp_path, config_of("my"), False, [tmp_path / "my.yaml"])
    (folder / "run.json").write_text("[]")
    with pytest.raises(RunFolderTaken, match=r"my/run\.json: not a run record"):
        claim_in(tmp_path, config_of("my"), False, [tmp_path / "my.yaml"])


def test_a_folder_made_before_runs_were_recorded_is_taken_over(tmp_path):
    folder = tmp_path / "results" / "runs" / "default" / "tables"
    folder.mkdir(parents=True)
    claim_in(tmp_path, config_of("default"), False, [])
    assert json.loads((folder.parent / "run.json").read_text())["configfiles"] == [DEFAULT]


# -- the hook: when the record is checked and written ------------------------------------------

def fake_workflow(calls):
    def execute(plugin):
        calls.append(("execute", plugin.common_settings.dryrun_exec))

    return SimpleNamespace(is_main_process=True, execute=execute,
                           execution_settings=SimpleNamespace(lock=True))


def plugin(dryrun):
    return SimpleNamespace(common_settings=SimpleNamespace(dryrun_exec=dryrun))


def test_guard_runs_calls_on_start_before_executing(tmp_path, monkeypatch):
    from snakemake.exceptions import WorkflowError

    from locks import claim_folder, guard_runs

    monkeypatch.chdir(tmp_path)
    calls = []
    workflow = fake_workflow(calls)
    guard_runs(workflow, on_start=lambda dryrun: calls.append(("on_start", dryrun)))
    workflow.execute(plugin(True))
    workflow.execute(plugin(False))
    assert calls == [("on_start", True), ("execute", True),
                     ("on_start", False), ("execute", False)]

    # What on_start raises stops the run before it executes, and the folder's lock is given
    # back: the next run can take it.
    def refuse(dryrun):
        raise WorkflowError("taken")

    calls.clear()
    workflow = fake_workflow(calls)
    guard_runs(workflow, on_start=refuse)
    with pytest.raises(WorkflowError, match="taken"):
        workflow.execute(plugin(False))
    assert calls == []
    os.close(claim_folder(tmp_path))

    # Job processes install nothing.
    job = SimpleNamespace(is_main_process=False, execute="untouched")
    guard_runs(job, on_start=refuse)
    assert job.execute == "untouched"
