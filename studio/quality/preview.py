"""Preview images of labels and quality maps: RGB uint8 panels side by side."""

from __future__ import annotations

import cv2
import numpy as np

from ..geometry import Geometry
from ..preprocessing import Preprocessed
from ..scene_io import Scene
from .labels import Labels

__all__ = ["colorize", "label_preview"]


def colorize(values: np.ndarray, lo: float = 0.0, hi: float = 1.0) -> np.ndarray:
    """(H, W) values -> (H, W, 3) RGB uint8 with the viridis colour map."""
    v = np.clip((np.nan_to_num(values) - lo) / max(hi - lo, 1e-12), 0, 1)
    bgr = cv2.applyColorMap(np.rint(v * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _input_panel(scene: Scene, prep: Preprocessed) -> np.ndarray:
    """The colour image, or the depth as gray for depth-only scenes (H, W, 3)."""
    if scene.color is not None:
        return scene.color.copy()
    d = prep.depth_m
    lo, hi = np.percentile(d, [1, 99])
    g = np.rint(255 * np.clip((hi - d) / max(hi - lo, 1e-6), 0, 1)).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2)


def label_preview(scene: Scene, prep: Preprocessed, geometry: Geometry, labels: Labels) -> np.ndarray:
    """(H, 4W + 3 gaps, 3) RGB uint8: input | S_Std | object mask with cluster colours | L."""
    h, w = scene.shape
    rng = np.random.default_rng(0)
    palette = rng.integers(60, 256, (int(labels.clusters.max()) + 1, 3)).astype(np.uint8)
    palette[0] = 0
    mask = np.where(labels.object_mask[..., None], 90, 0).astype(np.uint8).repeat(3, axis=2)
    mask = np.where(labels.clusters[..., None] > 0, palette[labels.clusters], mask)
    gap = np.full((h, 4, 3), 255, np.uint8)
    panels = [_input_panel(scene, prep), colorize(geometry.s_std), mask, colorize(labels.label)]
    out = panels[0]
    for p in panels[1:]:
        out = np.concatenate([out, gap, p], axis=1)
    return np.ascontiguousarray(out)
