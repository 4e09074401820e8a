"""The real-scene check of the training loop: grasps, grasps on objects, objects reached and the
workspace's keep shares (the figures of ``studio eval --real``)."""

from __future__ import annotations

import dataclasses

import numpy as np

from studio.quality.analytic import AnalyticQuality
from studio.quality.realcheck import real_scene_report, real_score
from studio.scene_io import save_scene
from tests.conftest import box_scene


def _two_objects(tmp_path):
    """A box that the gripper fits and, beside it, a 4 x 4 px object no cup seals on."""
    sc = box_scene()
    depth, inst = sc.depth_m.copy(), sc.instances.copy()
    depth[20:24, 130:134] = 0.9
    inst[20:24, 130:134] = 2
    return save_scene(dataclasses.replace(sc, depth_m=depth, instances=inst), tmp_path / "two")


def test_report_counts_the_objects_that_hold_a_grasp(tmp_path):
    with_ids = _two_objects(tmp_path)
    no_ids = save_scene(dataclasses.replace(box_scene(), instances=None), tmp_path / "bg_only")
    rep = real_scene_report(AnalyticQuality(), [tmp_path])
    two, bg = rep["two"], rep["bg_only"]
    assert two["grasps"] >= 1 and two["on_objects"] == two["grasps"]
    assert (two["objects"], two["objects_reached"], two["truth"]) == (2, 1, "instances")
    # truth from the empty-bin image: grasps on objects, but no objects to count
    assert bg["truth"] == "background" and bg["on_objects"] == bg["grasps"] >= 1
    assert bg["objects"] is None and bg["objects_reached"] is None
    # with the mask the figures of studio eval --real too; none without it
    assert two["on_objects_share"] == 1.0 and two["kept_objects"] > 0.9
    assert two["kept_other"] < 0.05 and "kept_objects" not in bg
    assert with_ids.is_dir() and no_ids.is_dir()
    assert real_score(rep, rep) == 1.0
    assert np.isnan(real_score({}, rep))
