"""The quality stage's input building and post-processing as they were before the speed-up of
2026-12-24 (one resize per channel, NCHW padding, float temporaries), kept verbatim as the
reference that the fast versions in studio/quality are tested against (bit for bit)."""

from __future__ import annotations

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from studio.preprocessing import fill_holes, large_hole_mask, valid_depth_mask
from studio.quality.analytic import ForegroundParams
from studio.quality.inputs import DEPTH_CLIP, DEPTH_SCALE_M, reference_plane_depth


def plane_depth(normal, d, fx, fy, cx, cy, shape_hw):
    h, w = shape_hw
    nx, ny, nz = (float(c) for c in normal)
    u = (np.arange(w, dtype=np.float32) - cx) / fx
    v = (np.arange(h, dtype=np.float32) - cy) / fy
    denom = nx * u[None, :] + ny * v[:, None] + np.float32(nz)  # n . r for r = (u, v, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(denom < -1e-4, -float(d) / denom, np.inf)
    return z.astype(np.float32)


def support_reference_depth(plane, intrinsics, shape_hw, background_depth_m=None):
    if plane is not None:
        k = intrinsics
        return plane_depth(plane.normal, plane.d, k.fx, k.fy, k.cx, k.cy, shape_hw)
    if background_depth_m is not None and background_depth_m.shape == tuple(shape_hw):
        bg = background_depth_m.astype(np.float32)
        return reference_plane_depth(bg, np.isfinite(bg) & (bg > 0))
    return None


def network_input(gray, depth_m, measured, s_std, reference_depth_m=None):
    z = depth_m.astype(np.float32)
    z_ref = reference_plane_depth(z, measured) if reference_depth_m is None else reference_depth_m
    d = np.clip((z_ref - z) / DEPTH_SCALE_M, -DEPTH_CLIP, DEPTH_CLIP)
    g = np.zeros_like(z) if gray is None else 2.0 * gray.astype(np.float32) - 1.0
    s = 2.0 * s_std.astype(np.float32) - 1.0
    return np.stack([g, d, s]).astype(np.float32)


def working_image(net, inputs):
    scene, prep, geo = inputs.scene, inputs.prep, inputs.geometry
    h, w = scene.shape
    ref = None if net.input_version < 3 else support_reference_depth(
        inputs.support_plane, scene.intrinsics, (h, w), scene.background_depth_m)
    image = network_input(inputs.gray, prep.depth_m, prep.measured, geo.s_std, ref)
    f = net.working_scale((h, w), geo.px_per_mm)
    if abs(f - 1.0) > 1e-3:
        size = (max(32, round(w * f)), max(32, round(h * f)))
        interp = cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR
        image = np.stack([cv2.resize(c, size, interpolation=interp) for c in image])
    return image


def pad32(x):
    h, w = x.shape[-2:]
    ph, pw = (-h) % 32, (-w) % 32
    if ph or pw:
        x = F.pad(x, (0, pw, 0, ph), mode="replicate")
    return x, (h, w)


@torch.no_grad()
def predict_image(net, image):
    """The int8 / fp32 path of the old NetworkQuality.predict_image."""
    x = torch.from_numpy(np.ascontiguousarray(image, np.float32))[None].to(net.device)
    x, (h, w) = pad32(x)
    q = net.model(x.contiguous(memory_format=torch.channels_last))[0, 0, :h, :w]
    return q.float().cpu().numpy()


def predict(net, inputs):
    scene, prep = inputs.scene, inputs.prep
    h, w = scene.shape
    q = predict_image(net, working_image(net, inputs))
    if q.shape != (h, w):
        q = cv2.resize(q, (w, h), interpolation=cv2.INTER_LINEAR)
    q = np.where(prep.large_holes, 0.0, np.clip(q, 0.0, 1.0))
    if net.params.background_gate and scene.background_depth_m is not None:
        g = net.params.gate
        q = q * foreground_from_background(prep.depth_m, scene.background_depth_m,
                                           g.background_threshold_m, g.background_margin_px)
    return q.astype(np.float32)


def foreground_from_background(depth_m, background_m, threshold_m, margin_px):
    bg_valid = valid_depth_mask(background_m)
    if not bg_valid.any():
        return np.zeros(depth_m.shape, bool)
    bg = fill_holes(np.where(bg_valid, background_m, 0).astype(np.float32), bg_valid)
    if margin_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1, 2 * margin_px + 1))
        bg = cv2.erode(bg, k, borderType=cv2.BORDER_REPLICATE)
    comparable = ~large_hole_mask(bg_valid, 3)
    return ((bg - depth_m) > threshold_m) & comparable


def clean_mask(mask, erode_px, min_blob_px):
    m = mask.astype(np.uint8)
    if erode_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * erode_px + 1, 2 * erode_px + 1))
        m = cv2.erode(m, k)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=4)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_blob_px
    keep[0] = False
    return keep[labels]


def analytic_q(inputs, foreground, params=ForegroundParams()):
    """The old AnalyticQuality.predict, given the raw foreground (before cleaning)."""
    fg = clean_mask(foreground, params.erode_px, params.min_blob_px)
    q = (1.0 - inputs.geometry.s_std) * fg * ~inputs.prep.large_holes
    return q.astype(np.float32)
