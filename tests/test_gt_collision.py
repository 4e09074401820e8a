"""Ground-truth collision: constructed meshes beside a grasp (hit / miss), sampling bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from studio.collision import CollisionParams
from studio.errors import StudioError
from studio.footprints import load_library
from studio.gt_collision import (clip_triangle, grasp_intersects, meshes_from_parts,
                                 sample_triangles)

EYE = np.eye(3)  # tool frame = camera frame: approach along +z, the gripper at z < 0


def footprint(name: str, group: str = "all"):
    g = next(g for g in load_library() if g.name == name)
    return next(f for f in g.footprints() if f.group == group)


def box(lo, hi, iid=1):
    lo, hi = np.asarray(lo, float) * 1e-3, np.asarray(hi, float) * 1e-3
    m = trimesh.creation.box(extents=hi - lo)
    m.apply_translation((lo + hi) / 2)
    return (np.asarray(m.vertices), np.asarray(m.faces), iid)


def hit(parts, fp=None, pos=(0.0, 0.0, 0.0), R=EYE, **kw):
    meshes = meshes_from_parts(parts)
    return grasp_intersects(np.asarray(pos), R, fp or footprint("single-cup"), meshes, **kw)


def test_box_beside_the_body_hits_or_misses_by_a_millimetre():
    # single cup: body 30 x 30 mm (half 15) from z = -20 to -200 mm (80 mm + 100 mm approach)
    assert hit([box((16, -10, -60), (40, 10, -30))]) == (False, set())
    assert hit([box((14, -10, -60), (40, 10, -30))]) == (True, {1})
    # the approach sweep: 150 mm above the contact is still inside the swept body
    assert hit([box((-5, -5, -160), (5, 5, -150), iid=7)])[1] == {7}
    assert not hit([box((-5, -5, -260), (5, 5, -250))])[0]  # beyond the sweep


def test_grasped_surface_under_the_cup_is_ignored_but_a_step_is_not():
    floor = box((-200, -200, 0), (200, 200, 20), iid=0)  # the grasped surface at z = 0
    assert not hit([floor])[0]
    lip = box((-200, -200, -5), (200, 200, 20), iid=0)  # 5 mm up: within the 8 mm lip
    assert not hit([lip])[0]
    step = box((-200, -200, -10), (200, 200, 20), iid=0)  # 10 mm up: the cup's rigid part
    assert hit([step]) == (True, {0})
    assert not hit([step], params=CollisionParams(contact_mm=12.0))[0]


def test_tilted_approach_and_multi_cup_gripper():
    fp = footprint("linear-3cup")  # body 160 x 40 mm, cups at x = -50, 0, 50
    wall = box((85, -100, -100), (95, 100, 0))  # a wall 5 mm beyond the body's end (80)
    assert not hit([wall], fp)[0]
    a = math.radians(90)  # yaw the tool by 90 degrees: the body now runs along y
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    side = box((25, -100, -100), (35, 100, 0))  # 5 mm beside the yawed body (half width 20)
    assert not hit([side], fp, R=Rz)[0]
    assert hit([side], fp)[0]  # unyawed, the body reaches x = 80


def test_sampling_covers_every_point_within_the_bound():
    rng = np.random.default_rng(0)
    tris = rng.uniform(-0.05, 0.05, (20, 3, 3))
    s = 0.002
    pts = sample_triangles(tris, s)
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)
    w = rng.dirichlet(np.ones(3), (20, 200))
    q = np.einsum("mkj,mjd->mkd", w, tris).reshape(-1, 3)
    assert tree.query(q)[0].max() <= s / math.sqrt(3) + 1e-12


def test_clip_triangle_keeps_the_part_inside():
    tri = np.array([[-1.0, -1.0, 0.0], [3.0, -1.0, 0.0], [-1.0, 3.0, 0.0]])
    lo, hi = np.array([0.0, 0.0, -1.0]), np.array([1.0, 1.0, 1.0])
    part = clip_triangle(tri, lo, hi)
    area = sum(0.5 * np.linalg.norm(np.cross(t[1] - t[0], t[2] - t[0])) for t in part)
    assert area == pytest.approx(1.0)  # the unit square lies inside the triangle
    assert len(clip_triangle(tri, lo + 5, hi + 5)) == 0


def test_bad_spacing_is_a_clear_error():
    with pytest.raises(StudioError, match="out of range"):
        hit([box((0, 0, -50), (5, 5, -40))], spacing_mm=0.0)


@pytest.fixture(scope="module")
def synth_scene():
    from studio.synth import generate_scene

    return generate_scene("typical", 3, (120, 76), scene_type="tabletop")


@pytest.mark.slow
def test_regenerated_meshes_match_the_scene(synth_scene):
    from studio.gt_collision import scene_meshes

    sc = synth_scene
    m = scene_meshes(sc)
    ids = {o["id"] for o in sc.meta["objects"]}
    assert set(np.unique(m.instance)) == ids | {0}
    K = sc.intrinsics
    for k in ids:  # each object's vertices project onto its own pixels of instances.png
        v = m.triangles[m.instance == k].reshape(-1, 3)
        u = np.rint(K.fx * v[:, 0] / v[:, 2] + K.cx).astype(int)
        w = np.rint(K.fy * v[:, 1] / v[:, 2] + K.cy).astype(int)
        ok = (u >= 0) & (u < sc.shape[1]) & (w >= 0) & (w < sc.shape[0])
        mask = sc.instances == k
        if mask.sum() > 20 and ok.any():
            ys, xs = np.nonzero(mask)
            assert xs.min() - 3 <= np.median(u[ok]) <= xs.max() + 3
            assert ys.min() - 3 <= np.median(w[ok]) <= ys.max() + 3


def test_a_tampered_layout_is_refused(synth_scene):
    import copy

    from studio.gt_collision import scene_meshes

    sc = copy.deepcopy(synth_scene)
    sc.meta["objects"][0]["T_bin_object"][0][3] += 0.01
    with pytest.raises(StudioError, match="regenerated layout differs"):
        scene_meshes(sc)
    sc.meta["source"] = "camera"
    with pytest.raises(StudioError, match="studio synth"):
        scene_meshes(sc)


@pytest.mark.slow
def test_evaluate_reports_collide_with_and_without_the_check(synth_scene, tmp_path):
    from studio.evaluation import aggregate, evaluate
    from studio.pipeline import DetectParams
    from studio.scene_io import save_scene

    d = save_scene(synth_scene, tmp_path / "tt_0003")
    # workspace off: at 120x76 (10 mm per pixel) the estimated workspace's pixel-sized
    # erosion leaves no object big enough to grasp; the plane fits keep grasps to check
    res = evaluate([d], ["ours", "top-k-pixels"], params=DetectParams(
                       quality="analytic", workspace="off").replace(rotation_step_deg=30),
                   collision_modes=(True, False), background=False)
    t = aggregate(res)
    assert list(t) == ["tabletop:typical"]
    rows = t["tabletop:typical"]
    assert set(rows) == {"ours", "ours, no check", "top-k-pixels"}
    for r in rows.values():
        assert 0.0 <= r["collide"] <= 100.0 and 0.0 <= r["on_objects"] <= 100.0
    assert all(o.collides is not None for r in res for o in r.outcomes)


def test_scene_category_and_bad_collision_modes(tmp_path):
    from studio.evaluation import evaluate, scene_category

    assert scene_category({"category": "typical"}) == "typical"
    assert scene_category({"category": "typical", "synth": {"scene_type": "bin"}}) == "typical"
    assert scene_category({"category": "simple", "synth": {"scene_type": "tabletop"}}) == \
        "tabletop:simple"
    assert scene_category({"category": "closerange", "synth": {"scene_type": "tote"}}) == \
        "closerange"
    with pytest.raises(StudioError, match="collision modes"):
        evaluate([tmp_path], collision_modes=())


@pytest.mark.slow
def test_evaluate_names_the_switch_when_meshes_cannot_be_regenerated(synth_scene, tmp_path):
    import copy

    from studio.evaluation import evaluate
    from studio.pipeline import DetectParams
    from studio.scene_io import save_scene

    sc = copy.deepcopy(synth_scene)
    sc.meta["objects"][0]["T_bin_object"][0][3] += 0.01
    d = save_scene(sc, tmp_path / "tt_bad")
    p = DetectParams(quality="analytic").replace(rotation_step_deg=30)
    with pytest.raises(StudioError, match="no-gt-collision"):
        evaluate([d], ["single-cup"], params=p)
    res = evaluate([d], ["single-cup"], params=p, gt_collision=False)
    assert all(o.collides is None for r in res for o in r.outcomes)


@pytest.mark.slow
def test_eval_cli_collision_off_and_no_background(tmp_path):
    import subprocess
    import sys

    from tests.conftest import REPO
    from tests.test_evaluation import scene_with_gt

    scene_with_gt(tmp_path)
    out = tmp_path / "r.md"
    r = subprocess.run([sys.executable, "-m", "studio", "eval", str(tmp_path), "--quality",
                        "analytic", "--methods", "ours", "--collision", "off", "--no-background",
                        "--workspace", "estimate", "--out", str(out)],
                       capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stderr
    text = out.read_text()
    assert "| ours, no check |" in text and "| ours |" not in text
    assert "workspace estimate, background images ignored" in text
    assert "| - |" in text  # not a synthetic scene: no Collide figure


def test_a_box_between_the_cups_under_the_body_misses_by_two_millimetres():
    fp = footprint("linear-3cup")  # cups r = 12 at x = 0, 50; body bottom at z = -20 mm
    gap = box((14, -5, -18), (36, 5, -10))  # 2 mm from both cups and from the body
    assert hit([gap], fp) == (False, set())
    assert hit([box((11, -5, -18), (36, 5, -10))], fp)[0]  # 1 mm into the centre cup
    assert hit([box((14, -5, -21), (36, 5, -10))], fp)[0]  # 1 mm into the body
