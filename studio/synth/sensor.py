"""Sensor model: turn an exact render into a structured-light depth measurement.

What a real structured-light camera does to depth, and how it is modelled (all vectorised):

- **holes** where the projector does not reach the surface (shadow band on one side of each
  depth edge, from the projector's baseline), at steep incidence (camera or projector ray
  grazing the surface), on dark surfaces (too little reflected pattern), on specular highlights
  (saturation), and along depth edges; holes cluster in blobs (a spatially correlated random
  field decides which pixels drop out);
- **transparent surfaces** return no depth, the depth of what lies behind (slightly biased), or,
  at glints, their own depth; patches of each, not salt-and-pepper;
- **flying pixels** at depth edges: a mixture of foreground and background depth;
- **noise** along the ray, sigma(z) = a + b z^2, stronger at grazing angles and on dark surfaces,
  partly spatially correlated;
- optional **spikes**: a small fraction of pixels with a far-away depth.

Depth is camera-frame z in metres; 0 = no measurement.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .artefacts import smooth_normal
from .render import Render

__all__ = ["SensorModel", "measure_depth", "correlated_uniform", "depth_edges"]


@dataclass(frozen=True)
class SensorModel:
    """Parameters of the depth sensor model (metres, degrees, probabilities)."""

    noise_a_m: float = 0.00015  # sigma(z) = a + b z^2
    noise_b_per_m: float = 0.00025
    noise_correlation: float = 0.3  # share of the noise variance that is spatially smooth
    noise_scale_px: float = 4.0  # correlation length of the smooth noise at 1944 px width
    grazing_start_deg: float = 68.0  # incidence where holes begin ...
    grazing_end_deg: float = 82.0  # ... and where every pixel is a hole
    dark_signal_low: float = 0.03  # reflected signal (albedo x cos) below which all is a hole
    dark_signal_high: float = 0.08  # ... and above which none
    specular_saturation: float = 0.35  # highlight strength at which pixels saturate
    edge_jump_m: float = 0.01  # depth step that counts as an edge
    edge_hole_probability: float = 0.35
    flying_probability: float = 0.3  # chance that a remaining edge pixel mixes fg and bg depth
    base_hole_probability: float = 0.003  # random dropouts anywhere
    hole_blob_px: float = 3.0  # size of hole clusters at 1944 px width
    transparent_hole: float = 0.55  # transparent pixels: share with no depth ...
    transparent_through: float = 0.3  # ... with the depth behind (the rest: own depth)
    transparent_bias_m: float = 0.004  # through-depth error (refraction), std
    spike_fraction: float = 2e-5
    spike_max_m: float = 6.0


def _erf(x: np.ndarray) -> np.ndarray:
    """Error function (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7)."""
    s = np.sign(x)
    a = np.abs(x)
    t = 1.0 / (1.0 + 0.3275911 * a)
    y = 1.0 - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t
               + 0.254829592) * t * np.exp(-a * a)
    return s * y


def correlated_uniform(rng: np.random.Generator, shape: tuple[int, int], sigma_px: float,
                       correlation: float = 0.7) -> np.ndarray:
    """Uniform [0, 1) random field (H, W): a smooth field mixed with white noise."""
    smooth = smooth_normal(rng, shape, sigma_px)
    white = rng.standard_normal(shape).astype(np.float32)
    g = np.sqrt(correlation) * smooth + np.sqrt(1.0 - correlation) * white
    return (0.5 * (1.0 + _erf(g / np.sqrt(2.0)))).astype(np.float32)


def depth_edges(depth_m: np.ndarray, jump_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(edge mask, local min depth, local max depth) over 3x3 windows; inf depth = background."""
    finite = np.isfinite(depth_m)
    far = float(np.max(depth_m[finite])) + 1.0 if finite.any() else 10.0
    d = np.where(finite, depth_m, far).astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    lo, hi = cv2.erode(d, k), cv2.dilate(d, k)
    return (hi - lo) > jump_m, lo, hi


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis of (H, W, 3), at least 1e-9."""
    return np.maximum(np.sqrt(np.einsum("hwc,hwc->hw", v, v)), 1e-9)


def _ramp(x: np.ndarray, start: float, end: float) -> np.ndarray:
    """0 below ``start``, 1 above ``end``, linear in between."""
    return np.clip((x - start) / (end - start), 0.0, 1.0)


def measure_depth(render: Render, albedo_gray: np.ndarray, specular: np.ndarray,
                  rng: np.random.Generator, model: SensorModel | None = None) -> np.ndarray:
    """Measured depth (H, W) float32 in metres, 0 = hole, from an exact render.

    ``albedo_gray`` (H, W) is the albedo of the opaque surface, ``specular`` (H, W) the projector
    highlight on it (:func:`studio.synth.shading.specular_map`).
    """
    m = model or SensorModel()
    H, W = render.first.part.shape
    px = W / 1944.0  # feature sizes are given at the Zivid Two's 1944 px width
    cam = render.camera
    op, fi = render.opaque, render.first

    # 1. Which surface is measured: transparent pixels are a hole, see through, or see the glint.
    choice = correlated_uniform(rng, (H, W), 6.0 * px, correlation=0.85)
    trans = render.transparent
    t_hole = trans & (choice < m.transparent_hole)
    t_through = trans & ~t_hole & (choice < m.transparent_hole + m.transparent_through)
    t_surface = trans & ~t_hole & ~t_through
    depth = np.where(t_surface, fi.depth_m, op.depth_m).astype(np.float32)
    normals = np.where(t_surface[..., None], fi.normals_bin, op.normals_bin)
    points = np.where(t_surface[..., None], fi.points_bin, op.points_bin)
    bias = rng.normal(0.0, m.transparent_bias_m, (H, W)).astype(np.float32)
    depth = np.where(t_through, depth + np.abs(bias), depth)
    valid = np.isfinite(depth)

    # 2. Hole probabilities from the geometry and the surface.
    to_cam = cam.centre_bin_m.astype(np.float32) - points
    to_proj = cam.projector_bin_m.astype(np.float32) - points
    cos_c = np.abs(np.einsum("hwc,hwc->hw", normals, to_cam)) / _norm(to_cam)
    cos_p = np.einsum("hwc,hwc->hw", normals, to_proj) / _norm(to_proj)
    angle = np.degrees(np.arccos(np.clip(np.minimum(cos_c, np.abs(cos_p)), 0.0, 1.0)))
    p_grazing = _ramp(angle, m.grazing_start_deg, m.grazing_end_deg)
    signal = albedo_gray * np.clip(cos_p, 0.0, 1.0)
    p_dark = 1.0 - _ramp(signal, m.dark_signal_low, m.dark_signal_high)
    p_dark = np.where(t_surface, 0.0, p_dark)  # glints are bright
    p_spec = np.where(specular > m.specular_saturation, 0.85, 0.0)
    edges, lo, hi = depth_edges(fi.depth_m, m.edge_jump_m)
    if px > 1.4:  # at high resolution the edge band is wider than one pixel
        edges = cv2.dilate(edges.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    p_edge = np.where(edges, m.edge_hole_probability, 0.0)
    p_keep = (1 - p_grazing) * (1 - p_dark) * (1 - p_spec) * (1 - p_edge) * (1 - m.base_hole_probability)
    u = correlated_uniform(rng, (H, W), m.hole_blob_px * px, correlation=0.6)
    holes = (u > p_keep) | t_hole | ~valid
    shadow = ~render.projector_lit & ~t_surface
    holes |= shadow

    # 3. Flying pixels: mix foreground and background depth at remaining edge pixels.
    fly = edges & ~holes & (rng.uniform(size=(H, W)) < m.flying_probability)
    alpha = rng.uniform(size=(H, W)).astype(np.float32)
    depth = np.where(fly, alpha * lo + (1 - alpha) * hi, depth)

    # 4. Noise along the ray: sigma(z) = a + b z^2, more at grazing angles and low signal.
    z = np.where(holes, 0.0, depth)
    sigma = m.noise_a_m + m.noise_b_per_m * z * z
    sigma *= 1.0 + 1.5 * (1.0 - np.clip(cos_c, 0.0, 1.0)) ** 2
    sigma *= np.sqrt(np.clip(0.25 / np.maximum(signal, 1e-3), 1.0, 4.0))
    c = m.noise_correlation
    noise = np.sqrt(1 - c) * rng.standard_normal((H, W)).astype(np.float32) \
        + np.sqrt(c) * smooth_normal(rng, (H, W), m.noise_scale_px * px)
    z = np.where(holes, 0.0, z + sigma * noise)

    # 5. Spikes.
    if m.spike_fraction > 0:
        spike = (rng.uniform(size=(H, W)) < m.spike_fraction) & (z > 0)
        far = rng.uniform(0.0, 1.0, (H, W)) * (m.spike_max_m - 1.5 * z) + 1.5 * z
        z = np.where(spike, np.minimum(far, m.spike_max_m), z)
    return np.maximum(z, 0.0).astype(np.float32)
