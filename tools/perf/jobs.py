"""The fixed cost of one Task 2 job: what every localize_local_sfm / localize_global_map job pays
before its first query, whatever its size. One job serves every k of the grid (localization.smk),
so this cost is paid once per dataset x descriptor x feature.

(a) a fresh interpreter importing what the job imports, as Snakemake runs the adapter script
(Snakemake's preamble unpickles its ``snakemake`` object, which imports snakemake.script; the
adapter's imports; the stage's first-use import of locbench.localization.pose_estimation, which
loads pycolmap); (b) reading the job's inputs (dataset.json, the retrieval file, opening the
features file, the match shards, and Task 2b's map), timed in-process on the harness's scene.
"""
from __future__ import annotations

import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from locbench.formats.dataset import Dataset

from .measure import Recorder, measure

# The import statements of each job, in the order the job runs them (the preamble's unpickling
# of params.options imports locbench.infra.options, whose classes the options are).
JOB_IMPORTS = {
    "task2a": ("import snakemake.script",
               "import locbench.infra.options",
               "from locbench.infra import logs",
               "from locbench.stages import localize_local_sfm",
               "import locbench.localization.pose_estimation",
               "import pycolmap"),
    "task2b": ("import snakemake.script",
               "import locbench.infra.options",
               "from locbench.infra import logs",
               "from locbench.stages import localize_global_map",
               "import locbench.localization.pose_estimation, locbench.geometry.sfm",
               "import pycolmap"),
}


@dataclass
class JobInputs:
    """The files one Task 2 job reads, written for the harness's scene."""
    dataset: str
    features: str
    ranking: str
    matches: list  # the shards: the map's, then the retrieval pairs'
    index: str  # the global map's index.npz (what a Task 2b job reads of the map)


@dataclass
class JobCost:
    task: str
    import_s: float  # median wall time of the fresh interpreters (start included)
    import_spread: float
    python_s: float  # median of a bare interpreter (`python -c pass`)
    read_s: float  # median of reading the inputs in-process
    read_parts: dict  # seconds of each input (last repeat)
    ks: list  # the default's k values this job serves
    top_imports: list  # [(module, seconds)] the largest top-level imports (-X importtime)

    @property
    def fixed_s(self) -> float:
        return self.import_s + self.read_s

    @property
    def per_k_s(self) -> float:
        return self.fixed_s / max(1, len(self.ks))


def write_job_inputs(dataset, dataset_path: str, features_path: str, loc, map_matches: str,
                     map_index: str, folder: Path) -> JobInputs:
    """The ranking (the pose oracle's, every query) and the retrieval shard (the query and top-k
    pairs not in the map's shard, as rule retrieval_pairs lists them) beside the map's files."""
    from locbench.formats.features_io import (build_pair_matches, canonical_pair, read_matches,
                                              write_matches)
    from locbench.retrieval.ranking import write_retrieval

    folder.mkdir(parents=True, exist_ok=True)
    index = {im.name: j for j, im in enumerate(dataset.mapping)}
    names = [q.name for q in dataset.queries]
    indices = [[index[d] for d in loc.retrieved[q]] for q in names]
    scores = [[-float(r) for r in range(loc.k_max)] for _ in names]
    ranking = str(folder / "ranking.h5")
    write_retrieval(ranking, names, [im.name for im in dataset.mapping], indices, scores,
                    {"descriptor": "oracle-pose", "top_k": loc.k_max})
    in_map = read_matches(map_matches)
    held = set(zip(in_map.names0, in_map.names1))
    m = loc.matches
    keep = [p for p, pair in enumerate(zip(m.names0, m.names1))
            if canonical_pair(*pair) not in held]
    rows = [slice(m.offsets[p], m.offsets[p + 1]) for p in keep]
    shard = build_pair_matches([(m.names0[p], m.names1[p]) for p in keep],
                               [m.matches[r] for r in rows], [m.scores[r] for r in rows],
                               [m.inlier[r] for r in rows] if m.inlier is not None else None)
    retrieval = str(folder / "retrieval.h5")
    write_matches(retrieval, shard)
    return JobInputs(dataset_path, features_path, ranking, [map_matches, retrieval], map_index)


def read_job_inputs(task: str, inputs: JobInputs, parts: dict | None = None):
    """What the stage reads before its first query (localization.localize_local_sfm /
    localize_global_map), each part timed into ``parts``."""
    from locbench.formats.features_io import LocalFeatureReader, merge_matches, read_matches
    from locbench.retrieval.ranking import read_retrieval
    from locbench.geometry.sfm import MapIndex

    parts = {} if parts is None else parts
    t0 = time.perf_counter()
    data = Dataset.read(inputs.dataset)
    t1 = time.perf_counter()
    ranked = read_retrieval(inputs.ranking)
    t2 = time.perf_counter()
    verified = merge_matches([read_matches(path) for path in inputs.matches])
    t3 = time.perf_counter()
    index = MapIndex.read(inputs.index) if task == "task2b" else None
    t4 = time.perf_counter()
    with LocalFeatureReader(inputs.features) as reader:
        reader[data.queries[0].name]  # the first query's features: the file's index is read
    t5 = time.perf_counter()
    parts.update({"dataset.json": t1 - t0, "retrieval file": t2 - t1, "match shards": t3 - t2,
                  "features file": t5 - t4})
    if index is not None:
        parts["map"] = t4 - t3
    return data, ranked, verified, index


def _python_s(code: str, cwd: Path, repeats: int) -> tuple[float, float]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                              text=True, timeout=120, check=False)
        times.append(time.perf_counter() - t0)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["?"])[-1]
            raise RuntimeError(f"job imports failed (exit {done.returncode}): {last[:300]}")
    median = statistics.median(times)
    return median, (max(times) - min(times)) / median


def import_code(task: str, repo_root: Path) -> str:
    scripts = str(repo_root / "workflow" / "scripts")
    # The adapter scripts find locbench on the path Snakefile's workflow sets up.
    return "; ".join((f"import sys; sys.path.insert(0, {scripts!r})",) + JOB_IMPORTS[task])


def top_imports(code: str, cwd: Path, n: int = 4) -> list[tuple[str, float]]:
    """The packages that cost most to import in one interpreter run (-X importtime): each
    package's cumulative time where it is first imported, at any depth (so a package imported
    by another counts in both: numpy inside snakemake)."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", code], cwd=cwd,
                          capture_output=True, text=True, timeout=120, check=False)
    totals: dict[str, float] = {}
    for line in done.stderr.splitlines():
        match = re.match(r"import time:\s+\d+ \|\s+(\d+) \|\s+([\w]+)$", line)
        if match:  # a package itself (no dot): its cumulative time includes its submodules
            totals[match.group(2)] = max(totals.get(match.group(2), 0.0),
                                         int(match.group(1)) / 1e6)
    return sorted(totals.items(), key=lambda kv: -kv[1])[:n]


def bench_job_fixed_cost(rec: Recorder, config: dict, inputs: JobInputs, repo_root: Path,
                         repeats: int) -> dict:
    """Rows 'job_fixed_cost' per task; returns {task: JobCost}."""
    python_s, _ = _python_s("pass", repo_root, repeats)
    out = {}
    for task in ("task2a", "task2b"):
        code = import_code(task, repo_root)
        _python_s(code, repo_root, 1)  # warm the file cache: a job follows other jobs
        import_s, spread = _python_s(code, repo_root, repeats)
        parts: dict = {}
        read_job_inputs(task, inputs)
        m = measure(partial(read_job_inputs, task, inputs, parts), repeats, 0)
        ks = list(config["grid"]["k"][task])
        cost = JobCost(task, import_s, spread, python_s, m.median, dict(parts), ks,
                       top_imports(code, repo_root))
        out[task] = cost
        shown = ", ".join(f"{name} {s:.2f} s" for name, s in cost.top_imports)
        rec.add("job_fixed_cost", task, "interpreters", repeats, "import_seconds", import_s, "s",
                repeats, spread, note=f"fresh `python -c` of the job's imports (interpreter "
                                      f"start {python_s:.3f} s included); largest: {shown}")
        rec.add("job_fixed_cost", task, "interpreters", repeats, "python_start_seconds",
                python_s, "s", repeats, note="`python -c pass`")
        rec.add("job_fixed_cost", task, "inputs", len(inputs.matches), "read_seconds", m.median,
                "s", m.repeats, m.spread,
                note="; ".join(f"{name} {s * 1e3:.1f} ms" for name, s in parts.items()))
        rec.add("job_fixed_cost", task, "job", None, "fixed_seconds", cost.fixed_s, "s",
                note=f"imports + inputs, once per job (k = {ks})")
        rec.add("job_fixed_cost", task, "k", len(ks), "fixed_seconds_per_k", cost.per_k_s, "s",
                note=f"the job's fixed cost shared by its {len(ks)} k values {ks}")
        rec.log(f"  {task}: imports {import_s:.3f} s (python {python_s:.3f} s), inputs "
                f"{m.median:.3f} s; per k {cost.per_k_s:.3f} s")
    return out
