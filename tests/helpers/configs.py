"""The embedded default config as the workflow sees it: config/config.yaml validated against
config/schema.yaml (the schema's defaults filled in), a fresh copy per call so that a test may
change it; descriptor entries given by name are added before the validation fills their
kind's defaults in."""
from __future__ import annotations

import copy
import functools
from pathlib import Path

import yaml
from snakemake.utils import validate

REPO = Path(__file__).resolve().parents[2]
SCHEMA = str(REPO / "config" / "schema.yaml")


@functools.lru_cache(maxsize=None)
def _raw_default_config() -> dict:
    with open(REPO / "config" / "config.yaml") as f:
        return yaml.safe_load(f)


def default_config(**descriptors) -> dict:
    config = copy.deepcopy(_raw_default_config())
    config["descriptors"].update(copy.deepcopy(descriptors))
    validate(config, SCHEMA)
    return config
