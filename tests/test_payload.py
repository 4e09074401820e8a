"""The static payload model (studio/payload.py) against hand-computed forces and moments, and
the footprint-file fields it reads (vacuum_kpa, friction, safety_factor, a cup's lip, area)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from studio.errors import StudioError
from studio.footprints import Cup, Gripper, dump_gripper_yaml, load_library, parse_gripper
from studio.payload import G, convex_hull, cup_outline, max_load_n, payload_of

#: 1000 mm^2 at 60 kPa: each cup pulls at most F = 60 N.
F = 60.0


def _gripper(*xs: float, radius: float = 10.0, **kw) -> Gripper:
    cups = tuple(Cup(f"c{i}", x, 0.0, "circle", radius_mm=radius, effective_area_mm2=1000.0)
                 for i, x in enumerate(xs))
    return Gripper("test", cups, (("all", tuple(c.id for c in cups)),), 360.0, **kw)


def _kg(w_n: float, safety: float = 2.0) -> float:
    return w_n / (G * safety)


DOWN = (0.0, 0.0, 1.0)  # gravity along the approach: a pick from above


def test_one_cup_on_axis_holds_its_pull():
    p = payload_of(_gripper(0.0).footprints()[0], (0, 0, 50), DOWN)
    assert p.holding_force_n == pytest.approx(F)
    assert p.max_kg == pytest.approx(_kg(F))  # 60 N / (9.81 x 2) = 3.06 kg
    assert p.limit == "pull" and p.sealed_cups == ("c0",) and p.com_offset_mm == 0


def test_one_cup_offset_load_tips_about_its_lip():
    # load e = 10 mm off a 10 mm cup: pull F at 0, compression C = F - W at the lip x = -10;
    # moment: 0 = W e + C (-10)... -> W = F r / (r + e) = 30 N
    p = payload_of(_gripper(0.0).footprints()[0], (10, 0, 50), DOWN)
    assert p.max_kg == pytest.approx(_kg(30.0)) and p.limit == "tipping"
    assert p.com_offset_mm == pytest.approx(10.0)


def test_two_cups_load_between_them():
    fp = _gripper(-50.0, 50.0).footprints()[0]
    centred = payload_of(fp, (0, 0, 40), DOWN)
    assert centred.max_kg == pytest.approx(_kg(2 * F)) and centred.limit == "pull"
    # load at x = 20: both cups pull 60 N, the far lip (x = -60) presses with C = 120 - W:
    # C * 60 = W * 20  ->  W = 90 N (tips about the far lip before either cup lets go)
    between = payload_of(fp, (20, 0, 40), DOWN)
    assert between.max_kg == pytest.approx(_kg(90.0)) and between.limit == "tipping"


def test_load_off_to_one_side_tips_the_cups():
    fp = _gripper(-50.0, 50.0).footprints()[0]
    # load at x = 100, outside the pattern: C * 60 = W * 100 with C = 120 - W -> W = 45 N,
    # less than one cup alone holds on its axis
    side = payload_of(fp, (100, 0, 40), DOWN)
    assert side.max_kg == pytest.approx(_kg(45.0)) and side.limit == "tipping"
    assert side.max_kg < payload_of(_gripper(0.0).footprints()[0], (0, 0, 40), DOWN).max_kg


def test_side_pick_holds_by_friction():
    # gravity across the cup plane: no pull against the weight, friction mu x the lips'
    # compression (all of the vacuum force, 120 N) = 0.5 x 120 = 60 N
    p = payload_of(_gripper(-50.0, 50.0).footprints()[0], (0, 0, 40), (1.0, 0.0, 0.0))
    assert p.max_kg == pytest.approx(_kg(60.0)) and p.limit == "friction"
    frictionless = _gripper(-50.0, 50.0, friction=0.0)
    assert payload_of(frictionless.footprints()[0], (0, 0, 40), (1, 0, 0)).max_kg == 0


def test_tilted_gravity_moment_from_the_depth_of_the_com():
    # gravity tilted 30 deg in x, CoM on the axis 100 mm deep: M = -c_z g_x = -50 mm per N;
    # q = -W M / C must stay within x <= 60 (the hull's right vertex):
    # 50 W = 60 (120 - W cos30) -> W = 7200 / (50 + 60 cos30) = 70.6 N; with mu = 1 friction,
    # W (sin30 + cos30) <= 120, allows 87.8 N; with mu = 0.5 it binds first (64.3 N)
    g = (math.sin(math.radians(30)), 0.0, math.cos(math.radians(30)))
    p = payload_of(_gripper(-50.0, 50.0, friction=1.0).footprints()[0], (0, 0, 100), g)
    w = 7200 / (50 + 60 * math.cos(math.radians(30)))
    assert p.max_kg == pytest.approx(_kg(w)) and p.limit == "tipping"
    slippery = payload_of(_gripper(-50.0, 50.0).footprints()[0], (0, 0, 100), g)
    assert slippery.max_kg == pytest.approx(_kg(60 / (0.5 + 0.5 * math.cos(math.radians(30)))))
    assert slippery.limit == "friction"


def test_unsealed_cups_do_not_hold():
    fp = _gripper(-50.0, 50.0).footprints()[0]
    p = payload_of(fp, (0, 0, 40), DOWN, [("c0", 0.9, 1.0), ("c1", 0.2, 1.0)])
    assert p.sealed_cups == ("c0",) and p.holding_force_n == pytest.approx(F)
    # the load sits 50 mm off the one sealed cup: W = F r / (r + e) = 60 * 10 / 60
    assert p.max_kg == pytest.approx(_kg(10.0))
    none = payload_of(fp, (0, 0, 40), DOWN, [("c0", 0.1, 1.0), ("c1", 0.9, 0.5)])
    assert none.max_kg == 0 and none.sealed_cups == () and none.limit == "none"


def test_closed_form_matches_a_brute_force_search():
    # random grippers and loads: at W* some compression centre in the hull balances, above it
    # none does (the hull test decides: q(W) = (S - W M) / C)
    rng = np.random.default_rng(3)
    for _ in range(50):
        xy = rng.uniform(-60, 60, (3, 2))
        hull = convex_hull(np.concatenate([xy + 5 * np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])
                                           [k] for k in range(4)]))
        f = rng.uniform(10, 50, 3)
        com = np.r_[rng.uniform(-80, 80, 2), rng.uniform(0, 100)]
        g = rng.normal(size=3)
        g[2] = abs(g[2]) + 0.2
        g /= np.linalg.norm(g)
        w, _ = max_load_n(f, xy, hull, com, g, 0.5)

        def feasible(W: float) -> bool:
            C = f.sum() - W * g[2]
            if C < -1e-9 or W * math.hypot(g[0], g[1]) > 0.5 * C + 1e-9:
                return False
            q = (f @ xy - W * (com[:2] * g[2] - com[2] * g[:2])) / C
            d = np.roll(hull, -1, 0) - hull
            return bool(np.all(d[:, 0] * (q[1] - hull[:, 1]) - d[:, 1] * (q[0] - hull[:, 0])
                               >= -1e-6))

        assert feasible(w * (1 - 1e-6)) and not feasible(w * (1 + 1e-3) + 1e-6)


def test_outlines_and_effective_areas():
    pad = Cup("p", 0, 0, "rect", width_mm=30, height_mm=20)
    assert pad.lip == pytest.approx(1.0)  # 10 % of the smaller half side
    assert pad.effective_area == pytest.approx(29 * 19)
    assert len(cup_outline(pad)) == 4
    cup = Cup("a", 0, 0, "circle", radius_mm=12, lip_mm=2)
    assert cup.effective_area == pytest.approx(math.pi * 11**2)
    assert Cup("b", 0, 0, radius_mm=12, effective_area_mm2=300).effective_area == 300
    circle = cup_outline(Cup("c", 5, 0, radius_mm=10))
    assert np.hypot(circle[:, 0] - 5, circle[:, 1]).max() == pytest.approx(10)


def test_footprint_fields_parse_validate_and_round_trip(tmp_path):
    d = yaml.safe_load(open("footprints/linear-3cup.yaml"))
    d.update(vacuum_kpa=75, friction=0.8, safety_factor=3)
    d["cups"][0].update(lip=3)
    d["cups"][1].update(area=2.5)
    d["units"] = "cm"
    for c in d["cups"]:
        c.update(x=c["x"] / 10, radius=c["radius"] / 10)
    d["cups"][0]["lip"] = 0.3
    d["body"] = None
    g = parse_gripper(d, tmp_path / "g.yaml")
    assert (g.vacuum_kpa, g.friction, g.safety_factor) == (75, 0.8, 3)
    assert g.cups[0].lip_mm == pytest.approx(3) and g.cups[1].effective_area == pytest.approx(250)
    again = parse_gripper(yaml.safe_load(dump_gripper_yaml(g)))
    assert again.same_as(g) and again.vacuum_kpa == 75
    lib = {x.name: x for x in load_library()}
    assert lib["single-cup"].vacuum_kpa == 60 and lib["single-cup"].safety_factor == 2
    assert "vacuum_kpa" not in dump_gripper_yaml(lib["single-cup"])  # defaults not written


@pytest.mark.parametrize("patch, field, value", [
    ({"vacuum_kpa": 120}, "vacuum_kpa", "120"), ({"vacuum_kpa": 0}, "vacuum_kpa", "0"),
    ({"friction": -0.1}, "friction", "-0.1"), ({"safety_factor": 0.5}, "safety_factor", "0.5"),
    ({"friction": "high"}, "friction", "high"),
    ({"cups": [{"id": "a", "radius": 10, "lip": 10}]}, "cups[0].lip", "10"),
    ({"cups": [{"id": "a", "radius": 10, "area": 400}]}, "cups[0].area", "400"),
    ({"cups": [{"id": "a", "radius": 10, "area": -1}]}, "cups[0].area", "-1"),
])
def test_bad_payload_fields_name_file_field_and_value(tmp_path, patch, field, value):
    d = {"name": "g", "cups": [{"id": "a", "radius": 10}], **patch}
    with pytest.raises(StudioError) as e:
        parse_gripper(d, tmp_path / "g.yaml")
    assert e.value.field == field and "g.yaml" in str(e.value) and value in str(e.value)


# ----------------------------------------------------------------------------------------------
# gravity, the object's region and its centre of mass (studio/payload_scene.py)

from studio.payload_scene import (ObjectRegions, grasp_payload, gravity_direction,  # noqa: E402
                                  rank_by_payload)
from studio.poses import Grasp, rotation_to_quaternion  # noqa: E402

FOCAL = 500.0


def _box_scene(occlude: bool = False):
    """A camera 1 m above a floor (normal up = camera -z) and a 100 x 60 x 100 mm box whose
    top is 0.9 m away, centred 40 mm right of the optical axis."""
    h, w = 240, 320
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    x_n, y_n = (u - w / 2) / FOCAL, (v - h / 2) / FOCAL
    z = np.full((h, w), 1.0)
    top = (np.abs(x_n * 0.9 - 0.04) <= 0.05) & (np.abs(y_n * 0.9) <= 0.03)
    z[top] = 0.9
    pts = np.stack([x_n * z, y_n * z, z], -1)
    measured = np.ones((h, w), bool)
    if occlude:  # the box's right part unmeasured (a shadow)
        measured[:, int(w / 2 + 0.06 / 0.9 * FOCAL):] = False
    objects = (1.0 - z) > 0.006
    return pts, measured, objects, top


def test_gravity_from_the_pose_else_the_support_else_the_camera():
    looking_down = np.diag([1.0, -1.0, -1.0, 1.0])
    g, src = gravity_direction(looking_down, (0, 1, 0))
    assert src == "pose" and np.allclose(g, (0, 0, 1))
    g, src = gravity_direction(None, (0, -0.6, -0.8))
    assert src == "support" and np.allclose(g, (0, 0.6, 0.8))
    g, src = gravity_direction(None, None)
    assert src == "camera" and np.allclose(g, (0, 0, 1))


def test_com_of_a_box_on_the_support_is_its_middle():
    pts, measured, objects, top = _box_scene()
    regions = ObjectRegions(pts, measured, objects, ((0, 0, -1), 1.0), FOCAL, 4.0)
    v, u = np.argwhere(top).mean(0).astype(int)
    est = regions.estimate(int(v), int(u), pts[v, u])
    assert est.com_m == pytest.approx([0.04, 0.0, 0.95], abs=1.5e-3)
    assert est.reliability > 0.95 and 0.4 * top.sum() < est.pixels < top.sum()  # edges cut
    flat = ObjectRegions(pts, measured, objects, None, FOCAL, 4.0).estimate(int(v), int(u), pts[v, u])
    assert flat.com_m[2] == pytest.approx(0.9) and flat.reliability <= 0.5  # no plane: surface


def test_grasps_on_one_object_share_its_estimate(monkeypatch):
    """The region of an object is estimated once per frame, whichever of its pixels a grasp
    holds (a packed layer of boxes is one region of 600k pixels at 1280x720: 18 grasps cost
    1.5 s before), and the shared estimate is the one a fresh instance computes."""
    pts, measured, objects, top = _box_scene()
    regions = ObjectRegions(pts, measured, objects, ((0, 0, -1), 1.0), FOCAL, 4.0)
    calls = []
    real = ObjectRegions._region_estimate
    monkeypatch.setattr(ObjectRegions, "_region_estimate",
                        lambda self, region: calls.append(1) or real(self, region))
    ys, xs = np.nonzero(top)
    picks = [(int(ys[i]), int(xs[i])) for i in np.linspace(0, len(ys) - 1, 5).astype(int)]
    ests = [regions.estimate(v, u, pts[v, u]) for v, u in picks]
    assert len(calls) == 1 and all(e is ests[0] for e in ests)
    fresh = ObjectRegions(pts, measured, objects, ((0, 0, -1), 1.0), FOCAL, 4.0)
    v, u = picks[-1]
    again = fresh.estimate(v, u, pts[v, u])
    assert np.array_equal(again.com_m, ests[0].com_m) and again.reliability == ests[0].reliability
    assert regions.estimate(5, 5, (1.0, 2.0, 3.0)).reliability == 0  # no region: not cached
    assert np.allclose(regions.estimate(5, 6, (4.0, 5.0, 6.0)).com_m, (4, 5, 6))


def test_an_occluded_region_is_less_reliable_and_no_region_falls_back():
    pts, measured, objects, top = _box_scene(occlude=True)
    regions = ObjectRegions(pts, measured, objects, ((0, 0, -1), 1.0), FOCAL, 4.0)
    v, u = np.argwhere(top & measured).mean(0).astype(int)
    est = regions.estimate(int(v), int(u), pts[v, u])
    assert 0.3 < est.reliability < 0.85
    floor = regions.estimate(5, 5, (1.0, 2.0, 3.0))  # on the support: no object there
    assert floor.reliability == 0 and np.allclose(floor.com_m, (1, 2, 3))


def _grasp(gripper: str, position, com_side_mm: float = 0.0):
    fp = {g.name: g for g in load_library()}[gripper].footprints()[0]
    R = np.eye(3)  # the tool frame is the camera's: approach along camera +z
    return Grasp(list(position), list(rotation_to_quaternion(R)), [0, 0], fp.gripper.name,
                 fp.group, [c.id for c in fp.cups], 0.0, 0.5, 0.5, footprint=fp)


def test_grasp_payload_in_the_tool_frame_and_the_ranking():
    g = _grasp("linear-3cup", (0.0, 0.0, 0.9))
    centred = grasp_payload(g, (0.0, 0.0, 0.95), (0, 0, 1), 0.9)
    forces = sum(c.effective_area for c in g.footprint.cups) * 60e-3
    assert centred.max_kg == pytest.approx(forces / (G * 2)) and centred.com_reliability == 0.9
    # a CoM 200 mm along the rail, beyond cup c (x = 50): tips; along tool x = camera x
    side = grasp_payload(g, (0.2, 0.0, 0.95), (0, 0, 1))
    assert side.limit == "tipping" and side.com_offset_mm == pytest.approx(200)
    assert grasp_payload(replace_fp(g), (0, 0, 1), (0, 0, 1)) is None
    a, b = _grasp("single-cup", (0, 0, 0.9)), _grasp("linear-3cup", (0, 0, 0.9))
    a.payload = grasp_payload(a, (0, 0, 0.95), (0, 0, 1))
    b.payload = grasp_payload(b, (0, 0, 0.95), (0, 0, 1))
    assert a.payload.max_kg < 2.0 < b.payload.max_kg
    assert rank_by_payload([a, b], None, False) == [a, b]
    assert rank_by_payload([a, b], 2.0, False) == [b, a]
    assert rank_by_payload([a, b], 2.0, True) == [b]
    d = b.to_dict()
    assert set(d["payload"]) >= {"max_kg", "holding_force_n", "com_offset_mm", "sealed_cups"}
    assert "payload" not in _grasp("single-cup", (0, 0, 1)).to_dict()


def replace_fp(g):
    import dataclasses
    return dataclasses.replace(g, footprint=None)


# ----------------------------------------------------------------------------------------------
# output: every grasp's payload, --payload-kg and --payload-strict


def test_detect_gives_every_grasp_a_payload_and_ranks_by_the_mass(tmp_path):
    import json
    import subprocess
    import sys

    from studio.pipeline import detect, match_and_pose

    det = detect("sample_scenes/typical_0000", quality="analytic")
    kgs = [g.payload.max_kg for g in det.grasps]
    assert len(kgs) > 3 and all(k >= 0 for k in kgs)
    assert all(set(d["payload"]) >= {"max_kg", "holding_force_n", "com_offset_mm", "sealed_cups"}
               for d in det.to_json())
    mass = float(np.median(kgs))
    ranked = match_and_pose(det.prepared, load_library(), det.params.replace(payload_kg=mass))
    holds = [g.payload.max_kg >= mass for g in ranked.grasps]
    assert holds == sorted(holds, reverse=True) and 0 < sum(holds) < len(holds)
    first = [g.score for g in ranked.grasps if g.payload.max_kg >= mass]
    assert first == sorted(first, reverse=True)
    strict = match_and_pose(det.prepared, load_library(),
                            det.params.replace(payload_kg=mass, payload_strict=True))
    assert len(strict.grasps) == sum(holds)
    out = tmp_path / "g.json"
    subprocess.run([sys.executable, "-m", "studio", "detect", "sample_scenes/typical_0000",
                    "--quality", "analytic", "--payload-kg", str(mass), "--payload-strict",
                    "--out", str(out), "--quiet"], check=True)
    cli = json.loads(out.read_text())
    cli = cli["grasps"] if isinstance(cli, dict) else cli
    assert len(cli) == sum(holds) and all(g["payload"]["max_kg"] >= mass - 1e-4 for g in cli)  # rounded


def test_a_grasp_that_cannot_hold_the_mass_is_replaced_by_a_footprint_that_can():
    from studio.pipeline import detect, match_and_pose

    det = detect("sample_scenes/typical_0000", quality="analytic")
    mass = 1.0
    asked = match_and_pose(det.prepared, load_library(), det.params.replace(payload_kg=mass))
    blind_px = {tuple(g.pixel): g for g in det.grasps}
    swapped = [g for g in asked.grasps if tuple(g.pixel) in blind_px
               and blind_px[tuple(g.pixel)].payload.max_kg < mass <= g.payload.max_kg]
    assert swapped, "no grasp was re-selected"
    for g in swapped:
        old = blind_px[tuple(g.pixel)]
        assert (g.gripper, g.activation_group, g.yaw_deg) != (old.gripper, old.activation_group,
                                                              old.yaw_deg)
        assert g.collision_free and g.pre_grasp is not None and g.score >= 0.05
    n_hold = sum(g.payload.max_kg >= mass for g in asked.grasps)
    assert n_hold >= sum(g.payload.max_kg >= mass for g in det.grasps) + len(swapped)


def test_an_object_resting_on_another_is_as_thick_as_its_step():
    # a 40 mm box on a 100 mm one: its columns reach down to the lower box's top, not the floor
    h, w = 240, 320
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    x_n, y_n = (u - w / 2) / FOCAL, (v - h / 2) / FOCAL
    z = np.full((h, w), 1.0)
    z[(np.abs(x_n * 0.9) <= 0.1) & (np.abs(y_n * 0.9) <= 0.07)] = 0.9
    top = (np.abs(x_n * 0.86) <= 0.05) & (np.abs(y_n * 0.86) <= 0.03)
    z[top] = 0.86
    pts = np.stack([x_n * z, y_n * z, z], -1)
    regions = ObjectRegions(pts, np.ones((h, w), bool), (1.0 - z) > 0.006, ((0, 0, -1), 1.0),
                            FOCAL, 4.0)
    est = regions.estimate(h // 2, w // 2, pts[h // 2, w // 2])
    assert est.com_m == pytest.approx([0.0, 0.0, 0.88], abs=2e-3)
