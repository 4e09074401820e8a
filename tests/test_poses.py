"""Pixel to pose: rotations, quaternions, clustering, one grasp per graspable area."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.footprints import load_gripper
from studio.matching import MatchParams, match_footprints
from studio.poses import (
    PoseParams, cluster_graspable, depth_steps, grasps_from_matches, quaternion_to_rotation,
    rotation_to_quaternion, tool_rotation,
)
from tests.conftest import REPO


@pytest.mark.parametrize("normal,yaw", [([0, 0, -1], 0), ([0, 0, -1], 90), ([0.3, -0.2, -0.93], 35),
                                        ([0.9, 0, -0.44], 170)])
def test_tool_rotation_z_is_minus_normal_and_x_follows_yaw(normal, yaw):
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    R = tool_rotation(n, yaw)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], -n, atol=1e-12)
    assert R[2, 2] > 0  # approach points away from the camera
    d = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
    # x is the image yaw direction projected onto the surface plane: in span(d, z), along d
    assert abs(R[:, 0] @ np.cross(R[:, 2], d)) < 1e-9 and R[:, 0] @ d > 0


def test_fronto_parallel_yaw_zero_is_the_camera_frame():
    np.testing.assert_allclose(tool_rotation(np.array([0, 0, -1.0]), 0), np.eye(3), atol=1e-12)


def test_quaternion_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        R = tool_rotation(-a * np.sign(a[2] + 1e-9), rng.uniform(0, 360))
        q = rotation_to_quaternion(R)
        assert np.linalg.norm(q) == pytest.approx(1.0) and q[3] >= 0
        np.testing.assert_allclose(quaternion_to_rotation(q), R, atol=1e-9)
    assert rotation_to_quaternion(np.diag([1.0, -1.0, -1.0])) == pytest.approx([1, 0, 0, 0])


def test_depth_steps_ignore_slopes_and_find_steps():
    z = np.tile(np.linspace(0.8, 1.0, 100, dtype=np.float32), (50, 1))  # steep smooth slope
    assert not depth_steps(z, 1.0, 4.0).any()
    z[:, 50:] += 0.006  # a 6 mm step
    e = depth_steps(z, 1.0, 4.0)
    assert e[:, 47:53].all() and not e[:, :44].any() and not e[:, 56:].any()
    assert not depth_steps(z, 1.0, 8.0).any()


def _two_boxes():
    h, w = 100, 160
    q = np.zeros((h, w), np.float32)
    q[20:80, 10:70] = 0.9
    q[30:70, 100:150] = 0.8
    n = np.zeros((h, w, 3), np.float32)
    n[..., 2] = -1
    z = np.ones((h, w), np.float32)
    f = 200.0
    u = (np.arange(w) - w / 2) / f
    v = (np.arange(h) - h / 2) / f
    pts = np.stack(np.broadcast_arrays(u[None] * z, v[:, None] * z, z), -1).astype(np.float32)
    return q, n, pts


def test_one_grasp_per_graspable_area_near_its_centre():
    q, n, pts = _two_boxes()
    fps = load_gripper(REPO / "footprints" / "single-cup.yaml").footprints()
    p = MatchParams(px_per_mm=0.2, rotation_step_deg=30)
    res = match_footprints(q, n, fps, p)
    params = PoseParams(min_cluster_area_mm2=100)
    labels, stats, _ = cluster_graspable(q, 0.2, params)
    assert labels.max() == 2
    grasps = grasps_from_matches(res, q, pts, n, np.ones(q.shape, bool), params)
    assert len(grasps) == 2
    assert grasps[0].score >= grasps[1].score
    centres = sorted(tuple(g.pixel) for g in grasps)
    assert abs(centres[0][0] - 39.5) <= 3 and abs(centres[0][1] - 49.5) <= 3
    assert abs(centres[1][0] - 124.5) <= 3 and abs(centres[1][1] - 49.5) <= 3
    for g in grasps:
        assert np.linalg.norm(g.quaternion) == pytest.approx(1.0)
        assert g.rotation[2, 2] > 0.99  # approach along +z (away from the camera)
        u, v = g.pixel
        np.testing.assert_allclose(g.position, pts[v, u])
        assert g.gripper == "single-cup" and g.cups == ["a"]
        assert g.cup_pixels == [[u, v]]


def test_only_measured_pixels_become_grasps_and_top_k():
    q, n, pts = _two_boxes()
    fps = load_gripper(REPO / "footprints" / "single-cup.yaml").footprints()
    res = match_footprints(q, n, fps, MatchParams(px_per_mm=0.2, rotation_step_deg=30))
    measured = np.ones(q.shape, bool)
    measured[:, 90:] = False  # the right box has no measured depth
    g = grasps_from_matches(res, q, pts, n, measured, PoseParams(min_cluster_area_mm2=100))
    assert len(g) == 1 and g[0].pixel[0] < 90
    g = grasps_from_matches(res, q, pts, n, np.ones(q.shape, bool),
                            PoseParams(min_cluster_area_mm2=100, top_k=1))
    assert len(g) == 1


def test_small_areas_are_ignored():
    q, n, pts = _two_boxes()
    fps = load_gripper(REPO / "footprints" / "single-cup.yaml").footprints()
    res = match_footprints(q, n, fps, MatchParams(px_per_mm=0.2, rotation_step_deg=30))
    # the right box is 50 x 40 px = 250 x 200 mm at 0.2 px/mm: 50000 mm^2
    g = grasps_from_matches(res, q, pts, n, np.ones(q.shape, bool),
                            PoseParams(min_cluster_area_mm2=60000))
    assert len(g) == 1


def test_each_grasp_carries_its_footprint_channel_and_score_terms():
    """The grasp record: footprint, channel and terms agree with the matching's own maps."""
    h, w = 120, 160
    q = np.zeros((h, w), np.float32)
    q[20:100, 20:70] = 0.9
    q[30:90, 100:150] = 0.6
    n = np.zeros((h, w, 3), np.float32)
    n[..., 2] = -1
    pts = np.zeros((h, w, 3), np.float32)
    pts[..., 2] = 1.0
    fps = [f for g in (load_gripper(REPO / "footprints" / "linear-3cup.yaml"),
                       load_gripper(REPO / "footprints" / "single-cup.yaml")) for f in g.footprints()]
    match = match_footprints(q, n, fps, MatchParams(px_per_mm=0.5, rotation_step_deg=15))
    grasps = grasps_from_matches(match, q, pts, n, np.ones((h, w), bool), PoseParams())
    assert len(grasps) == 2
    for g in grasps:
        u, v = g.pixel
        assert g.footprint is match.footprints[g.footprint_index]
        assert g.footprint_index == int(match.o_type[v, u])
        ch = match.channels[g.channel]
        assert (ch.footprint, ch.yaw_deg) == (g.footprint_index, g.yaw_deg)
        assert g.terms.score == pytest.approx(g.score, abs=1e-5)
        assert g.terms.weight == pytest.approx(ch.weight)
        assert [c.id for c in g.terms.cups] == g.cups
        assert [list(c.pixel) for c in g.terms.cups] == g.cup_pixels
        d = g.to_dict()
        assert set(d["score_terms"]) == {"weight", "a", "mean_quality", "f_std", "penalty"}
        assert "footprint" not in d and "terms" not in d
    # the brighter area wins, and its Q shows in the terms
    assert grasps[0].pixel[0] < 80 and grasps[0].terms.a == pytest.approx(0.9, abs=1e-6)


def test_place_cups_clips_to_the_image_and_reports_the_share_inside():
    from studio.footprints import place_cups

    fp = load_gripper(REPO / "footprints" / "single-cup.yaml").footprints()[0]
    r = fp.cups[0].radius_mm
    (inside,) = place_cups(fp.cups, 1.0, 0.0, 50, 50, (100, 100))
    (edge,) = place_cups(fp.cups, 1.0, 0.0, 50, 0, (100, 100))  # centre on the left border
    (gone,) = place_cups(fp.cups, 1.0, 0.0, 50, -100, (100, 100))
    assert inside.inside == 1.0 and inside.area_px == pytest.approx(math.pi * r * r, rel=0.05)
    assert 0.45 < edge.inside < 0.6 and edge.cols.min() == 0
    assert gone.inside == 0.0 and gone.centre == (-100, 50)


def _near_strip(rows: tuple[int, int], h: int = 120, w: int = 200, z_near: float = 0.5):
    """Q, normals, points: a horizontal strip (Q 0.9, facing the camera) at ``z_near`` m, in a
    band of surfaces at that depth seen at a grazing 72 degrees (Q 0), in front of a floor at
    1 m: a shelf board's front edge between its faces, 0.5 m nearer than the back wall."""
    q = np.zeros((h, w), np.float32)
    n = np.zeros((h, w, 3), np.float32)
    n[...] = (0.0, -0.95, -0.31)
    z = np.ones((h, w), np.float32)
    q[rows[0]:rows[1], 20:180] = 0.9
    n[rows[0]:rows[1], :] = (0.0, 0.0, -1.0)
    z[30:90, :] = z_near
    f = 200.0
    u = (np.arange(w) - w / 2) / f
    v = (np.arange(h) - h / 2) / f
    pts = np.stack(np.broadcast_arrays(u[None] * z, v[:, None] * z, z), -1).astype(np.float32)
    return q, n, pts, f


def test_a_grasp_is_scored_with_its_footprint_at_its_own_depth():
    """The matching runs at the working depth's scale (1 m: 0.2 px/mm); a grasp on a surface at
    0.5 m gets the gripper as it lands there: cups 50 mm apart are 20 px apart, not 10."""
    q, n, pts, f = _near_strip((45, 75))  # 30 px = 75 mm tall at 0.5 m
    fps = load_gripper(REPO / "footprints" / "linear-3cup.yaml").footprints()
    match = match_footprints(q, n, fps, MatchParams(px_per_mm=0.2, rotation_step_deg=15))
    fixed = grasps_from_matches(match, q, pts, n, np.ones(q.shape, bool), PoseParams())
    own = grasps_from_matches(match, q, pts, n, np.ones(q.shape, bool), PoseParams(), fx_px=f)
    assert len(fixed) == len(own) == 1 and own[0].pixel == fixed[0].pixel

    def pitch(g) -> float:
        c = np.asarray(g.cup_pixels, float)
        return float(np.linalg.norm(np.diff(c, axis=0), axis=1).mean())

    assert len(own[0].cups) >= 2
    assert pitch(fixed[0]) == pytest.approx(50 * 0.2, abs=1.0)
    assert pitch(own[0]) == pytest.approx(50 * f / 500.0, abs=1.0)
    assert own[0].terms.cups[0].radius_px > fixed[0].terms.cups[0].radius_px
    assert own[0].score == pytest.approx(own[0].terms.score, abs=1e-9)


def test_a_near_strip_that_only_the_working_scale_fits_is_no_grasp():
    """A 10 mm strip 0.33 m from the camera (a board's front edge): the 20 mm cup fits it at the
    working depth's scale (1 m), but at the strip's own depth it hangs over the tilted faces
    beside it, so the edge-wrapping penalty drops the score below min_score: no grasp."""
    q, n, pts, f = _near_strip((57, 63), z_near=0.33)
    fps = load_gripper(REPO / "footprints" / "single-cup.yaml").footprints()
    match = match_footprints(q, n, fps, MatchParams(px_per_mm=0.2, rotation_step_deg=30))
    fixed = grasps_from_matches(match, q, pts, n, np.ones(q.shape, bool), PoseParams())
    assert len(fixed) == 1 and fixed[0].score > 0.5
    own = grasps_from_matches(match, q, pts, n, np.ones(q.shape, bool), PoseParams(), fx_px=f)
    assert own == [], [(g.score, g.terms.f_std, g.terms.a) for g in own]
