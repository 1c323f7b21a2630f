"""``python -m tools.perf --dry-run``: what a run would measure and write, checked without
measuring and without writing anything (the README's commands are tested this way)."""
from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from . import REPO
from .plan import (DESCRIPTOR_KINDS, FEATURE_NAMES, FEATURE_VARIANTS, FULL_PLAN, OUTPUT_FILES,
                   PAPER_CONFIG, QUICK_PLAN, TARGET_JOB_FIXED_S, TARGET_MATCHING_RATIO,
                   TARGET_R2D2_PRECISION_DELTA, TARGET_R2D2_SPEEDUP, TARGET_RETRIEVAL_RATIO,
                   TARGET_SNAKEMAKE_S, TARGET_TASK2_RATIO, PerfError, Plan)


def _feature_inputs(config: dict, repo_root: Path, plan: Plan) -> list[str]:
    """One line per measured feature: its parameters' check and its weights file."""
    from locbench.local_features import check_params, check_weights

    from .timings import feature_params

    lines = []
    for name in FEATURE_NAMES:
        base = FEATURE_VARIANTS.get(name, (name,))[0]
        if base not in config["features"]:
            lines.append(f"    {name}: skipped (not defined in the default config)")
            continue
        kind, params = feature_params(config, name, repo_root, plan)
        try:
            check_params(kind, params)
        except ValueError as error:
            raise PerfError(f"config features.{base}: {error}") from error
        try:
            check_weights(kind, params)
            where = f"weights {params['weights']}" if "weights" in params else "no weights"
            lines.append(f"    {name}: {plan.feature_images.get(name, (1,))} images, {where}")
        except FileNotFoundError as error:
            lines.append(f"    {name}: would be skipped ({str(error).splitlines()[0]})")
    return lines


def dry_run(out_dir: str | os.PathLike, quick: bool = False, threads: int = 1,
            repo_root: str | os.PathLike | None = None, snakemake: bool = True,
            plan: Plan | None = None) -> str:
    """The text of what a run would do; raises PerfError when the plan, the config or the
    paper's config is invalid. Reads, never writes (not even ``out_dir``)."""
    from .projection import load_paper_config
    from .strecha import strecha_entry
    from .timings import load_config

    if int(threads) < 1:
        raise PerfError(f"threads must be >= 1, got {threads}")
    repo_root = Path(repo_root) if repo_root else REPO
    plan = plan or (QUICK_PLAN if quick else FULL_PLAN)
    plan.check()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise PerfError(f"--out {out}: exists and is not a folder")
    from snakemake.exceptions import WorkflowError

    try:
        config = load_config(repo_root)
    except WorkflowError as error:
        raise PerfError(f"config/config.yaml: does not validate against config/schema.yaml: "
                        f"{error}") from error
    paper = load_paper_config(repo_root, config)
    entry, why = strecha_entry(config, repo_root)
    strecha = f"{entry['path']} ({plan.strecha_images or 'all'} mapping images)" if entry \
        else f"skipped: {why}"
    if snakemake:
        snake = (f"snakemake -n all, {plan.snakemake_repeats} timed run(s)"
                 if importlib.util.find_spec("snakemake") else "skipped: snakemake missing")
    else:
        snake = "skipped (--no-snakemake)"
    grid = paper["grid"]
    lines = [
        (f"plan {plan.name}: valid; config/config.yaml and {PAPER_CONFIG} validate against "
         f"config/schema.yaml; {threads} thread(s)"),
        (f"scene: {plan.scene} seed {plan.scene_seed}, {plan.n_mapping} mapping + "
         f"{plan.n_query} query images, {plan.width}x{plan.height}"),
        "would measure:",
        (f"  descriptors {', '.join(DESCRIPTOR_KINDS)}: {plan.descriptor_images} images "
         f"(fit on {plan.descriptor_fit_images})"),
        "  local features:",
        *_feature_inputs(config, repo_root, plan),
        f"  r2d2 match precision, bfloat16 and float32: {strecha}",
        f"  matching: {plan.match_pairs} pairs (SIFT), numpy / torch float32 products",
        (f"  retrieval: {plan.retrieval_queries} queries x {plan.retrieval_dim}-d x "
         f"{plan.retrieval_db_sizes} database images, and the product of the largest"),
        f"  map building: {plan.map_sizes} database images",
        (f"  task 2a / 2b: k {plan.loc_ks} ({plan.loc_k_queries} queries), queries "
         f"{plan.loc_queries} (k {plan.loc_queries_k})"),
        f"  job fixed cost: {plan.job_repeats} fresh interpreters per task + reading its inputs",
        "  peak memory: one forkserver child per stage at its largest size, and a baseline",
        f"  {snake}",
        (f"  paper grid projection: datasets {grid['datasets']}, descriptors "
         f"{grid['descriptors']}, features {grid['features']}, k task2a "
         f"{grid['k']['task2a']}, task2b {grid['k']['task2b']}"),
        "targets:",
        f"  a_matching_over_numpy >= {TARGET_MATCHING_RATIO}",
        f"  b_task2a_over_task2b <= {TARGET_TASK2_RATIO} at k {plan.loc_ks}",
        f"  c_snakemake_dry_run < {TARGET_SNAKEMAKE_S} s",
        f"  d_r2d2_bf16_over_f32 >= {TARGET_R2D2_SPEEDUP}",
        f"  d_r2d2_precision_delta <= {TARGET_R2D2_PRECISION_DELTA}",
        f"  e_retrieval_over_numpy >= {TARGET_RETRIEVAL_RATIO}",
        f"  f_job_fixed_cost <= {TARGET_JOB_FIXED_S} s per Task 2 job",
        f"would write under {out}/: {', '.join(OUTPUT_FILES)}",
        "dry run: nothing measured, nothing written",
    ]
    return "\n".join(lines)
