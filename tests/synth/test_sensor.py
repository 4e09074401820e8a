"""Sensor model: noise grows with depth, holes where a structured-light camera loses depth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from studio.synth.camera import Camera, look_at, zivid_two_intrinsics
from studio.synth.objects import BinConfig, Material, ground_part, make_object
from studio.synth.render import render, scene_geometry
from studio.synth.sensor import SensorModel, correlated_uniform, depth_edges, measure_depth
from studio.synth.shading import LightConfig, albedo_map, specular_map
from studio.synth.statistics import local_plane_residual_mm

from .conftest import CLEAR, GREY, at, box, environment, overhead_camera

CLEAN = SensorModel(spike_fraction=0.0, base_hole_probability=0.0)
GRAY = np.array([0.299, 0.587, 0.114], np.float32)


def _measure(placed, env, camera, model=CLEAN, seed=0):
    """(render, measured depth) of a hand-built scene."""
    geo = scene_geometry(placed, env)
    rend = render(geo, camera)
    alb = albedo_map(geo, rend.opaque)
    spec = specular_map(geo, rend, rend.opaque, LightConfig())
    depth = measure_depth(rend, np.einsum("hwc,c->hw", alb, GRAY), spec, np.random.default_rng(seed), model)
    return rend, depth


def _plane_noise_mm(height_m: float, model: SensorModel = CLEAN) -> tuple[float, float]:
    """(median local-plane residual in mm, depth in m) of a grey floor seen from height_m."""
    cam = overhead_camera((320, 200), height_m)
    rend, depth = _measure([], [ground_part(BinConfig(), GREY)], cam, model)
    centre = depth[50:150, 80:240]
    res = local_plane_residual_mm(centre)
    return float(np.nanmedian(res)), float(np.median(centre[centre > 0]))


def test_noise_grows_with_depth_as_a_plus_b_z2():
    near, z_near = _plane_noise_mm(0.6)
    far, z_far = _plane_noise_mm(1.8)
    sigma = lambda z: (CLEAN.noise_a_m + CLEAN.noise_b_per_m * z * z) * 1000  # noqa: E731
    assert far > 2.0 * near
    assert far / near == pytest.approx(sigma(z_far) / sigma(z_near), rel=0.25)
    # The local plane fit sees the white part and some of the smooth part of the noise.
    for measured, z in ((near, z_near), (far, z_far)):
        assert 0.6 * sigma(z) < measured < 1.1 * sigma(z)


def test_noise_free_model_is_exact_on_a_plane():
    model = dataclasses.replace(CLEAN, noise_a_m=0.0, noise_b_per_m=0.0)
    cam = overhead_camera((160, 100), 1.0)
    rend, depth = _measure([], [ground_part(BinConfig(), GREY)], cam, model)
    valid = depth > 0
    assert valid.mean() > 0.99
    np.testing.assert_allclose(depth[valid], rend.first.depth_m[valid], atol=1e-6)


@pytest.fixture(scope="module")
def box_scene():
    """A grey 200 x 150 x 50 mm box in the grey bin, clean sensor."""
    return _measure([at(1, box(200, 150, 50, GREY), 0.0, 0.0)], environment(), overhead_camera())


def test_projector_shadow_is_a_hole_band_beside_the_box(box_scene):
    """The projector sits 12 cm to the camera's +x: the box casts its shadow on the -x side,
    about 50 mm * 220 mm / 1150 mm - 50 mm * 100 mm / 1150 mm = 5.2 mm wide on the floor."""
    rend, depth = box_scene
    shadow = ~rend.projector_lit & (rend.instances == 0)
    assert shadow.any()
    assert np.all(depth[shadow] == 0)
    cols = np.arange(rend.camera.width)
    box_cols = cols[rend.instances[200] == 1]
    left = shadow[200] & (cols < box_cols.min()) & (cols >= box_cols.min() - 15)
    right = shadow[200] & (cols > box_cols.max()) & (cols <= box_cols.max() + 15)
    assert not right.any()
    assert left[box_cols.min() - 1]  # the band starts at the box's edge
    mm_per_px = 1200.0 / rend.camera.intrinsics.fx  # on the floor, 1.2 m away
    assert left.sum() * mm_per_px == pytest.approx(5.2, abs=1.5 * mm_per_px)


def test_flying_pixels_mix_fore_and_background(box_scene):
    rend, depth = box_scene
    edges, lo, hi = depth_edges(rend.first.depth_m, 0.01)
    mixed = edges & (depth > 0) & (depth > lo + 0.005) & (depth < hi - 0.005)
    assert mixed.sum() >= 10


def _incidence_deg(rend) -> np.ndarray:
    """The sensor's incidence angle: the larger of the camera's and the projector's (degrees)."""
    cam, hits = rend.camera, rend.first
    n = hits.normals_bin

    def cos_to(p: np.ndarray) -> np.ndarray:
        d = p - hits.points_bin
        return np.abs(np.einsum("hwc,hwc->hw", n, d)) / np.linalg.norm(d, axis=-1)

    cos = np.minimum(cos_to(cam.centre_bin_m), cos_to(cam.projector_bin_m))
    return np.degrees(np.arccos(np.clip(cos, 0, 1)))


def test_grazing_walls_lose_depth(box_scene):
    """The bin's inner walls are seen at 70-80 deg: holes ramp up from 68 deg (all at 82)."""
    rend, depth = box_scene
    angle = _incidence_deg(rend)
    wall = rend.first.hit & (angle > 70) & (angle < 80)
    floor = rend.first.hit & (angle < 30) & ~(~rend.projector_lit)
    assert wall.sum() > 500
    assert (depth[wall] == 0).mean() > 0.3 + (depth[floor] == 0).mean()
    steep = dataclasses.replace(CLEAN, grazing_start_deg=60.0, grazing_end_deg=69.0)
    rend2, depth2 = _measure([at(1, box(200, 150, 50, GREY), 0.0, 0.0)], environment(),
                             overhead_camera(), steep)
    past = rend2.first.hit & (_incidence_deg(rend2) > 69.0)
    assert past.sum() > 500 and np.all(depth2[past] == 0)


def test_dark_surfaces_lose_depth():
    black = box(200, 150, 50, Material((0.02, 0.02, 0.02)))
    rend, depth = _measure([at(1, black, 0.0, 0.0)], environment(), overhead_camera())
    top = rend.instances == 1
    assert (depth[top] == 0).mean() > 0.9
    rend, depth = _measure([at(1, box(200, 150, 50, GREY), 0.0, 0.0)], environment(), overhead_camera())
    assert (depth[rend.instances == 1] == 0).mean() < 0.1


def test_transparent_surfaces_give_holes_or_the_depth_behind():
    clear = make_object("box", {"length": 200, "width": 150, "height": 60}, [CLEAR])
    rend, depth = _measure([at(1, clear, 0.0, 0.0)], environment(), overhead_camera())
    px = rend.instances == 1
    holes = (depth[px] == 0).mean()
    assert 0.3 < holes < 0.9
    valid = px & (depth > 0)
    behind = depth[valid] > rend.first.depth_m[valid] + 0.03  # the floor, 60 mm further
    assert behind.mean() > 0.5


def test_spikes_fraction():
    model = dataclasses.replace(CLEAN, spike_fraction=0.01)
    cam = overhead_camera((320, 200), 1.2)
    rend, depth = _measure([], [ground_part(BinConfig(), GREY)], cam, model)
    far = depth > 1.5
    assert far.mean() == pytest.approx(0.01, abs=0.003)
    assert depth.max() <= model.spike_max_m


def test_deterministic_given_the_generator(box_scene):
    rend, depth = box_scene
    _, again = _measure([at(1, box(200, 150, 50, GREY), 0.0, 0.0)], environment(), overhead_camera())
    np.testing.assert_array_equal(depth, again)


def test_correlated_uniform_is_uniform():
    u = correlated_uniform(np.random.default_rng(0), (200, 300), 3.0, 0.6)
    assert u.min() >= 0 and u.max() < 1
    assert u.mean() == pytest.approx(0.5, abs=0.02)
    assert u.std() == pytest.approx(np.sqrt(1 / 12), abs=0.02)
    # Neighbours are correlated (hole blobs), far pixels are not.
    a = u - 0.5
    near = np.mean(a[:, :-1] * a[:, 1:]) / a.var()
    far = np.mean(a[:, :-50] * a[:, 50:]) / a.var()
    assert near > 0.3 and abs(far) < 0.05


def test_camera_tilt_keeps_projector_beside_camera():
    """The projector offset is in the camera frame: it follows a rolled camera."""
    T = look_at(np.array([0.0, 0.0, 1.2]), np.zeros(3), roll_rad=np.pi / 2)
    cam = Camera(zivid_two_intrinsics((64, 40)), 64, 40, T)
    np.testing.assert_allclose(np.linalg.norm(cam.projector_bin_m - cam.centre_bin_m), 0.12)
    np.testing.assert_allclose(cam.projector_bin_m[2], 1.2, atol=1e-9)
