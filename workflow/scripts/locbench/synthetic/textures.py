"""Procedural textures of the synthetic scenes (facades, paving, storefronts, tiles), drawn from
seeded generators."""
from __future__ import annotations

import colorsys

import cv2
import numpy as np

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
    w_m = w_px / rho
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
