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
    from locbench.formats.kapture import read_kapture_dataset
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


# Under pytest-xdist (pyproject's addopts: two workers, --dist loadgroup) a group's tests run in
# one worker, one after the other. Each module is a group, so that its module-scoped fixtures
# (test_workflow's finished tiny run, test_performance's harness run) are built once, not once
# per worker; modules that share a per-process cache are one group, so that it is built once.
SHARED_CACHES = {
    # tools/harness/acceptance.py: the acceptance scenes' features, matches and maps.
    "acceptance": ("test_acceptance_retrieval", "test_acceptance_maps",
                   "test_acceptance_localization", "test_whitening"),
    # tests/helpers/strecha_sfm.py: the Strecha model and its matches.
    "strecha-sfm": ("test_fast_triangulation", "test_degenerate", "test_pose_estimation",
                    "test_sfm"),
}
GROUP_OF_MODULE = {module: group for group, modules in SHARED_CACHES.items()
                   for module in modules}


# The longest groups first (--no-loadscope-reorder keeps this order; xdist's own puts the
# groups with the most tests first): a worker that took a long group last would run alone at
# the end while the other idles. Measured durations of a serial run, longest first; the
# other groups follow in collection order.
LONGEST_FIRST = ("test_workflow", "acceptance", "test_figure_layout", "test_readme",
                 "test_performance", "test_paper_grid", "test_cluster", "test_concurrency")


def group_of(item) -> str:
    module = item.path.stem
    return GROUP_OF_MODULE.get(module, module)


def pytest_collection_modifyitems(config, items):
    rank = {group: i for i, group in enumerate(LONGEST_FIRST)}
    # sorted() is stable: within a group, and among the unranked groups, collection order.
    items[:] = sorted(items, key=lambda item: rank.get(group_of(item), len(rank)))
    for item in items:
        item.add_marker(pytest.mark.xdist_group(group_of(item)))
