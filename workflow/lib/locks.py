"""One run at a time in a working folder, and a killed run resumes with a plain `snakemake all`.

Snakemake locks its working directory with files in ``.snakemake/locks``. A run killed with
SIGKILL (or a power loss) leaves them behind, and Snakemake cannot tell such a stale lock from
a live one: the next run would stop and ask for ``--unlock``. Guessing liveness from other
processes (their working directory, their command line) misses runs it cannot inspect and so
can remove a live run's lock and its partial files.

Here liveness is exact instead: the main process of a real run takes an exclusive ``flock`` on
``.snakemake/locbench-run.lock`` in its working folder (where ``--directory`` points, since
Snakemake changes into it before the Snakefile is read) and keeps the file open while it runs.
The kernel drops the lock when that process ends, however it ends. So:

- a second run that cannot take the lock is refused before it changes anything, and is told
  which run holds the folder;
- a run that takes the lock knows that every lock file in ``.snakemake/locks`` is stale and
  removes it, with the temporary ``.<name>.*.part`` files the killed run left.

Only real runs take part (see :func:`guard_runs`): dry runs, ``--unlock``, ``--rulegraph``,
``--report`` and jobs run by Snakemake on cluster nodes or in job subprocesses neither wait for
nor hold the lock.

This module lives in workflow/lib, beside the rules and outside the library: :func:`guard_runs`
wraps a method of Snakemake's workflow object, and the library (workflow/scripts/locbench)
holds no Snakemake code.
"""
from __future__ import annotations

import errno
import fcntl
import functools
import json
import os
import shlex
import socket
import sys
import time
from pathlib import Path

RUN_LOCK = "locbench-run.lock"


class FolderInUse(Exception):
    """Another live run holds the working folder."""


# -- the run lock ------------------------------------------------------------------------------

def _open_locked(path: Path) -> int | None:
    """An open descriptor of ``path`` holding an exclusive flock, or None if another holds it."""
    while True:
        # os.open makes the descriptor non-inheritable (PEP 446): job processes started with
        # fork+exec do not carry the lock, so it lasts exactly as long as this process.
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except PermissionError:
            # Another user's file in a shared folder: flock needs no write access.
            fd = os.open(path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        except BaseException:
            os.close(fd)
            raise
        # The file is never deleted by this module, but someone may delete or replace it (rm -rf
        # .snakemake) between open and flock: a lock on an inode that the path no longer names
        # would exclude nobody, so take it again on the file the path names now.
        try:
            named = os.stat(path)
            held = os.fstat(fd)
            if (named.st_dev, named.st_ino) == (held.st_dev, held.st_ino):
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _start_ticks(pid: int) -> int | None:
    """Start of process ``pid`` in clock ticks since boot (Linux /proc), or None.

    With the pid it names one process for good: a pid reused later has another start."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def _start_time(ticks: int | None) -> float:
    """Seconds since the epoch of a start given in ticks since boot (now if unknown)."""
    try:
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return time.time() - uptime + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, TypeError):
        return time.time()


def claim_folder(workdir: str | os.PathLike = ".") -> int:
    """Take the run lock of ``workdir``; return its descriptor (keep it open while running).

    Raises FolderInUse, with a message naming the run that holds it, when another live process
    holds it; OSError when the file system cannot lock files (see :func:`guard_runs`).
    """
    workdir = Path(workdir).resolve()
    meta = workdir / ".snakemake"
    meta.mkdir(exist_ok=True)
    path = meta / RUN_LOCK
    fd = _open_locked(path)
    if fd is None:
        raise FolderInUse(_refusal(workdir, path))
    # Who holds the folder, for the message another run shows when it is refused. Written only
    # while holding the lock; readers tolerate a half-written or empty file.
    pid = os.getpid()
    ticks = _start_ticks(pid)
    holder = {"pid": pid, "host": socket.gethostname(), "start_ticks": ticks,
              "started": _start_time(ticks),
              "command": list(getattr(sys, "orig_argv", sys.argv)), "folder": str(workdir)}
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(holder) + "\n").encode(), 0)
    except OSError:  # opened read-only: the lock holds all the same, only without details
        pass
    return fd


def release_folder(fd: int) -> None:
    """Give the run lock back (closing the descriptor releases the flock)."""
    os.close(fd)


def read_holder(workdir: str | os.PathLike = ".", wait: float = 1.0) -> dict:
    """What the holder of the run lock wrote about itself ({} if nothing readable in ``wait`` s).

    The holder writes just after it takes the lock: a run refused at that very moment waits a
    little for the details instead of reporting an unknown holder.
    """
    path = Path(workdir) / ".snakemake" / RUN_LOCK
    deadline = time.monotonic() + wait
    while True:
        try:
            holder = json.loads(path.read_text())
            if isinstance(holder, dict) and "pid" in holder:
                return holder
        except (OSError, ValueError):
            pass
        if time.monotonic() >= deadline:
            return {}
        time.sleep(0.05)


def _refusal(workdir: Path, path: Path) -> str:
    holder = read_holder(workdir)
    lines = [f"Another Snakemake run is working in {workdir}. This run stopped before doing "
             "anything: the other run's lock and files are as they were."]
    pid = holder.get("pid")
    if pid is not None and not _describes_a_live_process(holder):
        # The details are an earlier holder's (written by a run that could open the file for
        # writing; this holder could not) or the holder is a child that inherited the lock.
        pid = None
    if pid is None:
        lines.append(f"  held by: a live process (its details in {path} are missing)")
    else:
        where = holder.get("host")
        lines.append(f"  held by: process {pid}"
                     + ("" if where == socket.gethostname() else f" on host {where}"))
        started = holder.get("started")
        lines.append("  started: " + time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started))
                     + f" ({_duration(time.time() - started)} ago)")
        command = holder.get("command")
        if isinstance(command, list) and command:
            lines.append("  command: " + shlex.join(str(part) for part in command))
    stop = f"`kill {pid}`" if pid is not None else "stopping it"
    lines += [
        "To proceed: wait for that run to finish, or stop it (" + stop + "; the next "
        "`snakemake all` resumes where it stopped). To run something else at the same time, "
        "give it another working folder with --directory. Dry runs (-n), --rulegraph and "
        "--report work while it runs. Do not use --unlock for this: the lock is not stale, "
        "that run is alive.",
    ]
    return "\n".join(lines)


def _describes_a_live_process(holder: dict) -> bool:
    """Whether ``holder`` (as written by claim_folder) names a process alive now: same pid and
    same start time, so that a reused pid is not taken for the holder."""
    pid, started = holder.get("pid"), holder.get("started")
    if not isinstance(pid, int) or not isinstance(started, (int, float)):
        return False
    if holder.get("host") != socket.gethostname():
        return True  # another machine (a shared file system): cannot check, trust it
    actual = _start_ticks(pid)
    if actual is not None or holder.get("start_ticks") is not None:
        return actual == holder.get("start_ticks")
    try:
        os.kill(pid, 0)  # no /proc: at least alive
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _duration(seconds: float) -> str:
    seconds = max(0, int(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes = seconds // 60
    return f"{minutes} min" if minutes < 60 else f"{minutes // 60} h {minutes % 60:02d} min"


# -- what a killed run leaves ------------------------------------------------------------------

def _live_workflow_processes(workdir: Path, ignore: set[int]) -> list[int] | None:
    """PIDs of other processes in ``workdir`` that belong to a Snakemake run (from Linux /proc;
    None where there is no /proc to tell)."""
    found = []
    proc = Path("/proc")
    if not proc.is_dir():
        return None
    for entry in proc.iterdir():
        if not entry.name.isdigit() or int(entry.name) in ignore:
            continue
        try:
            if Path(os.readlink(entry / "cwd")).resolve() != workdir:
                continue
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # the process ended, or is not ours to inspect
            continue
        if "snakemake" in cmdline:
            found.append(int(entry.name))
    return found


def _own_launchers() -> set[int]:
    """This process and its ancestors (a shell, a test runner): never another run's jobs."""
    ignore = {os.getpid()}
    parent = os.getppid()
    while parent > 1:
        ignore.add(parent)
        try:
            stat = Path(f"/proc/{parent}/stat").read_text()
            parent = int(stat.rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    return ignore


def remove_stale_locks(workdir: str | os.PathLike = ".") -> list[str]:
    """Remove ``.snakemake/locks/*.lock``; return the removed file names.

    Call it only while holding the run lock (:func:`claim_folder`): then no live run guarded
    by it works in the folder, and the lock files are a killed run's.
    """
    locks = Path(workdir) / ".snakemake" / "locks"
    removed = []
    for path in sorted(locks.glob("*.lock")) if locks.is_dir() else []:
        try:
            path.unlink()
            removed.append(path.name)
        except FileNotFoundError:
            pass
    return removed


def remove_partial_files(root: str | os.PathLike) -> int:
    """Delete the temporary ``.<name>.*.part`` files that killed jobs left under ``root``.

    Outputs are written to such files and renamed into place (locbench's io_utils.atomic_path),
    so a leftover is never mistaken for a result; this only tidies up after a stale lock was
    found.
    """
    count = 0
    root = Path(root)
    if root.is_dir():
        for path in root.rglob(".*.part"):
            try:
                if path.is_dir():
                    continue
                path.unlink()
                count += 1
            except FileNotFoundError:
                pass
    return count


def clear_killed_run(workdir: str | os.PathLike = ".", results: str = "results") -> str | None:
    """With the run lock held: remove what killed runs left; return a message saying so.

    Returns None when there was nothing to remove. Temporary files are looked for even without
    a stale lock: a job killed alone (the out-of-memory killer) leaves its own while the run
    goes on and ends normally.
    """
    workdir = Path(workdir).resolve()
    removed = remove_stale_locks(workdir)
    said = "Removed the stale lock of a run that was killed; resuming." if removed else None
    if not any((workdir / results).rglob(".*.part")):
        return said
    # The killed run's main process is gone, but its job processes may not be (`kill -9` of
    # the main process alone leaves them running): their temporary files are left to them.
    # Leaving such files is always safe, they are never taken for results.
    jobs = _live_workflow_processes(workdir, _own_launchers())
    if jobs is None or jobs:
        why = (f"other Snakemake processes work in this folder, maybe jobs of a killed run "
               f"(pids {', '.join(map(str, jobs))})" if jobs else
               "without /proc, live jobs of a killed run cannot be ruled out")
        return " ".join(filter(None, [said, f"Temporary files of killed jobs left: {why}."]))
    count = remove_partial_files(workdir / results)
    return " ".join(filter(None, [said, f"Removed {count} temporary files of killed jobs."]))


# -- the hook in the Snakefile -----------------------------------------------------------------

def guard_runs(workflow, results: str = "results", on_start=None) -> None:
    """Make every real run of ``workflow`` hold its working folder (call at the Snakefile's top).

    The Snakefile is read before Snakemake decides what to do with it: ``--unlock``,
    ``--rulegraph``, ``--report`` and a run are told apart only after (snakemake/cli.py,
    args_to_api; api.py, DAGApi), so nothing at the top of a Snakefile can tell them apart.
    Only a run, dry or real, goes through ``Workflow.execute`` (snakemake/api.py,
    DAGApi.execute_workflow); there the executor says whether it is a dry run. So the check
    wraps that method of this workflow object:

    - jobs (``workflow.is_main_process`` false: ``--mode remote`` on cluster nodes,
      ``--mode subprocess`` locally) belong to a run whose main process holds the folder:
      nothing is installed for them;
    - a dry run and a run with ``--nolock`` go through untouched;
    - a real run (``--touch`` too: it changes files) takes the run lock or is refused, clears a
      killed run's lock and temporary files, runs, and gives the lock back.

    ``on_start(dryrun)``, if given, is called as a run, dry or real, starts: before anything
    is built, and for a real run holding the lock, before a killed run's files are cleared.
    What it raises stops the run (and gives the lock back).
    """
    if not workflow.is_main_process:
        return
    from snakemake.exceptions import WorkflowError
    from snakemake.logging import logger

    execute = workflow.execute

    @functools.wraps(execute)
    def execute_holding_the_folder(*args, **kwargs):
        plugin = kwargs.get("executor_plugin", args[0] if args else None)
        dryrun = getattr(getattr(plugin, "common_settings", None), "dryrun_exec", False)
        settings = workflow.execution_settings
        if dryrun or (settings is not None and not settings.lock):
            if on_start is not None:
                on_start(dryrun)
            return execute(*args, **kwargs)
        try:
            fd = claim_folder(".")
        except FolderInUse as busy:
            raise WorkflowError(str(busy)) from None
        except OSError as error:
            if error.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                raise
            # Without file locks nothing tells a live run from a killed one: remove nothing.
            # Snakemake's own lock still stops overlapping runs; a stale one needs --unlock.
            logger.warning(f"WARNING: {Path('.snakemake', RUN_LOCK).resolve()} cannot be "
                           f"locked on this file system ({error.strerror}): concurrent runs "
                           "are not detected and a killed run's lock is not removed.")
            if on_start is not None:
                on_start(False)
            return execute(*args, **kwargs)
        try:
            if on_start is not None:
                on_start(False)
            message = clear_killed_run(".", results)
            if message:
                logger.warning(message)
            return execute(*args, **kwargs)
        finally:
            release_folder(fd)

    workflow.execute = execute_holding_the_folder
