"""Depth measurement of a render by a camera preset: the artefacts of its sensor family.

Zivid and PhoXi presets use the original structured-light model (:func:`.sensor.measure_depth`)
with their own parameters and baseline. The other families compose the artefacts of
:mod:`studio.synth.artefacts` in the order a real sensor produces them:

1. which surface is measured (transparent: hole, the surface behind, or its own glint);
2. dropout on dark, specular and grazing surfaces (in blobs), occlusion shadows from the
   projector / second imager (a second ray cast, :mod:`.render`), the stereo left band;
3. flying pixels at depth edges (time of flight, coded light);
4. grid jitter (Kinect v1), axial noise and, per scene at random, a ripple (noise smooth over
   several pixels: what a camera's own depth filtering leaves of its noise; on the real
   SR300 / F200 scenes the 25 px plane residual is 2-5x the 7 px one, where white noise gives
   1, ``studio synth-stats``), disparity quantisation, the dot-window test;
5. the working range, then spikes.

Depth is camera-frame z in metres, 0 = no measurement.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from . import artefacts as af
from .presets import ArtefactParams, CameraPreset
from .render import Render
from .sensor import correlated_uniform, depth_edges, measure_depth

__all__ = ["measure", "sample_sensor_state", "axial_sigma", "NOMINAL_SUBPIXEL_PX"]

#: Intel's nominal subpixel RMS of the D400 (used when no per-scene value was drawn).
NOMINAL_SUBPIXEL_PX = 0.08


def sample_sensor_state(preset: CameraPreset, rng: np.random.Generator) -> dict[str, Any]:
    """Per-scene random sensor constants drawn from ``rng``: stereo's subpixel RMS s (px) and,
    with the preset's ``ripple_probability``, a ripple's gain and scale (native px)."""
    if preset.sensor is not None:
        return {}
    p = preset.artefacts
    state: dict[str, Any] = {}
    if p.noise == "stereo":
        lo, hi = p.subpixel_px
        state["subpixel_px"] = round(float(rng.uniform(lo, hi)), 4)
    if p.ripple_probability > 0 and rng.random() < p.ripple_probability:
        state["ripple_gain"] = round(float(rng.uniform(*p.ripple_gain)), 3)
        state["ripple_scale_px"] = round(float(rng.uniform(*p.ripple_scale_px)), 2)
    return state


def axial_sigma(z_m: np.ndarray, preset: CameraPreset, state: dict[str, Any],
                incidence_rad: np.ndarray | float = 0.0) -> np.ndarray:
    """Axial noise std (m) of ``preset`` at depth ``z``; only the Kinect v1 law uses the
    incidence angle (radians)."""
    p = preset.artefacts
    if p.noise == "stereo":
        s = state.get("subpixel_px", NOMINAL_SUBPIXEL_PX)
        return af.stereo_sigma(z_m, s, preset.focal_px, preset.baseline_m)
    if p.noise == "nguyen":
        return af.nguyen_sigma(z_m, p.noise_a_m, p.noise_b, incidence_rad)
    if p.noise == "linear":
        return af.linear_sigma(z_m, p.noise_a_m, p.noise_b)
    if p.noise == "quadratic":
        return af.quadratic_sigma(z_m, p.noise_a_m, p.noise_b)
    raise ValueError(f"unknown noise law {p.noise!r}")


def _surface(render: Render, rng: np.random.Generator, p: ArtefactParams, px: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(depth, normals, points, glint mask, hole mask) of the measured surface per pixel."""
    H, W = render.first.part.shape
    choice = correlated_uniform(rng, (H, W), 6.0 * px, correlation=0.85)
    trans = render.transparent
    t_hole = trans & (choice < p.transparent_hole)
    t_through = trans & ~t_hole & (choice < p.transparent_hole + p.transparent_through)
    t_surface = trans & ~t_hole & ~t_through
    op, fi = render.opaque, render.first
    depth = np.where(t_surface, fi.depth_m, op.depth_m).astype(np.float32)
    normals = np.where(t_surface[..., None], fi.normals_bin, op.normals_bin)
    points = np.where(t_surface[..., None], fi.points_bin, op.points_bin)
    return depth, normals, points, t_surface, t_hole | ~np.isfinite(depth)


def _dropout(render: Render, normals: np.ndarray, points: np.ndarray, glint: np.ndarray,
             albedo: np.ndarray, specular: np.ndarray, rng: np.random.Generator,
             p: ArtefactParams, px: float) -> tuple[np.ndarray, np.ndarray]:
    """(hole mask, incidence angle in radians) (H, W) from dark, specular and grazing surfaces
    and random blobs."""
    cam = render.camera
    to_cam = cam.centre_bin_m.astype(np.float32) - points
    to_src = cam.projector_bin_m.astype(np.float32) - points
    norm = lambda v: np.maximum(np.linalg.norm(v, axis=-1), 1e-9)  # noqa: E731
    cos_c = np.abs(np.einsum("hwc,hwc->hw", normals, to_cam)) / norm(to_cam)
    cos_s = np.einsum("hwc,hwc->hw", normals, to_src) / norm(to_src)
    cos_i = np.minimum(cos_c, np.abs(cos_s)) if p.shadows else cos_c
    incidence = np.degrees(np.arccos(np.clip(cos_i, 0.0, 1.0)))
    signal = np.where(glint, 1.0, albedo * np.clip(cos_s if p.shadows else cos_c, 0.0, 1.0))
    p_drop = af.dropout_probability(incidence, signal, specular,
                                    (p.grazing_start_deg, p.grazing_end_deg),
                                    (p.dark_signal_low, p.dark_signal_high),
                                    p.specular_saturation, p.specular_hole_probability)
    p_keep = (1.0 - p_drop) * (1.0 - p.base_hole_probability)
    u = correlated_uniform(rng, p_drop.shape, p.hole_blob_px * px, correlation=0.6)
    return u > p_keep, np.radians(incidence)


def _measure_family(render: Render, albedo: np.ndarray, specular: np.ndarray,
                    rng: np.random.Generator, preset: CameraPreset, state: dict[str, Any]) -> np.ndarray:
    """Depth (H, W) float32 m of a non-Zivid family, artefacts composed as in the module doc."""
    p = preset.artefacts
    H, W = render.first.part.shape
    px = W / preset.size[0]
    f_img = render.camera.intrinsics.fx
    depth, normals, points, glint, holes = _surface(render, rng, p, px)
    dropped, incidence = _dropout(render, normals, points, glint, albedo, specular, rng, p, px)
    holes |= dropped
    if p.shadows and preset.baseline_m > 0:
        holes |= ~render.projector_lit & ~glint
    if p.left_band:
        holes |= af.left_band(depth, f_img, preset.baseline_m)
    z = np.where(holes, 0.0, depth).astype(np.float32)
    if p.flying_probability > 0:
        edges, lo, hi = depth_edges(render.first.depth_m, p.edge_jump_m)
        z, _ = af.flying_pixels(z, edges, lo, hi, rng, p.flying_probability)
    z = af.jitter_grid(z, rng, p.lateral_jitter_px * px)
    sigma = axial_sigma(z, preset, state, incidence)
    z = af.add_axial_noise(z, sigma, af.unit_noise(rng, (H, W), p.noise_correlation, 2.0 * px))
    gain = float(state.get("ripple_gain", 0.0))
    if gain > 0:
        z = af.add_axial_noise(z, gain * sigma, af.smooth_normal(rng, (H, W),
                                                                 state["ripple_scale_px"] * px))
    if p.disparity_step_px > 0:
        z = af.quantise_disparity(z, preset.focal_px, preset.baseline_m, p.disparity_step_px)
    if p.dot_window_px > 1:
        window = max(int(round(p.dot_window_px * px)) | 1, 3)
        z = np.where(af.dot_window_filter(z > 0, window, p.dot_min_valid), z, 0.0)
    near, far = preset.range_m
    z = np.where((z >= near) & (z <= far), z, 0.0).astype(np.float32)
    if p.spike_fraction > 0:
        z, _ = af.spikes(z, rng, p.spike_fraction, p.spike_max_m)
    return z


def measure(render: Render, albedo_gray: np.ndarray, specular: np.ndarray,
            rng: np.random.Generator, preset: CameraPreset, state: dict[str, Any] | None = None,
            legacy: bool = False) -> np.ndarray:
    """Measured depth (H, W) float32 m, 0 = hole, of ``render`` by ``preset``.

    ``legacy`` (the original Zivid-like generator) skips the working-range cut so that old
    seeds reproduce exactly.
    """
    state = state if state is not None else {}
    if preset.sensor is not None:
        if legacy:
            return measure_depth(render, albedo_gray, specular, rng, preset.sensor)
        model = dataclasses.replace(preset.sensor, spike_fraction=0.0)
        z = measure_depth(render, albedo_gray, specular, rng, model)
        near, far = preset.range_m
        z = np.where((z >= near) & (z <= far), z, 0.0).astype(np.float32)
        if preset.sensor.spike_fraction > 0:  # spikes after the range cut, as for the others
            z, _ = af.spikes(z, rng, preset.sensor.spike_fraction, preset.sensor.spike_max_m)
        return z
    return _measure_family(render, albedo_gray, specular, rng, preset, state)
