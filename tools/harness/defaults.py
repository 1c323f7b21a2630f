"""The library's typed options as the embedded default configures them: config/config.yaml,
validated against config/schema.yaml (which fills every default in) the way the Snakefile does,
and turned into options by the rules' own locbench.wiring.stage_options, so that a test uses the one
set of defaults a user gets."""
from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import yaml

from locbench.infra.options import (LocalModelOptions, MatchingOptions, PoseEstimationOptions,
                                    TriangulationOptions)
from locbench.wiring.stage_options import stage_options, with_dataset

REPO = Path(__file__).resolve().parents[2]


@functools.lru_cache(maxsize=None)
def _config() -> dict:
    from snakemake.utils import validate

    with open(REPO / "config" / "config.yaml", encoding="utf-8") as f:
        config = yaml.safe_load(f)
    validate(config, str(REPO / "config" / "schema.yaml"))
    return config


def config() -> dict:
    """A fresh copy of the validated default configuration."""
    import copy

    return copy.deepcopy(_config())


def config_with_dataset(name: str, entry: dict) -> dict:
    """The validated default configuration with one more dataset (a test's own scene), its
    entry's defaults filled in by the schema as the workflow's are."""
    from snakemake.utils import validate

    extended = with_dataset(config(), name, entry)
    validate(extended, str(REPO / "config" / "schema.yaml"))
    return extended


def triangulation(**changes) -> TriangulationOptions:
    return dataclasses.replace(stage_options("build_global_map", _config())["options"],
                               **changes)


def pose_estimation(task: str = "task2b", **changes) -> PoseEstimationOptions:
    rule, key = {"task2a": ("localize_local_sfm", "pose"),
                 "task2b": ("localize_global_map", "options")}[task]
    options = stage_options(rule, _config())[key]
    return dataclasses.replace(options, **changes)


def local_model(**changes) -> LocalModelOptions:
    return dataclasses.replace(stage_options("localize_local_sfm", _config())["model"], **changes)


def matching(**changes) -> MatchingOptions:
    return dataclasses.replace(stage_options("match_features", _config(), feature="sift")["options"],
                               **changes)
