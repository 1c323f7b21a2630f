"""Light levels between a scene's day and its night, and its queries rendered again at one.

``lighting_at(day, night, darkness)`` blends the two lightings of a scene kind that has both
(handheld, driving): darkness 0 is the day, 1 the night. Daylight (ambient, sun, sky) fades
linearly with the darkness while the night's light rises linearly (its ambient, the sky's
glow); street lamps, lit windows and (driving) headlights are switched on from darkness 0.5
on, as at dusk, when the camera also takes the night's response (gamma, filmic shoulder).
The exposure moves geometrically from the day's to the night's, as an auto-exposure does; the
sensor noise linearly.

``render_queries_at`` renders every query of a generated scene again from the same pose at a
darkness, with the same per-image random draws as ``generate_scene`` (exposure, white balance,
noise, and the indoor occluders): at darkness 0 a day query comes out byte-identical to the
generated one. The geometry does not change, so neither does the scene's exact visibility.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np

from ..geometry.rigid import quaternion_to_rotation, rotation_to_quaternion
from ..sweeps.levels import LIT_KINDS
from .generate import view_rng
from .layouts import build_scene
from .renderer import _render
from .scene import JPEG_QUALITY, SCENE_KINDS, Lighting, intrinsics
from .views import _VIEWS

# From this darkness on, the night's lamps, windows and camera response are on.
LAMPS_ON = 0.5


def _mix(a, b, w):
    if a is None and b is None:
        return None
    a = np.zeros(3, np.float32) if a is None else np.asarray(a, np.float32)
    b = np.zeros(3, np.float32) if b is None else np.asarray(b, np.float32)
    return (1.0 - w) * a + w * b


def lighting_at(day: Lighting, night: Lighting, darkness: float) -> Lighting:
    """The lighting at ``darkness`` in [0, 1] between ``day`` (0) and ``night`` (1)."""
    darkness = float(darkness)
    if not 0.0 <= darkness <= 1.0:
        raise ValueError(f"darkness {darkness!r} is outside [0, 1] (0 day, 1 night)")
    if darkness == 0.0:
        return day
    if darkness == 1.0:
        return night
    w = darkness
    lamps = w >= LAMPS_ON
    sun_color = None if day.sun_color is None else (1.0 - w) * np.asarray(day.sun_color,
                                                                            np.float32)
    return dataclasses.replace(
        day,
        ambient=_mix(day.ambient, night.ambient, w),
        sun_direction=day.sun_direction, sun_color=sun_color,
        lights=list(night.lights) if lamps else [],
        emissive_color=(np.asarray(night.emissive_color, np.float32) if lamps
                        else np.zeros(3, np.float32)),
        sky_horizon=_mix(day.sky_horizon, night.sky_horizon, w),
        sky_zenith=_mix(day.sky_zenith, night.sky_zenith, w),
        exposure=float(day.exposure ** (1.0 - w) * night.exposure ** w),
        exposure_jitter=(1.0 - w) * day.exposure_jitter + w * night.exposure_jitter,
        white_balance_jitter=(1.0 - w) * day.white_balance_jitter + w * night.white_balance_jitter,
        read_noise=(1.0 - w) * day.read_noise + w * night.read_noise,
        shot_noise=(1.0 - w) * day.shot_noise + w * night.shot_noise,
        gamma=night.gamma if lamps else day.gamma,
        filmic=night.filmic if lamps else day.filmic,
        headlights=night.headlights if lamps else False,
        max_lights=night.max_lights)


def render_queries_at(kind: str, out_dir, darkness: float, *, seed: int, n_mapping: int,
                      n_query: int, width: int, height: int, layout: dict | None = None
                      ) -> dict[str, str]:
    """Render the queries of the scene ``generate_scene(kind, seed=seed, ...)`` writes again at
    ``darkness``, as JPEGs under ``out_dir`` named as the scene's queries; returns query name ->
    file. The scene parameters must be the generated scene's, else the poses differ."""
    if kind not in LIT_KINDS:
        raise ValueError(f"scene {kind!r} has one lighting only; an illumination sweep needs "
                         f"a day and a night ({', '.join(LIT_KINDS)})")
    scene = build_scene(kind, seed, layout)
    K = intrinsics(width, height)
    views = _VIEWS[kind](scene, np.random.default_rng([seed, SCENE_KINDS.index(kind), 1]),
                         n_mapping, n_query)
    lighting = lighting_at(scene.lighting["day"], scene.lighting["night"], darkness)
    scene.lighting = {**scene.lighting, "sweep": lighting}
    out_dir = Path(out_dir)
    written = {}
    for index, view in enumerate(views):
        if view.role != "query":
            continue
        qvec = rotation_to_quaternion(view.rotation)
        R = quaternion_to_rotation(qvec)
        t = -R @ view.center
        rng = view_rng(kind, seed, index)
        # The indoor scene's occluders and degradations follow these draws in generate_scene;
        # it has no night (LIT_KINDS), so the render is all a query takes here.
        image, _trace = _render(scene, K, R, t, width, height, "sweep", rng)
        path = out_dir / view.name
        path.parent.mkdir(parents=True, exist_ok=True)
        ok, buffer = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            raise RuntimeError(f"{path}: JPEG encoding failed")
        path.write_bytes(buffer.tobytes())
        written[view.name] = str(path)
    return written
