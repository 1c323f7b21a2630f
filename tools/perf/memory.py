"""Peak memory of each stage: its largest measured size run in a child process of its own.

The children are forked by multiprocessing's 'forkserver': a fresh interpreter that imports
what every stage needs (BASE_IMPORTS) once, then forks one child per stage. Each child runs one
stage and reports its peak resident set (VmHWM of /proc/self/status, else
getrusage(RUSAGE_SELF).ru_maxrss); a baseline child runs nothing, and a stage's increment is
its peak minus the baseline's: the memory of its data and work, not of its libraries.

Why not the harness's own children and getrusage(RUSAGE_CHILDREN): that is the maximum over
every child waited for so far (stages measured one after another cannot be told apart), and
Linux carries ru_maxrss across fork and exec, so a child of the harness would report at least
the harness's own size at the fork (hundreds of MiB) whatever it does. A child of the small
forkserver starts at the imports' size, which the baseline child measures.
"""
from __future__ import annotations

import multiprocessing
import resource
import time
from dataclasses import dataclass

from .measure import Recorder

# Imported by every child before its work (the baseline imports only these): the increment of
# a stage is then its data and work, not its libraries.
BASE_IMPORTS = ("numpy", "torch", "cv2", "h5py", "pycolmap", "locbench.formats.features_io",
                "locbench.matching.mutual_nn", "locbench.retrieval.ranking",
                "locbench.local_features", "locbench.global_descriptors",
                "locbench.localization.pose_estimation", "locbench.geometry.sfm",
                "locbench.stages.localization", "locbench.stages.maps",
                "locbench.stages.matching")
CHILD_TIMEOUT_S = 600.0


@dataclass
class PeakMemory:
    stage: str
    size_name: str
    size: object
    peak_bytes: int  # the child's maximum resident set
    seconds: float  # the child's work (imports excluded)
    baseline_bytes: int = 0

    @property
    def increment_bytes(self) -> int:
        return max(0, self.peak_bytes - self.baseline_bytes)


# -- the children's work (module-level: a child finds them by name) --------------------------

def _baseline() -> None:
    return None


def _descriptors(kind, params, fitted, paths, threads) -> None:
    from locbench.global_descriptors import encode_images

    encode_images(kind, params, fitted, paths, threads=threads)


def _local_features(kind, params, paths, names, threads) -> None:
    from locbench.local_features import extract_features

    extract_features(kind, params, paths, names, threads=threads)


def _matching(features, pairs, ratio, batch_size, threads) -> None:
    from locbench.formats.features_io import LocalFeatureReader
    from locbench.matching.mutual_nn import match_pairs

    with LocalFeatureReader(features) as reader:
        match_pairs(reader, pairs, ratio=ratio, batch_size=batch_size, threads=threads)


def _retrieval(queries, database, dim, top_k, chunk_size, seed) -> None:
    import numpy as np

    from locbench.retrieval.ranking import rank_database

    # The job holds both descriptor sets (read from its file) and the block of similarities.
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((queries, dim), dtype=np.float32)
    db = rng.standard_normal((database, dim), dtype=np.float32)
    rank_database(q, db, top_k, chunk_size)


def _map_building(dataset, features, config, threads, results, name) -> None:
    from locbench.wiring.layout import Layout

    from .timings import _build_map

    _build_map(dataset, features, config, threads, Layout(results=results), name, {})


def _task2(task, inputs, config, ks, folder) -> None:
    # The job of one query shard holding every query (its gathering is a job of its own).
    common = dict(dataset=inputs.dataset, features=inputs.features, ranking=inputs.ranking,
                  matches=inputs.matches, ks=ks, descriptor="oracle-pose", feature="sift",
                  poses=f"{folder}/poses.csv")
    localize_shard(task, config, inputs.index, **common)


def localize_shard(task, config, index, **common) -> None:
    """One query shard of Task 2a or 2b through its stage, with the options its rule builds
    from ``config`` (``common``: the stage's paths and run keys, its ks the harness's own)."""
    from locbench import stages
    from locbench.wiring.stage_options import stage_options

    if task == "task2a":
        stages.localize_local_sfm(**{**stage_options("localize_local_sfm", config), **common})
    else:
        stages.localize_global_map(index=index,
                                   **{**stage_options("localize_global_map", config), **common})


WORK = {"baseline": _baseline, "descriptors": _descriptors, "local_features": _local_features,
        "matching": _matching, "retrieval": _retrieval, "map_building": _map_building,
        "task2": _task2}


def peak_rss_bytes() -> int:
    """This process's peak resident set: VmHWM (the high-water mark of its own address space),
    else ru_maxrss (kilobytes on Linux)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def resolve_work(work: str):
    """A WORK name, or ``module:function`` (the scale benchmark's work, tools.perf.scale)."""
    if work in WORK:
        return WORK[work]
    import importlib

    module, _, function = work.partition(":")
    if not function:
        raise KeyError(f"unknown memory work {work!r}")
    return getattr(importlib.import_module(module), function)


def _child(conn, work: str, kwargs: dict, clock: str = "wall") -> None:
    import importlib

    try:
        for name in BASE_IMPORTS:  # preloaded by the server: no-ops, unless it could not
            importlib.import_module(name)
        fn = resolve_work(work)
        now = time.process_time if clock == "cpu" else time.perf_counter
        t0 = now()
        fn(**kwargs)
        seconds = now() - t0
        conn.send(("ok", peak_rss_bytes(), seconds))
    except BaseException as error:  # noqa: BLE001 - reported to the parent, which raises
        conn.send(("error", f"{type(error).__name__}: {error}", 0.0))
    finally:
        conn.close()


def _context():
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([*BASE_IMPORTS, __name__])
    return context


def peak_memory(work: str, kwargs: dict, timeout_s: float = CHILD_TIMEOUT_S,
                clock: str = "wall") -> tuple[int, float]:
    """(peak resident bytes, work seconds) of ``WORK[work](**kwargs)`` (or of the function
    ``module:function`` names) in a forkserver child. ``clock``: ``wall`` (perf_counter), or
    ``cpu`` (the child's CPU time, all its threads: a single-threaded stage's time on a
    machine that other work shares)."""
    if clock not in ("wall", "cpu"):
        raise ValueError(f"peak_memory: clock is wall or cpu, not {clock!r}")
    context = _context()
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_child, args=(send, work, kwargs, clock), daemon=True)
    child.start()
    send.close()
    try:
        if not receive.poll(timeout_s):
            child.terminate()
            raise RuntimeError(f"memory child {work!r}: no answer within {timeout_s:.0f} s")
        status, value, seconds = receive.recv()
    except EOFError:
        status, value, seconds = "error", f"the child died (exit code {child.exitcode})", 0.0
    finally:
        child.join(timeout=30)
    if status != "ok":
        raise RuntimeError(f"memory child {work!r}: {value}")
    return int(value), float(seconds)


def bench_memory(rec: Recorder, runs: list[tuple[str, str, object, str, dict]]) -> dict:
    """Peak memory of each (stage, size_name, size, work, kwargs) of ``runs`` and of the
    baseline; rows 'memory'; returns {stage: PeakMemory} (the baseline under 'baseline')."""
    peak, seconds = peak_memory("baseline", {})
    baseline = PeakMemory("baseline", "", None, peak, seconds)
    rec.add("memory", "baseline", "", None, "peak_rss_mb", peak / 2 ** 20, "MiB",
            note="a forkserver child doing nothing; the server imported "
                 + ", ".join(BASE_IMPORTS))
    out = {"baseline": baseline}
    for stage, size_name, size, work, kwargs in runs:
        peak, seconds = peak_memory(work, kwargs)
        m = PeakMemory(stage, size_name, size, peak, seconds, baseline.peak_bytes)
        out[stage] = m
        rec.add("memory", stage, size_name, size, "peak_rss_mb", peak / 2 ** 20, "MiB",
                note=f"forkserver child, its VmHWM; work {seconds:.2f} s")
        rec.add("memory", stage, size_name, size, "increment_mb", m.increment_bytes / 2 ** 20,
                "MiB", note="peak minus the baseline child's")
        rec.log(f"  memory {stage:22s} {size_name}={size}: peak {peak / 2 ** 20:.0f} MiB, "
                f"+{m.increment_bytes / 2 ** 20:.0f} MiB over the imports")
    return out
