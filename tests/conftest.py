"""Shared fixtures: the read-only real data in ../shared (fail, not skip, in CI without it)."""
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
STRECHA = SHARED / "data" / "strecha"
WEIGHTS = SHARED / "weights"


def require(path: Path) -> Path:
    if not path.exists():
        message = f"{path} is missing (the tests need ../shared beside the repository)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return path


@pytest.fixture(scope="session")
def strecha_root() -> Path:
    return require(STRECHA)


@pytest.fixture(scope="session")
def strecha(strecha_root):
    from locbench.kapture import read_kapture_dataset
    return read_kapture_dataset("strecha", strecha_root)


# Each synthetic scene is built once per session (tests/helpers/scene_cache.py): installed
# before the test modules import build_scene.
from helpers import scene_cache  # noqa: E402

scene_cache.install()


@pytest.fixture
def fresh_scenes(monkeypatch):
    """The library's own build_scene, for a test of its determinism."""
    scene_cache.uninstall(monkeypatch)
