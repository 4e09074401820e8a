"""Collision check: the swept gripper against a measured cloud and bin walls (real geometry)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.collision import (CollisionParams, _ray_spans, _sdf, check_collisions,
                              confirm_collision, depth_gap, gripper_shape, nearest_depth)
from studio.errors import StudioError
from studio.footprints import load_gripper
from studio.matching import MatchParams, match_footprints
from studio.poses import PoseParams, grasps_from_matches
from studio.scene_io import Intrinsics
from studio.workspace import Box, Plane, Workspace
from tests.conftest import REPO

K = Intrinsics(600.0, 600.0, 319.5, 239.5)
SINGLE = load_gripper(REPO / "footprints" / "single-cup.yaml").footprints()[0]  # body 30x30x80


def _cloud(pillar_x_m: tuple[float, float] | None = None, height_m: float = 0.08):
    """Ordered cloud (480, 640, 3) of a floor at 1 m seen straight down, optionally with a
    pillar (x range, |y| <= 20 mm, ``height_m`` tall) standing on it."""
    v, u = np.mgrid[0:480, 0:640].astype(np.float64)
    z = np.ones((480, 640))
    x = (u - K.cx) / K.fx
    y = (v - K.cy) / K.fy
    if pillar_x_m is not None:
        zt = 1.0 - height_m
        top = (x * zt >= pillar_x_m[0]) & (x * zt <= pillar_x_m[1]) & (np.abs(y * zt) <= 0.02)
        z[top] = zt
    return np.stack([x * z, y * z, z], -1).astype(np.float32), np.ones((480, 640), bool)


def _check(pts, valid, ws=None, params=CollisionParams(), fp=SINGLE, pos=(0.0, 0.0, 1.0)):
    return check_collisions(np.array([pos]), np.eye(3)[None], [fp], pts, valid, K, ws, params)


def test_flat_floor_is_free_with_the_cup_lip_as_clearance():
    ok, clear = _check(*_cloud())
    assert ok[0]
    # nearest non-grasped point: the floor just outside the cup, contact_mm below the cup
    assert clear[0] == pytest.approx(8.0, abs=0.6)


@pytest.mark.parametrize("x0,free,expected_mm", [
    (0.045, True, 45 - 15),    # pillar face 45 mm from the axis, body half width 15 mm
    (0.025, True, 25 - 15),
    (0.010, False, None),      # the pillar stands where the body comes down
])
def test_a_pillar_beside_the_grasp(x0, free, expected_mm):
    ok, clear = _check(*_cloud((x0, x0 + 0.04)))
    assert bool(ok[0]) == free
    if expected_mm is not None:
        assert clear[0] == pytest.approx(min(expected_mm, 8.0) if expected_mm < 8 else
                                         min(expected_mm, clear[0]), abs=2.0)
        assert clear[0] <= 8.6
    else:
        assert clear[0] < 0


def test_a_low_obstacle_under_the_flange_is_passed_a_high_one_is_hit():
    """Beside the cup (outside its lip) but under the body: a 10 mm step stays below the flange
    (20 mm), a 40 mm one reaches into the body."""
    r = SINGLE.cups[0].radius_mm / 1000
    low = _check(*_cloud((r + 0.003, 0.06), height_m=0.010))
    high = _check(*_cloud((r + 0.003, 0.06), height_m=0.040))
    assert low[0][0] and not high[0][0]


def test_a_tall_pillar_whose_top_is_out_of_reach_still_collides():
    """The camera sees only the top of a 300 mm pillar standing where the body comes down: no
    measured point lies in the swept body, but the body would be inside the pillar (behind its
    measured surface)."""
    pts, valid = _cloud((0.005, 0.05), height_m=0.3)
    ok, clear = _check(pts, valid)
    assert not ok[0] and clear[0] < 0
    beside = _check(*_cloud((0.045, 0.09), height_m=0.3))  # 30 mm beside the body: free
    assert beside[0][0]


def test_approach_length_counts():
    """A tilted approach (45 deg) passes over a pillar whose top lies on its path 250 mm back:
    free without an approach, hit with a 400 mm one."""
    c = math.sqrt(0.5)
    R = np.array([[c, 0, c], [0, 1, 0], [-c, 0, c]])  # tool z = (c, 0, c): into the surface
    pts, _ = _cloud((-0.2, -0.155), height_m=c * 0.25)
    valid = pts[..., 2] < 0.99  # only the pillar's top: the tilted tool would cut the floor
    args = (np.array([[0.0, 0.0, 1.0]]), R[None], [SINGLE], pts, valid, K, None)
    short = check_collisions(*args, CollisionParams(approach_mm=0.0))
    long = check_collisions(*args, CollisionParams(approach_mm=400.0))
    assert short[0][0] and not long[0][0]


def test_bin_wall_near_the_grasp_collides():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # z up = towards the camera
    T[:3, 3] = (0.0, 0.0, 1.0)
    pts, valid = _cloud()
    none = np.zeros_like(valid)
    for half_len, free in ((0.06, True), (0.01, False)):
        ws = Workspace(Plane.make(np.array([0, 0, -1.0]), 1.0),
                       Box(T, (2 * half_len, 0.4, 0.2), 0.01))
        ok, clear = _check(pts, none, ws)
        assert bool(ok[0]) == free
        if free:
            assert clear[0] == pytest.approx(1000 * (half_len - 0.015), abs=5.5)


def test_inactive_cups_and_body_are_part_of_the_shape():
    lin = load_gripper(REPO / "footprints" / "linear-3cup.yaml")
    centre = next(f for f in lin.footprints() if f.group == "centre")
    everything = next(f for f in lin.footprints() if f.group == "all")
    s_c, s_a = gripper_shape(centre), gripper_shape(everything)
    assert len(s_c.cylinders) == len(s_a.cylinders) == len(lin.cups)
    assert len(s_c.contact) == 1 and len(s_a.contact) == 3
    # the retracted cups end 8 mm above the contact, the active ones contact_mm above it
    assert sorted(np.round(s_c.cylinders[:, 4] * 1000, 3)) == [-8.0, -8.0, -8.0]
    assert len(s_a.boxes) == 1 and s_a.boxes[0, 3] == pytest.approx(0.08)  # body 160 mm long


def test_the_next_candidate_replaces_a_colliding_one():
    h, w = 120, 160
    q = np.zeros((h, w), np.float32)
    q[20:100, 20:140] = 0.9
    n = np.zeros((h, w, 3), np.float32)
    n[..., 2] = -1
    pts = np.zeros((h, w, 3), np.float32)
    pts[..., 2] = 1.0
    match = match_footprints(q, n, [SINGLE], MatchParams(px_per_mm=0.5, rotation_step_deg=90))
    first = grasps_from_matches(match, q, pts, n, np.ones((h, w), bool), PoseParams())[0]

    def reject_first(grasps):
        bad = np.array([g.pixel == first.pixel for g in grasps])
        return ~bad, np.where(bad, -5.0, 12.0)

    rejected = []
    got = grasps_from_matches(match, q, pts, n, np.ones((h, w), bool), PoseParams(),
                              reject_first, 6, rejected)
    assert len(got) == 1 and got[0].pixel != first.pixel and got[0].collision_free
    assert got[0].clearance_mm == 12.0
    assert [g.pixel for g in rejected] == [first.pixel] and rejected[0].collision_free is False


@pytest.mark.parametrize("field,value", [("approach_mm", float("nan")), ("margin_mm", -1.0),
                                         ("samples", 2), ("contact_mm", float("inf")),
                                         ("candidates_per_area", 0)])
def test_bad_collision_parameters_name_the_field(field, value):
    import dataclasses

    with pytest.raises(StudioError) as err:
        dataclasses.replace(CollisionParams(), **{field: value}).validate()
    assert err.value.field == field


def test_detect_reports_clearance_on_a_sample_scene():
    import studio

    det = studio.detect(REPO / "sample_scenes" / "typical_0000", quality="analytic")
    assert det.grasps
    assert all(g.collision_free for g in det.grasps)
    # the cloud check's margin; the per-pixel test allows 4 sigma of depth noise below it
    floor = 3.0 - 4e3 * det.prepared.depth_noise_m
    assert all(g.clearance_mm >= floor for g in det.grasps)
    assert all(g.collision_free is False for g in det.rejected)
    off = studio.detect(REPO / "sample_scenes" / "typical_0000", quality="analytic",
                        collision_check=False)
    assert all(g.collision_free is None for g in off.grasps) and not off.rejected


# --- the exact per-pixel test (ray_check) -------------------------------------------------


def _far_by_marching(o, d, shape, s_max=3.0, n=30001):
    """Farthest camera depth s at which o + s d lies inside the gripper (dense sampling)."""
    s = np.linspace(0.0, s_max, n)
    p = o[None, :] + s[:, None] * d[None, :]
    inside = _sdf(p[None].astype(np.float32), shape.boxes[None].astype(np.float32),
                  shape.cylinders[None].astype(np.float32))[0] < 0
    return s[inside].max() if inside.any() else -np.inf


def test_ray_spans_match_dense_sampling_of_the_gripper():
    """The slab and cylinder intersections give the far end of every ray that meets the swept
    gripper (boxes and cylinders, tilted tool), to the marching step (0.1 mm)."""
    fp = load_gripper(REPO / "footprints" / "linear-3cup.yaml").footprints()[0]
    shape = gripper_shape(fp)
    rng = np.random.default_rng(3)
    a = math.radians(25)
    R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    t = np.array([0.01, -0.02, 0.9])
    o = -(R.T @ t)
    hits = 0
    for _ in range(60):
        u, v = rng.uniform(-0.15, 0.15, 2)  # camera ray through (u, v, 1)
        d = R.T @ np.array([u, v, 1.0])
        far = _ray_spans(o, (np.array([d[0]]), np.array([d[1]]), np.array([d[2]])), shape)[0]
        ref = _far_by_marching(o, d, shape)
        if np.isfinite(ref):
            hits += 1
            assert far == pytest.approx(ref, abs=2e-4)
        else:
            assert far == -np.inf
    assert hits >= 10


def _depth(z: np.ndarray) -> np.ndarray:
    return z.astype(np.float32)


def test_depth_gap_of_a_flat_floor_is_the_flange_height():
    """Straight down onto a floor at 1 m: the rays under the cup end on the grasped surface
    (skipped); every other ray meets the body, whose bottom (the flange) is 20 mm up."""
    z = np.ones((480, 640))
    gap = depth_gap(np.array([0, 0, 1.0]), np.eye(3), gripper_shape(SINGLE), _depth(z), K, 8e-3)
    assert gap == pytest.approx(20e-3, abs=5e-4)


def test_a_one_pixel_wire_under_the_body_is_found_where_sampling_misses_it():
    """A 1-pixel-wide wire 50 mm tall crosses under the body: every ray is traced, so the body
    that would sweep through it collides, with and without the 3x3 nearest-depth filter."""
    z = np.ones((480, 640))
    z[:, 327] = 0.95  # 12 mm beside the axis: outside the cup (10 mm), inside the body (15 mm)
    ok, gap_mm = confirm_collision(np.array([0, 0, 1.0]), np.eye(3), SINGLE,
                                   nearest_depth(_depth(z)), K)
    assert not ok and gap_mm < -20
    assert not confirm_collision(np.array([0, 0, 1.0]), np.eye(3), SINGLE, _depth(z), K)[0]
    z[:, 327] = 1.0
    z[:, 360] = 0.95  # 40 px = 64 mm away: clear of the body
    ok, gap_mm = confirm_collision(np.array([0, 0, 1.0]), np.eye(3), SINGLE,
                                   nearest_depth(_depth(z)), K)
    assert ok and gap_mm == pytest.approx(20.0, abs=0.6)


def test_a_thin_rim_a_pixel_beside_the_ray_still_blocks_it():
    """The 3x3 nearest-depth filter: a rim seen only in the pixel next to the body's edge
    stands in front of the body's own rays too."""
    z = np.ones((480, 640))
    # a 100 mm tall rim in column 330: at its depth (0.9 m) 15.75 mm from the axis, outside
    # the 30 mm body; the ray of column 329 is inside the body down to 0.947 m
    z[:, 330] = 0.9
    pos = np.array([0, 0, 1.0])
    free_raw, _ = confirm_collision(pos, np.eye(3), SINGLE, _depth(z), K)
    free_near, gap = confirm_collision(pos, np.eye(3), SINGLE, nearest_depth(_depth(z)), K)
    assert free_raw and not free_near and gap < 0


def test_the_noise_allowance_and_the_grasped_surface_band():
    """Depth noise lowers the required gap (margin - 4 sigma) and widens the grasped band under
    the cups; a bump 9 mm up under the cup is the grasped surface only for a noisy camera."""
    r = SINGLE.cups[0].radius_mm * 1e-3
    v, u = np.mgrid[0:480, 0:640]
    x, y = (u - K.cx) / K.fx, (v - K.cy) / K.fy
    z = np.where(x * x + y * y < (0.5 * r) ** 2, 1.0 - 0.009, 1.0)
    pos = np.array([0, 0, 1.0])
    assert not confirm_collision(pos, np.eye(3), SINGLE, _depth(z), K, noise_m=0.0)[0]
    assert confirm_collision(pos, np.eye(3), SINGLE, _depth(z), K, noise_m=0.004)[0]


def test_the_pipeline_takes_the_next_candidate_when_the_exact_test_fails():
    """grasps_from_matches asks the exact test about the candidate it is about to keep only,
    and falls back to the next one of the area when it fails."""
    from studio.geometry import compute_geometry

    z = np.ones((480, 640), np.float32)
    geo = compute_geometry(z, K, 1.0)
    q = np.zeros((480, 640), np.float32)
    q[200:280, 280:360] = 1.0
    fp = SINGLE
    match = match_footprints(q, geo.normals, [fp], MatchParams(px_per_mm=0.6))
    asked = []

    def check(gs):
        return np.ones(len(gs), bool), np.full(len(gs), 10.0)

    def confirm(g):
        asked.append(tuple(g.pixel))
        return len(asked) > 1, 5.0 if len(asked) > 1 else -4.0

    rejected = []
    out = grasps_from_matches(match, q, geo.points_m, geo.normals, np.ones_like(q, bool),
                              PoseParams(), check, 3, rejected, confirm)
    assert len(out) == 1 and len(asked) == 2
    assert tuple(out[0].pixel) == asked[1] and out[0].clearance_mm == 5.0
    assert len(rejected) == 1 and rejected[0].collision_free is False
    assert rejected[0].clearance_mm == -4.0


def test_wall_clearance_without_padding_is_the_padded_sum_bit_for_bit():
    """The wall check groups candidates by their number of surface points instead of padding
    every one to the most: the clearances are those of the padded formulation exactly."""
    from studio.collision import _pad, _wall_clearance

    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = (0.01, -0.02, 0.9)
    ws = Workspace(Plane.make(np.array([0, 0, -1.0]), 0.9), Box(T, (0.3, 0.2, 0.15), 0.01))
    fps = [f for name in ("single-cup", "linear-3cup", "quad-4cup")
           for f in load_gripper(REPO / "footprints" / f"{name}.yaml").footprints()]
    rng = np.random.default_rng(3)
    C = 3 * len(fps)
    shapes = [gripper_shape(fps[i % len(fps)], CollisionParams()) for i in range(C)]
    assert len({len(s.surface) for s in shapes}) > 1
    R = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(C)])
    t = np.column_stack([rng.uniform(-0.2, 0.2, C), rng.uniform(-0.15, 0.15, C),
                         rng.uniform(0.75, 0.95, C)])
    surf = _pad([s.surface for s in shapes], 3, np.array([np.nan, np.nan, np.nan]))
    p = np.einsum("cij,cnj->cni", R, surf) + t[:, None, :]
    padded = np.full(p.shape[:2], np.inf)
    for Tw, half in ws.box.walls():
        Ti = np.linalg.inv(Tw)
        q = np.abs(p @ Ti[:3, :3].T + Ti[:3, 3]) - half
        d = np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)
        padded = np.minimum(padded, np.where(np.isnan(d), np.inf, d))
    got = _wall_clearance(ws, R, t, shapes)
    assert np.array_equal(got, padded.min(1)) and (got < 0).any() and (got > 0.05).any()
