"""Ground truth on hand-built scenes whose answer is known (camera straight above, 640x400)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from studio.synth.ground_truth import (GraspQualityParams, ObjectTruth, disc_kernel, grasp_quality,
                                       pixel_points)
from studio.synth.layout import drop_at
from studio.synth.objects import BinConfig, make_object
from studio.scene_io import Intrinsics

from .conftest import CLEAR, WHITE, at, box, project, render_objects

P = GraspQualityParams()


def _disc(r: float) -> np.ndarray:
    """Binary disc structuring element of radius r pixels."""
    k = disc_kernel(r)
    return (k > 0).astype(np.uint8)


class TestDiscKernel:
    def test_sums_to_one_and_is_round(self):
        k = disc_kernel(3)
        assert k.shape == (7, 7)
        assert k.sum() == pytest.approx(1.0)
        assert k[3, 0] > 0 and k[0, 0] == 0  # (3, 0) is on the circle, the corner is not

    def test_fractional_radius(self):
        assert (disc_kernel(2.5) > 0).sum() == 21  # offsets with x^2 + y^2 <= 6.25


class TestPixelPoints:
    def test_back_projection(self):
        K = Intrinsics(100.0, 100.0, 1.0, 1.0)
        d = np.full((3, 3), 2.0, np.float32)
        d[0, 0] = 0.0
        pts = pixel_points(d, K)
        np.testing.assert_allclose(pts[2, 2], [0.02, 0.02, 2.0], rtol=1e-6)
        assert np.isnan(pts[0, 0]).all()


@pytest.fixture(scope="module")
def scene():
    """A 200 x 150 x 50 mm box lying flat at the bin centre: (render, ground-truth terms)."""
    _, rend, terms = render_objects([at(1, box(200, 150, 50), 0.0, 0.0)])
    return rend, terms


class TestSingleBox:
    """A 200 x 150 x 50 mm box lying flat at the bin centre."""

    def test_centre_is_the_best_pixel(self, scene):
        rend, terms = scene
        q = terms.quality
        u, v = project(rend.camera, np.array([0.0, 0.0, 0.05]))
        vy, ux = np.unravel_index(int(np.argmax(q)), q.shape)
        assert abs(ux - u) <= 1.0 and abs(vy - v) <= 1.0
        # Hand-worked: flat top (planarity 1), q = 0.25 + 0.75 (1 - d / 125 mm), d = distance of
        # the pixel's point from the box centre, 125 mm = the box's half diagonal.
        pts = pixel_points(rend.first.depth_m, rend.camera.intrinsics)
        com = terms.distance_mm  # distance to the COM, horizontal
        d = float(com[vy, ux])
        p_cam = pts[vy, ux]
        assert d < 2.0 and p_cam[2] == pytest.approx(1.15, abs=1e-4)
        assert q[vy, ux] == pytest.approx(0.25 + 0.75 * (1 - d / 125.0), abs=1e-4)
        assert q[vy, ux] > 0.98

    def test_border_band_is_zero_inside_positive(self, scene):
        rend, terms = scene
        mask = (rend.instances == 1).astype(np.uint8)
        r = float(terms.radius_px[rend.instances == 1].max())
        assert r == pytest.approx(576.13 * 10 / 1150, rel=0.01)  # fx * 10 mm / z
        inner = cv2.erode(mask, _disc(r + 1.5)).astype(bool)
        band = mask.astype(bool) & ~cv2.erode(mask, _disc(r - 1)).astype(bool)
        assert band.sum() > 100
        assert np.all(terms.quality[band] == 0)
        assert np.all(terms.quality[inner] > 0.25)

    def test_floor_and_bin_are_zero(self, scene):
        rend, terms = scene
        assert np.all(terms.quality[rend.instances == 0] == 0)

    def test_quality_rises_towards_the_centre(self, scene):
        rend, terms = scene
        u, v = project(rend.camera, np.array([0.0, 0.0, 0.05]))
        row = terms.quality[int(round(v))]
        cols = np.nonzero(row > 0)[0]
        left = row[cols[0]:int(u)]
        right = row[int(u) + 1:cols[-1] + 1]
        assert np.all(np.diff(left) > 0) and np.all(np.diff(right) < 0)

    def test_quality_in_unit_interval(self, scene):
        _, terms = scene
        assert terms.quality.dtype == np.float32
        assert terms.quality.min() >= 0 and terms.quality.max() <= 1


def test_touching_boxes_gap_is_zero():
    """Two boxes of equal height touching at x = 0: the top is one continuous plane, yet no cup
    disc may straddle the seam."""
    a, b = box(150, 100, 50), box(150, 100, 50)
    _, rend, terms = render_objects([at(1, a, -0.075, 0.0), at(2, b, 0.075, 0.0)])
    u0, v0 = project(rend.camera, np.array([0.0, 0.0, 0.05]))
    v = int(round(v0))
    depth = rend.first.depth_m[v]
    assert depth[int(u0) - 2] == pytest.approx(depth[int(u0) + 3], abs=1e-5)  # no depth step
    r = float(terms.radius_px[v, int(u0)])
    cols = np.arange(rend.camera.width)
    dist = np.abs(cols - u0)
    q = terms.quality[v]
    assert np.all(q[dist <= r] == 0)
    near = (dist >= r + 1.5) & (dist <= r + 10)
    assert near.sum() >= 10 and np.all(q[near] > 0)


def test_transparent_object_scores_zero():
    spec = make_object("box", {"length": 150, "width": 100, "height": 60}, [CLEAR])
    _, rend, terms = render_objects([at(1, spec, 0.0, 0.0)])
    assert (rend.instances == 1).sum() > 1000
    assert rend.transparent[rend.instances == 1].all()
    assert np.all(terms.quality == 0)


def test_object_under_another_scores_zero():
    """B (small) rests partly on A: A may not be picked, B may."""
    a, b = box(200, 150, 50), box(100, 80, 30)
    placed = drop_at([a, b], [(0.0, 0.0, 0.0), (0.12, 0.0, 0.0)], BinConfig())
    assert placed[1].supports == [1]
    # Overlap 30 x 80 mm of A's 200 x 150 mm top (the conservative cells add a rim).
    assert placed[0].covered_by == [2]
    assert placed[0].covered_fraction == pytest.approx(30 * 80 / (200 * 150), abs=0.02)
    assert placed[1].T_bin_object[2, 3] == pytest.approx(0.05 + 0.015, abs=1e-6)
    _, rend, terms = render_objects(placed)
    assert (rend.instances == 1).sum() > 1000
    assert np.all(terms.quality[rend.instances == 1] == 0)
    assert (terms.quality[rend.instances == 2] > 0).sum() > 100


def test_cylinder_planarity_hand_worked():
    """A lying cylinder of radius R: the normals in a disc of radius rho spread by
    S = rho / (2 R), so the best quality is 1 - (S / 0.25)^2 near the COM."""
    R = 50.0
    spec = make_object("cylinder", {"radius": R, "length": 200, "lying": 1}, [WHITE])
    _, rend, terms = render_objects([at(1, spec, 0.0, 0.0)])
    top = rend.instances == 1
    r_px = float(np.rint(terms.radius_px[top].max() * 2) / 2)
    z_top = 1.2 - 2 * R / 1000
    rho_mm = r_px * z_top * 1000 / rend.camera.intrinsics.fx
    expected = 1 - (rho_mm / (2 * R) / 0.25) ** 2
    assert terms.quality.max() == pytest.approx(expected, abs=0.04)


def test_narrow_cylinder_is_not_graspable():
    spec = make_object("cylinder", {"radius": 8, "length": 150, "lying": 1}, [WHITE])
    _, rend, terms = render_objects([at(1, spec, 0.0, 0.0)])
    assert (rend.instances == 1).sum() > 200
    assert np.all(terms.quality == 0)


def test_steep_surface_is_not_graspable():
    """Only the normal's tilt from 'up' decides: on a synthetic plane tilted 70 deg all is 0."""
    H, W = 60, 80
    K = Intrinsics(500.0, 500.0, (W - 1) / 2, (H - 1) / 2)
    depth = np.full((H, W), 1.0, np.float32)
    n = np.array([math.sin(math.radians(70)), 0.0, -math.cos(math.radians(70))], np.float32)
    normals = np.broadcast_to(n, (H, W, 3)).copy()
    ids = np.ones((H, W), np.int32)
    trans = np.zeros((H, W), bool)
    objs = {1: ObjectTruth(np.array([0, 0, 1.0], np.float32), 50.0)}
    up = np.array([0.0, 0.0, -1.0])  # camera looks down: up is -z
    q_steep = grasp_quality(depth, normals, ids, trans, K, objs, up).quality
    flat = np.broadcast_to(np.array([0, 0, -1.0], np.float32), (H, W, 3)).copy()
    q_flat = grasp_quality(depth, flat, ids, trans, K, objs, up).quality
    assert np.all(q_steep == 0)
    assert q_flat.max() > 0.9
    r = 500 * 10 / 1000  # 5 px
    assert np.all(q_flat[:5, :] == 0) and q_flat[int(r) + 2, W // 2] > 0  # image border


def test_params_change_the_cup_size():
    """A larger cup leaves a smaller graspable area on the same box."""
    spec = box(200, 150, 50)
    _, rend, small = render_objects([at(1, spec, 0.0, 0.0)])
    from studio.synth.generate import exact_quality

    big = exact_quality(rend, [at(1, spec, 0.0, 0.0)], GraspQualityParams(cup_radius_mm=25.0))
    assert 0 < (big.quality > 0).sum() < (small.quality > 0).sum()


def test_shapes_are_checked():
    K = Intrinsics(100.0, 100.0, 10.0, 10.0)
    depth = np.ones((20, 30), np.float32)
    with pytest.raises(ValueError, match=r"normals_camera: expected shape \(20, 30, 3\)"):
        grasp_quality(depth, np.zeros((20, 30), np.float32), np.zeros((20, 30), np.int32),
                      np.zeros((20, 30), bool), K, {}, np.array([0, 0, -1.0]))
