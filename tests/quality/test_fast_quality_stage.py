"""The quality stage's fast input building, padding and post-processing (2026-12-24) equal the
previous code (kept in reference_quality.py) bit for bit: the working image, Q, the analytic
Q, the background gate and the transfer check's decision."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from studio.params import DetectParams
from studio.pipeline import prepare
from studio.preprocessing import same_depth_image
from studio.quality import QualityInputs, get_quality_source
from studio.quality import analytic
from studio.quality.analytic import (AnalyticQuality, foreground_from_background,
                                     foreground_mask, transfer_check)
from studio.quality.inputs import (network_input, pad32_channels_last, plane_depth,
                                   support_reference_depth)
from studio.quality.network import InferenceParams, NetworkQuality
from studio.scene_io import load_scene

from . import reference_quality as ref
from .conftest import boxes_scene

SAMPLES = ("typical_0000", "complex_0000")  # 512x320


def _inputs_of(scene):
    pr = prepare(scene, DetectParams(quality="analytic"))
    return QualityInputs(pr.scene, pr.prep, pr.geometry, pr.workspace_mask, pr.workspace.plane)


@pytest.fixture(scope="module")
def shipped():
    net, _ = get_quality_source("auto")
    return net


def _sample_scene(name):
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "sample_scenes" / name
    if not root.is_dir():
        pytest.skip(f"{root} not found")
    return load_scene(root)


def _all_scenes(real_scenes):
    scenes = []
    for p in real_scenes:
        if p.name in ("arc_test-image", "kpick_test"):
            sc = load_scene(p)
            scenes += [(p.name, sc), (p.name + "@1280x800", sc.resized(1280, 800))]
    for name in SAMPLES:
        sc = _sample_scene(name)
        scenes += [(name, sc), (name + "@256x160", sc.resized(256, 160))]  # 256: enlarged
    return scenes


def test_working_image_and_q_equal_the_previous_code_on_real_and_sample_scenes(shipped,
                                                                                real_scenes):
    as_captured = NetworkQuality(shipped.model, shipped.meta, shipped.path,
                                 InferenceParams(match_scale=False), shipped.device)
    as_captured.precision = shipped.precision
    scales = set()
    for name, sc in _all_scenes(real_scenes):
        inp = _inputs_of(sc)
        # at the captured size only where that is small (the forward pass costs the time)
        for net in (shipped, as_captured) if max(sc.shape) <= 512 else (shipped,):
            f = net.working_scale(sc.shape, inp.geometry.px_per_mm)
            scales.add("down" if f < 1 - 1e-3 else "up" if f > 1 + 1e-3 else "same")
            old, new = ref.working_image(net, inp), net.working_image(inp)
            assert new.shape == old.shape and new.dtype == np.float32, name
            np.testing.assert_array_equal(new, old, err_msg=name)
            q_old, q_new = ref.predict(net, inp), net.predict(inp)
            assert q_new.dtype == np.float32 and q_new.shape == sc.shape
            np.testing.assert_array_equal(q_new, q_old, err_msg=name)
    assert scales == {"down", "up", "same"}  # every resampling path was compared


def test_analytic_q_gate_and_transfer_check_equal_the_previous_code(shipped, real_scenes):
    for name, sc in _all_scenes(real_scenes):
        inp = _inputs_of(sc)
        p = analytic.ForegroundParams()
        raw = (foreground_from_background(inp.prep.depth_m, sc.background_depth_m,
                                          p.background_threshold_m, p.background_margin_px)
               if sc.background_depth_m is not None else None)
        if raw is not None:
            old_raw = ref.foreground_from_background(inp.prep.depth_m, sc.background_depth_m,
                                                     p.background_threshold_m,
                                                     p.background_margin_px)
            np.testing.assert_array_equal(raw, old_raw, err_msg=name)
        fg, method = foreground_mask(inp, p)
        qa = AnalyticQuality().predict(inp)
        # the old product on the same cleaned mask, and the cleaning itself against the old one
        old_qa = ((1.0 - inp.geometry.s_std) * fg * ~inp.prep.large_holes).astype(np.float32)
        np.testing.assert_array_equal(qa, old_qa, err_msg=name)
        if method == "background":
            r = raw & inp.workspace_mask if inp.workspace_mask is not None else raw
            np.testing.assert_array_equal(fg, ref.clean_mask(r, p.erode_px, p.min_blob_px))
        q = shipped.predict(inp)
        for threshold in (0.5, 0.9):
            note, q_ana = transfer_check(q, inp, threshold, 150.0)
            ws = inp.workspace_mask
            ws_px = float(q.size if ws is None else np.count_nonzero(ws))
            net_px = float(np.count_nonzero(q >= threshold))
            if net_px >= 0.2 * ws_px:
                assert note is None and q_ana is None
                continue
            old = old_qa * ws if ws is not None else old_qa
            np.testing.assert_array_equal(q_ana, old, err_msg=name)
            ana = float(np.count_nonzero(old >= threshold))
            fires = not (ana < 3.0 * 150.0 * inp.geometry.px_per_mm ** 2 or net_px >= 0.2 * ana)
            assert (note is not None) == fires, name


@pytest.mark.parametrize("seed", range(6))
def test_clean_mask_equals_the_previous_code(seed):
    rng = np.random.default_rng(seed)
    h, w = (480, 640) if seed % 2 else (37, 53)
    mask = rng.uniform(size=(h, w)) < (0.3, 0.6, 0.9)[seed % 3]
    if seed == 5:  # one large blob only: every blob kept
        mask = np.zeros((h, w), bool)
        mask[50:300, 100:400] = True
    for erode, min_blob in ((2, 30), (0, 1), (1, 5), (0, 0)):
        np.testing.assert_array_equal(analytic._clean_mask(mask, erode, min_blob),
                                      ref.clean_mask(mask, erode, min_blob))


@pytest.mark.parametrize("shape", [(3, 50, 70), (3, 64, 96), (3, 1, 33), (3, 200, 310)])
def test_padding_equals_replicate_padding_in_channels_last(shape):
    rng = np.random.default_rng(1)
    planar = rng.uniform(-1, 1, shape).astype(np.float32)
    old, hw = ref.pad32(torch.from_numpy(planar)[None])
    old = old.contiguous(memory_format=torch.channels_last)
    view = np.ascontiguousarray(planar.transpose(1, 2, 0)).transpose(2, 0, 1)
    for image in (planar, view, planar.astype(np.float64)):
        hwc, size = pad32_channels_last(image)
        x = torch.from_numpy(hwc).permute(2, 0, 1)[None]  # as predict_image feeds the network
        assert size == hw and x.shape == old.shape and x.dtype == torch.float32
        assert x.is_contiguous(memory_format=torch.channels_last)
        assert torch.equal(x, old)


def test_plane_depth_and_network_input_equal_the_previous_code():
    rng = np.random.default_rng(3)
    for normal, d in (((0, 0, -1), 1.0), ((0.2, -0.3, -0.93), 0.8), ((1, 0, 0), 0.5),
                      ((0.05, 0.99, 0.1), 0.3)):
        new = plane_depth(normal, d, 400.0, 410.0, 79.5, 63.5, (128, 160))
        np.testing.assert_array_equal(new, ref.plane_depth(normal, d, 400.0, 410.0, 79.5, 63.5,
                                                           (128, 160)))
        assert new.dtype == np.float32
    depth = rng.uniform(0.5, 1.5, (48, 64)).astype(np.float32)
    measured = rng.uniform(size=depth.shape) > 0.1
    s_std = rng.uniform(size=depth.shape).astype(np.float32)
    gray = rng.uniform(size=depth.shape)
    z_ref = plane_depth((0.1, 0, -1), 1.1, 60.0, 60.0, 32, 24, depth.shape)
    for g in (None, gray, gray.astype(np.float32)):
        for r in (None, z_ref, z_ref.astype(np.float64)):
            for s in (s_std, s_std.astype(np.float64)):
                new = network_input(g, depth, measured, s, r)
                assert new.dtype == np.float32 and new.shape == (3, 48, 64)
                np.testing.assert_array_equal(new, ref.network_input(g, depth, measured, s, r))


def test_support_reference_depth_equals_the_previous_code_without_a_plane():
    sc = boxes_scene(w=160, h=128, boxes=((10, 10, 150, 118, 0.9),))
    new = support_reference_depth(None, sc.intrinsics, sc.shape, sc.background_depth_m)
    np.testing.assert_array_equal(new, ref.support_reference_depth(None, sc.intrinsics, sc.shape,
                                                                   sc.background_depth_m))


def test_the_empty_bin_cache_follows_the_values():
    rng = np.random.default_rng(2)
    depth = rng.uniform(0.8, 1.0, (60, 80)).astype(np.float32)
    bg = np.full((60, 80), 1.0, np.float32)
    bg[10:20, 10:20] = np.nan
    first = foreground_from_background(depth, bg, 0.015, 5)
    np.testing.assert_array_equal(first, ref.foreground_from_background(depth, bg, 0.015, 5))
    again = bg.copy()  # another array, the same values (NaN included): the cached preparation
    cached = analytic._last_background[0][2]
    np.testing.assert_array_equal(foreground_from_background(depth, again, 0.015, 5), first)
    assert analytic._last_background[0][2] is cached
    changed = bg.copy()
    changed[30:40, 30:40] = 0.9  # a new object in the "empty" bin: prepared anew
    np.testing.assert_array_equal(foreground_from_background(depth, changed, 0.015, 5),
                                  ref.foreground_from_background(depth, changed, 0.015, 5))
    assert analytic._last_background[0][2] is not cached
    as64 = changed.astype(np.float64)  # equal values of another dtype: compared by value
    np.testing.assert_array_equal(foreground_from_background(depth, as64, 0.015, 5),
                                  ref.foreground_from_background(depth, changed, 0.015, 5))
    assert same_depth_image(np.array([0.0, np.nan], np.float32),
                            np.array([0.0, np.nan], np.float32))
    assert not same_depth_image(np.array([0.0, 1.0]), np.array([0.0, 2.0]))
    assert not same_depth_image(np.zeros(3, np.float32),
                                np.array([0.0, -0.0, 0.0], np.float32))
