"""Colour image of a render: textured albedo, Lambertian shading with the projector as light.

The structured-light projector also lights the colour image (as on a Zivid), so its shadows
show in colour where the depth has holes; a dim overhead room light and ambient light fill in.
Transparent surfaces show the scene behind them, slightly tinted, with a specular glint.
Radiance is linear; the image is gamma-encoded sRGB-like uint8 with sensor noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .render import Hits, Render, SceneGeometry
from .textures import albedo, texture_coordinates_mm

__all__ = ["LightConfig", "albedo_map", "specular_map", "shade", "pixels_by_part"]


@dataclass(frozen=True)
class LightConfig:
    """Light intensities (linear units) and the colour camera's response."""

    ambient: float = 0.18
    projector: float = 0.9
    room: float = 0.35
    room_direction_bin: tuple[float, float, float] = (0.3, -0.2, 1.0)  # towards the light
    shininess: float = 60.0
    exposure: float = 1.0
    transparent_transmission: float = 0.75
    color_noise: float = 1.5 / 255.0  # std of the colour sensor noise (encoded units)


def albedo_map(geometry: SceneGeometry, hits: Hits) -> np.ndarray:
    """Linear RGB albedo (H, W, 3) float32 of the surfaces in ``hits`` (0 where no hit)."""
    H, W = hits.part.shape
    out = np.zeros((H * W, 3), np.float32)
    part = hits.part.ravel()
    pts = hits.points_bin.reshape(-1, 3)
    nrm = hits.normals_bin.reshape(-1, 3)
    for i, sel in pixels_by_part(part):
        rp = geometry.parts[i]
        T = rp.T_texture_bin
        p_tex = np.einsum("nj,ij->ni", pts[sel], T[:3, :3].astype(np.float32)) + T[:3, 3].astype(np.float32)
        n_tex = np.einsum("nj,ij->ni", nrm[sel], T[:3, :3].astype(np.float32))
        u, v, key = texture_coordinates_mm(p_tex, n_tex, rp.uv_mode)
        out[sel] = albedo(rp.material, u, v, key)
    return out.reshape(H, W, 3)


def pixels_by_part(part: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(part index, flat pixel indices) for every part present in a flat part-index array."""
    order = np.argsort(part, kind="stable")
    sorted_part = part[order]
    ids, starts = np.unique(sorted_part, return_index=True)
    ends = np.append(starts[1:], len(part))
    return [(int(i), order[a:b]) for i, a, b in zip(ids, starts, ends) if i >= 0]


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis."""
    return np.sqrt(np.einsum("...c,...c->...", v, v))


def _unit(v: np.ndarray) -> np.ndarray:
    """Normalise the last axis."""
    return v / np.maximum(_norm(v), 1e-12)[..., None]


def _gloss(geometry: SceneGeometry, hits: Hits) -> np.ndarray:
    """Per-pixel gloss (H, W) of the surfaces in ``hits``."""
    g = np.array([p.material.gloss for p in geometry.parts] + [0.0], np.float32)
    return g[np.where(hits.part >= 0, hits.part, len(g) - 1)]


def specular_map(geometry: SceneGeometry, render: Render, hits: Hits, cfg: LightConfig) -> np.ndarray:
    """Specular highlight (H, W) of the projector on ``hits`` (Blinn-Phong, times gloss)."""
    cam = render.camera
    to_light = _unit(cam.projector_bin_m.astype(np.float32) - hits.points_bin)
    to_eye = _unit(cam.centre_bin_m.astype(np.float32) - hits.points_bin)
    half = _unit(to_light + to_eye)
    ndh = np.clip(np.einsum("hwc,hwc->hw", hits.normals_bin, half), 0.0, 1.0)
    return _gloss(geometry, hits) * ndh ** cfg.shininess * hits.hit


def _radiance(render: Render, hits: Hits, alb: np.ndarray, spec: np.ndarray,
              lit: np.ndarray, cfg: LightConfig) -> np.ndarray:
    """Linear radiance (H, W, 3) of ``hits`` under ambient, projector and room light."""
    cam = render.camera
    to_proj = cam.projector_bin_m.astype(np.float32) - hits.points_bin
    dist = _norm(to_proj)
    ref = float(np.linalg.norm(cam.projector_bin_m))  # falloff relative to the bin floor's distance
    to_proj_unit = to_proj / np.maximum(dist, 1e-9)[..., None]
    n_l = np.clip(np.einsum("hwc,hwc->hw", hits.normals_bin, to_proj_unit), 0, 1)
    room = _unit(np.asarray(cfg.room_direction_bin, np.float32))
    n_r = np.clip(np.einsum("hwc,c->hw", hits.normals_bin, room), 0.0, 1.0)
    falloff = (ref / np.maximum(dist, 1e-3)) ** 2
    diffuse = cfg.ambient + cfg.projector * n_l * falloff * lit + cfg.room * n_r
    return alb * diffuse[..., None] + (spec * lit * cfg.projector)[..., None]


def shade(geometry: SceneGeometry, render: Render, rng: np.random.Generator,
          cfg: LightConfig | None = None, albedo_opaque: np.ndarray | None = None,
          specular_opaque: np.ndarray | None = None) -> np.ndarray:
    """RGB uint8 image (H, W, 3) of the render (albedo/highlight of the opaque hits if known)."""
    cfg = cfg or LightConfig()
    a_opaque = albedo_map(geometry, render.opaque) if albedo_opaque is None else albedo_opaque
    s_opaque = specular_opaque
    if s_opaque is None:
        s_opaque = specular_map(geometry, render, render.opaque, cfg)
    img = _radiance(render, render.opaque, a_opaque, s_opaque, render.projector_lit, cfg)
    if render.transparent.any():
        a_first = albedo_map(geometry, render.first)
        s_first = specular_map(geometry, render, render.first, cfg)
        surface = _radiance(render, render.first, a_first, np.zeros_like(s_first),
                            np.ones_like(render.projector_lit), cfg)
        t = cfg.transparent_transmission
        mixed = t * img + (1 - t) * 0.6 * surface + (s_first * cfg.projector)[..., None]
        img = np.where(render.transparent[..., None], mixed, img)
    H, W = render.first.part.shape
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    r2 = ((xx - W / 2) / (W / 2)) ** 2 + ((yy - H / 2) / (H / 2)) ** 2
    img = img * (1.0 - 0.12 * r2)[..., None] * cfg.exposure  # vignetting
    enc = np.clip(img, 0.0, 1.0) ** np.float32(1 / 2.2)
    enc = enc + rng.normal(0.0, cfg.color_noise, enc.shape).astype(np.float32)
    return np.clip(enc * 255.0 + 0.5, 0, 255).astype(np.uint8)
