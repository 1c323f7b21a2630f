"""Synthetic benchmark scenes: the embedded default datasets, rendered as kapture.

Three scene kinds mirror the paper's datasets:

- ``handheld`` (Aachen-like): three squares (40 x 40 m each) side by side, each enclosed by
  textured facades that hide it from the others, with a few free-standing blocks; hand-held
  database views on two loops per square, queries a few metres and up to ~35 degrees away from
  the database; query subsets ``day`` and ``night``.
- ``driving`` (RobotCar-like): a winding 300 m street between facades (its bends hide what
  lies beyond them); one forward-looking database traversal; day and night query traversals
  within 1 m laterally and 5 degrees in heading of it.
- ``indoor`` (Baidu-like): a 60 m shopping corridor whose storefronts repeat a few templates;
  queries with free orientation, blur, noise, compression and people in front; subset ``all``.

Geometry is a set of one-sided textured rectangles (metres, world z up). Rendering is exact
ray-plane intersection per pixel with a z-buffer, so every image comes with its exact depth map
(camera z, ``inf`` where the ray meets nothing). Textures are procedural, generated from the
seed, packed into one mip-mapped atlas and sampled trilinearly (which keeps distant and grazing
surfaces from aliasing, so local features stay repeatable between views).

Ground-truth visibility is exact: a fixed set of surface points (ids 0..P-1) is observed by an
image iff the point projects into the image, in front of the camera, on the front side of its
surface, no surface lies between it and the camera (ray test against every rectangle), and the
rendered depth at its pixel agrees with its depth (which also removes points hidden by query
occluders and points on silhouette pixels). A visible point counts as observed only where a
local feature could be matched (the paper's covisibility relevance comes from an SfM model):
below OBSERVATION_INCIDENCE and within OBSERVATION_RANGE of its scene kind (65 degrees in the
squares and the street; 55 degrees and 20 m in the corridor). The observations are written as
kapture ``reconstruction/`` files with keypoints type ``groundtruth``; feature_id is the index
of the projection in the image's ``groundtruth`` keypoints file.

Everything random is drawn from generators seeded by (seed, scene kind, purpose, index), so a
seed gives byte-identical output.
"""
from __future__ import annotations

import colorsys
import json
import math
import os
import shutil
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .dataset import Camera
from .geometry import look_at, quaternion_to_rotation, rotation_to_quaternion
from .io_utils import atomic_write_text, replace_directory
from .kapture import HEADER, write_kapture, write_observations

SCENE_KINDS = ("handheld", "driving", "indoor")
SUBSETS = {"handheld": ["day", "night"], "driving": ["day", "night"], "indoor": ["all"]}

CAMERA_ID = "camera"
FOCAL_PER_WIDTH = 500.0 / 640.0  # f = 500 px at 640 px width: a 65 degree horizontal field
NEAR = 0.05                      # metres; no camera comes closer to a surface
MIP_LEVELS = 5                   # levels 0..4 of the texture atlas
ALIGN = 1 << (MIP_LEVELS - 1)    # texture sizes and offsets are multiples of this, so every
                                 # mip level of a texture is an exact 2x2 average of the last
ATLAS_WIDTH = 8192               # cv2.remap needs source sizes below 32767
# Surface points per scene: 100-800 observed per image.
N_POINTS = {"handheld": 30000, "driving": 12000, "indoor": 12000}
POINT_MARGIN = 0.03              # metres; points keep off rectangle edges (shared edges)
DEPTH_TOLERANCE = 0.03           # relative depth agreement for a point to count as visible
# A visible point counts as observed only where a local feature could be matched (the paper's
# relevance comes from an SfM model, whose points are where features matched), per scene kind:
# - below an angle between the ray and the surface normal: SIFT-like descriptors stop matching
#   across large viewpoint changes (Mikolajczyk et al., IJCV 2005);
# - within a range where the geometry does not bound it: the corridor's far end is lost in the
#   blurred, compressed queries. The handheld squares are closed (57 m at most) and the
#   street's bends hide it beyond about 40 m.
# They were calibrated against a SIFT known-pose triangulation of database and query images
# together (tests/test_acceptance_retrieval.py): in every scene 95% or more of the (query,
# database) pairs are covisible in both or in neither.
OBSERVATION_INCIDENCE = {"handheld": 65.0, "driving": 65.0, "indoor": 55.0}   # degrees
OBSERVATION_RANGE = {"handheld": math.inf, "driving": math.inf, "indoor": 20.0}   # metres
JPEG_QUALITY = 95

# -- scene representation ------------------------------------------------------------------

@dataclass
class Light:
    position: np.ndarray          # world, metres
    color: np.ndarray             # linear BGR, already scaled by the intensity
    direction: np.ndarray | None = None   # spot axis; None for an omnidirectional light
    exponent: float = 0.0


@dataclass
class Lighting:
    ambient: np.ndarray                   # linear BGR
    sun_direction: np.ndarray | None      # towards the sun
    sun_color: np.ndarray | None
    lights: list[Light]
    emissive_color: np.ndarray            # linear BGR of lit windows / shop fronts (0: off)
    sky_horizon: np.ndarray | None        # linear BGR, None indoors (closed geometry)
    sky_zenith: np.ndarray | None
    exposure: float
    exposure_jitter: float                # std of log2 exposure per image
    white_balance_jitter: float
    read_noise: float                     # linear units
    shot_noise: float
    gamma: float
    filmic: bool                          # soft shoulder (night: lamps' hot spots)
    headlights: bool = False              # lights carried by the camera (driving at night)
    max_lights: int = 8                   # nearest point lights evaluated per image (the cost)


@dataclass
class Scene:
    """Textured rectangles, the surface points and the lighting of one synthetic scene.

    Rectangle q spans ``origin[q] + a * axis_u[q] + b * axis_v[q]`` for ``0 <= a <= size[q, 0]``,
    ``0 <= b <= size[q, 1]`` (metres); it is seen from the side of ``normal[q] = v x u``.
    """
    kind: str
    seed: int
    origin: np.ndarray            # (Q, 3)
    axis_u: np.ndarray            # (Q, 3) unit
    axis_v: np.ndarray            # (Q, 3) unit, orthogonal to axis_u
    normal: np.ndarray            # (Q, 3) unit, front side
    size: np.ndarray              # (Q, 2) metres
    tex_rect: np.ndarray          # (Q, 4) int: x0, y0, width, height in the level-0 atlas
    atlas: list[np.ndarray]       # mip levels, uint8 (H, W, 4): BGR albedo (sRGB) + emissive
    points: np.ndarray            # (P, 3) surface points, ids = row index
    point_quad: np.ndarray        # (P,) rectangle of each point
    lighting: dict[str, Lighting]
    layout: dict = field(default_factory=dict)   # scene-kind parameters for the trajectories

    @property
    def n_quads(self) -> int:
        return len(self.origin)


@dataclass
class _Surface:
    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    width: float
    height: float
    texture: np.ndarray           # (h_px, w_px, 3) uint8 BGR
    emissive: np.ndarray          # (h_px, w_px) uint8


def scene_extent(scene: Scene) -> float:
    """Diagonal of the bounding box of every surface, in metres."""
    corners = _corners(scene).reshape(-1, 3)
    return float(np.linalg.norm(corners.max(0) - corners.min(0)))


def _corners(scene: Scene) -> np.ndarray:
    o, u, v = scene.origin, scene.axis_u * scene.size[:, :1], scene.axis_v * scene.size[:, 1:]
    return np.stack([o, o + u, o + u + v, o + v], axis=1)


def intrinsics(width: int, height: int) -> np.ndarray:
    """Calibration matrix of the synthetic camera (COLMAP convention, principal point centred)."""
    f = FOCAL_PER_WIDTH * width
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


# -- procedural textures -------------------------------------------------------------------

def _bgr(r, g, b) -> np.ndarray:
    return np.array([b, g, r], dtype=np.float32)


def _hsv(rng, h, s, v) -> tuple[int, int, int]:
    """A BGR uint8 colour with hue, saturation, value drawn from the given (lo, hi) ranges."""
    pick = [rng.uniform(*x) if isinstance(x, tuple) else x for x in (h, s, v)]
    r, g, b = colorsys.hsv_to_rgb(pick[0] % 1.0, min(max(pick[1], 0), 1), min(max(pick[2], 0), 1))
    return (int(b * 255), int(g * 255), int(r * 255))


def _fractal(rng, h: int, w: int, scales, beta: float = 1.0) -> np.ndarray:
    """Zero-mean unit-variance value noise summed over octaves (scales in texels).

    Coarse to fine: the running sum is resized to the next octave's grid and that octave's
    noise added, so only the last step works at full resolution. (Octaves need no mutual
    alignment: they are independent noise.)
    """
    scales = sorted({max(1, int(s)) for s in scales}, reverse=True)
    field = None
    for s in scales:
        gh, gw = -(-h // s) + 1, -(-w // s) + 1
        noise = rng.standard_normal((gh, gw), dtype=np.float32) * np.float32(s ** beta)
        if field is not None:
            noise += cv2.resize(field, (gw, gh), interpolation=cv2.INTER_CUBIC)
        field = noise
    flags = cv2.INTER_LINEAR if scales[-1] <= 4 else cv2.INTER_CUBIC
    out = field[:h, :w] if scales[-1] == 1 else cv2.resize(field, (w, h), interpolation=flags)
    out = np.ascontiguousarray(out)
    out -= out.mean()
    out *= np.float32(1.0 / (out.std() + 1e-6))
    return out


def _streaks(rng, h: int, w: int, length: int, width: int) -> np.ndarray:
    """Vertical weathering streaks (anisotropic noise)."""
    gh, gw = h // max(length, 1) + 4, w // max(width, 1) + 4
    grid = rng.standard_normal((gh, gw), dtype=np.float32)
    up = cv2.resize(grid, (gw * width, gh * length), interpolation=cv2.INTER_CUBIC)
    return up[:h, :w]


def _bond(rng, h: int, w: int, cell_w: float, cell_h: float, joint: int, stagger=None):
    """Per-cell random values and a joint mask of a bond of bricks / stones / tiles."""
    cell_w, cell_h = max(2.0, cell_w), max(2.0, cell_h)
    rows = (np.arange(h) // cell_h).astype(np.int32)
    nrows = int(rows[-1]) + 1
    if stagger is None:
        shift = rng.uniform(0, cell_w, nrows)
    else:
        shift = (np.arange(nrows) % 2) * stagger * cell_w
    xs = np.arange(w, dtype=np.float32)[None, :] + shift[rows].astype(np.float32)[:, None]
    cols = (xs * np.float32(1.0 / cell_w)).astype(np.int32)
    ncols = int(cols.max()) + 1
    cols += (rows * ncols)[:, None]
    values = rng.standard_normal(nrows * ncols, dtype=np.float32)[cols]
    joints = ((np.arange(h) % cell_h) < joint)[:, None] | ((xs - (xs // cell_w) * cell_w) < joint)
    return values, joints


def _random_word(rng, lo=3, hi=9) -> str:
    letters = "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789&"
    return "".join(letters[i] for i in rng.integers(0, len(letters) - 1, rng.integers(lo, hi + 1)))


_FONTS = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_COMPLEX,
          cv2.FONT_HERSHEY_TRIPLEX, cv2.FONT_HERSHEY_COMPLEX_SMALL, cv2.FONT_HERSHEY_SCRIPT_SIMPLEX)


def _text(img, rng, text, box, color, emissive=None, glow=0) -> None:
    """Text fitted into box = (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = box
    if x1 - x0 < 6 or y1 - y0 < 6:
        return
    font = _FONTS[int(rng.integers(len(_FONTS)))]
    (tw, th), base = cv2.getTextSize(text, font, 1.0, 1)
    scale = 0.9 * min((x1 - x0) / tw, (y1 - y0) / (th + base))
    thick = max(1, int(round(scale * rng.uniform(1.0, 2.5))))
    (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    org = (int(x0 + (x1 - x0 - tw) / 2), int(y0 + (y1 - y0 + th) / 2 - base / 3))
    cv2.putText(img, text, org, font, scale, color, thick, cv2.LINE_AA)
    if emissive is not None and glow:
        cv2.putText(emissive, text, org, font, scale, int(glow), thick, cv2.LINE_AA)


def _poster(img, rng, box) -> None:
    """A rectangle of shapes and text (posters, adverts, signs)."""
    x0, y0, x1, y1 = (int(v) for v in box)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return
    cv2.rectangle(img, (x0, y0), (x1, y1), _hsv(rng, (0, 1), (0, 0.9), (0.3, 1)), -1)
    w, h = x1 - x0, y1 - y0
    for _ in range(int(rng.integers(2, 7))):
        color = _hsv(rng, (0, 1), (0.3, 1), (0.1, 1))
        cx, cy = int(x0 + rng.uniform(0.1, 0.9) * w), int(y0 + rng.uniform(0.1, 0.9) * h)
        r = int(rng.uniform(0.05, 0.3) * min(w, h)) + 1
        shape = rng.integers(3)
        if shape == 0:
            cv2.circle(img, (cx, cy), r, color, -1, cv2.LINE_AA)
        elif shape == 1:
            cv2.rectangle(img, (cx - r, cy - r // 2), (cx + r, cy + r // 2), color, -1)
        else:
            cv2.ellipse(img, (cx, cy), (r, max(1, r // 2)), float(rng.uniform(0, 180)), 0, 360,
                        color, -1, cv2.LINE_AA)
    for k in range(int(rng.integers(1, 4))):
        ty = y0 + int(h * (0.15 + 0.3 * k))
        _text(img, rng, _random_word(rng, 2, 7), (x0 + w // 10, ty, x1 - w // 10, ty + h // 5),
              _hsv(rng, (0, 1), (0, 1), (0, 1)))
    cv2.rectangle(img, (x0, y0), (x1, y1), _hsv(rng, 0, 0, (0, 1)), max(1, w // 60))


def _graffiti(img, rng, box, extent) -> None:
    """A few tags: short coloured strokes of about ``extent`` texels within box."""
    x0, y0, x1, y1 = box
    for _ in range(int(rng.integers(1, 4))):
        n = int(rng.integers(3, 8))
        start = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        pts = start + np.cumsum(rng.normal(0, extent / 3, (n, 2)), 0)
        pts = np.clip(pts, (x0, y0), (x1, y1)).astype(np.int32)
        cv2.polylines(img, [pts], False, _hsv(rng, (0, 1), (0.6, 1), (0.5, 1)),
                      int(rng.integers(2, 7)), cv2.LINE_AA)


def _stains(img, rng, n, max_radius) -> None:
    """Darker / lighter translucent blobs at random places (weathering)."""
    h, w = img.shape[:2]
    overlay = img.copy()
    for _ in range(n):
        c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        axes = (int(rng.uniform(2, max_radius)), int(rng.uniform(2, max_radius)))
        cv2.ellipse(overlay, c, axes, float(rng.uniform(0, 180)), 0, 360,
                    _hsv(rng, (0, 1), (0, 0.4), (0.05, 0.9)), -1, cv2.LINE_AA)
    cv2.addWeighted(overlay, 0.35, img, 0.65, 0, dst=img)


def _finish(base: np.ndarray, rng, rho: float, grain=0.05) -> np.ndarray:
    """Float BGR (0..1) -> uint8 with a fine grain that gives close-up views some texture."""
    h, w = base.shape[:2]
    fine = _fractal(rng, h, w, (1, 2, 4), beta=0.5)
    out = base * (1.0 + grain * fine)[..., None]
    return np.clip(out * 255.0, 0, 255).astype(np.uint8)


def _shade(img: np.ndarray, factor: np.ndarray) -> np.ndarray:
    return np.clip(img.astype(np.float32) * factor[..., None], 0, 255).astype(np.uint8)


def _window(img, emis, rng, box, frame_color, glass_color, frame_px, style, lit) -> None:
    x0, y0, x1, y1 = box
    cv2.rectangle(img, (x0 - frame_px, y0 - frame_px), (x1 + frame_px, y1 + frame_px),
                  frame_color, -1)
    h, w = y1 - y0, x1 - x0
    grad = np.linspace(rng.uniform(0.5, 0.9), rng.uniform(0.9, 1.5), h, dtype=np.float32)
    glass = np.asarray(glass_color, np.float32)[None, None, :] * grad[:, None, None]
    glass = glass * (1 + 0.15 * rng.standard_normal((1, w, 1), dtype=np.float32))
    img[y0:y1, x0:x1] = np.clip(glass, 0, 255).astype(np.uint8)
    if rng.random() < 0.6:   # a reflection streak
        a = int(rng.uniform(0, w))
        cv2.line(img, (x0 + a, y1), (min(x1, x0 + a + h // 2), y0),
                 _hsv(rng, 0.6, 0.1, (0.5, 0.9)), max(1, w // 8), cv2.LINE_AA)
        img[y0 - frame_px:y0, x0 - frame_px:x1 + frame_px] = frame_color
        img[y1:y1 + frame_px, x0 - frame_px:x1 + frame_px] = frame_color
    if rng.random() < 0.4:   # curtains
        cw = int(w * rng.uniform(0.2, 0.5))
        side = x0 if rng.random() < 0.5 else x1 - cw
        cv2.rectangle(img, (side, y0), (side + cw, y1),
                      _hsv(rng, (0, 1), (0.2, 0.8), (0.4, 0.9)), -1)
    if style >= 1:
        cv2.line(img, ((x0 + x1) // 2, y0), ((x0 + x1) // 2, y1), frame_color,
                 max(1, frame_px // 2))
    if style >= 2:
        yy = y0 + h // 3
        cv2.line(img, (x0, yy), (x1, yy), frame_color, max(1, frame_px // 2))
    cv2.rectangle(img, (x0 - 2 * frame_px, y1 + frame_px),
                  (x1 + 2 * frame_px, y1 + 2 * frame_px + 1), _hsv(rng, 0, 0, (0.5, 0.95)), -1)
    if lit:
        emis[y0:y1, x0:x1] = int(255 * rng.uniform(0.45, 1.0))


def _facade_texture(rng, w_px: int, h_px: int, rho: float, shops: bool = True):
    """A building facade: wall material, storeys of windows, shops, signs, posters, weathering."""
    m = lambda metres: int(round(metres * rho))  # noqa: E731
    h_m, w_m = h_px / rho, w_px / rho
    wall = np.asarray(_hsv(rng, (0, 1), (0.05, 0.45), (0.45, 0.85)), np.float32) / 255.0
    low = _fractal(rng, h_px, w_px, (m(1.0), m(3), m(8)))
    mid = _fractal(rng, h_px, w_px, (4, 8, 16))
    tint = 1 + 0.025 * np.stack([_fractal(rng, h_px, w_px, (m(2),)) for _ in range(3)], -1)
    base = wall[None, None, :] * (1 + 0.10 * low + 0.06 * mid)[..., None] * tint
    style = int(rng.integers(3))
    if style == 1:    # bricks
        values, joints = _bond(rng, h_px, w_px, 0.24 * rho, 0.08 * rho, 1, stagger=0.5)
        base *= (1 + 0.12 * values)[..., None]
        base[joints] *= 0.7
    elif style == 2:  # stone blocks
        values, joints = _bond(rng, h_px, w_px, rng.uniform(0.5, 1.0) * rho,
                               rng.uniform(0.25, 0.45) * rho, 1, stagger=0.5)
        base *= (1 + 0.07 * values)[..., None]
        base[joints] *= 0.8
    streak = _streaks(rng, h_px, w_px, m(2.5), max(2, m(0.15)))
    base *= (1 - 0.06 * np.abs(streak))[..., None]
    img = _finish(base, rng, rho)
    emis = np.zeros((h_px, w_px), np.uint8)

    ground_floor = rng.uniform(3.6, 4.6) if shops else 0.3
    storey = rng.uniform(2.9, 3.5)
    spacing = rng.uniform(1.7, 2.8)
    n_cols = max(1, int((w_m - 0.6) // spacing))
    margin = (w_m - n_cols * spacing) / 2
    win_w = rng.uniform(0.8, min(1.5, spacing - 0.45))
    win_h = rng.uniform(1.2, min(1.9, storey - 0.9))
    sill = rng.uniform(0.7, storey - win_h - 0.15)
    frame_color = _hsv(rng, (0, 1), (0, 0.3), (0.1, 0.95))
    glass_color = _hsv(rng, (0.5, 0.7), (0.1, 0.5), (0.12, 0.35))
    frame_px = max(1, m(rng.uniform(0.04, 0.09)))
    win_style = int(rng.integers(3))
    band_color = _hsv(rng, (0, 1), (0, 0.3), (0.3, 0.9))
    lit_share = rng.uniform(0.2, 0.5)
    z = ground_floor
    while z + storey <= h_m - 0.4:
        yb = m(h_m - z)
        cv2.rectangle(img, (0, yb - max(1, m(0.12))), (w_px, yb), band_color, -1)
        for j in range(n_cols):
            if rng.random() < 0.05:
                continue
            xl = margin + j * spacing + (spacing - win_w) / 2
            box = (m(xl), m(h_m - (z + sill + win_h)), m(xl + win_w), m(h_m - (z + sill)))
            _window(img, emis, rng, box, frame_color, glass_color, frame_px, win_style,
                    rng.random() < lit_share)
        z += storey
    cv2.rectangle(img, (0, 0), (w_px, max(2, m(0.3))), band_color, -1)  # cornice

    if shops:
        x = rng.uniform(0.1, 0.6)
        top = m(h_m - ground_floor + 0.15)
        bottom = h_px - 1
        while x < w_m - 2.0:
            sw = min(rng.uniform(2.5, 6.5), w_m - x - 0.2)
            sign_h = rng.uniform(0.45, 0.8)
            x0, x1 = m(x), m(x + sw)
            ys0, ys1 = top, top + m(sign_h)
            sign_color = _hsv(rng, (0, 1), (0.3, 1), (0.2, 0.95))
            cv2.rectangle(img, (x0, ys0), (x1, ys1), sign_color, -1)
            text_color = tuple(255 - c for c in sign_color)
            lit_sign = rng.random() < 0.6
            _text(img, rng, _random_word(rng), (x0 + 4, ys0 + 2, x1 - 4, ys1 - 2), text_color,
                  emis, int(255 * rng.uniform(0.6, 1.0)) if lit_sign else 0)
            door_w = rng.uniform(0.9, 1.3)
            door_left = rng.random() < 0.5
            gx0 = x + (door_w + 0.1 if door_left else 0.1)
            gx1 = x + sw - (0.1 if door_left else door_w + 0.1)
            gy0, gy1 = ys1 + m(0.15), bottom - m(rng.uniform(0.3, 0.6))
            if gx1 - gx0 > 0.5 and gy1 - gy0 > 8:
                box = (m(gx0), gy0, m(gx1), gy1)
                cv2.rectangle(img, (box[0] - 2, box[1] - 2), (box[2] + 2, box[3] + 2),
                              (30, 30, 30), -1)
                inner = _hsv(rng, (0, 1), (0, 0.4), (0.1, 0.35))
                cv2.rectangle(img, box[:2], box[2:], inner, -1)
                for _ in range(int(rng.integers(4, 16))):   # goods on display
                    cx = int(rng.uniform(box[0], box[2]))
                    cy = int(rng.uniform(box[1] + (box[3] - box[1]) * 0.3, box[3]))
                    r = int(rng.uniform(0.05, 0.3) * rho) + 1
                    color = _hsv(rng, (0, 1), (0.3, 1), (0.3, 1))
                    if rng.random() < 0.5:
                        cv2.rectangle(img, (cx - r, cy - 2 * r), (cx + r, cy), color, -1)
                    else:
                        cv2.circle(img, (cx, cy - r), r, color, -1, cv2.LINE_AA)
                if rng.random() < 0.5:
                    _text(img, rng, _random_word(rng, 3, 6), (box[0] + 3, box[1] + 3, box[2] - 3,
                          box[1] + (box[3] - box[1]) // 4), _hsv(rng, (0, 1), (0.5, 1), (0.8, 1)))
                if rng.random() < 0.7:
                    emis[box[1]:box[3], box[0]:box[2]] = int(255 * rng.uniform(0.4, 0.9))
            dx = m(x + door_w * 0.1) if door_left else m(x + sw - door_w - 0.05)
            cv2.rectangle(img, (dx, gy0), (dx + m(door_w * 0.9), bottom),
                          _hsv(rng, (0, 1), (0, 0.6), (0.05, 0.4)), -1)
            cv2.circle(img, (dx + m(door_w * 0.75), (gy0 + bottom) // 2), max(1, m(0.04)),
                       (200, 200, 200), -1)
            x += sw + rng.uniform(0.2, 1.5)
            if x < w_m - 1.2 and rng.random() < 0.6:
                pw, ph = rng.uniform(0.5, 1.0), rng.uniform(0.7, 1.4)
                px0 = m(x - rng.uniform(0.15, 0.2) - pw)
                py1 = h_px - m(rng.uniform(0.6, 1.0))
                if px0 > m(x - 1.5):
                    _poster(img, rng, (px0, py1 - m(ph), px0 + m(pw), py1))
    else:
        for _ in range(int(rng.integers(1, 4))):
            pw, ph = rng.uniform(0.6, 1.6), rng.uniform(0.8, 1.6)
            px0 = m(rng.uniform(0, max(0.1, w_m - pw)))
            py1 = h_px - m(rng.uniform(0.4, 1.0))
            _poster(img, rng, (px0, py1 - m(ph), px0 + m(pw), py1))
    _graffiti(img, rng, (0, h_px - m(2.4), w_px, h_px - m(0.2)), m(1.2))
    for _ in range(int(rng.integers(1, 4))):   # plaques with numbers and names
        px, py = m(rng.uniform(0, w_m - 0.6)), h_px - m(rng.uniform(2.0, 3.2))
        cv2.rectangle(img, (px, py), (px + m(0.5), py + m(0.3)), (235, 235, 235), -1)
        _text(img, rng, str(int(rng.integers(1, 200))), (px + 1, py + 1, px + m(0.5) - 1,
              py + m(0.3) - 1), (40, 40, 160))
    if rng.random() < 0.5:   # drain pipe
        px = m(rng.uniform(0.2, w_m - 0.2))
        cv2.line(img, (px, 0), (px, h_px), _hsv(rng, 0, 0, (0.1, 0.5)), max(2, m(0.08)))
    _stains(img, rng, int(w_m * h_m / 8) + 2, max(4, m(0.8)))
    dirt = np.clip((np.arange(h_px, dtype=np.float32) - (h_px - m(1.0))) / max(1, m(1.0)), 0, 1)
    img = _shade(img, 1 - 0.25 * dirt[:, None] * (0.6 + 0.4 * np.abs(
        _fractal(rng, h_px, w_px, (m(0.3), m(1.0))))))
    return img, emis


def _paving_texture(rng, w_px: int, h_px: int, rho: float):
    """Square paving: stones in rows, slabs, drains, manholes, markings, stains."""
    m = lambda metres: int(round(metres * rho))  # noqa: E731
    base_color = np.asarray(_hsv(rng, (0.05, 0.15), (0.05, 0.3), (0.45, 0.75)), np.float32) / 255
    values, joints = _bond(rng, h_px, w_px, rng.uniform(0.4, 0.7) * rho,
                           rng.uniform(0.3, 0.5) * rho, 1)
    slab_values, slab_joints = _bond(rng, h_px, w_px, 1.2 * rho, 1.2 * rho, 1, stagger=0.0)
    zone = _fractal(rng, h_px, w_px, (m(6), m(12))) > 0.6   # zones of large slabs
    values = np.where(zone, slab_values, values)
    joints = np.where(zone, slab_joints, joints)
    noise = _fractal(rng, h_px, w_px, (4, 16, m(3)))
    base = base_color[None, None, :] * (1 + 0.12 * values + 0.08 * noise)[..., None]
    base[joints] *= 0.55
    img = _finish(base, rng, rho, grain=0.08)
    yy, xx = h_px // 2, w_px // 2
    for k in range(int(rng.integers(3, 7))):   # rings of darker stones (a centre mosaic)
        cv2.circle(img, (xx, yy), m(1.0 + 1.3 * k), _hsv(rng, (0, 1), (0, 0.5), (0.2, 0.7)),
                   max(2, m(0.25)))
    for _ in range(int(w_px * h_px / (rho * rho) / 40)):   # manholes, drains, tree grates
        cx, cy = int(rng.uniform(0, w_px)), int(rng.uniform(0, h_px))
        kind = rng.integers(3)
        if kind == 0:
            r = m(rng.uniform(0.3, 0.45))
            cv2.circle(img, (cx, cy), r, (60, 60, 60), -1, cv2.LINE_AA)
            for a in range(-r, r, max(2, m(0.06))):
                cv2.line(img, (cx + a, cy - r), (cx + a, cy + r), (95, 95, 95), 1)
            cv2.circle(img, (cx, cy), r, (40, 40, 40), 2, cv2.LINE_AA)
        elif kind == 1:
            s = m(rng.uniform(0.6, 1.2))
            cv2.rectangle(img, (cx, cy), (cx + s, cy + s), (50, 55, 60), -1)
            for a in range(0, s, max(2, m(0.08))):
                cv2.line(img, (cx + a, cy), (cx + a, cy + s), (110, 110, 110), 1)
        else:
            _text(img, rng, _random_word(rng, 2, 5), (cx, cy, cx + m(2.0), cy + m(0.5)),
                  _hsv(rng, (0, 1), (0.5, 1), (0.7, 1)))
    _stains(img, rng, int(w_px * h_px / (rho * rho) / 6), max(4, m(0.7)))
    return img, np.zeros((h_px, w_px), np.uint8)


def _block_texture(rng, w_px: int, h_px: int, rho: float):
    """Kiosks, pedestals, shelters, parked vans: panels, posters, text."""
    m = lambda metres: int(round(metres * rho))  # noqa: E731
    color = np.asarray(_hsv(rng, (0, 1), (0.1, 0.7), (0.3, 0.9)), np.float32) / 255
    values, joints = _bond(rng, h_px, w_px, rng.uniform(0.5, 1.5) * rho,
                           rng.uniform(0.5, 1.5) * rho, max(1, m(0.02)), stagger=0.0)
    noise = _fractal(rng, h_px, w_px, (4, m(1)))
    base = color[None, None, :] * (1 + 0.1 * values + 0.08 * noise)[..., None]
    base[joints] *= 0.6
    img = _finish(base, rng, rho)
    for _ in range(int(rng.integers(1, 4))):
        pw = min(w_px / rho * 0.8, rng.uniform(0.4, 1.2))
        ph = min(h_px / rho * 0.8, rng.uniform(0.4, 1.2))
        px = m(rng.uniform(0, w_px / rho - pw))
        py = m(rng.uniform(0, h_px / rho - ph))
        _poster(img, rng, (px, py, px + m(pw), py + m(ph)))
    _graffiti(img, rng, (0, 0, w_px, h_px), m(0.8))
    emis = np.zeros((h_px, w_px), np.uint8)
    if rng.random() < 0.5:
        emis[:] = int(255 * rng.uniform(0.1, 0.3))
    return img, emis


def _street_ground_texture(rng, w_px, h_px, rho, x0, y1, centre, half_road, half_street):
    """Road (asphalt, lane markings, crossings) between pavements along a curved centre line.

    Texel (i, j) is at world (x0 + (j + 0.5) / rho, y1 - (i + 0.5) / rho).
    """
    xs = x0 + (np.arange(w_px, dtype=np.float32) + 0.5) / rho
    ys = y1 - (np.arange(h_px, dtype=np.float32) + 0.5) / rho
    lateral = ys[:, None] - centre(xs)[None, :]          # signed distance to the centre line
    road = np.abs(lateral) < half_road
    asphalt = _fractal(rng, h_px, w_px, (1, 2, 6, int(rho * 2)), beta=0.7)
    color = np.where(road[..., None], _bgr(0.22, 0.22, 0.24)[None, None, :],
                     _bgr(0.55, 0.52, 0.47)[None, None, :])
    values, joints = _bond(rng, h_px, w_px, 0.5 * rho, 0.5 * rho, 1)
    pave = 1 + 0.1 * values + 0.06 * asphalt
    pave = np.where(joints, 0.6, pave)
    factor = np.where(road, 1 + 0.18 * asphalt, pave)
    patches = _fractal(rng, h_px, w_px, (int(rho * 1.5), int(rho * 5)))
    factor = factor * np.where(road, 1 + 0.12 * np.clip(patches, -1.5, 1.5), 1.0)
    base = color * factor[..., None]
    white = (np.abs(lateral) < 0.07) & ((xs[None, :] % 6.0) < 3.0)        # dashed centre line
    white |= np.abs(np.abs(lateral) - (half_road - 0.35)) < 0.08        # edge lines
    for xc in rng.uniform(xs[0] + 10, xs[-1] - 10, 3):                  # zebra crossings
        white |= (np.abs(xs[None, :] - xc) < 2.0) & ((lateral % 1.0) < 0.5) & road
    base[white] = _bgr(0.85, 0.85, 0.82)
    curb = np.abs(np.abs(lateral) - half_road) < 0.12
    base[curb] = _bgr(0.7, 0.7, 0.68)
    img = _finish(base, rng, rho, grain=0.06)
    for xc in rng.uniform(xs[0], xs[-1], int((xs[-1] - xs[0]) / 8)):    # manholes, cracks, text
        side = rng.uniform(-half_street + 0.5, half_street - 0.5)
        cx = int((xc - x0) * rho)
        cy = int((y1 - (centre(np.float32(xc)) + side)) * rho)
        kind = rng.integers(3)
        if kind == 0:
            r = int(0.35 * rho)
            cv2.circle(img, (cx, cy), r, (50, 50, 55), -1, cv2.LINE_AA)
            cv2.circle(img, (cx, cy), r, (30, 30, 30), 2, cv2.LINE_AA)
            cv2.line(img, (cx - r, cy), (cx + r, cy), (80, 80, 80), 2)
        elif kind == 1:
            pts = np.cumsum(rng.normal(0, 0.4 * rho, (6, 2)), 0) + (cx, cy)
            cv2.polylines(img, [pts.astype(np.int32)], False, (25, 25, 25), 1, cv2.LINE_AA)
        else:
            _text(img, rng, _random_word(rng, 2, 4),
                  (cx, cy, cx + int(2.5 * rho), cy + int(1.0 * rho)), (215, 215, 215))
    _stains(img, rng, int(w_px * h_px / (rho * rho) / 10), int(0.8 * rho))
    return img, np.zeros((h_px, w_px), np.uint8)


def _storefront_template(rng, w_px, h_px, rho):
    """A mall shop: sign band with the shop's name, display window, door, frame."""
    m = lambda metres: int(round(metres * rho))  # noqa: E731
    h_m, w_m = h_px / rho, w_px / rho
    wall = np.asarray(_hsv(rng, (0, 1), (0, 0.15), (0.75, 0.95)), np.float32) / 255
    base = wall[None, None, :] * (1 + 0.04 * _fractal(rng, h_px, w_px, (4, m(1))))[..., None]
    img = _finish(base, rng, rho, grain=0.03)
    emis = np.zeros((h_px, w_px), np.uint8)
    band_top, band_bottom = m(0.3), m(rng.uniform(1.0, 1.3))
    brand = _hsv(rng, (0, 1), (0.5, 1), (0.3, 0.9))
    cv2.rectangle(img, (m(0.1), band_top), (w_px - m(0.1), band_bottom), brand, -1)
    logo_r = (band_bottom - band_top) // 3
    logo = (m(0.6), (band_top + band_bottom) // 2)
    cv2.circle(img, logo, logo_r, (255, 255, 255), -1, cv2.LINE_AA)
    cv2.circle(img, logo, logo_r // 2, brand, -1, cv2.LINE_AA)
    _text(img, rng, _random_word(rng, 4, 8), (m(1.1), band_top + 4, w_px - m(0.3), band_bottom - 4),
          (255, 255, 255), emis, 255)
    glass_top = band_bottom + m(0.15)
    frame = _hsv(rng, (0, 1), (0, 0.3), (0.1, 0.5))
    cv2.rectangle(img, (m(0.1), glass_top), (w_px - m(0.1), h_px), frame, -1)
    inner = (m(0.18), glass_top + m(0.08), w_px - m(0.18), h_px - m(0.05))
    cv2.rectangle(img, inner[:2], inner[2:], _hsv(rng, (0, 1), (0, 0.3), (0.5, 0.85)), -1)
    door_x = m(rng.uniform(0.4, w_m - 1.8))
    shelves = int(rng.integers(3, 6))
    for k in range(shelves):   # shelves of goods
        sy = glass_top + m(0.4) + k * (h_px - glass_top - m(0.6)) // shelves
        cv2.line(img, (inner[0], sy), (inner[2], sy), (90, 90, 90), max(1, m(0.03)))
        x = inner[0] + m(0.05)
        while x < inner[2] - m(0.2):
            gw = m(rng.uniform(0.08, 0.35))
            gh = m(rng.uniform(0.1, 0.35))
            color = _hsv(rng, (0, 1), (0.3, 1), (0.3, 1))
            if rng.random() < 0.7:
                cv2.rectangle(img, (x, sy - gh), (x + gw, sy - 1), color, -1)
            else:
                cv2.circle(img, (x + gw // 2, sy - gw // 2), gw // 2, color, -1, cv2.LINE_AA)
            x += gw + m(rng.uniform(0.02, 0.1))
    for _ in range(int(rng.integers(1, 3))):   # mannequins
        mx = int(rng.uniform(inner[0] + m(0.3), inner[2] - m(0.3)))
        cv2.ellipse(img, (mx, h_px - m(0.9)), (m(0.2), m(0.55)), 0, 0, 360,
                    _hsv(rng, (0, 1), (0.3, 0.9), (0.3, 0.9)), -1, cv2.LINE_AA)
        cv2.circle(img, (mx, h_px - m(1.6)), m(0.11), (200, 200, 210), -1, cv2.LINE_AA)
    cv2.rectangle(img, (door_x, glass_top + m(0.1)), (door_x + m(1.4), h_px),
                  _hsv(rng, (0, 1), (0, 0.2), (0.15, 0.35)), -1)
    cv2.rectangle(img, (door_x, glass_top + m(0.1)), (door_x + m(1.4), h_px), frame,
                  max(2, m(0.05)))
    _poster(img, rng, (inner[2] - m(1.0), glass_top + m(0.3), inner[2] - m(0.2),
                       glass_top + m(1.3)))
    _text(img, rng, _random_word(rng, 3, 5), (inner[0] + m(0.1), h_px - m(0.5), inner[0] + m(1.3),
          h_px - m(0.15)), (0, 0, 230))
    return img, emis


def _vary(rng, texture: np.ndarray, rho: float) -> np.ndarray:
    """A storefront instance: the template with a colour tint, lighting gradient, stickers."""
    h, w = texture.shape[:2]
    tint = (1 + 0.04 * rng.standard_normal(3)).astype(np.float32)
    ramp = np.linspace(1 - 0.06 * rng.random(), 1 + 0.06 * rng.random(), w, dtype=np.float32)
    out = np.clip(texture.astype(np.float32) * tint[None, None, :] * ramp[None, :, None], 0, 255)
    out = out.astype(np.uint8)
    for _ in range(int(rng.integers(0, 3))):
        sx, sy = int(rng.uniform(0, w - 0.3 * rho)), int(rng.uniform(h * 0.4, h - 0.3 * rho))
        cv2.rectangle(out, (sx, sy), (sx + int(0.15 * rho), sy + int(0.1 * rho)),
                      _hsv(rng, (0, 1), (0.5, 1), (0.6, 1)), -1)
    return out


def _pillar_texture(rng, w_px, h_px, rho):
    """Wall between shops: marble-like panels with distinct signs (the only unique cues)."""
    m = lambda metres: int(round(metres * rho))  # noqa: E731
    color = np.asarray(_hsv(rng, (0, 1), (0, 0.25), (0.5, 0.9)), np.float32) / 255
    veins = np.abs(_fractal(rng, h_px, w_px, (m(0.1), m(0.4), m(1.2))))
    base = color[None, None, :] * (0.85 + 0.25 * np.clip(veins, 0, 2) / 2)[..., None]
    values, joints = _bond(rng, h_px, w_px, w_px, 0.6 * rho, max(1, m(0.01)), stagger=0.0)
    base *= (1 + 0.05 * values)[..., None]
    base[joints] *= 0.7
    img = _finish(base, rng, rho)
    for _ in range(int(rng.integers(1, 3))):
        ph = rng.uniform(0.4, 0.9)
        py = m(rng.uniform(1.0, h_px / rho - ph - 0.2))
        _poster(img, rng, (m(0.05), py, w_px - m(0.05), py + m(ph)))
    if rng.random() < 0.4:   # fire extinguisher / hydrant box
        cv2.rectangle(img, (w_px // 3, h_px - m(0.9)), (2 * w_px // 3, h_px - m(0.4)),
                      (20, 20, 200), -1)
    return img, np.zeros((h_px, w_px), np.uint8)


def _tile_texture(rng, w_px, h_px, rho, tile=0.6, ceiling=False):
    """Floor tiles (two-tone, regular) or ceiling panels with light panels."""
    t = tile * rho
    jy, jx = np.arange(h_px) // t, np.arange(w_px) // t
    checker = ((jy[:, None] + jx[None, :]) % 2).astype(np.float32)
    values, joints = _bond(rng, h_px, w_px, t, t, max(1, int(0.008 * rho)), stagger=0.0)
    c0 = np.asarray(_hsv(rng, (0, 1), (0, 0.2), (0.6, 0.9)), np.float32) / 255
    c1 = c0 * rng.uniform(0.75, 0.9)
    base = c0 * (1 - checker[..., None]) + c1 * checker[..., None]
    base = base * (1 + 0.04 * values + 0.05 * _fractal(rng, h_px, w_px, (4, int(t))))[..., None]
    base[joints] *= 0.6
    img = _finish(base, rng, rho, grain=0.04)
    emis = np.zeros((h_px, w_px), np.uint8)
    if ceiling:
        for yy in range(int(t), h_px - int(t), int(4 * t)):
            for xx in range(int(t), w_px - int(t), int(4 * t)):
                cv2.rectangle(img, (xx, yy), (xx + int(t), yy + int(t)), (250, 250, 250), -1)
                emis[yy:yy + int(t), xx:xx + int(t)] = 255
    else:
        _stains(img, rng, int(w_px * h_px / (rho * rho) / 3), int(0.3 * rho))
    return img, emis


def _advert_texture(rng, w_px, h_px, rho):
    """End walls: large adverts and signs, unique in the scene."""
    img, emis = _pillar_texture(rng, w_px, h_px, rho)
    for _ in range(int(rng.integers(2, 5))):
        pw, ph = rng.uniform(1.0, 2.5), rng.uniform(0.8, 2.0)
        px = int(rng.uniform(0, w_px - pw * rho))
        py = int(rng.uniform(0, h_px - ph * rho))
        _poster(img, rng, (px, py, px + int(pw * rho), py + int(ph * rho)))
    return img, emis


# -- geometry helpers ----------------------------------------------------------------------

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


def _build_handheld(seed: int) -> Scene:
    rng = np.random.default_rng([seed, 0, 0])
    builder = _Builder(rng)
    half = HANDHELD_HALF
    rho_facade, rho_ground = 48.0, 40.0
    centres = [i * HANDHELD_PITCH for i in range(HANDHELD_SQUARES)]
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


def _build_driving(seed: int) -> Scene:
    rng = np.random.default_rng([seed, 1, 0])
    builder = _Builder(rng)
    length, half_street, half_road = STREET_LENGTH, 8.0, 5.0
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


def _build_indoor(seed: int) -> Scene:
    rng = np.random.default_rng([seed, 2, 0])
    builder = _Builder(rng)
    length, half_width, height = 60.0, 3.5, 4.2
    rho_wall, rho_floor = 90.0, 50.0
    shop_w = 5.4
    templates = [_storefront_template(np.random.default_rng(rng.integers(2 ** 63)),
                                      *_tex_size(shop_w, height, rho_wall), rho_wall)
                 for _ in range(3)]
    for side in (1, -1):
        x = 0.0
        previous = -1
        while x < length - 0.01:
            pillar_w = min(rng.uniform(0.8, 1.6), length - x)
            for w, is_shop in ((pillar_w, False), (shop_w, True)):
                w = min(w, length - x)
                if w < 0.2:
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


def build_scene(kind: str, seed: int = 0) -> Scene:
    """The geometry, textures, surface points and lighting of a scene kind (deterministic)."""
    if kind not in SCENE_KINDS:
        raise ValueError(f"kind: unknown synthetic scene kind {kind!r}; expected one of "
                         f"{', '.join(SCENE_KINDS)}")
    _check_seed(seed)
    return _BUILDERS[kind](int(seed))


# -- rendering -----------------------------------------------------------------------------

def _clip_bbox(corners_cam: np.ndarray, K: np.ndarray, width: int, height: int):
    """Pixel bounding box (x0, x1, y0, y1) of a rectangle clipped to z >= NEAR, or None."""
    poly = []
    for i in range(4):
        p, q = corners_cam[i], corners_cam[(i + 1) % 4]
        if p[2] >= NEAR:
            poly.append(p)
        if (p[2] >= NEAR) != (q[2] >= NEAR):
            poly.append(p + (NEAR - p[2]) / (q[2] - p[2]) * (q - p))
    if not poly:
        return None
    poly = np.array(poly)
    u = K[0, 0] * poly[:, 0] / poly[:, 2] + K[0, 2]
    v = K[1, 1] * poly[:, 1] / poly[:, 2] + K[1, 2]
    x0 = max(0, int(math.floor(u.min() - 0.5)) - 1)
    x1 = min(width, int(math.ceil(u.max() - 0.5)) + 2)
    y0 = max(0, int(math.floor(v.min() - 0.5)) - 1)
    y1 = min(height, int(math.ceil(v.max() - 0.5)) + 2)
    if x0 >= x1 or y0 >= y1:
        return None
    return x0, x1, y0, y1


@dataclass
class _Trace:
    depth: np.ndarray       # (H, W) float32, inf where nothing
    ids: np.ndarray         # (H, W) int32, -1 where nothing
    drawn: np.ndarray       # rectangles that are front-facing and inside the frustum
    center: np.ndarray
    X: np.ndarray           # (W,) normalised image coordinates of pixel centres
    Y: np.ndarray           # (H,)


def _trace(scene: Scene, K, R, t, width, height) -> _Trace:
    R = np.asarray(R, float)
    t = np.asarray(t, float)
    center = -R.T @ t
    X = ((np.arange(width) + 0.5 - K[0, 2]) / K[0, 0]).astype(np.float32)
    Y = ((np.arange(height) + 0.5 - K[1, 2]) / K[1, 1]).astype(np.float32)
    rel = center - scene.origin
    s = -(scene.normal * rel).sum(1)           # n . (O - c): negative on the front side
    a0 = (scene.axis_u * rel).sum(1)
    b0 = (scene.axis_v * rel).sum(1)
    nc = (scene.normal @ R.T).astype(np.float32)
    uc = (scene.axis_u @ R.T).astype(np.float32)
    vc = (scene.axis_v @ R.T).astype(np.float32)
    corners_cam = _corners(scene) @ R.T + t
    depth = np.full((height, width), np.inf, np.float32)
    ids = np.full((height, width), -1, np.int32)
    drawn = []
    for q in np.flatnonzero(s < -1e-9):
        box = _clip_bbox(corners_cam[q], K, width, height)
        if box is None:
            continue
        drawn.append(q)
        x0, x1, y0, y1 = box
        xs, ys = X[x0:x1][None, :], Y[y0:y1][:, None]
        denom = nc[q, 0] * xs + nc[q, 1] * ys + nc[q, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.float32(s[q]) / denom
        a = np.float32(a0[q]) + z * (uc[q, 0] * xs + uc[q, 1] * ys + uc[q, 2])
        b = np.float32(b0[q]) + z * (vc[q, 0] * xs + vc[q, 1] * ys + vc[q, 2])
        zbuf = depth[y0:y1, x0:x1]
        hit = (denom < 0) & (z > NEAR) & (z < zbuf)
        hit &= (a >= 0) & (a <= scene.size[q, 0]) & (b >= 0) & (b <= scene.size[q, 1])
        zbuf[hit] = z[hit]
        ids[y0:y1, x0:x1][hit] = q
    return _Trace(depth, ids, np.array(drawn, np.int64), center, X, Y)


# sRGB (0..255, in quarter steps after blending) -> linear
_BLEND_TO_LINEAR = ((np.arange(1021, dtype=np.float64) / 1020.0) ** 2.2).astype(np.float32)


def _sample_atlas(scene: Scene, x_atlas, y_atlas, level_f):
    """Trilinear samples of the atlas at level-0 atlas coordinates (N,): (N, 3) linear albedo
    (BGR) and (N,) emissive in 0..1. Coordinates must keep 2**floor(level) texels off the edges
    of their texture so that no sample reaches a neighbouring texture."""
    top = MIP_LEVELS - 1
    level0 = np.minimum(level_f.astype(np.int32), top)
    frac = level_f - level0
    blended = np.empty((len(x_atlas), 4), np.float32)

    def fetch(level, x, y):
        scale = np.float32(1.0 / (1 << level))
        n, cols = len(x), 1024
        rows = -(-n // cols)
        mx = np.zeros(rows * cols, np.float32)
        my = np.zeros(rows * cols, np.float32)
        np.multiply(x, scale, out=mx[:n])
        np.multiply(y, scale, out=my[:n])
        mx -= np.float32(0.5)
        my -= np.float32(0.5)
        texels = cv2.remap(scene.atlas[level], mx.reshape(rows, cols), my.reshape(rows, cols),
                           cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return texels.reshape(-1, 4)[:n].astype(np.float32)

    for level in range(MIP_LEVELS):
        sel = np.flatnonzero(level0 == level)
        if not len(sel):
            continue
        x, y = x_atlas[sel], y_atlas[sel]
        lo = fetch(level, x, y)
        if level < top:
            # Blending in sRGB rather than linear: invisible at these mip steps, much cheaper.
            lo += frac[sel][:, None] * (fetch(level + 1, x, y) - lo)
        blended[sel] = lo
    albedo = _BLEND_TO_LINEAR[(blended[:, :3] * 4.0 + 0.5).astype(np.int32)]
    return albedo, blended[:, 3] * np.float32(1 / 255)


def _lights_for(lighting: Lighting, center, R):
    lights = list(lighting.lights)
    if lighting.headlights:
        forward = R[2].copy()
        forward[2] = 0
        forward /= np.linalg.norm(forward) + 1e-12
        right = np.array([forward[1], -forward[0], 0.0])
        spot = forward + np.array([0, 0, -0.08])
        spot /= np.linalg.norm(spot)
        for side in (-0.7, 0.7):
            pos = center + 1.5 * forward + side * right
            pos[2] = 0.7
            lights.append(Light(pos, _bgr(1.0, 0.95, 0.85) * 60.0, spot, 8.0))
    if len(lights) > lighting.max_lights:
        distance = [np.linalg.norm(light.position - center) for light in lights]
        lights = [lights[i] for i in np.argsort(distance, kind="stable")[:lighting.max_lights]]
    return lights


def render(scene: Scene, K, R, t, width: int, height: int, condition: str = "day", rng=None):
    """Render a view: (image uint8 (H, W, 3) BGR, depth float32 (H, W), inf where nothing).

    K: 3x3 pinhole calibration (COLMAP convention); R, t: world-to-camera. The depth is the
    camera z of the surface seen at each pixel centre. ``rng`` draws the per-image exposure,
    white balance and sensor noise (a fixed generator when None).
    """
    image, trace = _render(scene, K, R, t, width, height, condition, rng)
    return image, trace.depth


def _render(scene: Scene, K, R, t, width, height, condition, rng):
    if condition not in scene.lighting:
        raise ValueError(f"condition: scene {scene.kind!r} has no lighting {condition!r}; it has "
                         f"{', '.join(scene.lighting)}")
    rng = np.random.default_rng(0) if rng is None else rng
    K = np.asarray(K, float)
    R = np.asarray(R, float)
    lighting = scene.lighting[condition]
    trace = _trace(scene, K, R, t, width, height)
    # Per-pixel arrays in image order over all pixels; pixels that see nothing get dummy
    # texture coordinates and are overwritten by the sky at the end.
    flat_ids = trace.ids.ravel()
    z = trace.depth.ravel()
    n_pix = width * height
    x_atlas = np.zeros(n_pix, np.float32)
    y_atlas = np.zeros(n_pix, np.float32)
    level = np.zeros(n_pix, np.float32)
    xs = np.broadcast_to(trace.X[None, :], (height, width)).ravel()
    ys = np.broadcast_to(trace.Y[:, None], (height, width)).ravel()
    rel = trace.center - scene.origin
    a0 = (scene.axis_u * rel).sum(1)
    b0 = (scene.axis_v * rel).sum(1)
    nc = (scene.normal @ R.T).astype(np.float32)
    uc = (scene.axis_u @ R.T).astype(np.float32)
    vc = (scene.axis_v @ R.T).astype(np.float32)
    plane_distance = np.abs((scene.normal * rel).sum(1))
    inv_f = np.float32(1.0 / math.sqrt(K[0, 0] * K[1, 1]))
    for q in trace.drawn:
        # Per rectangle, every coefficient is a scalar: no per-pixel gathers.
        sel = np.flatnonzero(flat_ids == q)
        if not len(sel):
            continue
        x, y, zq = xs[sel], ys[sel], z[sel]
        rho_u = np.float32(scene.tex_rect[q, 2] / scene.size[q, 0])
        rho_v = np.float32(scene.tex_rect[q, 3] / scene.size[q, 1])
        u = (np.float32(a0[q]) + zq * (uc[q, 0] * x + uc[q, 1] * y + uc[q, 2])) * rho_u
        v = (np.float32(b0[q]) + zq * (vc[q, 0] * x + vc[q, 1] * y + vc[q, 2])) * rho_v
        # Texel footprint of a pixel: the plane's texture mapping has Jacobian determinant
        # rho^2 z^3 / (f^2 d) (d: distance to the plane); its long axis is longer by
        # 1/sqrt(cos) of the incidence angle. Between the two, grazing surfaces neither alias
        # nor blur away.
        cos_incidence = np.abs(nc[q, 0] * x + nc[q, 1] * y + nc[q, 2]) / np.sqrt(x * x + y * y + 1)
        iso = np.float32(math.sqrt(rho_u * rho_v / plane_distance[q])) * inv_f * zq * np.sqrt(zq)
        stretch = np.float32(1 / 3) / np.sqrt(np.maximum(cos_incidence, np.float32(1e-4)))
        footprint = iso * np.maximum(stretch, np.float32(1.0))
        lvl = np.clip(np.log2(np.maximum(footprint, np.float32(1e-6))), 0, MIP_LEVELS - 1)
        level[sel] = lvl
        margin = np.exp2(np.minimum(np.floor(lvl), MIP_LEVELS - 2))
        x0, y0, w_px, h_px = (np.float32(c) for c in scene.tex_rect[q])
        x_atlas[sel] = x0 + np.clip(u, margin, w_px - margin)
        y_atlas[sel] = y0 + np.clip(v, margin, h_px - margin)
    albedo, emissive = _sample_atlas(scene, x_atlas, y_atlas, level)

    per_quad = np.broadcast_to(lighting.ambient, (scene.n_quads + 1, 3)).astype(np.float32)
    if lighting.sun_direction is not None:
        sun = np.maximum(scene.normal @ lighting.sun_direction, 0)[:, None] * lighting.sun_color
        per_quad[:-1] += sun.astype(np.float32)
    irradiance = per_quad[flat_ids]          # id -1 takes the spare last row
    lights = _lights_for(lighting, trace.center, R)
    if lights:
        rt = R.T.astype(np.float32)
        c = trace.center.astype(np.float32)
        finite = np.where(flat_ids >= 0, z, np.float32(0))
        px = c[0] + finite * (rt[0, 0] * xs + rt[0, 1] * ys + rt[0, 2])
        py = c[1] + finite * (rt[1, 0] * xs + rt[1, 1] * ys + rt[1, 2])
        pz = c[2] + finite * (rt[2, 0] * xs + rt[2, 1] * ys + rt[2, 2])
        normal = np.vstack([scene.normal, np.zeros((1, 3))]).astype(np.float32)
        nx, ny, nz = normal[flat_ids, 0], normal[flat_ids, 1], normal[flat_ids, 2]
        falloff = np.empty((len(lights), n_pix), np.float32)
        lx, ly, lz = (np.empty(n_pix, np.float32) for _ in range(3))
        d2, tmp = np.empty(n_pix, np.float32), np.empty(n_pix, np.float32)
        for k, light in enumerate(lights):
            lp = light.position.astype(np.float32)
            np.subtract(lp[0], px, out=lx)
            np.subtract(lp[1], py, out=ly)
            np.subtract(lp[2], pz, out=lz)
            np.multiply(lx, lx, out=d2)
            d2 += ly * ly
            d2 += lz * lz
            inv = np.sqrt(d2)
            inv += np.float32(1e-6)
            np.reciprocal(inv, out=inv)
            out = falloff[k]
            np.multiply(nx, lx, out=out)          # cosine of incidence times distance ...
            np.multiply(ny, ly, out=tmp)
            out += tmp
            np.multiply(nz, lz, out=tmp)
            out += tmp
            out *= inv                            # ... over the distance
            np.maximum(out, 0, out=out)
            d2 += np.float32(1.0)                 # inverse square, softened within a metre
            out /= d2
            if light.direction is not None:       # a spot: cos^exponent of the off-axis angle
                dvec = light.direction.astype(np.float32)
                along = lx * -dvec[0]
                along -= ly * dvec[1]
                along -= lz * dvec[2]
                along *= inv
                np.maximum(along, 0, out=along)
                out *= along ** np.float32(light.exponent)
        # Accumulated without BLAS: a large OpenBLAS product leaves its worker threads
        # spinning, which costs more than the product on a busy machine.
        for channel in range(3):
            total = falloff[0] * np.float32(lights[0].color[channel])
            for k in range(1, len(lights)):
                total += falloff[k] * np.float32(lights[k].color[channel])
            irradiance[:, channel] += total
    linear = albedo * irradiance
    if lighting.emissive_color.any():
        # A lit window shows what is behind it (curtains, goods) lit from inside.
        lit = np.flatnonzero(emissive > 0)
        glow = np.float32(0.3) + np.float32(2.0) * albedo[lit]
        glow *= emissive[lit, None] * lighting.emissive_color.astype(np.float32)[None, :]
        linear[lit] += glow
    sky = np.flatnonzero(flat_ids < 0)
    if len(sky):
        if lighting.sky_horizon is not None:
            sx, sy = xs[sky], ys[sky]
            up = R[0, 2] * sx + R[1, 2] * sy + R[2, 2]
            elevation = np.clip(up / np.sqrt(sx * sx + sy * sy + 1), 0, 1) ** 0.6
            linear[sky] = (lighting.sky_horizon[None, :] * (1 - elevation[:, None])
                           + lighting.sky_zenith[None, :] * elevation[:, None])
        else:
            linear[sky] = 0.0
    exposure = lighting.exposure * 2.0 ** (lighting.exposure_jitter * rng.standard_normal())
    balance = 1 + lighting.white_balance_jitter * rng.standard_normal(3)
    linear *= (exposure * balance).astype(np.float32)[None, :]
    if lighting.filmic:
        # A toe (black level) and a soft shoulder: dark surroundings stay dark, lamps' hot
        # spots and lit windows roll off instead of clipping.
        linear = 1.0 - np.exp(-np.maximum(linear - np.float32(0.002), 0) * np.float32(1.2))
    noise_std = np.sqrt(lighting.shot_noise * np.maximum(linear, 0) + lighting.read_noise ** 2)
    # Uniform noise of the same standard deviation: as good as Gaussian at these levels, and
    # several times cheaper to draw.
    noise = rng.random(linear.shape, dtype=np.float32) - np.float32(0.5)
    noise *= noise_std
    linear += noise * np.float32(math.sqrt(12.0))
    np.clip(linear, 0, 1, out=linear)
    encoded = _ENCODE[lighting.gamma][(linear * 4095.0 + 0.5).astype(np.int32)]
    return encoded.reshape(height, width, 3), trace


_ENCODE = {g: np.round(255.0 * (np.arange(4096) / 4095.0) ** (1.0 / g)).astype(np.uint8)
           for g in (2.2, 2.4)}


# -- exact visibility ----------------------------------------------------------------------


def visible_points(scene: Scene, K, R, t, width: int, height: int, depth: np.ndarray,
                   drawn: np.ndarray | None = None, max_range: float = math.inf,
                   max_incidence: float = 90.0):
    """Ids and pixel coordinates (COLMAP convention) of the surface points a view observes.

    A point is observed iff it projects inside the image, in front of the camera, on the front
    side of its rectangle, within ``max_range`` metres and ``max_incidence`` degrees of
    incidence, no rectangle lies between it and the camera centre, and ``depth`` at its pixel
    agrees with its depth to DEPTH_TOLERANCE (which removes points under occluders drawn into
    ``depth`` and points on silhouette pixels). The defaults (no range limit, 90 degrees) give
    plain visibility; generate_scene passes the scene kind's observation limits.
    """
    K, R, t = np.asarray(K, float), np.asarray(R, float), np.asarray(t, float)
    center = -R.T @ t
    cam = np.einsum("pk,jk->pj", scene.points, R) + t    # einsum: no BLAS threads (see above)
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * cam[:, 0] / z + K[0, 2]
        v = K[1, 1] * cam[:, 1] / z + K[1, 2]
    to_camera = center - scene.points
    distance = np.linalg.norm(to_camera, axis=1)
    cos_incidence = ((to_camera * scene.normal[scene.point_quad]).sum(1)
                     / np.maximum(distance, 1e-12))
    facing = cos_incidence > max(math.cos(math.radians(max_incidence)), 0.0)
    cand = np.flatnonzero((z > NEAR) & (u >= 0) & (u < width) & (v >= 0) & (v < height) & facing
                          & (distance <= max_range))
    if drawn is None:
        drawn = np.flatnonzero(((center - scene.origin) * scene.normal).sum(1) > 0)
    if len(cand) and len(drawn):
        p = scene.points[cand]
        ray = p - center                                   # tau in (0, 1) lies before the point
        n = scene.normal[drawn]
        num = ((scene.origin[drawn] - center) * n).sum(1)  # (Q,)
        den = np.einsum("mk,qk->mq", ray, n)               # (M, Q)
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = num[None, :] / den
        hit = center[None, None, :] + tau[..., None] * ray[:, None, :]
        rel = hit - scene.origin[drawn][None]
        a = (rel * scene.axis_u[drawn][None]).sum(2)
        b = (rel * scene.axis_v[drawn][None]).sum(2)
        blocked = (den < 0) & (tau > 1e-6) & (tau < 1 - 1e-6)
        blocked &= (a >= 0) & (a <= scene.size[drawn, 0][None]) & (b >= 0)
        blocked &= b <= scene.size[drawn, 1][None]
        blocked &= scene.point_quad[cand][:, None] != drawn[None, :]
        cand = cand[~blocked.any(1)]
    cols = np.floor(u[cand]).astype(np.int64)
    rows = np.floor(v[cand]).astype(np.int64)
    rendered = depth[rows, cols]
    agree = np.abs(rendered - z[cand]) <= DEPTH_TOLERANCE * z[cand]
    cand = cand[agree]
    return cand, np.stack([u[cand], v[cand]], 1)


# -- query degradations --------------------------------------------------------------------

def _person(canvas, mask, rng, center, up, scale):
    """A standing person (head, torso, legs, arms) drawn along the image direction ``up``."""
    right = np.array([-up[1], up[0]])
    angle = math.degrees(math.atan2(right[1], right[0]))

    def at(x_m, y_m):
        p = center + scale * (x_m * right + y_m * up)
        return (int(round(p[0])), int(round(p[1])))

    shirt = _hsv(rng, (0, 1), (0.2, 0.9), (0.2, 0.9))
    trousers = _hsv(rng, (0, 1), (0.1, 0.7), (0.1, 0.5))
    skin = _hsv(rng, (0.03, 0.1), (0.3, 0.6), (0.3, 0.9))
    parts = [
        ("ellipse", at(0, 0.5), (0.22, 0.36), shirt),
        ("line", at(-0.1, 0.15), at(-0.12, -0.85), 0.14, trousers),
        ("line", at(0.1, 0.15), at(0.12, -0.85), 0.14, trousers),
        ("line", at(-0.22, 0.75), at(-0.35 + rng.uniform(-0.1, 0.1), 0.05), 0.09, shirt),
        ("line", at(0.22, 0.75), at(0.35 + rng.uniform(-0.1, 0.1), 0.05), 0.09, shirt),
        ("ellipse", at(0, 0.98), (0.1, 0.13), skin),
    ]
    for part in parts:
        if part[0] == "ellipse":
            _, c, axes, color = part
            axes = (max(1, int(scale * axes[0])), max(1, int(scale * axes[1])))
            for target, value in ((canvas, color), (mask, 255)):
                cv2.ellipse(target, c, axes, angle, 0, 360, value, -1, cv2.LINE_8)
        else:
            _, p0, p1, width, color = part
            thickness = max(1, int(scale * width))
            for target, value in ((canvas, color), (mask, 255)):
                cv2.line(target, p0, p1, value, thickness, cv2.LINE_8)


def _add_occluders(image, depth, K, R, rng, count):
    """People and boards between the camera and the scene, drawn into image and depth.

    Each occluder is a fronto-parallel planar cut-out at camera depth d, so its exact depth is d
    wherever it covers a pixel; it stands upright in the world (drawn along the image direction
    of the world's up vector).
    """
    height, width = depth.shape
    f = K[0, 0]
    up_cam = np.asarray(R, float) @ np.array([0.0, 0.0, 1.0])
    norm = np.linalg.norm(up_cam[:2])
    up = up_cam[:2] / norm if norm > 1e-3 else np.array([0.0, -1.0])   # pixels, y down
    for _ in range(count):
        d = rng.uniform(1.0, 4.0)
        center = np.array([rng.uniform(0.1, 0.9) * width, rng.uniform(0.3, 0.9) * height])
        if rng.random() < 0.7:
            canvas = np.zeros_like(image)
            mask = np.zeros((height, width), np.uint8)
            _person(canvas, mask, rng, center, up, f / d)
        else:
            w_m, h_m = rng.uniform(0.4, 1.2), rng.uniform(0.5, 1.5)
            board = np.zeros((max(8, int(f * h_m / d)), max(8, int(f * w_m / d)), 3), np.uint8)
            _poster(board, rng, (0, 0, board.shape[1] - 1, board.shape[0] - 1))
            # getRotationMatrix2D turns the board's up (0, -1) into (-sin, -cos) of its angle.
            angle = math.degrees(math.atan2(-up[0], -up[1]))
            M = cv2.getRotationMatrix2D((board.shape[1] / 2, board.shape[0] / 2), angle, 1.0)
            M[:, 2] += center - np.array([board.shape[1] / 2, board.shape[0] / 2])
            canvas = cv2.warpAffine(board, M, (width, height), flags=cv2.INTER_LINEAR)
            mask = cv2.warpAffine(np.full(board.shape[:2], 255, np.uint8), M, (width, height),
                                  flags=cv2.INTER_NEAREST)
        shading = 1 + 0.15 * _fractal(rng, height, width, (3, 12))
        paint = (mask > 0) & (d < depth)
        image[paint] = np.clip(canvas[paint] * shading[paint][:, None], 0, 255).astype(np.uint8)
        depth[paint] = np.float32(d)
    return image, depth


def _degrade(image, rng):
    """Low-quality query: motion or defocus blur, exposure change, noise, strong compression."""
    img = image.astype(np.float32)
    if rng.random() < 0.6:
        length = int(rng.integers(3, 12))
        kernel = np.zeros((length, length), np.float32)
        angle = rng.uniform(0, math.pi)
        c = (length - 1) / 2
        dx, dy = math.cos(angle) * c, math.sin(angle) * c
        cv2.line(kernel, (int(round(c - dx)), int(round(c - dy))),
                 (int(round(c + dx)), int(round(c + dy))), 1.0, 1)
        img = cv2.filter2D(img, -1, kernel / kernel.sum())
    else:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.7, 1.8))
    gain = rng.uniform(0.75, 1.25)
    sigma = rng.uniform(2, 7)
    img = img * gain + rng.normal(0, sigma, img.shape).astype(np.float32)
    img = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    ok, buffer = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(30, 70))])
    return cv2.imdecode(buffer, cv2.IMREAD_COLOR)


# -- trajectories --------------------------------------------------------------------------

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


# -- generation ----------------------------------------------------------------------------

def view_rng(kind: str, seed: int, index: int) -> np.random.Generator:
    """The generator of the per-image randomness (exposure, noise, occluders, degradations) of
    view ``index`` (mapping views first, then queries in subset order), as generate_scene
    uses it: ``render(..., rng=view_rng(kind, seed, index))`` reproduces a mapping image."""
    return np.random.default_rng([int(seed), SCENE_KINDS.index(kind), 2, int(index)])


def _check_seed(seed):
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {seed!r}")


def _check_positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise ValueError(f"{name}: must be a positive integer, got {value!r}")


def _remove_stale(parent: Path, name: str) -> None:
    """Delete temporary folders of killed runs (their process is gone)."""
    for stale in parent.glob(f"{name}.tmp-*"):
        try:
            pid = int(stale.name.rsplit("-", 1)[1])
        except ValueError:
            continue
        alive = pid != os.getpid()
        if alive:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                alive = False
            except PermissionError:
                pass
        if not alive:
            shutil.rmtree(stale, ignore_errors=True)


def _write_keypoints(root: Path, keypoints: dict[str, np.ndarray]) -> None:
    folder = root / "reconstruction" / "keypoints" / "groundtruth"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "keypoints.txt").write_text(f"{HEADER}\n# name, dtype, dsize\n"
                                          "groundtruth, float32, 2\n", encoding="utf-8")
    for name, uv in keypoints.items():
        path = folder / f"{name}.kpt"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(np.ascontiguousarray(uv, dtype="<f4").tobytes())


def generate_scene(kind: str, out_dir, seed: int = 0, n_mapping: int = 100, n_query: int = 40,
                   width: int = 640, height: int = 480) -> dict:
    """Render a synthetic scene and write it as a benchmark dataset folder.

    ``out_dir/mapping`` and ``out_dir/query`` are kaptures (images, poses, exact visibility of
    the surface points as ``groundtruth`` observations and keypoints), ``out_dir/subsets/
    <subset>.txt`` list the query names of each subset. ``n_query`` is split evenly over the
    subsets. Returns a summary (counts, extent in metres, visible points per image, seconds).
    """
    if kind not in SCENE_KINDS:
        raise ValueError(f"kind: unknown synthetic scene kind {kind!r}; expected one of "
                         f"{', '.join(SCENE_KINDS)}")
    for name, value in (("n_mapping", n_mapping), ("n_query", n_query), ("width", width),
                        ("height", height)):
        _check_positive(name, value)
    _check_seed(seed)
    subsets = SUBSETS[kind]
    if n_query < len(subsets):
        raise ValueError(f"n_query: {n_query} queries cannot fill the {len(subsets)} subsets "
                         f"{subsets} of scene {kind!r}")
    if width < 16 or height < 16:
        raise ValueError(f"width, height: {width}x{height} is too small (16 pixels at least)")
    start = time.perf_counter()
    kind_index = SCENE_KINDS.index(kind)
    scene = build_scene(kind, seed)
    built = time.perf_counter()
    K = intrinsics(width, height)
    views = _VIEWS[kind](scene, np.random.default_rng([seed, kind_index, 1]), n_mapping, n_query)

    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(out_dir.parent, out_dir.name)
    tmp = out_dir.parent / f"{out_dir.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    camera = Camera("PINHOLE", width, height, (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    records = {"mapping": [], "query": []}
    poses = {"mapping": {}, "query": {}}
    observations = {"mapping": defaultdict(list), "query": defaultdict(list)}
    keypoints = {"mapping": {}, "query": {}}
    visible_counts = {"mapping": [], "query": []}
    subset_lists = {s: [] for s in subsets}
    try:
        for index, view in enumerate(views):
            # Render with exactly the rotation that the written quaternion encodes.
            qvec = rotation_to_quaternion(view.rotation)
            R = quaternion_to_rotation(qvec)
            t = -R @ view.center
            image_rng = view_rng(kind, seed, index)
            image, trace = _render(scene, K, R, t, width, height, view.condition, image_rng)
            depth = trace.depth
            if kind == "indoor" and view.role == "query":
                image, depth = _add_occluders(image, depth.copy(), K, R, image_rng,
                                              int(image_rng.integers(0, 4)))
                image = _degrade(image, image_rng)
            ids, uv = visible_points(scene, K, R, t, width, height, depth, trace.drawn,
                                     max_range=OBSERVATION_RANGE[kind],
                                     max_incidence=OBSERVATION_INCIDENCE[kind])
            role_root = tmp / view.role
            path = role_root / "sensors" / "records_data" / view.name
            path.parent.mkdir(parents=True, exist_ok=True)
            ok, buffer = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            if not ok:
                raise RuntimeError(f"{path}: JPEG encoding failed")
            path.write_bytes(buffer.tobytes())
            timestamp = len(records[view.role])
            records[view.role].append((timestamp, CAMERA_ID, view.name))
            poses[view.role][(timestamp, CAMERA_ID)] = tuple(qvec.tolist() + t.tolist())
            for feature_id, point in enumerate(ids.tolist()):
                observations[view.role][point].append((view.name, feature_id))
            keypoints[view.role][view.name] = uv
            visible_counts[view.role].append(len(ids))
            if view.subset is not None:
                subset_lists[view.subset].append(view.name)
        for role in ("mapping", "query"):
            role_root = tmp / role
            write_kapture(role_root, {CAMERA_ID: camera}, records[role], poses[role])
            write_observations(role_root, scene.points, observations[role])
            _write_keypoints(role_root, keypoints[role])
        for subset, names in subset_lists.items():
            atomic_write_text(tmp / "subsets" / f"{subset}.txt", "".join(f"{n}\n" for n in names))
        counts = {role: len(records[role]) for role in records}
        summary = {
            "kind": kind, "seed": int(seed), "width": width, "height": height,
            "focal_px": float(K[0, 0]), "n_mapping": counts["mapping"], "n_query": counts["query"],
            "queries_per_subset": {s: len(v) for s, v in subset_lists.items()},
            "n_points": int(len(scene.points)), "n_surfaces": scene.n_quads,
            "extent_m": round(scene_extent(scene), 3),
            "mean_visible_points_mapping": round(float(np.mean(visible_counts["mapping"])), 1),
            "mean_visible_points_query": round(float(np.mean(visible_counts["query"])), 1),
            "min_visible_points": int(min(min(v) for v in visible_counts.values())),
        }
        atomic_write_text(tmp / "scene.json", json.dumps(summary, indent=1, sort_keys=True) + "\n")
        replace_directory(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    end = time.perf_counter()
    summary.update({"seconds": round(end - start, 2), "seconds_build": round(built - start, 2)})
    return summary
