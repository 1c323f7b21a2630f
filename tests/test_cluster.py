"""Cluster profiles: their keys are Snakemake options, their scripts speak PBS / Grid Engine /
LSF, and the workflow runs through the cluster-generic executor on a fake PBS (tests/helpers)
with real jobs, one of them killed by the "scheduler" and retried with more memory."""
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

from conftest import REPO
from helpers import fake_pbs

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

PROFILES = REPO / "profiles"
SUBMIT = PROFILES / "cluster-generic" / "submit.sh"
STATUS = PROFILES / "cluster-generic" / "status.sh"
# The tiny dataset's scene: the corridor (0.7 s to build; the handheld squares take 6 s in
# the scene job), whose kind none of these tests depends on.
TINY = {
    # Features in two image shards: the cluster runs each as a job of its own, then their index.
    "datasets": {"tiny": {"format": "synthetic", "scene": "indoor", "seed": 3, "n_mapping": 4,
                          "n_query": 2, "width": 96, "height": 64, "shards": {"features": 2}}},
    "grid": {"datasets": ["tiny"], "descriptors": ["random"], "features": ["sift"]},
}


def load_profile(name):
    with open(PROFILES / name / "config.v8+.yaml") as f:
        return yaml.safe_load(f)


def snakemake(args, cwd, env=None, timeout=240):
    return subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
                           *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture
def tiny_config(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


def rule_names():
    names = set()
    for smk in (REPO / "workflow" / "rules").glob("*.smk"):
        names.update(re.findall(r"^rule (\w+):", smk.read_text(), flags=re.M))
    return names


def test_profiles_share_tuning_and_name_existing_rules():
    slurm, generic = load_profile("slurm"), load_profile("cluster-generic")
    assert slurm["executor"] == "slurm" and generic["executor"] == "cluster-generic"
    for key in ("set-threads", "set-resources", "groups", "group-components", "cores", "jobs",
                "retries", "scheduler", "rerun-incomplete", "default-resources"):
        assert slurm[key] == generic[key], f"profiles differ in {key}"
    rules = rule_names()
    named = set(slurm["set-threads"]) | set(slurm["set-resources"]) | set(slurm["groups"])
    assert named <= rules, f"profiles name rules that do not exist: {sorted(named - rules)}"
    heavy = {"extract_local_features", "encode_global_descriptors", "fit_global_descriptor",
             "match_features", "build_global_map", "build_global_map_part", "ground_truth_model",
             "localize_local_sfm", "localize_global_map"}
    assert heavy <= set(slurm["set-resources"]) and heavy <= set(slurm["set-threads"])
    assert set(slurm["groups"].values()) <= set(slurm["group-components"])


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["slurm", "cluster-generic"])
def test_profile_is_accepted_and_reaches_the_jobs(profile, tmp_path, tiny_config):
    # A dry run parses every profile key (an unknown one stops Snakemake) and prints what each
    # job would get; the executor itself is not started.
    targets = ["results/tiny/features/sift.h5", "results/tiny/ground_truth/pose.h5"] + [
        f"results/tiny/task1/{bound}/poses.csv" for bound in ("oracle", "random")]
    run = snakemake([*targets, "-n", "--workflow-profile", str(PROFILES / profile),
                     "--directory", str(tmp_path / "work"), "--configfile", str(tiny_config)],
                    cwd=tmp_path)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-3000:]
    assert f"workflow specific profile {PROFILES / profile}" in out
    jobs = {m.group(1): m.group(2) for m in
            re.finditer(r"rule (\w+):\n(.*?)(?=\n\S|\n\s*\[|\Z)", out, flags=re.S)}
    assert re.search(r"threads: 8\n.*mem_mb=3000,.*runtime=480", jobs["extract_local_features"])
    assert re.search(r"mem_mb=16000,.*runtime=60", jobs["pose_relevance"])
    # The two Task 1 jobs (each every k of a bound) are bundled into one group job.
    assert out.count("Group job small") == 1
    assert len(re.findall(r"^\s+rule approximate_poses_of_bound:", out, flags=re.M)) == 2


def fake_commands(tmp_path, commands):
    """Executables that print canned output: {name: (stdout, exit code)}."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    for name, (text, code) in commands.items():
        (bin_dir / name).write_text(f"#!/usr/bin/env bash\ncat <<'EOF'\n{text}\nEOF\nexit {code}\n")
        (bin_dir / name).chmod(0o755)
    return bin_dir


PBS_RUNNING = "Job Id: 7.srv\n    job_state = R\n    queue = workq"
PBS_DONE = "Job Id: 7.srv\n    job_state = F\n    Exit_status = {}"
TORQUE_DONE = "<Data><Job><Job_Id>7.srv</Job_Id><job_state>C</job_state><exit_status>{}" \
              "</exit_status></Job></Data>"
SGE_TABLE = ("job-ID prior   name  user state submit/start at     queue  slots\n"
             "-----------------------------------------------------------------\n"
             "     7 0.555 snake root {}     01/01/2026 10:00:00 all.q@n1   1")
SGE_ACCT = "qname all.q\njobnumber 7\nfailed {}\nexit_status {}"


@pytest.mark.parametrize("scheduler, commands, expected", [
    ("pbs", {"qstat": (PBS_RUNNING, 0)}, "running"),
    ("pbs", {"qstat": (PBS_DONE.format(0), 0)}, "success"),
    ("pbs", {"qstat": (PBS_DONE.format(271), 0)}, "failed"),        # killed (256 + SIGTERM)
    ("pbs", {"qstat": (TORQUE_DONE.format(0), 0)}, "success"),
    ("pbs", {"qstat": (TORQUE_DONE.format(1), 0)}, "failed"),
    ("pbs", {"qstat": ("qstat: Unknown Job Id 7.srv", 153)}, "failed"),
    ("pbs", {"qstat": ("Connection refused", 1)}, "running"),       # ask again next time
    ("sge", {"qstat": (SGE_TABLE.format("r"), 0)}, "running"),
    ("sge", {"qstat": (SGE_TABLE.format("qw"), 0)}, "running"),
    ("sge", {"qstat": (SGE_TABLE.format("Eqw"), 0)}, "failed"),
    ("sge", {"qstat": ("", 1), "qacct": (SGE_ACCT.format(0, 0), 0)}, "success"),
    ("sge", {"qstat": ("", 1), "qacct": (SGE_ACCT.format(0, 1), 0)}, "failed"),
    ("sge", {"qstat": ("", 1), "qacct": (SGE_ACCT.format(100, 0), 0)}, "failed"),
    ("sge", {"qstat": ("", 1), "qacct": ("error: job id 7 not found", 1)}, "running"),
    ("lsf", {"bjobs": ("RUN", 0)}, "running"),
    ("lsf", {"bjobs": ("PEND", 0)}, "running"),
    ("lsf", {"bjobs": ("DONE", 0)}, "success"),
    ("lsf", {"bjobs": ("EXIT", 0)}, "failed"),
    ("lsf", {"bjobs": ("Job <7> is not found", 255)}, "failed"),
])
def test_status_script_maps_scheduler_states(tmp_path, scheduler, commands, expected):
    bin_dir = fake_commands(tmp_path, commands)
    env = {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "LOCBENCH_SCHEDULER": scheduler}
    run = subprocess.run([str(STATUS), "7"], env=env, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    assert run.stdout == expected + "\n"


def recording_command(bin_dir, name, stdout):
    """An executable that records its arguments (one per line) and its stdin, and prints stdout."""
    path = bin_dir / name
    path.write_text(f'#!/usr/bin/env bash\nprintf "%s\\n" "$@" > "{bin_dir}/{name}.args"\n'
                    f'cat > "{bin_dir}/{name}.stdin"\necho "{stdout}"\n')
    path.chmod(0o755)


@pytest.mark.parametrize("scheduler, command, printed, job_id, expected", [
    ("pbs", "qsub", "42.server", "42.server",
     [("-N", "extract_local_f"), ("-l", "select=1:ncpus=8:mem=32000mb"),
      ("-l", "walltime=48:00:00")]),
    ("sge", "qsub", "42", "42",   # h_vmem is per slot: 32000 MB over 8 slots
     [("-N", "extract_local_f"), ("-pe", "smp", "8"), ("-l", "h_vmem=4000M"),
      ("-l", "h_rt=48:00:00")]),
    ("lsf", "bsub", "Job <42> is submitted to queue <normal>.", "42",
     [("-J", "extract_local_f"), ("-n", "8"), ("-R", "span[hosts=1] rusage[mem=32000]"),
      ("-M", "32000"), ("-W", "2880")]),
])
def test_submit_script_passes_resources(tmp_path, scheduler, command, printed, job_id, expected):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    recording_command(bin_dir, command, printed)
    jobscript = tmp_path / "job.sh"
    jobscript.write_text("#!/bin/sh\necho job\n")
    env = {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "LOCBENCH_SCHEDULER": scheduler}
    run = subprocess.run([str(SUBMIT), "--name", "extract_local_features", "--cpus", "8",
                          "--mem", "32000", "--time", "2880", str(jobscript)],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[0] == job_id
    args = (bin_dir / f"{command}.args").read_text().splitlines()
    for flag, *values in expected:
        given = [args[j + 1:j + 1 + len(values)] for j, a in enumerate(args) if a == flag]
        assert values in given, (flag, values, args)
    if scheduler == "lsf":
        assert (bin_dir / "bsub.stdin").read_text() == jobscript.read_text()
    else:
        assert args[-1] == str(jobscript)
    assert (tmp_path / "logs" / "cluster").is_dir()


def test_submit_script_rejects_bad_resources(tmp_path):
    jobscript = tmp_path / "job.sh"
    jobscript.write_text("#!/bin/sh\n")
    run = subprocess.run([str(SUBMIT), "--name", "match_features", "--cpus", "2", "--mem", "0",
                          "--time", "10", str(jobscript)], cwd=tmp_path, capture_output=True,
                         text=True, timeout=30)
    assert run.returncode == 2 and "match_features" in run.stderr and "'0'" in run.stderr
    run = subprocess.run([str(SUBMIT), str(jobscript)], cwd=tmp_path, capture_output=True,
                         text=True, env={**os.environ, "LOCBENCH_SCHEDULER": "condor"}, timeout=30)
    assert run.returncode == 2 and "condor" in run.stderr


@pytest.mark.slow
def test_workflow_runs_on_a_fake_pbs_with_a_retry(tmp_path, tiny_config):
    bin_dir, state = tmp_path / "bin", tmp_path / "pbs"
    fake_pbs.install(bin_dir)
    # The profile's submit command names submit.sh relative to the repository root; this run
    # works in another directory, so the same command is given with an absolute path.
    submit_cmd = load_profile("cluster-generic")["cluster-generic-submit-cmd"]
    prefix = "profiles/cluster-generic/submit.sh "
    assert submit_cmd.startswith(prefix)
    submit_cmd = f"{SUBMIT} {submit_cmd[len(prefix):]}"
    workdir = tmp_path / "work"
    targets = ["results/tiny/dataset.json", "results/tiny/ground_truth/pose.h5",
               "results/tiny/retrieval/random.h5", "results/tiny/features/sift.h5"]
    run = snakemake([*targets, "--workflow-profile", str(PROFILES / "cluster-generic"),
                     "--cluster-generic-submit-cmd", submit_cmd, "--directory", str(workdir),
                     "--configfile", str(tiny_config), "--jobs", "2", "--retries", "1",
                     "--latency-wait", "5", "--seconds-between-status-checks", "1"],
                    cwd=tmp_path, env=fake_pbs.environment(bin_dir, state,
                                                           FAKE_PBS_PREEMPT="pose_relevance"))
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-4000:]

    subs = fake_pbs.submissions(state)
    by_name = {}
    for sub in subs:
        by_name.setdefault(sub.name, []).append(sub)
    assert sorted(by_name) == ["extract_local_f", "generate_synthe", "import_dataset",
                               "link_local_feat", "pose_relevance", "retrieve"]
    assert len(by_name["extract_local_f"]) == 2  # one job per image shard
    # The rule's own resources, then the profile's set-resources (8000 * attempt, 120 min).
    assert by_name["generate_synthe"][0].resources == {"ncpus": "1", "mem": "2000mb"}
    assert by_name["generate_synthe"][0].walltime == "00:20:00"
    assert by_name["import_dataset"][0].resources["mem"] == "8000mb"
    assert by_name["import_dataset"][0].walltime == "02:00:00"
    # pose_relevance was killed on its first attempt and resubmitted with twice the memory.
    first, second = by_name["pose_relevance"]
    assert fake_pbs.exit_code(state, first.job_id) == 271
    assert fake_pbs.exit_code(state, second.job_id) == 0
    assert (first.resources["mem"], second.resources["mem"]) == ("16000mb", "32000mb")
    assert all(fake_pbs.exit_code(state, s.job_id) == 0 for s in subs if s is not first)

    # The jobs computed the real files: the relevance equals the library's on the same dataset.
    from locbench.formats.dataset import Dataset
    from locbench.geometry.rigid import viewing_direction
    from locbench.retrieval.relevance import pose_relevance, read_relevance
    dataset = Dataset.read(workdir / "results/tiny/dataset.json")
    assert (len(dataset.mapping), len(dataset.queries)) == (4, 2)
    relevance = read_relevance(workdir / "results/tiny/ground_truth/pose.h5")
    db, queries = dataset.mapping, dataset.queries
    expected = pose_relevance(dataset.centers(queries),
                              np.array([viewing_direction(q.qvec) for q in queries]),
                              dataset.centers(db), np.array([viewing_direction(d.qvec) for d in db]),
                              25.0, 45.0)
    np.testing.assert_array_equal(relevance.relevant, expected)
    assert (workdir / "results/tiny/retrieval/random.h5").stat().st_size > 0
    # The shards' index reads every image, each from its shard's file.
    from locbench.formats.features_io import LocalFeatureReader
    with LocalFeatureReader(workdir / "results/tiny/features/sift.h5") as features:
        assert all(im.name in features for im in dataset.images)
    assert (workdir / "logs/tiny/pose_relevance.log").exists()
