"""Pictures of a tracking world and the agent's path (``render_mode="rgb_array"``; thesis Figures 4.3, 4.5).

Numpy only, so that rendering works in any process: the odour field as a
white-to-green background (trail concentration; plume log-rate), the trail's
centreline in red (with its breaks), the agent's path in black, the start as a
blue dot and the target as a red square. The frame covers the world and the
path with a margin, equal scale on both axes, north up.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from .render import segment_cells


def _frame(points: np.ndarray, size: int, margin: float = 12.0):
    lo = points.min(axis=0) - margin
    hi = points.max(axis=0) + margin
    span = float(max(hi - lo))
    centre = (lo + hi) / 2.0
    lo = centre - span / 2.0
    return lo, size / span


def _line(img, pts_px, colour, thick=1):
    h, w = img.shape[:2]
    lo = (thick - 1) // 2
    for (x0, y0), (x1, y1) in itertools.pairwise(pts_px):
        for cx, cy in segment_cells(x0, y0, x1, y1):
            r0, c0 = max(0, cy - lo), max(0, cx - lo)
            img[r0:max(r0, min(h, cy - lo + thick)), c0:max(c0, min(w, cx - lo + thick))] = colour


def _dot(img, x, y, r, colour, square=False):
    h, w = img.shape[:2]
    ys, xs = np.ogrid[:h, :w]
    mask = (np.maximum(abs(xs - x), abs(ys - y)) <= r) if square else ((xs - x) ** 2 + (ys - y) ** 2 <= r * r)
    img[mask] = colour


def draw_world(env, size: int = 480) -> np.ndarray:
    """An RGB picture of ``env``'s current world and path, ``size x size``."""
    path = np.asarray(env.path, dtype=np.float64)
    trail = getattr(env, "trail", None) if type(env).__name__ == "TrailEnv" else None
    anchors = [path, np.asarray([env.target])]
    if trail is not None:
        anchors.append(trail.centre)
    lo, scale = _frame(np.concatenate(anchors), size)

    # Pixel centres in world coordinates (row 0 = north edge).
    u = (np.arange(size) + 0.5) / scale
    gx, gy = np.meshgrid(lo[0] + u, lo[1] + size / scale - u)
    xy = np.stack([gx, gy], axis=-1)
    if trail is not None:
        field = trail.odour_field(xy)
    else:
        rate = env.plume.rate_field(xy)
        field = np.clip(np.log10(np.maximum(rate, 1e-6)) / 2.0 + 0.5, 0.0, 1.0)  # 0.1 .. 10 detections/step
    img = np.empty((size, size, 3), dtype=np.uint8)
    img[..., 0] = (255 * (1 - 0.75 * field)).astype(np.uint8)
    img[..., 1] = (255 * (1 - 0.25 * field)).astype(np.uint8)
    img[..., 2] = (255 * (1 - 0.75 * field)).astype(np.uint8)

    def px(p):
        p = np.atleast_2d(p)
        return np.stack([(p[:, 0] - lo[0]) * scale, (lo[1] + size / scale - p[:, 1]) * scale], axis=1)

    if trail is not None:
        _line(img, px(trail.centre[:: max(1, len(trail.centre) // 400)]), (200, 30, 30), thick=1)
    _line(img, px(path), (0, 0, 0), thick=2)
    (sx, sy), = px(path[:1])
    _dot(img, sx, sy, max(3, size // 80), (30, 60, 230))
    (tx, ty), = px(np.asarray([env.target]))
    _dot(img, tx, ty, max(2, math.ceil(env.target_radius * scale)), (220, 0, 0), square=True)
    return img
