"""The library's typed options as the embedded default configures them: config/config.yaml,
validated against config/schema.yaml (which fills every default in) the way the Snakefile does,
so that a test uses the one set of defaults a user gets."""
from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import yaml

from locbench.options import (LocalModelOptions, MatchingOptions, PoseEstimationOptions,
                              TriangulationOptions)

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


def triangulation(**changes) -> TriangulationOptions:
    return dataclasses.replace(TriangulationOptions.from_config(_config()["triangulation"]),
                               **changes)


def pose_estimation(task: str = "task2b", **changes) -> PoseEstimationOptions:
    options = PoseEstimationOptions.from_config(_config()[task], seed=_config()["seed"])
    return dataclasses.replace(options, **changes)


def local_model(**changes) -> LocalModelOptions:
    return dataclasses.replace(LocalModelOptions.from_config(_config()["task2a"]), **changes)


def matching(**changes) -> MatchingOptions:
    return dataclasses.replace(MatchingOptions.from_config(_config()["matching"]), **changes)
