"""The embedded default config as the workflow sees it: config/config.yaml validated against
config/schema.yaml (the schema's defaults filled in), a fresh copy per call so that a test may
change it."""
from __future__ import annotations

import copy
import functools
from pathlib import Path

import yaml
from snakemake.utils import validate

REPO = Path(__file__).resolve().parents[2]
SCHEMA = str(REPO / "config" / "schema.yaml")


@functools.lru_cache(maxsize=None)
def _default_config() -> dict:
    with open(REPO / "config" / "config.yaml") as f:
        config = yaml.safe_load(f)
    validate(config, SCHEMA)
    return config


def default_config() -> dict:
    return copy.deepcopy(_default_config())
