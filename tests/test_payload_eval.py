"""Payload ground truth of synthetic scenes and the Payload-success figures of studio eval."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.evaluation import GraspOutcome, SceneResult, scene_metrics
from studio.payload_eval import PayloadOutcome, payload_metrics, scene_truth
from studio.synth.catalogue import (CATEGORIES, DENSITY_KG_M3, mass_class_kg, object_mass_kg,
                                    random_object, sample_objects)


def test_object_mass_is_density_class_times_volume():
    spec = random_object("heavy_carton", np.random.default_rng(0))
    d = spec.dims_mm
    mass, density = object_mass_kg(spec)
    assert density == DENSITY_KG_M3["heavy_carton"]
    assert mass == pytest.approx(density * d["length"] * d["width"] * d["height"] * 1e-9)
    jug = random_object("jug", np.random.default_rng(1))
    r, length = jug.dims_mm["radius"], jug.dims_mm["length"]
    assert object_mass_kg(jug)[0] == pytest.approx(1000 * math.pi * r * r * length * 1e-9,
                                                   rel=0.01)  # a 64-sided prism
    assert mass_class_kg(0.7) == 1.0 and mass_class_kg(2.0) == 2.0 and mass_class_kg(99) == 20


def test_heavy_goods_are_cartons_jugs_and_tools_of_half_a_kg_to_five():
    rng = np.random.default_rng(0)
    masses = {}
    for _ in range(30):
        for s in sample_objects(CATEGORIES["heavy"], rng):
            masses.setdefault(s.info["kind_name"], []).append(object_mass_kg(s)[0])
    assert set(masses) == {"heavy_carton", "jug", "steel_tool"}
    allm = np.concatenate([np.asarray(v) for v in masses.values()])
    assert np.percentile(allm, 5) >= 0.4 and np.percentile(allm, 95) <= 5.5


def test_scene_truth_reads_masses_and_gravity():
    meta = {"T_bin_camera": np.diag([1.0, -1.0, -1.0, 1.0]).tolist(),
            "objects": [{"id": 3, "mass_kg": 1.5, "mass_class_kg": 2.0,
                         "com_camera_m": [0, 0, 1], "dims_mm": {"radius": 40, "length": 200,
                                                                 "lying": 1}},
                        {"id": 4, "kind": "box"}]}
    t = scene_truth(meta)
    assert t.gravity == pytest.approx((0, 0, 1)) and set(t.objects) == {3}
    assert t.objects[3].size_mm == 200 and t.classes() == [2.0]
    assert scene_truth({"objects": [{"id": 1}]}) is None


def _o(oid: int, feasible: bool, holds: bool, est: float, cls: float = 2.0, gripper="g",
       err: float | None = 0.1) -> GraspOutcome:
    return GraspOutcome(feasible, 0.5, oid, 2, False, None,
                        PayloadOutcome(gripper, holds, est, cls, err))


def test_payload_success_blind_ranked_and_strict_by_hand():
    # object 1: the first grasp cannot hold (est 1 < class 2), the second can and does;
    # object 2: no grasp reaches its class in the ranked run (strict drops it)
    blind = [_o(1, True, False, 1.0), _o(2, True, False, 0.5, err=0.5), _o(1, True, True, 3.0)]
    ranked = [_o(1, True, True, 3.0), _o(2, True, False, 0.5), _o(1, True, False, 1.0)]
    r = SceneResult("s", "heavy", "ours", blind, 2, payload_runs={2.0: ranked})
    m = payload_metrics([r])
    assert m["payload"] == 0.0  # blind: both first grasps fail
    assert m["payload_ranked"] == 50.0 and m["objects_ranked"] == 100.0
    assert m["payload_strict"] == 100.0 and m["objects_strict"] == 50.0
    assert m["com_within"] == pytest.approx(200 / 3)
    full = scene_metrics([r])
    assert full["holds[g]"] == pytest.approx(100 / 3) and full["grasps[g]"] == 3
    none = scene_metrics([SceneResult("s", "simple", "ours", [_o(1, True, True, 1)][:0], 1)])
    assert math.isnan(none["payload"])


@pytest.mark.slow
def test_eval_reports_payload_success_on_a_heavy_goods_scene(tmp_path):
    from studio.evaluation import aggregate, evaluate, markdown_report
    from studio.synth import generate_scene
    from studio.scene_io import save_scene

    sc = generate_scene("heavy", 0, (256, 160))
    assert all(o["mass_kg"] > 0 and o["mass_class_kg"] >= o["mass_kg"]
               for o in sc.meta["objects"])
    save_scene(sc, tmp_path / "heavy_0000")
    res = evaluate([tmp_path], ["ours"], gt_collision=False,
                   params=__import__("studio").DetectParams(quality="analytic"))
    assert res[0].payload_runs and any(o.payload for o in res[0].outcomes)
    report = markdown_report(aggregate(res))
    assert "Payload, ranked" in report and "| heavy | ours |" in report
