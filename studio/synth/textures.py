"""Procedural textures: albedo (linear RGB in [0, 1]) at texture coordinates in mm.

Texture coordinates come from a part's texture frame (:class:`studio.synth.objects.Part`):
``box`` mode projects on the face the local normal points out of, ``cylinder`` mode unrolls the
mantle (arc length, height) around the frame's z axis, ``planar`` mode uses (x, y). A face key
(int) tells faces apart so that each face of a box gets its own print. All functions are
vectorised over the N sample points; randomness comes from integer hashes of the texture seed,
so the same part always looks the same.
"""

from __future__ import annotations

import numpy as np

from .objects import Material

__all__ = ["texture_coordinates_mm", "albedo", "value_noise"]


def _hash(*keys: np.ndarray | int) -> np.ndarray:
    """Integer hash of broadcast uint32 keys to floats in [0, 1)."""
    h = np.uint32(0x9E3779B9)
    with np.errstate(over="ignore"):
        for k in keys:
            k = np.asarray(k).astype(np.int64).astype(np.uint32)
            h = h ^ (k + np.uint32(0x7F4A7C15) + (h << np.uint32(6)) + (h >> np.uint32(2)))
            h = h * np.uint32(0x85EBCA6B)
            h = h ^ (h >> np.uint32(13))
            h = h * np.uint32(0xC2B2AE35)
            h = h ^ (h >> np.uint32(16))
    return (h.astype(np.float64) / 4294967296.0).astype(np.float32)


def value_noise(u_mm: np.ndarray, v_mm: np.ndarray, cell_mm: float, seed: int) -> np.ndarray:
    """Smooth value noise in [0, 1) with feature size ``cell_mm`` (bilinear, smoothstep)."""
    x, y = u_mm / cell_mm, v_mm / cell_mm
    ix, iy = np.floor(x), np.floor(y)
    fx, fy = x - ix, y - iy
    fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
    ix, iy = ix.astype(np.int64), iy.astype(np.int64)
    n00, n10 = _hash(ix, iy, seed), _hash(ix + 1, iy, seed)
    n01, n11 = _hash(ix, iy + 1, seed), _hash(ix + 1, iy + 1, seed)
    return (n00 * (1 - fx) + n10 * fx) * (1 - fy) + (n01 * (1 - fx) + n11 * fx) * fy


def texture_coordinates_mm(points_tex_m: np.ndarray, normals_tex: np.ndarray,
                           uv_mode: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u_mm, v_mm, face_key) of points (N, 3) with normals (N, 3) in the texture frame."""
    p = points_tex_m * 1000.0
    if uv_mode == "box":
        axis = np.argmax(np.abs(normals_tex), axis=1)
        sign = np.take_along_axis(normals_tex, axis[:, None], 1)[:, 0] > 0
        u = np.where(axis == 0, p[:, 1], p[:, 0])
        v = np.where(axis == 2, p[:, 1], p[:, 2])
        key = axis * 2 + sign
    elif uv_mode == "cylinder":
        radius = np.hypot(p[:, 0], p[:, 1])
        cap = np.abs(normals_tex[:, 2]) > 0.7
        u = np.where(cap, p[:, 0], np.arctan2(p[:, 1], p[:, 0]) * np.maximum(radius, 1e-6))
        v = np.where(cap, p[:, 1], p[:, 2])
        key = np.where(cap, 1 + (normals_tex[:, 2] > 0), 0)
    elif uv_mode == "planar":
        u, v = p[:, 0], p[:, 1]
        key = (normals_tex[:, 2] > 0).astype(np.int64)
    else:
        raise ValueError(f"unknown uv_mode {uv_mode!r}")
    return u.astype(np.float32), v.astype(np.float32), np.asarray(key, dtype=np.int64)


def _label(u: np.ndarray, v: np.ndarray, key: np.ndarray, seed: int,
           base: np.ndarray) -> np.ndarray:
    """A printed carton: coloured face, a white label with text lines and a barcode, a band."""
    rgb = np.broadcast_to(base, (len(u), 3)).copy()
    h = lambda i: _hash(seed, key, i)  # noqa: E731 - per-face random number i
    # A coloured band across the face.
    band_c = np.stack([h(1), h(2), h(3)], -1) * 0.8 + 0.1
    band_y, band_w = (h(4) - 0.5) * 80, 8 + h(5) * 25
    in_band = np.abs(v - band_y) < band_w / 2
    rgb[in_band] = band_c[in_band]
    # A white label with dark text lines and a barcode.
    cu, cv = (h(6) - 0.5) * 60, (h(7) - 0.5) * 60
    hw, hh = 15 + h(8) * 30, 10 + h(9) * 25
    lu, lv = u - cu, v - cv
    in_label = (np.abs(lu) < hw) & (np.abs(lv) < hh)
    rgb[in_label] = 0.85
    line_pitch = 3.5 + h(10) * 3.0
    row = np.floor((lv + hh) / line_pitch).astype(np.int64)
    frac = (lv + hh) / line_pitch - row
    word = np.floor((lu + hw) / (4 + 6 * h(11))).astype(np.int64)
    text = (frac < 0.45) & (_hash(seed, key, row, word) > 0.3) & (lu < hw * 0.9) & (lu > -hw * 0.9)
    text &= lv > -hh * 0.1  # text on the upper half of the label
    rgb[in_label & text] = 0.08
    bar_w = 0.5 + 0.6 * _hash(seed, key, np.floor(lu * 2.0).astype(np.int64), 99)
    bars = (lv < -hh * 0.3) & (lv > -hh * 0.9) & (np.abs(lu) < hw * 0.7) & (bar_w > 0.8)
    rgb[in_label & bars] = 0.05
    return rgb


def albedo(material: Material, u_mm: np.ndarray, v_mm: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Linear RGB albedo (N, 3) float32 of ``material`` at texture coordinates (mm)."""
    base = np.asarray(material.rgb, dtype=np.float32)
    seed = int(material.texture_seed)
    n = len(u_mm)
    if material.texture == "plain":
        shade = 1.0 + 0.03 * (value_noise(u_mm, v_mm, 40.0, seed) - 0.5)
        rgb = base[None, :] * shade[:, None]
    elif material.texture == "carton":
        fibre = value_noise(u_mm, v_mm, 6.0, seed) - 0.5
        blotch = value_noise(u_mm, v_mm, 35.0, seed + 1) - 0.5
        rgb = base[None, :] * (1.0 + 0.10 * fibre + 0.12 * blotch)[:, None]
        tape = (key == 5) & (np.abs(v_mm) < 24.0)  # packing tape along the top face
        rgb[tape] = base * 1.25 + 0.05
        print_mask = (key != 5) & (_hash(seed, key, 1) > 0.5)
        if print_mask.any():
            rgb[print_mask] = _label(u_mm[print_mask], v_mm[print_mask], key[print_mask], seed,
                                     rgb[print_mask])
    elif material.texture == "label":
        rgb = _label(u_mm, v_mm, key, seed, base)
    elif material.texture == "stripes":
        pitch = 8.0 + 30.0 * float(_hash(seed, 0, 0))
        idx = np.floor(v_mm / pitch).astype(np.int64)
        pal = np.stack([_hash(seed, idx, 1), _hash(seed, idx, 2), _hash(seed, idx, 3)], -1)
        pick = _hash(seed, idx, 4) > 0.5
        rgb = np.where(pick[:, None], pal * 0.8 + 0.1, base[None, :])
        rgb = np.where((key > 0)[:, None], base[None, :] * 0.8, rgb)  # plain lids
    elif material.texture == "mottled":
        a = value_noise(u_mm, v_mm, 15.0, seed) - 0.5
        b = value_noise(u_mm, v_mm, 60.0, seed + 7) - 0.5
        second = np.array([_hash(seed, 0, 5), _hash(seed, 0, 6), _hash(seed, 0, 7)], dtype=np.float32)
        mix = np.clip((b * 3.0 + 0.5), 0, 1)[:, None]
        rgb = (base[None, :] * (1 - 0.5 * mix) + second[None, :] * 0.5 * mix) * (1 + 0.15 * a)[:, None]
    else:  # pragma: no cover - Material validates the name
        raise ValueError(material.texture)
    return np.clip(rgb.reshape(n, 3), 0.0, 1.0).astype(np.float32)
