"""Each synthetic scene built once per test session (conftest.py installs this).

``locbench.synthetic.build_scene`` (geometry, procedural textures, surface points) takes 1 to
11 s a scene and depends on nothing but (kind, seed, layout). Many tests build the same
scenes: the acceptance scenes are built by generate_synthetic_scene and again by the helpers'
``scene_of`` (true depth, visibility); test_synthetic's seed-5 scenes by its generate_scene
fixture and again by its own ``scene_of``; the default config's scenes by the acceptance
training split, test_every_scene_of_the_default_config_builds and test_layouts_change_the_place;
the seed-5 handheld square by three tests of two modules.

``install`` replaces the name ``build_scene`` in ``locbench.synthetic``, in
``locbench.synthetic.generate`` (what generate_scene calls) and in
``locbench.synthetic.illumination`` (what an illumination sweep's queries are rendered again
from) by :func:`cached_build_scene`:
the first build of a key is pickled into a per-session folder, every later call reads it
back, a new copy each time, so no test sees what another did to its scene (or what the
first caller does to the one built for it). Arguments that
are not a plain key (an unknown kind, a float seed, ...) go to the library's function, which
raises as before; nothing is stored for them. ``locbench.synthetic.layouts.build_scene`` stays
the library's own; a test of build_scene's determinism uses the ``fresh_scenes`` fixture
(conftest.py), which puts it back for that test.
"""
from __future__ import annotations

import atexit
import json
import numbers
import os
import pickle
import shutil
import tempfile
from pathlib import Path

from locbench import synthetic
from locbench.synthetic import generate, illumination, layouts

ORIGINAL = layouts.build_scene
# What the folder may hold; beyond that a new scene is built and returned, not stored.
MAX_BYTES = 4 * 1024 ** 3

_folder: Path | None = None
_stored: dict[tuple, Path] = {}
_bytes = 0


def _session_folder() -> Path:
    global _folder
    if _folder is None:
        _folder = Path(tempfile.mkdtemp(prefix="locbench-scenes-"))
        atexit.register(shutil.rmtree, _folder, True)
    return _folder


def _key(kind, seed, layout) -> tuple | None:
    if not isinstance(kind, str) or isinstance(seed, bool) \
            or not isinstance(seed, numbers.Integral):
        return None
    if layout is not None and not isinstance(layout, dict):
        return None
    try:
        return kind, int(seed), json.dumps(layout or {}, sort_keys=True)
    except (TypeError, ValueError):
        return None


def cached_build_scene(kind: str, seed: int = 0, layout: dict | None = None):
    """build_scene(kind, seed, layout), built once per session (see the module's docstring)."""
    global _bytes
    key = _key(kind, seed, layout)
    if key is None:
        return ORIGINAL(kind, seed, layout)
    path = _stored.get(key)
    if path is not None:
        with open(path, "rb") as f:
            return pickle.load(f)
    scene = ORIGINAL(kind, seed, layout)
    data = pickle.dumps(scene, protocol=pickle.HIGHEST_PROTOCOL)
    if _bytes + len(data) <= MAX_BYTES:
        path = _session_folder() / f"scene-{len(_stored)}.pickle"
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
        _stored[key] = path
        _bytes += len(data)
    return scene


def install() -> None:
    synthetic.build_scene = cached_build_scene
    generate.build_scene = cached_build_scene
    illumination.build_scene = cached_build_scene


def uninstall(monkeypatch) -> None:
    """For one test: the library's own build_scene wherever install put the cached one."""
    monkeypatch.setattr(synthetic, "build_scene", ORIGINAL)
    monkeypatch.setattr(generate, "build_scene", ORIGINAL)
    monkeypatch.setattr(illumination, "build_scene", ORIGINAL)
