"""Sensor artefacts per family, each checked against its published formula on real renders."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from studio.synth import artefacts as af
from studio.synth.camera import Camera, look_at
from studio.synth.objects import BinConfig, Material, ground_part
from studio.synth.presets import get_preset, preset_intrinsics
from studio.synth.render import render, scene_geometry
from studio.synth.sensors import axial_sigma, measure
from studio.synth.shading import LightConfig, albedo_map, specular_map

from .conftest import GREY, at, box

GRAY = np.array([0.299, 0.587, 0.114], np.float32)
QUIET = dict(spike_fraction=0.0, base_hole_probability=0.0)


def _preset(name: str, **changes):
    """A preset with artefact parameters changed (spikes and random holes off by default)."""
    p = get_preset(name)
    return dataclasses.replace(p, artefacts=dataclasses.replace(p.artefacts, **{**QUIET, **changes}))


def _camera(preset, size, height_m: float) -> Camera:
    """``preset`` straight above the origin at ``height_m``, with its baseline along +x."""
    T = look_at(np.array([0.0, 0.0, height_m]), np.zeros(3))
    return Camera(preset_intrinsics(preset, size), size[0], size[1], T, (preset.baseline_m, 0.0, 0.0))


def _measure(preset, size, height_m, placed=(), material=GREY, state=None, seed=0):
    """(render, measured depth) of objects on a floor seen from straight above."""
    geo = scene_geometry(list(placed), [ground_part(BinConfig(), material)])
    rend = render(geo, _camera(preset, size, height_m))
    alb = albedo_map(geo, rend.opaque)
    spec = specular_map(geo, rend, rend.opaque, LightConfig())
    depth = measure(rend, np.einsum("hwc,c->hw", alb, GRAY), spec, np.random.default_rng(seed),
                    preset, state or {})
    return rend, depth


def _plane_std(preset, height_m, state=None, size=(160, 120)) -> tuple[float, float]:
    """(std of measured - exact depth on a grey floor, mean exact z) in metres."""
    rend, depth = _measure(preset, size, height_m, state=state)
    exact = rend.first.depth_m
    ok = depth > 0
    assert ok.mean() > 0.8
    return float(np.std(depth[ok] - exact[ok])), float(exact[ok].mean())


@pytest.mark.parametrize("s", [0.08, 0.25])
def test_stereo_noise_is_z2_s_over_f_b(s):
    """D4xx: sigma_z = z^2 s / (f B) (Intel's D400 tuning paper), at two distances."""
    preset = _preset("realsense-d435", left_band=False)
    for height in (0.5, 1.0):
        std, z = _plane_std(preset, height, {"subpixel_px": s})
        expected = z * z * s / (preset.focal_px * preset.baseline_m)
        assert std == pytest.approx(expected, rel=0.15), (height, std, expected)


def test_kinect_noise_follows_nguyen():
    """Kinect v1 without quantisation: sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 m."""
    preset = _preset("kinect-v1", disparity_step_px=0.0)
    for height in (0.8, 1.6):
        std, z = _plane_std(preset, height)
        assert std == pytest.approx(0.0012 + 0.0019 * (z - 0.4) ** 2, rel=0.15)


@pytest.mark.parametrize("name", ["realsense-sr300", "azure-kinect"])
def test_other_noise_laws_on_a_plane(name):
    """Coded light a + b z^2 and time of flight a + b z, as the preset states them."""
    preset = _preset(name, flying_probability=0.0)
    for height in (0.6, 1.2):
        std, z = _plane_std(preset, height)
        assert std == pytest.approx(float(axial_sigma(np.float32(z), preset, {})), rel=0.15)


def test_kinect_depth_lies_on_eighth_pixel_disparities():
    """Handa et al. 2014: disparity f B / z quantised to 1/8 px (native focal length)."""
    preset = _preset("kinect-v1")
    _, depth = _measure(preset, (160, 120), 1.3)
    z = depth[depth > 0]
    assert z.size > 1000
    levels = af.disparity_levels(z, preset.focal_px, preset.baseline_m, 1 / 8)
    np.testing.assert_allclose(levels, np.round(levels), atol=2e-3)
    # noise spreads the depth over several levels, each about z^2 / (8 f B) apart
    assert len(np.unique(np.round(levels))) >= 4


def test_nguyen_incidence_term():
    """Nguyen et al. 2012: + 0.0001 / sqrt(z) * t^2 / (pi/2 - t)^2, steep beyond 60 degrees."""
    z = np.array([1.0, 1.0, 1.0])
    t = np.radians([0.0, 60.0, 80.0])
    s = af.nguyen_sigma(z, incidence_rad=t)
    base = 0.0012 + 0.0019 * 0.36
    np.testing.assert_allclose(s, base + 0.0001 * t**2 / (np.pi / 2 - t) ** 2, rtol=1e-5)
    assert s[1] - base == pytest.approx(0.0004, rel=1e-3) and s[2] > 3 * s[1]


def test_quantise_disparity_formula():
    z = np.array([[0.8, 1.234, 0.0, np.inf]], np.float32)
    q = af.quantise_disparity(z, 580.0, 0.075, 0.125)
    fb = 580.0 * 0.075
    assert q[0, 0] == pytest.approx(fb / (np.round(fb / 0.8 / 0.125) * 0.125), rel=1e-6)
    assert abs(q[0, 1] - 1.234) <= 1.234**2 / fb * 0.125 / 2 + 1e-6
    assert q[0, 2] == 0 and q[0, 3] == 0


@pytest.mark.parametrize("height", [0.5, 0.9])
def test_stereo_left_band_is_f_b_over_z_wide(height):
    """Stereo: the left f B / z columns have no depth (the second imager does not see them)."""
    preset = _preset("realsense-d435")
    size = (320, 180)
    _, depth = _measure(preset, size, height)
    f = preset_intrinsics(preset, size).fx
    expected = f * preset.baseline_m / height
    rows = depth[60:120]
    widths = [int(np.argmax(r > 0)) for r in rows]  # first valid column per row
    assert abs(np.median(widths) - expected) <= 2.0
    assert (depth[60:120, int(expected) + 3:] > 0).mean() > 0.9


def test_left_band_function_matches_formula():
    z = np.full((4, 100), 0.5, np.float32)
    band = af.left_band(z, 400.0, 0.05)
    assert band[0].sum() == int(np.ceil(400 * 0.05 / 0.5 - 0.5))


def test_occlusion_shadow_width_from_the_baseline():
    """A box casts a shadow from the second imager: about f B (1/z_top - 1/z_floor) px wide."""
    preset = _preset("realsense-d435", left_band=False, grazing_start_deg=89.0, grazing_end_deg=89.9)
    size = (320, 180)
    height = 0.8
    tall = box(120, 120, 200)
    rend, depth = _measure(preset, size, height, placed=[at(1, tall, 0.0, 0.0)])
    f = preset_intrinsics(preset, size).fx
    z_top, z_floor = height - 0.2, height
    expected = f * preset.baseline_m * (1 / z_top - 1 / z_floor)
    row = size[1] // 2
    inst = rend.instances[row]
    left_edge = int(np.argmax(inst > 0))  # first box column
    holes = depth[row, :left_edge] == 0
    run = 0
    for h in holes[::-1]:  # the hole run right before the box's left edge
        if not h:
            break
        run += 1
    assert abs(run - expected) <= 2.0, (run, expected)
    # no such shadow on the other side of the box
    right_edge = size[0] - int(np.argmax(inst[::-1] > 0))
    assert (depth[row, right_edge:right_edge + 5] > 0).all()


def test_dropout_probability_formula():
    inc = np.array([0.0, 77.5, 90.0])
    p = af.dropout_probability(inc, np.full(3, 1.0), np.zeros(3), (70, 85), (0.02, 0.06), 0.4, 0.85)
    np.testing.assert_allclose(p, [0.0, 0.5, 1.0])
    p = af.dropout_probability(np.zeros(3), np.array([0.01, 0.04, 0.5]), np.array([0.0, 0.0, 0.9]),
                               (70, 85), (0.02, 0.06), 0.4, 0.85)
    np.testing.assert_allclose(p, [1.0, 0.5, 0.85])


@pytest.mark.parametrize("name", ["realsense-d435", "kinect-v1", "azure-kinect", "realsense-sr300"])
def test_dark_surfaces_drop_out(name):
    preset = _preset(name, left_band=False)
    _, grey = _measure(preset, (160, 120), 0.9)
    _, dark = _measure(preset, (160, 120), 0.9, material=Material((0.01, 0.01, 0.01)))
    assert (grey > 0).mean() > 0.9
    assert (dark > 0).mean() < 0.1


def test_grazing_surfaces_drop_out():
    """A floor seen at 80+ degrees incidence returns (almost) nothing."""
    preset = _preset("realsense-d435", left_band=False)
    geo = scene_geometry([], [ground_part(BinConfig(), GREY, half_extent_m=10.0)])
    T = look_at(np.array([0.0, -0.6, 0.25]), np.array([0.0, 0.0, 0.0]))
    cam = Camera(preset_intrinsics(preset, (160, 120)), 160, 120, T, (preset.baseline_m, 0, 0))
    rend = render(geo, cam)
    alb = albedo_map(geo, rend.opaque)
    depth = measure(rend, np.einsum("hwc,c->hw", alb, GRAY), np.zeros((120, 160)),
                    np.random.default_rng(0), preset, {"subpixel_px": 0.1})
    normals, pts = rend.normals_camera("opaque"), rend.points_camera("opaque")
    cos = np.abs(np.einsum("hwc,hwc->hw", normals, pts)) / np.maximum(np.linalg.norm(pts, axis=-1), 1e-9)
    steep = rend.opaque.hit & (cos < np.cos(np.radians(85.5)))
    flat = rend.opaque.hit & (cos > np.cos(np.radians(60))) & (rend.opaque.depth_m > preset.range_m[0] + 0.01)
    assert steep.sum() > 200 and (depth[steep] > 0).mean() < 0.05
    assert flat.sum() > 200 and (depth[flat] > 0).mean() > 0.9


def test_flying_pixels_only_at_edges_between_fg_and_bg():
    """Time of flight: edge pixels mix foreground and background depth."""
    preset = _preset("azure-kinect", noise_a_m=0.0, noise_b=0.0, flying_probability=0.6)
    rend, depth = _measure(preset, (160, 120), 1.0, placed=[at(1, box(200, 150, 150), 0.0, 0.0)])
    edges, lo, hi = _edges(rend.first.depth_m, preset.artefacts.edge_jump_m)
    exact = rend.first.depth_m
    off = (depth > 0) & (np.abs(depth - exact) > 1e-4)
    assert off.sum() > 10
    assert edges[off].all()
    assert (depth[off] >= lo[off] - 1e-6).all() and (depth[off] <= hi[off] + 1e-6).all()
    share = off.sum() / max(((depth > 0) & edges).sum(), 1)
    assert 0.4 < share < 0.8


def _edges(depth: np.ndarray, jump: float):
    """(edge mask, local min, local max) as the sensor model computes them."""
    from studio.synth.sensor import depth_edges

    return depth_edges(depth, jump)


def test_flying_pixels_function():
    rng = np.random.default_rng(0)
    z = np.full((50, 50), 1.0, np.float32)
    edges = np.zeros((50, 50), bool)
    edges[:, 25] = True
    out, mask = af.flying_pixels(z, edges, np.full_like(z, 0.8), np.full_like(z, 1.0), rng, 0.5)
    assert not mask[:, :25].any() and 10 < mask[:, 25].sum() < 40
    assert ((out[mask] >= 0.8) & (out[mask] <= 1.0)).all()


def test_spikes_fraction_and_range():
    rng = np.random.default_rng(1)
    z = np.full((400, 500), 0.7, np.float32)
    out, mask = af.spikes(z, rng, 0.01, 6.0)
    assert mask.mean() == pytest.approx(0.01, rel=0.1)
    assert (out[mask] >= 1.05 - 1e-6).all() and (out[mask] <= 6.0).all()
    assert (out[~mask] == 0.7).all()


def test_spikes_appear_in_the_measurement():
    preset = _preset("realsense-d435", left_band=False, spike_fraction=0.01)
    rend, depth = _measure(preset, (160, 120), 0.7)
    far = depth > 1.4 * rend.first.depth_m
    assert 0.003 < far.mean() < 0.02


def test_jitter_and_dot_window():
    rng = np.random.default_rng(0)
    plane = np.full((40, 40), 1.0, np.float32)
    np.testing.assert_array_equal(af.jitter_grid(plane, rng, 0.5), plane)
    step = np.where(np.arange(40)[None, :] < 20, 1.0, 2.0).astype(np.float32).repeat(40, 0)
    out = af.jitter_grid(step, rng, 0.5)
    assert set(np.unique(out)) <= {1.0, 2.0} and (out != step).any()
    valid = np.zeros((30, 30), bool)
    valid[5:25, 5:25] = True
    valid[2, 2] = True  # an isolated valid pixel has too few valid neighbours
    kept = af.dot_window_filter(valid, 9, 0.6)
    assert not kept[2, 2] and kept[15, 15] and not kept[5, 5]


def test_ripple_is_smooth_noise_of_gain_times_sigma():
    """A ripple of gain 3 adds std 3 sigma (total sqrt(1 + 9) sigma) that is smooth: the 25 px
    plane residual is well above the 7 px one, as on the real SR300 / F200 scenes; without
    it the noise is white (ratio about 1)."""
    from studio.synth.statistics import depth_statistics

    preset = _preset("realsense-sr300", flying_probability=0.0)
    size = (320, 240)
    plain_std, z = _plane_std(preset, 0.6, {}, size)
    rippled_std, _ = _plane_std(preset, 0.6, {"ripple_gain": 3.0, "ripple_scale_px": 8.0}, size)
    assert rippled_std == pytest.approx(np.sqrt(10.0) * plain_std, rel=0.2)
    _, plain = _measure(preset, size, 0.6)
    _, rippled = _measure(preset, size, 0.6, state={"ripple_gain": 3.0, "ripple_scale_px": 8.0})
    assert depth_statistics(plain).noise_ratio < 1.3
    assert depth_statistics(rippled).noise_ratio > 2.0


def test_ripple_is_drawn_per_scene_for_the_camera_families_only():
    from studio.synth.sensors import sample_sensor_state

    rng = np.random.default_rng(0)
    states = [sample_sensor_state(get_preset("realsense-d435"), rng) for _ in range(400)]
    share = np.mean(["ripple_gain" in s for s in states])
    assert share == pytest.approx(get_preset("realsense-d435").artefacts.ripple_probability, abs=0.07)
    gains = [s["ripple_gain"] for s in states if "ripple_gain" in s]
    assert 0.5 <= min(gains) and max(gains) <= 6.0 and all("subpixel_px" in s for s in states)
    assert sample_sensor_state(get_preset("zivid-two"), rng) == {}
    never = _preset("realsense-sr300", ripple_probability=0.0)
    assert all("ripple_gain" not in sample_sensor_state(never, rng) for _ in range(50))
