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


@pytest.fixture(scope="session")
def paper_placeholders(tmp_path_factory):
    """The paper's three datasets as placeholders of the real sizes (tests/helpers/placeholder.py,
    seed 0), written once per session (about 10 s; test_paper_grid and test_readme each wrote
    them): (folder, summaries). A test copies them with ``copy_paper_placeholders``."""
    from helpers.placeholder import write_paper_placeholders

    folder = tmp_path_factory.mktemp("paper-placeholders")
    return folder, write_paper_placeholders(folder, seed=0)


def copy_paper_placeholders(placeholders, datasets: Path) -> dict:
    """The session's placeholders copied into ``datasets`` (as write_paper_placeholders would
    have written them there); their summaries, roots in ``datasets``."""
    import shutil

    folder, summaries = placeholders
    shutil.copytree(folder, datasets, symlinks=True)
    return {name: {**summary, "root": str(datasets / Path(summary["root"]).relative_to(folder))}
            for name, summary in summaries.items()}
