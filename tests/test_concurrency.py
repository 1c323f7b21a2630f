"""Two runs in one working folder, with real Snakemake processes on a tiny synthetic scene.

A first run is paused (SIGSTOP of its process group) at a moment when one of its jobs is writing
an output (a ``.<name>.*.part`` file exists) and Snakemake's lock is in place. While it is
paused, a second ``snakemake all`` in the same folder must be refused, naming the first run,
and must change nothing; dry runs and ``--rulegraph`` must work; after SIGCONT the first run
must finish as if nothing had happened. Each way of naming the folder is covered: the first
run started elsewhere with ``--directory`` and the second from inside, and the reverse.
"""
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

import pytest
import yaml

from conftest import REPO

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

# The corridor (0.7 s to build, the handheld squares 6 s): the first run reaches its writing
# sooner; what it writes, and how, does not depend on the scene kind.
TINY = {
    "datasets": {"tiny": {"format": "synthetic", "scene": "indoor", "seed": 3, "n_mapping": 4,
                          "n_query": 2, "width": 96, "height": 64}},
    "grid": {"datasets": ["tiny"], "descriptors": ["random"], "features": ["sift"]},
}
# Two jobs (scene, import) that write many files through .part files: short, and long enough
# to be caught writing.
FIRST_TARGET = "results/tiny/dataset.json"


def command(*args, configfile, directory=None):
    where = ["--directory", str(directory)] if directory is not None else []
    return [sys.executable, "-m", "snakemake", *args, "--snakefile", str(REPO / "Snakefile"),
            *where, "--cores", "2", "--configfile", str(configfile)]


def snakemake(*args, cwd, configfile, directory=None, timeout=120):
    run = subprocess.run(command(*args, configfile=configfile, directory=directory), cwd=cwd,
                         capture_output=True, text=True, timeout=timeout)
    return run.returncode, run.stdout + run.stderr


def partial_files(workdir):
    results = workdir / "results"
    return sorted(results.rglob(".*.part")) if results.is_dir() else []


def snakemake_locks(workdir):
    locks = workdir / ".snakemake" / "locks"
    return sorted(locks.glob("*.lock")) if locks.is_dir() else []


def snapshot(workdir):
    """Every file of the run's state (results, Snakemake's locks and incomplete markers): path,
    size, modification time and, for lock files, their text."""
    state = {}
    for folder in ("results", ".snakemake/locks", ".snakemake/incomplete"):
        for path in sorted((workdir / folder).rglob("*")):
            if path.is_file():
                stat = path.stat()
                text = path.read_text() if path.suffix == ".lock" else None
                state[str(path.relative_to(workdir))] = (stat.st_size, stat.st_mtime_ns, text)
    return state


@contextmanager
def paused_run(workdir, cwd, configfile, directory):
    """A run of FIRST_TARGET, stopped while one of its jobs writes an output; yields the Popen.

    On leaving, the run continues and is awaited (killed if the test failed before)."""
    log = open(configfile.parent / "first.log", "w+")
    run = subprocess.Popen(command(FIRST_TARGET, configfile=configfile, directory=directory),
                           cwd=cwd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    run.log = log
    finished = False
    try:
        deadline = time.time() + 120
        while True:
            assert run.poll() is None and time.time() < deadline, \
                "the first run ended before it could be paused"
            if partial_files(workdir) and snakemake_locks(workdir):
                os.killpg(run.pid, signal.SIGSTOP)
                if partial_files(workdir) and snakemake_locks(workdir):
                    break  # still true now that nothing of it moves
                os.killpg(run.pid, signal.SIGCONT)
            time.sleep(0.02)
        yield run
        finished = True
    finally:
        for sig in ((signal.SIGCONT,) if finished else (signal.SIGKILL, signal.SIGCONT)):
            try:
                os.killpg(run.pid, sig)
            except ProcessLookupError:  # it has ended
                pass
        run.wait(timeout=120)
        log.close()


def resume_and_check(run, workdir):
    """The first run, continued, completes: its output is whole and nothing of it is left over."""
    os.killpg(run.pid, signal.SIGCONT)
    run.wait(timeout=120)
    run.log.seek(0)
    out = run.log.read()
    assert run.returncode == 0 and "2 of 2 steps (100%) done" in out, out[-4000:]
    from locbench.formats.dataset import Dataset
    dataset = Dataset.read(workdir / FIRST_TARGET)
    assert (len(dataset.mapping), len(dataset.queries)) == (4, 2)
    assert not partial_files(workdir) and not snakemake_locks(workdir)


def assert_refused(code, out, first):
    assert code != 0, out[-3000:]
    assert "Another Snakemake run is working in" in out, out[-3000:]
    assert f"held by: process {first.pid}" in out and "started: " in out
    assert f"command: {sys.executable} -m snakemake {FIRST_TARGET}" in out
    assert "To proceed: wait for that run to finish" in out
    # Refused before Snakemake started anything: no DAG, no job.
    assert "Building DAG of jobs" not in out and "rule " not in out


@pytest.fixture
def scene(tmp_path):
    configfile = tmp_path / "tiny.yaml"
    configfile.write_text(yaml.safe_dump(TINY))
    workdir, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    workdir.mkdir()
    elsewhere.mkdir()
    return workdir, elsewhere, configfile


@pytest.mark.slow
def test_run_from_elsewhere_is_not_disturbed_by_a_run_from_inside(scene):
    """The issue's case: the live run was started with --directory from another folder."""
    workdir, elsewhere, configfile = scene
    with paused_run(workdir, cwd=elsewhere, configfile=configfile, directory=workdir) as first:
        before = snapshot(workdir)
        assert any(name.endswith(".part") for name in before)

        code, out = snakemake("all", cwd=workdir, configfile=configfile)
        assert_refused(code, out, first)
        assert snapshot(workdir) == before

        # Looking is allowed while it runs, and changes nothing either.
        code, out = snakemake("all", "-n", cwd=workdir, configfile=configfile)
        assert code == 0 and "This was a dry-run" in out, out[-3000:]
        code, out = snakemake("all", "--rulegraph", cwd=workdir, configfile=configfile)
        assert code == 0 and "digraph" in out, out[-3000:]
        assert snapshot(workdir) == before

        resume_and_check(first, workdir)


@pytest.mark.slow
def test_run_from_inside_is_not_disturbed_by_a_run_from_elsewhere(scene):
    workdir, elsewhere, configfile = scene
    with paused_run(workdir, cwd=workdir, configfile=configfile, directory=None) as first:
        before = snapshot(workdir)
        code, out = snakemake("all", cwd=elsewhere, configfile=configfile, directory=workdir)
        assert_refused(code, out, first)
        assert snapshot(workdir) == before

        # Even if someone removes Snakemake's lock of the live run (--unlock does, by design),
        # the run lock still holds: the next `snakemake all` is refused and deletes nothing.
        code, out = snakemake("--unlock", cwd=elsewhere, configfile=configfile,
                              directory=workdir)
        assert code == 0, out[-3000:]
        assert not snakemake_locks(workdir)
        code, out = snakemake("all", cwd=workdir, configfile=configfile)
        assert_refused(code, out, first)
        assert {name: value for name, value in snapshot(workdir).items()
                if not name.startswith(".snakemake/locks")} == \
            {name: value for name, value in before.items()
             if not name.startswith(".snakemake/locks")}

        resume_and_check(first, workdir)
