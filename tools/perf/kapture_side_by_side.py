"""python -m tools.perf.kapture_side_by_side --sample PATH [--runs 5] [--out DIR] [--dry-run]

Times this workflow's `all` (config/tutorial.yaml) beside kapture-localization's own tutorial
pipeline (kapture_pipeline_mapping.py, then kapture_pipeline_image_retrieval_benchmark.py: the
map and the benchmark of Tasks 1, 2a and 2b) on the authors' tutorial sample
(kapture-localization's samples/virtual_gallery_tutorial), strictly alternating, each run from a
clean folder, and reports the wall-clock medians, their ratio (ours / theirs), the CPU seconds
of each run and the machine's load (`uptime`'s 1-minute average) before and after each run.

Needs, besides this repository's environment: kapture-localization's pipeline scripts (on PATH,
or in --kapture-bin), COLMAP (`colmap` on PATH, or --colmap) and the sample. Where something is
missing it says what and how to get it, and exits with status 2 (a dry run says so too, and
exits 0). kapture 1.1.12 installs its tools without the `.py` that kapture-localization 1.1.10
calls them by (kapture_merge.py, ...): this script puts links of those names in a temporary
folder at the front of PATH for kapture-localization's runs.

Writes under --out: runs.csv (one row per run), summary.json and summary.md.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "config" / "tutorial.yaml"
# Where config/tutorial.yaml expects the sample, relative to the folder snakemake runs in.
SAMPLE_LINK = Path("datasets") / "virtual_gallery_tutorial"
KAPTURE_SCRIPTS = ("kapture_pipeline_mapping.py", "kapture_pipeline_image_retrieval_benchmark.py")
# kapture's tools that kapture-localization's pipelines call by a `.py` name.
KAPTURE_TOOLS = ("kapture_merge", "kapture_import_colmap", "kapture_export_LTVL2020")
# What the sample must hold (relative to it), and one binary file that must be real data, not a
# Git LFS pointer.
SAMPLE_PARTS = ("mapping/sensors/records_camera.txt", "query/sensors/trajectories.txt",
                "local_features/r2d2_500/keypoints/keypoints.txt",
                "global_features/AP-GeM-LM18/global_features/global_features.txt")
GET_SAMPLE = ("the sample is kapture-localization's samples/virtual_gallery_tutorial (git clone "
              "the naver/kapture-localization repository, or git archive that folder)")
GET_KAPTURE = ("install kapture-localization in a virtual environment of its own "
               "(python3 -m venv venv-kl && venv-kl/bin/pip install torch==2.13.0 "
               "kapture-localization; version 1.1.10 needs numpy<1.24 and pycolmap 0.6: "
               "venv-kl/bin/pip install numpy==1.23.5 pycolmap==0.6.1 'scipy<1.12' "
               "'opencv-python<4.9' 'matplotlib<3.8' 'numba<0.59' 'numpy-quaternion<2023.0.3' "
               "'cvxpy<1.5'), then give --kapture-bin venv-kl/bin")
GET_COLMAP = "install COLMAP (Debian: apt-get install colmap, version 3.8), or give --colmap"

# kapture-localization's tutorial (doc/tutorial.adoc), as run in a copy of the sample.
FEATURE_ARGS = ["-kpt", "./local_features/r2d2_500/keypoints",
                "-desc", "./local_features/r2d2_500/descriptors",
                "-gfeat", "./global_features/AP-GeM-LM18/global_features",
                "-matches", "./local_features/r2d2_500/NN_no_gv/matches",
                "-matches-gv", "./local_features/r2d2_500/NN_colmap_gv/matches",
                "--colmap-map", "./colmap-sfm/r2d2_500/AP-GeM-LM18_top5"]


def kapture_commands(colmap: str) -> list[list[str]]:
    """The tutorial's two commands: the map, then the image-retrieval benchmark."""
    return [
        ["kapture_pipeline_mapping.py", "-v", "info", "-i", "./mapping", *FEATURE_ARGS,
         "--topk", "5", "-colmap", colmap],
        ["kapture_pipeline_image_retrieval_benchmark.py", "-v", "info", "-i", "./mapping",
         "--query", "./query", *FEATURE_ARGS,
         "-o", "./image_retrieval_benchmark/r2d2_500/AP-GeM-LM18_top5/AP-GeM-LM18_top5/",
         "--topk", "5", "--config", "2", "-colmap", colmap],
    ]


def our_command(snakemake: str, cores: int) -> list[str]:
    """This workflow's `all` on the sample, run in a clean folder holding the sample's link."""
    return [snakemake, "-s", str(REPO / "Snakefile"), "--cores", str(cores), "all",
            "--configfile", str(CONFIG)]


@dataclass
class Tools:
    kapture_bin: Path | None = None
    colmap: str | None = None
    snakemake: str | None = None
    missing: list[str] = field(default_factory=list)


def find_tools(sample: Path, kapture_bin: str | None, colmap: str | None,
               snakemake: str | None) -> Tools:
    """Everything the measurement needs, and what of it is missing (with how to get it)."""
    tools = Tools()
    search = kapture_bin if kapture_bin is not None else os.environ.get("PATH", "")
    found = [shutil.which(name, path=search) for name in KAPTURE_SCRIPTS]
    if all(found):
        tools.kapture_bin = Path(os.path.abspath(found[0])).parent  # the runs change folder
    else:
        names = ", ".join(n for n, f in zip(KAPTURE_SCRIPTS, found) if not f)
        where = f"in {kapture_bin}" if kapture_bin is not None else "on PATH"
        tools.missing.append(f"kapture-localization: no {names} {where}; {GET_KAPTURE}")
    tools.colmap = shutil.which(colmap or "colmap")
    if tools.colmap is not None:
        tools.colmap = os.path.abspath(tools.colmap)
    else:
        tools.missing.append(f"COLMAP: no {colmap or 'colmap'} executable; {GET_COLMAP}")
    tools.snakemake = shutil.which(snakemake) if snakemake else (
        shutil.which("snakemake", path=str(Path(sys.executable).parent))
        or shutil.which("snakemake"))
    if tools.snakemake is not None:
        tools.snakemake = os.path.abspath(tools.snakemake)
    else:
        tools.missing.append("snakemake: not found beside this Python nor on PATH; pip install "
                             "-r environment.txt, or give --snakemake")
    tools.missing.extend(sample_problems(sample))
    return tools


def sample_problems(sample: Path) -> list[str]:
    if not sample.is_dir():
        return [f"the tutorial sample: {sample} is not a folder; {GET_SAMPLE}, and give its "
                "path with --sample"]
    problems = [f"the tutorial sample: {sample / part} is missing; {GET_SAMPLE}"
                for part in SAMPLE_PARTS if not (sample / part).is_file()]
    images = sorted((sample / "mapping" / "sensors" / "records_data").rglob("*.jpg"))
    if not images:
        problems.append(f"the tutorial sample: no mapping images under {sample}/mapping/sensors/"
                        f"records_data; {GET_SAMPLE}")
    elif images[0].read_bytes()[:3] != b"\xff\xd8\xff":
        problems.append(f"the tutorial sample: {images[0]} is not a JPEG (a Git LFS pointer?); "
                        f"{GET_SAMPLE}, with its binary files")
    return problems


def kapture_path_shim(kapture_bin: Path, folder: Path) -> Path:
    """A folder of `<tool>.py` links to kapture's `<tool>` where only the latter exists."""
    folder.mkdir(parents=True, exist_ok=True)
    for tool in KAPTURE_TOOLS:
        target = kapture_bin / tool
        if target.is_file() and not (kapture_bin / f"{tool}.py").exists():
            link = folder / f"{tool}.py"
            if not link.exists():
                link.symlink_to(target)
    return folder


def load1() -> float:
    return os.getloadavg()[0]


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "load average: " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def timed(commands: list[list[str]], cwd: Path, env: dict, log: Path) -> dict:
    """Run the commands one after the other; wall and children's CPU seconds, load around."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load_before, up_before = load1(), uptime()
    start = time.perf_counter()
    returncode = 0
    with open(log, "w") as out:
        for command in commands:
            out.write(f"$ {shlex.join(command)}\n")
            out.flush()
            returncode = subprocess.run(command, cwd=cwd, env=env, stdout=out,
                                        stderr=subprocess.STDOUT).returncode
            if returncode != 0:
                break
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "returncode": returncode,
            "load1_before": round(load_before, 2), "load1_after": round(load1(), 2),
            "uptime_before": up_before, "uptime_after": uptime(), "log": str(log)}


def run_kapture(sample: Path, tools: Tools, work: Path, shim: Path, log: Path) -> dict:
    """kapture-localization's map + benchmark in a fresh copy of the sample (its pipelines
    write their matches, map and results into the dataset's folder)."""
    copy = work / "virtual_gallery_tutorial"
    shutil.copytree(sample, copy, symlinks=True)
    env = {**os.environ, "PATH": os.pathsep.join([str(shim), str(tools.kapture_bin),
                                                  os.environ.get("PATH", "")])}
    return timed(kapture_commands(tools.colmap), copy, env, log)


def run_ours(sample: Path, tools: Tools, work: Path, cores: int, log: Path) -> dict:
    """This workflow's `all` in an empty folder (no results, logs or .snakemake yet) whose
    datasets/virtual_gallery_tutorial links to the sample."""
    (work / SAMPLE_LINK).parent.mkdir(parents=True)
    (work / SAMPLE_LINK).symlink_to(sample.resolve())
    return timed([our_command(tools.snakemake, cores)], work, dict(os.environ), log)


def summarise(rows: list[dict]) -> dict:
    walls = {tool: [r["wall_s"] for r in rows if r["tool"] == tool] for tool in ("ours", "kapture")}
    cpus = {tool: [r["cpu_s"] for r in rows if r["tool"] == tool] for tool in ("ours", "kapture")}
    med = {tool: statistics.median(v) for tool, v in walls.items() if v}
    med_cpu = {tool: statistics.median(v) for tool, v in cpus.items() if v}
    ratio = med["ours"] / med["kapture"] if len(med) == 2 and med["kapture"] > 0 else None
    cpu_ratio = (med_cpu["ours"] / med_cpu["kapture"]
                 if len(med_cpu) == 2 and med_cpu["kapture"] > 0 else None)
    loads = [r["load1_before"] for r in rows] + [r["load1_after"] for r in rows]
    return {"median_wall_s": med, "median_cpu_s": med_cpu,
            "ratio_wall": None if ratio is None else round(ratio, 3),
            "ratio_cpu": None if cpu_ratio is None else round(cpu_ratio, 3),
            "load1_range": [min(loads), max(loads)] if loads else None,
            "runs": len(rows)}


def markdown(rows: list[dict], summary: dict, cores: int) -> str:
    lines = ["| run | tool | wall s | CPU s | load before | load after |",
             "|---:|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['run']} | {r['tool']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
                     f"{r['load1_before']:.2f} | {r['load1_after']:.2f} |")
    med, cpu = summary["median_wall_s"], summary["median_cpu_s"]
    lines += ["", f"Medians: ours {med.get('ours', float('nan')):.1f} s wall "
              f"({cpu.get('ours', float('nan')):.1f} s CPU, --cores {cores}), kapture-localization "
              f"{med.get('kapture', float('nan')):.1f} s wall "
              f"({cpu.get('kapture', float('nan')):.1f} s CPU); ratio ours / kapture-localization "
              f"{summary['ratio_wall']} (wall), {summary['ratio_cpu']} (CPU). Load (1-min) "
              f"{summary['load1_range']}."]
    return "\n".join(lines) + "\n"


def plan_text(sample: Path, tools: Tools, runs: int, cores: int, out: Path) -> str:
    colmap = tools.colmap or "colmap"
    lines = [f"python -m tools.perf.kapture_side_by_side: {runs} runs of each, alternating "
             f"(kapture-localization first), on {sample}", "",
             "kapture-localization (in a fresh copy of the sample):"]
    lines += ["  " + shlex.join(c) for c in kapture_commands(colmap)]
    lines += ["", f"this workflow (in an empty folder, {SAMPLE_LINK} -> the sample):",
              "  " + shlex.join(our_command(tools.snakemake or "snakemake", cores)), "",
              f"writes {out / 'runs.csv'}, {out / 'summary.json'}, {out / 'summary.md'}"]
    return "\n".join(lines)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m tools.perf.kapture_side_by_side",
        description="Time this workflow's `all` beside kapture-localization's map + benchmark "
                    "on the authors' tutorial sample, alternating.")
    parser.add_argument("--sample", default=str(SAMPLE_LINK),
                        help="the virtual_gallery_tutorial folder (default: %(default)s)")
    parser.add_argument("--runs", type=int, default=5, help="runs of each (default 5)")
    parser.add_argument("--out", default="results/performance/kapture_side_by_side",
                        help="output folder (default: %(default)s)")
    parser.add_argument("--cores", type=int, default=2, help="snakemake --cores (default 2)")
    parser.add_argument("--kapture-bin", default=None,
                        help="folder of kapture-localization's pipeline scripts (default: PATH)")
    parser.add_argument("--colmap", default=None, help="COLMAP executable (default: colmap)")
    parser.add_argument("--snakemake", default=None,
                        help="snakemake executable (default: beside this Python, or PATH)")
    parser.add_argument("--keep", action="store_true",
                        help="keep each run's folder (default: removed after the run)")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the commands and what is missing; run nothing")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs must be >= 1, got {args.runs}")
    if args.cores < 1:
        parser.error(f"--cores must be >= 1, got {args.cores}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    sample, out = Path(args.sample).resolve(), Path(args.out)
    tools = find_tools(sample, args.kapture_bin, args.colmap, args.snakemake)
    if args.dry_run:
        print(plan_text(sample, tools, args.runs, args.cores, out))
        for problem in tools.missing:
            print(f"missing for a real run: {problem}")
        return 0
    if tools.missing:
        print("python -m tools.perf.kapture_side_by_side cannot measure; missing:",
              file=sys.stderr)
        for problem in tools.missing:
            print(f"  - {problem}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    print(plan_text(sample, tools, args.runs, args.cores, out), flush=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="kapture-side-by-side-") as tmp:
        shim = kapture_path_shim(tools.kapture_bin, Path(tmp) / "shim")
        for run in range(1, args.runs + 1):
            for tool in ("kapture", "ours"):
                work = Path(tmp) / f"{tool}-{run}"
                work.mkdir()
                log = out / f"{tool}-{run}.log"
                row = (run_kapture(sample, tools, work, shim, log) if tool == "kapture"
                       else run_ours(sample, tools, work, args.cores, log))
                rows.append({"run": run, "tool": tool, **row})
                print(f"run {run} {tool:8s} {row['wall_s']:7.1f} s wall {row['cpu_s']:7.1f} s "
                      f"CPU rc {row['returncode']} load {row['load1_before']:.2f} -> "
                      f"{row['load1_after']:.2f}", flush=True)
                if row["returncode"] != 0:
                    print(f"{tool} failed (exit {row['returncode']}): see {log}", file=sys.stderr)
                    return 1
                if args.keep:
                    shutil.copytree(work, out / f"{tool}-{run}", symlinks=True)
                shutil.rmtree(work)
    with open(out / "runs.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = summarise(rows)
    (out / "summary.json").write_text(json.dumps({**summary, "cores": args.cores,
                                                  "sample": str(sample)}, indent=2) + "\n")
    text = markdown(rows, summary, args.cores)
    (out / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
