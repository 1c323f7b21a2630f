"""Camera trajectories of the synthetic scenes: database views and query views per scene kind."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.rigid import look_at
from .layouts import _street_centre, _street_slope
from .scene import SUBSETS

@dataclass
class _View:
    name: str
    role: str            # mapping | query
    subset: str | None
    condition: str
    rotation: np.ndarray
    center: np.ndarray


def _rotation(yaw: float, pitch: float, roll: float = 0.0) -> np.ndarray:
    """World-to-camera rotation looking along heading ``yaw`` (radians from +x, towards +y),
    tilted up by ``pitch``, rolled by ``roll`` about the optical axis."""
    forward = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw),
                        math.sin(pitch)])
    R = look_at(np.zeros(3), forward)
    c, s = math.cos(roll), math.sin(roll)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R


def _split(n_query: int, subsets: list[str]) -> dict[str, int]:
    base, extra = divmod(n_query, len(subsets))
    return {s: base + (1 if i < extra else 0) for i, s in enumerate(subsets)}


def _handheld_views(scene, rng, n_mapping, n_query):
    half = scene.layout["half"]
    centres = scene.layout["centres"]
    blocks = [(np.array(c), r) for c, r in scene.layout["blocks"]]
    # The database images are split evenly over the squares, each square walked on two loops.
    per_square = [n_mapping // len(centres) + (1 if i < n_mapping % len(centres) else 0)
                  for i in range(len(centres))]
    views, square_of = [], []
    for square, (cx, n_square) in enumerate(zip(centres, per_square)):
        n_outer = max(1, int(round(0.6 * n_square))) if n_square > 1 else n_square
        n_inner = n_square - n_outer
        phases = rng.uniform(0, 2 * np.pi, 8)
        theta0 = rng.uniform(0, 2 * np.pi)
        for i in range(n_outer):   # a loop looking out at the facades
            th = theta0 + 2 * np.pi * i / n_outer
            r = 10.5 + 2.0 * math.sin(3 * th + phases[0])
            yaw = th + 1.1 * math.sin(2 * th + phases[1]) + 0.25 * math.sin(5 * th + phases[2])
            pitch = math.radians(7 + 3 * math.sin(4 * th + phases[3]))
            height = 1.6 + 0.08 * math.sin(7 * th + phases[4])
            views.append((np.array([cx + r * math.cos(th), r * math.sin(th), height]), yaw,
                          pitch, math.radians(rng.normal(0, 1.0))))
        for i in range(n_inner):   # a wider loop looking across the square
            th = theta0 + np.pi / n_inner + 2 * np.pi * i / n_inner
            r = 15.5 + 1.0 * math.sin(2 * th + phases[5])
            yaw = th + np.pi + 0.9 * math.sin(2 * th + phases[6])
            pitch = math.radians(5 + 3 * math.sin(3 * th + phases[7]))
            views.append((np.array([cx + r * math.cos(th), r * math.sin(th), 1.6]), yaw, pitch,
                          math.radians(rng.normal(0, 1.0))))
        square_of += [square] * n_square
    out = [_View(f"db/{i:04d}.jpg", "mapping", None, "day", _rotation(y, p, ro), c)
           for i, (c, y, p, ro) in enumerate(views)]
    for subset, count in _split(n_query, SUBSETS["handheld"]).items():
        for i in range(count):
            for _ in range(200):   # a larger viewpoint change than between database views
                j = int(rng.integers(len(views)))
                c, yaw, pitch, _roll = views[j]
                cx = centres[square_of[j]]
                step = rng.uniform(1.0, 4.0)
                direction = rng.uniform(0, 2 * np.pi)
                center = c + step * np.array([math.cos(direction), math.sin(direction), 0.0])
                center[2] = rng.uniform(1.45, 1.75)
                if (np.abs(center[:2] - [cx, 0.0]) < half - 2.5).all() and all(
                        np.linalg.norm(center[:2] - bc) > br + 1.0 for bc, br in blocks):
                    break
            turn = rng.choice([-1.0, 1.0]) * math.radians(rng.uniform(8, 35))
            R = _rotation(yaw + turn, pitch + math.radians(rng.uniform(-6, 6)),
                          math.radians(rng.normal(0, 2.0)))
            out.append(_View(f"query/{subset}/{i:04d}.jpg", "query", subset, subset, R, center))
    return out


def _driving_views(scene, rng, n_mapping, n_query):
    L = scene.layout
    centre = _street_centre(L["amplitude"], L["phase"])
    lane = -2.0                         # right-hand lane, driving towards +x
    yaw_camera = math.radians(-8.0)     # looking slightly towards the right pavement

    def pose(x, lateral, d_yaw, pitch, height):
        slope = float(_street_slope(L["amplitude"], L["phase"], x))
        normal = np.array([-slope, 1.0]) / math.hypot(slope, 1.0)
        xy = np.array([x, float(centre(x))]) + lateral * normal
        roll = math.radians(rng.normal(0, 0.3))
        R = _rotation(math.atan(slope) + yaw_camera + d_yaw, pitch, roll)
        return R, np.array([xy[0], xy[1], height])

    out = []
    for i, x in enumerate(np.linspace(6.0, L["length"] - 6.0, n_mapping)):
        R, c = pose(x, lane, math.radians(rng.normal(0, 0.3)), math.radians(-1.5), 1.55)
        out.append(_View(f"db/{i:04d}.jpg", "mapping", None, "day", R, c))
    for subset, count in _split(n_query, SUBSETS["driving"]).items():
        xs = np.sort(rng.uniform(8.0, L["length"] - 8.0, count))
        ph = rng.uniform(0, 2 * np.pi, 2)
        wavelength = rng.uniform(40, 90, 2)
        for i, x in enumerate(xs):   # another traversal: within 1 m and 5 degrees of the first
            lateral = lane + np.clip(0.55 * math.sin(2 * np.pi * x / wavelength[0] + ph[0])
                                     + rng.normal(0, 0.1), -0.9, 0.9)
            d_yaw = math.radians(np.clip(3.0 * math.sin(2 * np.pi * x / wavelength[1] + ph[1])
                                         + rng.normal(0, 0.5), -4.5, 4.5))
            R, c = pose(x, lateral, d_yaw, math.radians(-1.5 + rng.normal(0, 0.7)),
                        1.55 + rng.normal(0, 0.03))
            out.append(_View(f"query/{subset}/{i:04d}.jpg", "query", subset, subset, R, c))
    return out


def _indoor_views(scene, rng, n_mapping, n_query):
    L = scene.layout
    length = L["length"]
    boxes = [(np.array(c), r) for c, r in L["boxes"]]
    out = []
    n_first = (n_mapping + 1) // 2
    phases = rng.uniform(0, 2 * np.pi, 4)
    for i in range(n_mapping):   # two passes, each facing one row of shops
        first = i < n_first
        k, n = (i, n_first) if first else (i - n_first, n_mapping - n_first)
        s = (k + 0.5) / max(n, 1)
        x = 2.0 + s * (length - 4.0) if first else length - 2.0 - s * (length - 4.0)
        y = 1.3 if first else -1.3
        facing = -np.pi / 2 if first else np.pi / 2
        yaw = facing + math.radians(30) * math.sin(2 * np.pi * 3 * s + phases[0 if first else 1])
        pitch = math.radians(6 + 3 * math.sin(2 * np.pi * 5 * s + phases[2]))
        R = _rotation(yaw, pitch, math.radians(rng.normal(0, 1.0)))
        out.append(_View(f"db/{i:04d}.jpg", "mapping", None, "day", R, np.array([x, y, 1.6])))
    for i in range(n_query):
        for _ in range(200):
            c = np.array([rng.uniform(3, length - 3), rng.uniform(-2.2, 2.2),
                          rng.uniform(1.2, 1.9)])
            if all(np.linalg.norm(c[:2] - bc) > br + 0.6 for bc, br in boxes):
                break
        R = _rotation(rng.uniform(0, 2 * np.pi), math.radians(rng.uniform(-20, 20)),
                      math.radians(rng.uniform(-15, 15)))
        out.append(_View(f"query/all/{i:04d}.jpg", "query", "all", "day", R, c))
    return out


_VIEWS = {"handheld": _handheld_views, "driving": _driving_views, "indoor": _indoor_views}
