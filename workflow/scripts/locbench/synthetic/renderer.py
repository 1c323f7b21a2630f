"""Rendering of a synthetic scene (exact ray-rectangle intersection, trilinear texture sampling,
lighting, sensor noise), its exact point visibility, and the degradations of indoor queries."""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .scene import DEPTH_TOLERANCE, MIP_LEVELS, NEAR, Light, Lighting, Scene, _corners
from .textures import _bgr, _fractal, _hsv, _poster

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
