"""Overlay images (no GUI): footprints drawn at their grasp pixels, rotated, coloured by score,
and colour maps for Q / O_Q heatmaps. Images are RGB uint8 (H, W, 3).
"""

from __future__ import annotations

import math
from typing import Sequence

import cv2
import numpy as np

from .footprints import place_cups
from .poses import Grasp

__all__ = ["heatmap", "base_image", "draw_grasps", "score_color"]


def heatmap(values: np.ndarray, vmin: float = 0.0, vmax: float = 1.0) -> np.ndarray:
    """A (H, W) map in [vmin, vmax] as an RGB turbo heatmap (uint8)."""
    x = np.clip((np.nan_to_num(values) - vmin) / max(vmax - vmin, 1e-9), 0, 1)
    bgr = cv2.applyColorMap((x * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def score_color(score: float) -> tuple[int, int, int]:
    """RGB colour of a score in [0, 1] on the viridis map (dark blue = low, yellow = high)."""
    v = np.array([[int(np.clip(score, 0, 1) * 255)]], np.uint8)
    b, g, r = cv2.applyColorMap(v, cv2.COLORMAP_VIRIDIS)[0, 0]
    return int(r), int(g), int(b)


def base_image(color: np.ndarray | None, depth_m: np.ndarray) -> np.ndarray:
    """The colour image, or a shaded depth image for depth-only scenes (RGB uint8)."""
    if color is not None:
        return color.copy()
    d = depth_m[depth_m > 0]
    lo, hi = (np.percentile(d, [2, 98]) if d.size else (0.0, 1.0))
    g = np.clip((hi - depth_m) / max(hi - lo, 1e-6), 0, 1)
    g = (g * 220 + 20).astype(np.uint8)
    return cv2.cvtColor(g, cv2.COLOR_GRAY2RGB)


def draw_grasps(
    image: np.ndarray,
    grasps: Sequence[Grasp],
    px_per_mm: float,
    *,
    alpha: float = 0.55,
    labels: bool = True,
) -> np.ndarray:
    """Draw each grasp's active cups at their pixels (filled, score colour), axis and rank.

    Grasps without a footprint (read from JSON) get their axis and rank only.
    """
    out = image.copy()
    layer = image.copy()
    for g in grasps:
        if g.footprint is not None:
            col = score_color(g.score)
            for pc in place_cups(g.footprint.cups, g.scale(px_per_mm), g.yaw_deg, g.pixel[1],
                                 g.pixel[0], out.shape):
                layer[pc.rows, pc.cols] = col
    out = cv2.addWeighted(layer, alpha, out, 1 - alpha, 0)
    for rank, g in enumerate(grasps, start=1):
        u, v = g.pixel
        col = score_color(g.score)
        yaw = math.radians(g.yaw_deg)
        L = max(6, int(12 * g.scale(px_per_mm)))
        end = (int(u + L * math.cos(yaw)), int(v + L * math.sin(yaw)))
        cv2.line(out, (u, v), end, (255, 255, 255), 2, cv2.LINE_AA)
        cv2.line(out, (u, v), end, col, 1, cv2.LINE_AA)
        if len(g.cup_pixels) > 1:
            pts = np.array(g.cup_pixels, np.int32)
            cv2.polylines(out, [pts], False, (255, 255, 255), 1, cv2.LINE_AA)
        cv2.circle(out, (u, v), 3, (255, 255, 255), -1, cv2.LINE_AA)
        if labels:
            cv2.putText(out, str(rank), (u + 4, v - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                        (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(out, str(rank), (u + 4, v - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                        (255, 255, 255), 1, cv2.LINE_AA)
    return out
