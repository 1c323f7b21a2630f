"""The three scene kinds' geometry, surface points and lighting (handheld squares, a winding
street, a shopping corridor)."""
from __future__ import annotations

import math

import cv2
import numpy as np

from .scene import (ALIGN, ATLAS_WIDTH, MIP_LEVELS, N_POINTS, POINT_MARGIN, SCENE_KINDS, Light,
                    Lighting, Scene, _check_seed, _Surface)
from .textures import (_advert_texture, _bgr, _block_texture, _facade_texture, _paving_texture,
                       _pillar_texture, _storefront_template, _street_ground_texture, _tile_texture,
                       _vary)

def _tex_size(width_m: float, height_m: float, rho: float) -> tuple[int, int]:
    w = max(ALIGN, int(round(width_m * rho / ALIGN)) * ALIGN)
    h = max(ALIGN, int(round(height_m * rho / ALIGN)) * ALIGN)
    return w, h


def _wall(p0, p1, z0: float, height: float):
    """Vertical rectangle over the ground segment p0 -> p1, seen from its right-hand side."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    length = float(np.linalg.norm(d))
    u = np.array([d[0] / length, d[1] / length, 0.0])
    origin = np.array([p0[0], p0[1], z0 + height])
    return origin, u, np.array([0.0, 0.0, -1.0]), length, height


def _horizontal(x0, x1, y0, y1, z, up=True):
    if up:
        return (np.array([x0, y1, z]), np.array([1.0, 0, 0]), np.array([0, -1.0, 0]),
                x1 - x0, y1 - y0)
    return np.array([x0, y0, z]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), x1 - x0, y1 - y0


def _box(center, size, height, angle):
    """Four outward walls and a top of a box standing on the ground."""
    e1 = np.array([math.cos(angle), math.sin(angle)])
    e2 = np.array([-math.sin(angle), math.cos(angle)])
    a, b = size[0] / 2, size[1] / 2
    c = np.asarray(center, float)
    corners = [c - a * e1 - b * e2, c + a * e1 - b * e2, c + a * e1 + b * e2, c - a * e1 + b * e2]
    faces = [_wall(corners[i], corners[(i + 1) % 4], 0.0, height) for i in range(4)]
    top_origin = np.array([corners[3][0], corners[3][1], height])
    faces.append((top_origin, np.array([e1[0], e1[1], 0.0]), np.array([-e2[0], -e2[1], 0.0]),
                  2 * a, 2 * b))
    return faces


class _Builder:
    def __init__(self, rng):
        self.rng = rng
        self.surfaces: list[_Surface] = []
        self.sample_weight: list[float] = []

    def add(self, geometry, rho, texture_fn, *args, sample_weight=1.0, texture=None, **kwargs):
        origin, u, v, width, height = geometry
        w_px, h_px = _tex_size(width, height, rho)
        if texture is None:
            child = np.random.default_rng(self.rng.integers(2 ** 63))
            texture = texture_fn(child, w_px, h_px, rho, *args, **kwargs)
        img, emis = texture
        if img.shape[:2] != (h_px, w_px):
            img = cv2.resize(img, (w_px, h_px), interpolation=cv2.INTER_AREA)
            emis = cv2.resize(emis, (w_px, h_px), interpolation=cv2.INTER_AREA)
        self.surfaces.append(_Surface(np.asarray(origin, float), np.asarray(u, float),
                                      np.asarray(v, float), float(width), float(height), img, emis))
        self.sample_weight.append(sample_weight)


def _pack_atlas(surfaces: list[_Surface]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Shelf-pack the textures (tallest first) into one atlas and build its mip levels."""
    order = sorted(range(len(surfaces)), key=lambda i: (-surfaces[i].texture.shape[0], i))
    rects = np.zeros((len(surfaces), 4), np.int64)
    x = y = shelf = 0
    for i in order:
        h, w = surfaces[i].texture.shape[:2]
        if w > ATLAS_WIDTH:
            raise ValueError(f"a texture of {w} texels is wider than the atlas ({ATLAS_WIDTH})")
        if x + w > ATLAS_WIDTH:
            x, y, shelf = 0, y + shelf, 0
        rects[i] = (x, y, w, h)
        x += w
        shelf = max(shelf, h)
    height = y + shelf
    if height >= 32767:
        raise ValueError(f"texture atlas of {height} rows exceeds OpenCV's remap limit; reduce "
                         "texel density")
    width = max(int((rects[:, 0] + rects[:, 2]).max()), ALIGN)
    atlas = np.zeros((height, width, 4), np.uint8)
    for i, s in enumerate(surfaces):
        x0, y0, w, h = rects[i]
        atlas[y0:y0 + h, x0:x0 + w, :3] = s.texture
        atlas[y0:y0 + h, x0:x0 + w, 3] = s.emissive
    levels = [atlas]
    for _ in range(1, MIP_LEVELS):
        prev = levels[-1]
        ph, pw = prev.shape[:2]
        # Pad to even sizes so that each level is an exact 2x2 average of the one below.
        if ph % 2 or pw % 2:
            prev = np.pad(prev, ((0, ph % 2), (0, pw % 2), (0, 0)))
        levels.append(cv2.resize(prev, (prev.shape[1] // 2, prev.shape[0] // 2),
                                 interpolation=cv2.INTER_AREA))
    return rects, levels


def _assemble(kind, seed, builder: _Builder, lighting, layout, rng, keep_point) -> Scene:
    surfaces = builder.surfaces
    rects, atlas = _pack_atlas(surfaces)
    origin = np.array([s.origin for s in surfaces])
    axis_u = np.array([s.u for s in surfaces])
    axis_v = np.array([s.v for s in surfaces])
    normal = np.cross(axis_v, axis_u)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    size = np.array([[s.width, s.height] for s in surfaces])
    # Surface points: area-weighted over rectangles, kept off the edges and out of places no
    # camera can see (ground under blocks, behind facades).
    area = size[:, 0] * size[:, 1] * np.asarray(builder.sample_weight)
    points, quads = [], []
    total, wanted = 0, N_POINTS[kind]
    while total < wanted:
        n = 2 * (wanted - total) + 64
        q = rng.choice(len(surfaces), size=n, p=area / area.sum())
        a = POINT_MARGIN + rng.random(n) * np.maximum(size[q, 0] - 2 * POINT_MARGIN, 0)
        b = POINT_MARGIN + rng.random(n) * np.maximum(size[q, 1] - 2 * POINT_MARGIN, 0)
        p = origin[q] + a[:, None] * axis_u[q] + b[:, None] * axis_v[q]
        keep = keep_point(p, normal[q])
        points.append(p[keep])
        quads.append(q[keep])
        total += int(keep.sum())
    points = np.concatenate(points)[:wanted]
    quads = np.concatenate(quads)[:wanted]
    return Scene(kind, seed, origin, axis_u, axis_v, normal, size, rects, atlas, points,
                 quads.astype(np.int64), lighting, layout)


def _day_lighting(rng, sky=True) -> Lighting:
    elevation = math.radians(rng.uniform(25, 50))
    azimuth = rng.uniform(0, 2 * math.pi)
    sun = np.array([math.cos(elevation) * math.cos(azimuth),
                    math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
    return Lighting(ambient=_bgr(0.36, 0.40, 0.46), sun_direction=sun,
                    sun_color=_bgr(1.0, 0.95, 0.86) * 0.85, lights=[],
                    emissive_color=np.zeros(3, np.float32),
                    sky_horizon=_bgr(0.75, 0.82, 0.92) if sky else None,
                    sky_zenith=_bgr(0.25, 0.42, 0.75) if sky else None,
                    exposure=1.0, exposure_jitter=0.15, white_balance_jitter=0.03,
                    read_noise=0.0015, shot_noise=0.0002, gamma=2.2, filmic=False)


_SODIUM = _bgr(1.0, 0.5, 0.12)
_LED = _bgr(0.85, 0.92, 1.0)


def _night_lighting(rng, lamp_positions, intensity) -> Lighting:
    lights = []
    for p in lamp_positions:
        color = _SODIUM if rng.random() < 0.8 else _LED
        lights.append(Light(np.asarray(p, float), color * intensity * rng.uniform(0.7, 1.3)))
    return Lighting(ambient=_bgr(0.012, 0.016, 0.03), sun_direction=None, sun_color=None,
                    lights=lights, emissive_color=_bgr(1.0, 0.6, 0.2) * 0.7,
                    sky_horizon=_bgr(0.05, 0.035, 0.03), sky_zenith=_bgr(0.004, 0.006, 0.015),
                    exposure=0.8, exposure_jitter=0.2, white_balance_jitter=0.02,
                    read_noise=0.004, shot_noise=0.002, gamma=2.4, filmic=True)


# -- scene builders ------------------------------------------------------------------------

# The handheld scene is several closed squares side by side, like the separate places of an old
# town: facades at least 9 m tall hide one square from the next, so that a query shares its view
# with the database images of its own square only. (In one open square a quarter of the
# database sees what any query sees, and a random top 5 localizes most queries.)
HANDHELD_SQUARES = 3
HANDHELD_HALF = 20.0             # metres, half the side of a square
HANDHELD_PITCH = 2 * HANDHELD_HALF + 4.0   # square centres apart along x (4 m of building)


def _handheld_square(builder, rng, cx, rho_facade, rho_ground):
    """Facades, paving and blocks of the square centred at (cx, 0); its blocks and lamps."""
    half = HANDHELD_HALF
    corners = [(cx - half, half), (cx + half, half), (cx + half, -half), (cx - half, -half)]
    for k in range(4):   # clockwise: each side faces the square
        p0, p1 = np.array(corners[k]), np.array(corners[(k + 1) % 4])
        length = np.linalg.norm(p1 - p0)
        cuts = [0.0]
        while cuts[-1] < length - 13:
            cuts.append(cuts[-1] + rng.uniform(6, 12))
        cuts.append(length)
        for s0, s1 in zip(cuts[:-1], cuts[1:]):
            a = p0 + (p1 - p0) * s0 / length
            b = p0 + (p1 - p0) * s1 / length
            builder.add(_wall(a, b, 0.0, rng.uniform(9, 18)), rho_facade, _facade_texture)
    builder.add(_horizontal(cx - half, cx + half, -half, half, 0.0), rho_ground, _paving_texture)
    blocks = []
    for size, height in (((3.0, 2.2), 2.8), ((2.0, 2.0), 4.0), ((3.5, 0.8), 1.0)):
        for _ in range(100):
            center = np.array([cx, 0.0]) + rng.uniform(-4.5, 4.5, 2)
            radius = 0.5 * math.hypot(*size)
            if all(np.linalg.norm(center - c) > radius + r + 1.5 for c, r in blocks):
                break
        blocks.append((center, radius))
        for face in _box(center, size, height, rng.uniform(0, math.pi)):
            builder.add(face, rho_facade, _block_texture)
    lamps = []
    for k in range(8):
        angle = 2 * math.pi * (k + rng.uniform(-0.2, 0.2)) / 8
        r = rng.uniform(16, 18)
        lamps.append((cx + r * math.cos(angle), r * math.sin(angle), rng.uniform(4, 5)))
    lamps += [(c[0] + 2.0, c[1], 3.5) for c, _ in blocks[:2]]
    return blocks, lamps


def _build_handheld(seed: int, squares: int = HANDHELD_SQUARES) -> Scene:
    rng = np.random.default_rng([seed, 0, 0])
    builder = _Builder(rng)
    half = HANDHELD_HALF
    rho_facade, rho_ground = 48.0, 40.0
    centres = [i * HANDHELD_PITCH for i in range(squares)]
    blocks, lamps = [], []
    for cx in centres:
        square_blocks, square_lamps = _handheld_square(builder, rng, cx, rho_facade, rho_ground)
        blocks += square_blocks
        lamps += square_lamps

    def keep(p, n):
        on_ground = n[:, 2] > 0.5
        inside = np.zeros(len(p), bool)
        for cx in centres:
            inside |= (np.abs(p[:, 0] - cx) < half - 0.05) & (np.abs(p[:, 1]) < half - 0.05)
        free = np.ones(len(p), bool)
        for c, r in blocks:
            free &= np.linalg.norm(p[:, :2] - c, axis=1) > r + 0.1
        return ~on_ground | (inside & free)

    lighting = {"day": _day_lighting(rng), "night": _night_lighting(rng, lamps, 5.0)}
    layout = {"half": half, "centres": centres, "blocks": [(c.tolist(), r) for c, r in blocks]}
    return _assemble("handheld", seed, builder, lighting, layout, rng, keep)


# The street winds: bends every 50 m whose inner facades hide the street beyond them (about
# 40 m ahead), so that a forward camera does not see, and match, its far end from everywhere.
STREET_LENGTH = 300.0            # metres along x
STREET_PERIOD = 100.0            # metres along x per left-right bend pair
STREET_AMPLITUDE = (15.0, 20.0)  # metres of lateral swing (drawn per seed)


def _street_centre(amplitude, phase):
    return lambda x: amplitude * np.sin(2 * np.pi * x / STREET_PERIOD + phase)


def _street_slope(amplitude, phase, x):
    return amplitude * 2 * np.pi / STREET_PERIOD * np.cos(2 * np.pi * x / STREET_PERIOD + phase)


def _build_driving(seed: int, street_length: float = STREET_LENGTH) -> Scene:
    rng = np.random.default_rng([seed, 1, 0])
    builder = _Builder(rng)
    length, half_street, half_road = float(street_length), 8.0, 5.0
    amplitude, phase = rng.uniform(*STREET_AMPLITUDE), rng.uniform(0, 2 * np.pi)
    centre = _street_centre(amplitude, phase)
    x_start, x_end = -4.0, length + 4.0
    rho_facade, rho_ground = 40.0, 30.0

    def side_point(x, side):   # side +1: left of the driving direction (+x), -1: right
        slope = _street_slope(amplitude, phase, x)
        normal = np.array([-slope, 1.0]) / math.hypot(slope, 1.0)
        return np.array([x, centre(x)]) + side * half_street * normal

    for side in (1, -1):
        cuts = [x_start]
        while cuts[-1] < x_end - 8:
            # 4-8 m of facade along the curve: short chords stay on the bends' inner walls.
            step = rng.uniform(4, 8) / math.hypot(1.0, _street_slope(amplitude, phase, cuts[-1]))
            cuts.append(cuts[-1] + step)
        cuts.append(x_end)
        for s0, s1 in zip(cuts[:-1], cuts[1:]):
            a, b = side_point(s0, side), side_point(s1, side)
            if side < 0:
                a, b = b, a   # walk so that the street is on the right-hand side
            builder.add(_wall(a, b, 0.0, rng.uniform(8, 20)), rho_facade, _facade_texture)
    for x, direction in ((x_start, 1), (x_end, -1)):
        a, b = side_point(x, -1), side_point(x, 1)
        if direction < 0:
            a, b = b, a
        builder.add(_wall(a, b, 0.0, 15.0), rho_facade, _facade_texture)
    y_lo = -amplitude - half_street - 0.5
    y_hi = amplitude + half_street + 0.5
    # The ground in pieces of at most 100 m: one texture of the whole street would be wider
    # than the atlas.
    edges = np.linspace(x_start, x_end, int(math.ceil((x_end - x_start) / 100.0)) + 1)
    for xa, xb in zip(edges[:-1], edges[1:]):
        builder.add(_horizontal(xa, xb, y_lo, y_hi, 0.0), rho_ground, _street_ground_texture,
                    xa, y_hi, centre, half_road, half_street)
    boxes = []
    for x in np.sort(rng.uniform(10, length - 10, 5)):   # kiosks, shelters, parked vans
        side = 1 if rng.random() < 0.5 else -1
        size = (rng.uniform(2.0, 4.5), rng.uniform(1.2, 1.8))
        offset = half_street - 0.3 - size[1] / 2 - rng.uniform(0, 0.8)
        slope = _street_slope(amplitude, phase, x)
        normal = np.array([-slope, 1.0]) / math.hypot(slope, 1)
        c = np.array([x, centre(x)]) + side * offset * normal
        boxes.append((c, 0.5 * math.hypot(*size)))
        for face in _box(c, size, rng.uniform(2.0, 2.8), math.atan(slope)):
            builder.add(face, rho_facade, _block_texture)

    def keep(p, n):
        on_ground = n[:, 2] > 0.5
        inside = (np.abs(p[:, 1] - centre(p[:, 0])) < half_street - 0.3)
        inside &= (p[:, 0] > x_start + 0.1) & (p[:, 0] < x_end - 0.1)
        free = np.ones(len(p), bool)
        for c, r in boxes:
            free &= np.linalg.norm(p[:, :2] - c, axis=1) > r + 0.1
        return ~on_ground | (inside & free)

    lamps = []
    for k, x in enumerate(np.arange(x_start + 8, x_end - 4, 18.0)):
        side = 1 if k % 2 else -1
        p = side_point(x + rng.uniform(-2, 2), side * 0.8)
        lamps.append((p[0], p[1], 6.0))
    lighting = {"day": _day_lighting(rng), "night": _night_lighting(rng, lamps, 8.0)}
    lighting["night"].headlights = True
    layout = {"length": length, "amplitude": amplitude, "phase": phase,
              "half_street": half_street, "half_road": half_road}
    return _assemble("driving", seed, builder, lighting, layout, rng, keep)


# The corridor: storefronts of a few templates repeat along it (Baidu's mall repeats its shops).
CORRIDOR_LENGTH = 60.0           # metres
STOREFRONTS = 3                  # storefront templates


def _build_indoor(seed: int, corridor_length: float = CORRIDOR_LENGTH,
                  storefronts: int = STOREFRONTS) -> Scene:
    rng = np.random.default_rng([seed, 2, 0])
    builder = _Builder(rng)
    length, half_width, height = float(corridor_length), 3.5, 4.2
    rho_wall, rho_floor = 90.0, 50.0
    shop_w = 5.4
    templates = [_storefront_template(np.random.default_rng(rng.integers(2 ** 63)),
                                      *_tex_size(shop_w, height, rho_wall), rho_wall)
                 for _ in range(storefronts)]
    for side in (1, -1):
        x = 0.0
        previous = -1
        while x < length - 0.01:
            pillar_w = min(rng.uniform(0.8, 1.6), length - x)
            for w, is_shop in ((pillar_w, False), (shop_w, True)):
                w = min(w, length - x)
                if w < 0.2 and length - x > 0.01:
                    # The wall's last sliver (under 0.2 m) closes as a thin pillar: skipped,
                    # it left x short of the end for ever (corridor lengths that are no sum
                    # of whole pieces hung here).
                    is_shop = False
                elif w < 0.2:
                    continue
                a, b = np.array([x, side * half_width]), np.array([x + w, side * half_width])
                if side < 0:
                    a, b = b, a
                geometry = _wall(a, b, 0.0, height)
                if is_shop and abs(w - shop_w) < 1e-9:
                    # Any template but the neighbour's: the same shop never twice in a row.
                    choices = [k for k in range(len(templates)) if k != previous]
                    previous = choice = choices[int(rng.integers(len(choices)))]
                    img, emis = templates[choice]
                    builder.add(geometry, rho_wall, None, texture=(_vary(rng, img, rho_wall), emis))
                else:
                    builder.add(geometry, rho_wall, _pillar_texture)
                x += w
    for x, direction in ((0.0, 1), (length, -1)):
        a, b = np.array([x, -half_width]), np.array([x, half_width])
        if direction < 0:
            a, b = b, a
        builder.add(_wall(a, b, 0.0, height), rho_wall * 0.6, _advert_texture)
    builder.add(_horizontal(0, length, -half_width, half_width, 0.0), rho_floor, _tile_texture)
    builder.add(_horizontal(0, length, -half_width, half_width, height, up=False), rho_floor * 0.6,
                _tile_texture, ceiling=True, sample_weight=0.3)
    boxes = []
    for x in (rng.uniform(12, 18), rng.uniform(30, 36), rng.uniform(44, 50)):
        size = (rng.uniform(1.2, 2.0), rng.uniform(0.6, 1.0))
        c = np.array([x, rng.uniform(-0.3, 0.3)])
        boxes.append((c, 0.5 * math.hypot(*size)))
        for face in _box(c, size, rng.uniform(0.8, 1.3), 0.0):
            builder.add(face, rho_wall * 0.6, _block_texture)

    def keep(p, n):
        on_floor = n[:, 2] > 0.5
        free = np.ones(len(p), bool)
        for c, r in boxes:
            free &= np.linalg.norm(p[:, :2] - c, axis=1) > r + 0.1
        return ~on_floor | free

    lamps = [(x, 0.0, height - 0.3) for x in np.arange(3.0, length, 6.0)]
    lights = [Light(np.array(p), _bgr(1.0, 0.95, 0.85) * 7.0) for p in lamps]
    indoor = Lighting(ambient=_bgr(0.42, 0.42, 0.40), sun_direction=np.array([0.3, 0.5, 0.81]),
                      sun_color=_bgr(0.25, 0.25, 0.25), lights=lights,
                      emissive_color=_bgr(1.0, 1.0, 0.95) * 0.6, sky_horizon=None, sky_zenith=None,
                      exposure=1.0, exposure_jitter=0.15, white_balance_jitter=0.03,
                      read_noise=0.002, shot_noise=0.0003, gamma=2.2, filmic=False,
                      max_lights=4)   # lamps every 6 m: farther ones add a few per cent
    layout = {"length": length, "half_width": half_width, "height": height,
              "boxes": [(c.tolist(), r) for c, r in boxes]}
    return _assemble("indoor", seed, builder, {"day": indoor}, layout, rng, keep)


_BUILDERS = {"handheld": _build_handheld, "driving": _build_driving, "indoor": _build_indoor}


# What the layout of each scene kind lets a dataset entry change (a training split's other
# places: more squares, another street, another mall), with the range each value must be in.
LAYOUT = {"handheld": {"squares": (int, 1, 12)},
          "driving": {"street_length": ((int, float), 60.0, 2000.0)},
          "indoor": {"corridor_length": ((int, float), 20.0, 400.0),
                     "storefronts": (int, 1, 12)}}


def check_layout(kind: str, layout: dict | None) -> dict:
    """The layout keys of a scene kind, checked; an unknown key or a value out of range is an
    error naming it."""
    layout = dict(layout or {})
    allowed = LAYOUT[kind]
    unknown = sorted(set(layout) - set(allowed))
    if unknown:
        raise ValueError(f"layout: unknown key(s) {unknown} for scene {kind!r}; known: "
                         f"{sorted(allowed)}")
    for key, value in layout.items():
        types, low, high = allowed[key]
        if isinstance(value, bool) or not isinstance(value, types) or not low <= value <= high:
            raise ValueError(f"layout.{key}: must be a number in [{low}, {high}], got {value!r}")
    return layout


def build_scene(kind: str, seed: int = 0, layout: dict | None = None) -> Scene:
    """The geometry, textures, surface points and lighting of a scene kind (deterministic)."""
    if kind not in SCENE_KINDS:
        raise ValueError(f"kind: unknown synthetic scene kind {kind!r}; expected one of "
                         f"{', '.join(SCENE_KINDS)}")
    _check_seed(seed)
    return _BUILDERS[kind](int(seed), **check_layout(kind, layout))
