"""The scene representation of the synthetic datasets: textured rectangles, surface points,
lighting, and the constants every part of the generator shares."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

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

def _check_seed(seed):
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {seed!r}")


def _check_positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise ValueError(f"{name}: must be a positive integer, got {value!r}")
