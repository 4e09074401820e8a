"""Workspace: the file format (validation names file and field), the mask, the estimate."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from studio.errors import StudioError
from studio.params import WorkspaceParams
from studio.geometry import GeometryParams, compute_geometry
from studio.scene_io import Intrinsics, Scene
from studio.workspace import (Box, Plane, Workspace, estimate_workspace, parse_workspace,
                              read_workspace, resolve_workspace, save_workspace,
                              workspace_to_dict)

K = Intrinsics(300.0, 300.0, 159.5, 119.5)
W, H = 320, 240


def _rot_x(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


BOXES = ((-0.1, 0.0, 0.08, 0.06, 0.05), (0.12, 0.05, 0.06, 0.06, 0.1))


def tabletop_cloud(tilt_deg: float = 30.0, table_dist_m: float = 0.8, boxes=BOXES,
                   table_half=(0.3, 0.2), panels=()):
    """Ray-cast depth (H, W) of a table (0.6 x 0.4 m) with two boxes (cx, cy, sx, sy, height),
    the floor 0.7 m below it and beyond its edges, seen from a camera tilted by ``tilt_deg``;
    and the table frame. ``panels`` are walls (x, height) standing on the table across its
    width at x (table frame, m)."""
    R = _rot_x(-tilt_deg)  # table frame -> camera: table normal tilted towards the camera
    n = R @ np.array([0.0, 0.0, -1.0])  # table 'up' in the camera frame (towards the camera)
    o = np.array([0.0, 0.0, table_dist_m])  # table centre
    e1, e2 = R @ np.array([1.0, 0, 0]), R @ np.array([0, 1.0, 0])
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1)
    best = np.full((H, W), np.inf)

    def hit_plane(p0, nn, inside):
        t = ((p0 @ nn) / (rays @ nn))
        pts = rays * t[..., None]
        ok = (t > 0) & inside(pts) & (t < best)
        best[ok] = t[ok]

    def local(pts):
        q = pts - o
        return q @ e1, q @ e2, q @ n

    hit_plane(o, n, lambda p: (np.abs(local(p)[0]) <= table_half[0])
              & (np.abs(local(p)[1]) <= table_half[1]))
    hit_plane(o - 0.7 * n, n, lambda p: np.ones(p.shape[:2], bool))  # the floor
    for cx, cy, sx, sy, hz in boxes:
        c = o + cx * e1 + cy * e2
        hit_plane(c + hz * n, n, lambda p, c=c, sx=sx, sy=sy: (np.abs((p - c) @ e1) <= sx / 2)
                  & (np.abs((p - c) @ e2) <= sy / 2))  # box tops
        for ax, half in ((e1, sx / 2), (e2, sy / 2)):  # box sides facing the camera
            for sgn in (-1, 1):
                face = c + sgn * half * ax
                other = e2 if ax is e1 else e1
                oh = sy / 2 if ax is e1 else sx / 2
                hit_plane(face, ax, lambda p, c=c, other=other, oh=oh, hz=hz:
                          (np.abs((p - c) @ other) <= oh) & ((p - c) @ n >= 0)
                          & ((p - c) @ n <= hz))
    for px, ph in panels:
        c = o + px * e1
        hit_plane(c, e1, lambda p, c=c, ph=ph: (np.abs((p - c) @ e2) <= table_half[1])
                  & ((p - c) @ n >= 0) & ((p - c) @ n <= ph))
    depth = np.where(np.isfinite(best), best, 0.0).astype(np.float32)
    return depth, n, o


def _cloud(depth):
    geo = compute_geometry(depth, K, float(np.median(depth[depth > 0])), GeometryParams())
    return geo.points_m, geo.normals


def test_tabletop_support_is_the_table_not_the_floor_behind_it():
    depth, n_true, o = tabletop_cloud()
    pts, nrm = _cloud(depth)
    trusted = depth > 0
    ws = estimate_workspace(pts, nrm, trusted, K)
    assert ws.plane is not None
    assert float(np.asarray(ws.plane.normal) @ n_true) > math.cos(math.radians(3))
    assert abs(ws.plane.height(o[None])[0]) < 0.01  # the table, not the floor 0.7 m below
    mask = ws.mask(pts, nrm, trusted)
    h_true = (pts - o) @ n_true
    tops = trusted & np.any([np.abs(h_true - b[4]) < 0.002 for b in BOXES], axis=0)
    sides = trusted & (h_true > 0.01) & (h_true < 0.2) & ~tops
    floor = trusted & (h_true < -0.1)
    table = trusted & (np.abs(h_true) < 0.002)
    assert mask[tops].mean() > 0.85
    assert mask[sides].mean() > 0.85  # the workspace keeps every object pixel ...
    steep = ws.too_steep(nrm)
    assert steep[sides].mean() > 0.8 and steep[tops].mean() < 0.1  # ... the approach judges
    assert not mask[floor].any()
    assert mask[table].mean() < 0.02


def test_camera_approach_keeps_steep_faces_that_face_the_camera():
    """A face 80 deg from the support's normal is steep; with ``camera_approach`` it is not
    where it faces the camera (53 deg from its line of sight here), and still is where it faces
    away (off the camera's rays)."""
    h, w = 40, 40
    pts = np.zeros((h, w, 3), np.float32)
    pts[..., 0], pts[..., 2] = -0.5, 1.0  # all on the camera's left: rays 27 deg off the axis
    t = math.radians(80)
    nrm = np.zeros((h, w, 3), np.float32)
    nrm[:, :20] = (math.sin(t), 0.0, -math.cos(t))   # turned towards the camera
    nrm[:, 20:] = (-math.sin(t), 0.0, -math.cos(t))  # turned away from it
    ws = Workspace(plane=Plane.make(np.array([0.0, 0.0, -1.0]), 1.0))
    assert ws.too_steep(nrm).all()
    with_camera = ws.too_steep(nrm, WorkspaceParams(camera_approach=True), pts)
    assert not with_camera[:, :16].any() and with_camera[:, 24:].all()
    assert (ws.too_steep(nrm, WorkspaceParams(), pts) == ws.too_steep(nrm)).all()  # off: as before


def shelf_front_cloud(side_x: float = -0.1, side_nz: float = -0.7):
    """Ray-cast depth (H, W) of a shelf compartment seen from the front: its back wall 1 m away
    (17 degrees to the view), a side wall at 55 degrees to the view through (side_x, 0, 0.8)
    that fills most of the image, and a box standing 0.1 m out from the back wall; with the
    back wall's and the side wall's normals and the box's pixels."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1)
    best = np.full((H, W), np.inf)
    owner = np.zeros((H, W), np.int64)

    def plane(n, p0, label, inside=lambda p: np.ones(p.shape[:2], bool)):
        n = np.asarray(n, float) / np.linalg.norm(n)
        t = (p0 @ n) / (rays @ n)
        ok = (t > 0) & inside(rays * t[..., None]) & (t < best)
        best[ok], owner[ok] = t[ok], label
        return n

    nb = plane([0.3, 0.0, -1.0], np.array([0.0, 0.0, 1.0]), 1)
    ns = plane([-1.0, 0.0, side_nz], np.array([side_x, 0.0, 0.8]), 2)
    x, y = -0.3, 0.05  # the box's centre on the back wall, then 0.1 m out from it
    c = np.array([x, y, (nb[2] - nb[0] * x) / nb[2]]) + 0.1 * nb
    e1 = np.cross(nb, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    plane(nb, c, 3, lambda p: (np.abs((p - c) @ e1) < 0.08) & (np.abs(p[..., 1] - c[1]) < 0.08))
    return np.where(np.isfinite(best), best, 0.0).astype(np.float32), nb, ns, owner == 3


def test_a_shelf_seen_from_the_front_rests_on_its_back_wall_not_a_larger_side_wall():
    """The side wall holds 2.7 x the back wall's points, at 55 degrees to the view: inliers x
    facing would take it (a wall standing across the compartment); inliers x facing^2 takes
    the back wall, and the box standing out from it is the workspace."""
    depth, nb, ns, box = shelf_front_cloud()
    pts, nrm = _cloud(depth)
    trusted = depth > 0
    back = trusted & (np.abs(pts @ nb - nb[2]) < 0.005)
    side = trusted & ~back & ~box
    assert side.sum() > 2 * back.sum()
    ws = estimate_workspace(pts, nrm, trusted, K)
    assert float(np.asarray(ws.plane.normal) @ nb) > math.cos(math.radians(3))
    mask = ws.mask(pts, nrm, trusted)
    assert mask[box].mean() > 0.8
    # the side wall bounds the region (one wall: no bin); it leans 18 degrees off upright,
    # so a strip of it stays over the region's edge, where the approach test drops it
    assert mask[side].mean() < 0.15 and mask[back].mean() < 0.02
    assert (mask & ~ws.too_steep(nrm))[side].mean() < 0.02


def _support_offset(boxes, **kw):
    """Height (m) of the table centre above the estimated support plane, and the masks."""
    depth, n_true, o = tabletop_cloud(boxes=boxes, **kw)
    pts, nrm = _cloud(depth)
    trusted = depth > 0
    ws = estimate_workspace(pts, nrm, trusted, K)
    assert ws.plane is not None
    h_true = (pts - o) @ n_true
    return ws.plane.height(o[None])[0], ws.mask(pts, nrm, trusted), trusted, h_true, ws


def test_coplanar_box_tops_are_not_a_support_above_the_table():
    # four flat boxes (5 cm) whose tops are one plane, a tall box standing among them: the
    # table is seen between the tops, so the tops' plane is not the support
    flat = [(sx * 0.14, sy * 0.1, 0.14, 0.1, 0.05) for sx in (-1, 1) for sy in (-1, 1)]
    off, mask, trusted, h, _ = _support_offset(flat + [(0.0, 0.0, 0.06, 0.06, 0.15)],
                                               table_half=(0.6, 0.45), table_dist_m=0.6)
    assert abs(off) < 0.01
    tops = trusted & (np.abs(h - 0.05) < 0.002)
    assert mask[tops].mean() > 0.85  # the flat boxes are objects, not the support surface


def _tops(h, boxes, trusted):
    """Pixels on the top faces of the boxes (heights within 2 mm)."""
    return trusted & np.any([np.abs(h - b[4]) < 0.002 for b in boxes], axis=0)


def test_a_table_filling_the_view_with_small_objects_is_no_packed_layer():
    few = ((-0.05, 0.0, 0.05, 0.04, 0.04), (0.08, 0.03, 0.04, 0.04, 0.06))
    off, mask, trusted, h, ws = _support_offset(few, table_half=(2.0, 2.0))
    assert abs(off) < 0.01, ws.notes
    assert mask[trusted & (np.abs(h) < 0.002)].mean() < 0.02  # the table is not foreground
    assert mask[_tops(h, few, trusted)].mean() > 0.8


def test_an_empty_plane_filling_the_view_stays_the_support():
    # nothing stands on it and nothing is seen through it: an empty bin floor, no objects
    off, mask, trusted, _, ws = _support_offset((), table_half=(2.0, 2.0))
    assert abs(off) < 0.005, ws.notes
    assert ws.box is None and "nothing rests" in " ".join(ws.notes)
    assert mask[trusted].mean() < 0.01


def test_an_empty_table_over_the_floor_is_the_support_not_an_object():
    """Nothing stands on the table or on the room's floor around it: the table is the support
    all the same (before, the floor was, and the whole empty table stood above it as an
    object for the analytic Q to grasp)."""
    off, mask, trusted, h, ws = _support_offset((), table_half=(0.3, 0.2))
    assert abs(off) < 0.005, ws.notes
    assert not mask[trusted & (np.abs(h) < 0.003)].any()
    assert not mask[trusted].any()


def test_a_packed_layer_filling_the_view_moves_the_support_below_it():
    # boxes 8 cm high packed with 12 mm gaps over the whole view: the table shows only in
    # the gaps, so the plane of the tops is no support; the support goes below the layer
    layer = [(x, y, 0.088, 0.068, 0.08) for x in np.arange(-0.65, 0.66, 0.1)
             for y in np.arange(-0.56, 0.57, 0.08)]
    off, mask, trusted, h, ws = _support_offset(layer, table_half=(2.0, 2.0))
    assert 0.0 < off < 0.03 and "packed layer" in " ".join(ws.notes), ws.notes  # at the table
    assert mask[_tops(h, layer, trusted)].mean() > 0.8  # the box tops are objects


def test_workspace_file_round_trip_and_backup(tmp_path):
    T = np.eye(4)
    T[:3, 3] = (0.01, -0.02, 1.1)
    T[:3, :3] = _rot_x(180)  # box z up = towards the camera
    ws = Workspace(Plane.make(np.array([0, 0, -1.0]), 1.1), Box(T, (0.6, 0.4, 0.2), 0.01),
                   ((0, 0), (100, 0), (100, 80)), notes=("hand-made",))
    path = tmp_path / "workspace.json"
    save_workspace(ws, path)
    back = read_workspace(path)
    assert workspace_to_dict(back) == workspace_to_dict(ws)
    assert back.box.is_bin and len(back.box.walls()) == 4
    save_workspace(Workspace(ws.plane), path)
    assert read_workspace(path).box is None
    assert read_workspace(tmp_path / "workspace.json.bak").box is not None  # previous kept


def _good() -> dict:
    T = np.eye(4)
    T[:3, :3] = _rot_x(180)
    T[2, 3] = 1.0
    return {"format": "studio-workspace", "version": 1,
            "support_plane": {"normal": [0, 0, -1], "d": 1.0},
            "bin": {"T_camera_bin": T.tolist(), "inner_size_m": [0.6, 0.4, 0.2],
                    "wall_thickness_m": 0.01}}


@pytest.mark.parametrize("mangle,field,words", [
    (lambda d: d.update(format="scene"), "format", "not a workspace"),
    (lambda d: d["support_plane"].update(normal=[0, 0, 0]), "support_plane.normal", "zero"),
    (lambda d: d["support_plane"].update(d=float("nan")), "support_plane.d", "finite"),
    (lambda d: d["bin"].update(inner_size_m=[0.6, -0.4, 0.2]), "bin.inner_size_m", "positive"),
    (lambda d: d["bin"].update(inner_size_m=[600, 400, 200]), "bin.inner_size_m", "positive"),
    (lambda d: d["bin"]["T_camera_bin"][0].__setitem__(0, 2.0), "bin.T_camera_bin", "rigid"),
    (lambda d: d["bin"].update(wall_thickness_m=0), "bin.wall_thickness_m", "range"),
    (lambda d: d.update(roi_box={"T_camera_box": np.eye(4).tolist(), "size_m": [1, 1, 1]}),
     "roi_box", "not both"),
    (lambda d: d["bin"]["T_camera_bin"].__setitem__(2, [0, 0, 1, 1.0]) or
     d["bin"]["T_camera_bin"].__setitem__(1, [0, 1, 0, 0]), "bin", "contradictory"),
    (lambda d: d.update(roi_polygon_px=[[0, 0], [1, 1]]), "roi_polygon_px", "3 or more"),
    (lambda d: d.update(colour="red"), "workspace.colour", "unknown key"),
])
def test_bad_workspace_files_name_the_file_and_field(tmp_path, mangle, field, words):
    d = _good()
    mangle(d)
    path = tmp_path / "workspace.json"
    path.write_text(json.dumps(d))
    with pytest.raises(StudioError) as err:
        read_workspace(path)
    assert err.value.file == path and err.value.field == field
    assert words in str(err.value)


def test_truncated_and_non_json_files_are_clear_errors(tmp_path):
    path = tmp_path / "workspace.json"
    path.write_text(json.dumps(_good())[:40])
    with pytest.raises(StudioError, match="invalid JSON at line 1"):
        read_workspace(path)
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(StudioError, match="UTF-8"):
        read_workspace(path)


def test_scene_file_wins_then_cell_file_then_mode(tmp_path):
    depth, _, _ = tabletop_cloud()
    pts, nrm = _cloud(depth)
    cell = tmp_path / "cell"
    scene_dir = cell / "scene_0"
    scene_dir.mkdir(parents=True)
    scene = Scene(depth, K, path=scene_dir)
    args = (scene, pts, nrm, depth > 0)
    # no file: the estimate, from the empty-bin image when there is one
    assert resolve_workspace(*args, "auto").source == "auto"
    with_bg = Scene(depth, K, background_depth_m=depth, path=scene_dir)
    from_bg = resolve_workspace(with_bg, *args[1:], "auto")
    assert from_bg.source == "auto (empty-bin image)" and from_bg.plane is not None
    assert resolve_workspace(*args, "estimate").source == "auto"
    with pytest.raises(StudioError, match="no workspace.json"):
        resolve_workspace(*args, "file")
    (cell / "workspace.json").write_text(json.dumps(_good()))
    assert resolve_workspace(*args, "auto").source == str(cell / "workspace.json")
    d = _good()
    del d["bin"]
    (scene_dir / "workspace.json").write_text(json.dumps(d))
    own = resolve_workspace(*args, "estimate")
    assert own.source == str(scene_dir / "workspace.json") and own.box is None
    (scene_dir / "workspace.json").write_text("{")
    with pytest.raises(StudioError) as err:
        resolve_workspace(*args, "auto")
    assert err.value.file == scene_dir / "workspace.json"


def test_parse_accepts_an_empty_workspace():
    ws = parse_workspace({"format": "studio-workspace", "version": 1})
    assert ws.empty


def test_a_large_box_top_with_one_object_on_it_is_not_the_support():
    """A big flat box on the table with one small box standing on it, eight objects around it:
    the box top is a nearer plane parallel to the table that holds something, as a table over
    the floor does, but only a small share of what rests on the table (``min_nearer_share``),
    so the table stays the support and the big box is an object (before, the box top was the
    support and only the small box on it was kept)."""
    spots = [(-0.4, -0.3), (-0.4, 0.0), (-0.4, 0.3), (0.4, -0.3), (0.4, 0.0), (0.4, 0.3),
             (0.0, -0.33), (0.0, 0.33)]
    objs = [(x, y, 0.08, 0.08, hz) for (x, y), hz in
            zip(spots, (0.06, 0.09, 0.08, 0.05, 0.07, 0.06, 0.08, 0.05))]
    big, small = (0.0, 0.0, 0.36, 0.24, 0.04), (0.1, 0.0, 0.05, 0.05, 0.08)
    off, mask, trusted, h, ws = _support_offset(objs + [big, small], table_half=(0.6, 0.45),
                                                table_dist_m=0.6)
    assert abs(off) < 0.01, ws.notes  # the table, not the box top 4 cm above it
    assert mask[_tops(h, [big], trusted)].mean() > 0.8  # the big box is graspable


def test_a_wall_that_bounds_few_of_the_objects_is_not_a_bin_wall():
    """A panel standing across the table, three of the four objects on one side of it and the
    fourth far out on the other, so that the panel lies on the three's side of the middle: as a
    bin wall it would cut the region down to the fourth object; it bounds less than half of
    what rests on the table (``min_bin_share``), so it is ignored and every object is kept."""
    objs = [(-0.22, -0.12, 0.07, 0.07, 0.06), (-0.22, 0.0, 0.07, 0.07, 0.05),
            (-0.22, 0.12, 0.07, 0.07, 0.08), (0.25, 0.0, 0.07, 0.07, 0.07)]
    off, mask, trusted, h, ws = _support_offset(objs, panels=[(-0.1, 0.25)],
                                                table_half=(0.35, 0.25))
    assert abs(off) < 0.01, ws.notes
    assert "not bin walls" in " ".join(ws.notes), ws.notes  # objects beyond it: no wall
    for b in objs:  # (the panel hides part of the tops next to it)
        assert mask[_tops(h, [b], trusted)].mean() > 0.6, (b, ws.notes)


@pytest.mark.slow
def test_an_empty_tote_on_the_floor_is_one_region_with_its_ground():
    """A synthetic tote whose floor lies within the plane tolerance of the ground around it
    (seed 104 of the random-camera totes, a Kinect v1): the empty-bin image's support plane
    holds both, in separate pixel parts. The region is all of its visible surface; with the
    largest part alone (the ground beside the tote) the region ended beside the objects and
    kept 27 % of their pixels."""
    from studio.pipeline import DetectParams, prepare
    from studio.synth.generate import generate_scene
    from studio.synth.viewpoint import PoseSpec

    sc = generate_scene("typical", 104, (320, 240), camera="random", scene_type="tote",
                        pose=PoseSpec("random"))
    pr = prepare(sc, DetectParams(quality="analytic"))
    assert pr.workspace.source == "auto (empty-bin image)"
    obj = (sc.instances > 0) & pr.prep.measured
    assert pr.workspace_mask[obj].mean() > 0.95, pr.workspace.notes
    assert pr.workspace_mask[(sc.instances == 0) & pr.prep.measured].mean() < 0.05


def test_an_empty_bin_image_of_a_table_with_furniture_on_the_floor_has_the_table_as_support():
    """An empty-bin image of a table whose room floor holds boxes beside it: the floor
    holds something, the table nothing. In a scene the floor would stay the support (the
    table an object on it); in an empty-bin image what stands on the floor is the table and
    the cell's furniture, so the table is the support (before, the whole room floor was the
    region and its noise could seed objects anywhere on it)."""
    stuff = [(x, y, 0.08, 0.08, -0.6) for x in (-0.5, 0.5) for y in (-0.3, 0.0, 0.3)]
    depth, n_true, o = tabletop_cloud(boxes=stuff, table_half=(0.25, 0.18))  # boxes on the floor
    pts, nrm = _cloud(depth)
    trusted = depth > 0
    scene_ws = estimate_workspace(pts, nrm, trusted, K)
    empty_ws = estimate_workspace(pts, nrm, trusted, K, empty=True)
    assert abs(scene_ws.plane.height(o[None])[0]) > 0.5, scene_ws.notes  # the floor
    assert abs(empty_ws.plane.height(o[None])[0]) < 0.005, empty_ws.notes  # the table
