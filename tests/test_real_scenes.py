"""Real-scene evaluation (studio.real_scenes, `studio eval --real`): grasps on objects, objects
reached, Multi and the workspace's keep shares, on hand-checked cases, a scene on disk, the
shared real scenes and synthetic scenes of every scene type (exact masks)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from studio.preprocessing import preprocess_depth
from studio.quality.analytic import AnalyticQuality
from studio.real_scenes import (RealSceneResult, camera_means, evaluate_real, real_scene_result,
                                real_table)
from studio.scene_io import Intrinsics, Scene, save_scene


def _detection(pixels: list[tuple[int, int]], keep: np.ndarray | None) -> SimpleNamespace:
    """A detection on a 40 x 30 scene with one object (rows 10:20, cols 10:20) and another
    (rows 5:8, cols 30:35); grasps at ``pixels`` (u, v); ``keep`` the workspace mask."""
    depth = np.full((30, 40), 1.0, np.float32)
    inst = np.zeros((30, 40), np.int32)
    inst[10:20, 10:20] = 1
    inst[5:8, 30:35] = 2
    scene = Scene(depth, Intrinsics(40.0, 40.0, 19.5, 14.5), instances=inst,
                  meta={"camera": "cam A"}, path=Path("/x/s0"))
    prepared = SimpleNamespace(scene=scene, prep=preprocess_depth(depth), workspace_mask=keep,
                               quality_source="analytic")
    return SimpleNamespace(prepared=prepared,
                           grasps=[SimpleNamespace(pixel=[u, v]) for u, v in pixels])


def test_a_grasp_two_pixels_off_a_mask_is_on_it_three_pixels_off_is_not():
    det = _detection([(15, 15), (21, 15), (23, 15), (32, 6), (12, 12)], None)
    r = real_scene_result(det)
    assert (r.grasps, r.on_objects, r.objects, r.objects_reached) == (5, 4, 2, 2)
    assert r.on_objects_share == pytest.approx(0.8) and r.multi == pytest.approx(2.0)
    assert r.kept_objects == 1.0 and r.kept_other == 1.0  # no workspace: everything kept
    assert r.camera == "cam A" and r.scene == "s0"


def test_the_keep_shares_count_measured_object_and_other_pixels_apart():
    keep = np.zeros((30, 40), bool)
    keep[10:15, 10:20] = True  # half of object 1
    keep[0:2, 0:40] = True  # 80 of the 1,200 - 115 other pixels
    r = real_scene_result(_detection([], keep))
    assert r.kept_objects == pytest.approx(50 / 115)
    assert r.kept_other == pytest.approx(80 / (1200 - 115))
    assert r.grasps == 0 and np.isnan(r.on_objects_share) and np.isnan(r.multi)


def test_camera_means_pool_grasps_and_objects_over_a_cameras_scenes():
    a = RealSceneResult("a", "cam 1", 4, 3, 4, 2, 0.5, 0.1)
    b = RealSceneResult("b", "cam 1", 1, 1, 4, 1, 1.0, 0.3)
    c = RealSceneResult("c", "cam 2", 0, 0, 2, 0, 0.9, 0.0)
    m = camera_means([a, b, c])
    assert set(m) == {"cam 1", "cam 2", "all"}
    assert m["cam 1"]["on_objects"] == pytest.approx(4 / 5)
    assert m["cam 1"]["objects_reached"] == pytest.approx(3 / 8)
    assert m["cam 1"]["multi"] == pytest.approx(4 / 3)
    assert m["cam 1"]["kept_objects"] == pytest.approx(0.75)
    assert m["all"]["objects_reached"] == pytest.approx(3 / 10)
    assert np.isnan(m["cam 2"]["on_objects"])
    table = real_table([a, b, c])
    assert "| a | cam 1 | 4 | 75 | 2/4 | 1.5 | 50 | 10 |" in table
    assert "| **mean** | all (3) | 1.7 | 80 | 30 % |" in table


def test_a_box_on_a_floor_is_kept_reached_and_its_floor_dropped(box_scene_dir: Path):
    for background in (True, False):  # the floor from the empty image, or estimated
        (r,) = evaluate_real([box_scene_dir], quality_source=AnalyticQuality(),
                             background=background)
        assert r.objects == 1 and r.objects_reached == 1, background
        assert r.grasps >= 1 and r.on_objects == r.grasps, background
        assert r.kept_objects > 0.9 and r.kept_other < 0.05, (background, r)


def _studio(*args: str) -> subprocess.CompletedProcess:
    """Run the `studio` CLI in a subprocess (text output)."""
    return subprocess.run([sys.executable, "-m", "studio", *args], capture_output=True,
                          text=True, timeout=600)


@pytest.mark.slow
def test_studio_eval_real_prints_the_table_and_writes_json(box_scene_dir: Path, tmp_path: Path):
    out = tmp_path / "real.json"
    res = _studio("eval", "--real", str(box_scene_dir), "--quality", "analytic",
                  "--json", str(out))
    assert res.returncode == 0, res.stderr
    assert "| box | test | " in res.stdout and "ws keeps obj %" in res.stdout
    (row,) = json.loads(out.read_text())
    assert row["objects"] == 1 and row["objects_reached"] == 1 and row["scene"] == "box"
    # without ground-truth quality the real-scene table is chosen by itself
    auto = _studio("eval", str(box_scene_dir), "--quality", "analytic")
    assert auto.returncode == 0 and "| box | test | " in auto.stdout, auto.stderr


@pytest.mark.slow
def test_shared_real_scenes_default_detection_keeps_its_grasps_on_objects(real_scenes):
    """The default detection on the shared masked scenes (read in place): every grasp within
    2 px of an object in the totes with an empty-tote image, and nothing kept outside them."""
    results = {r.scene: r for r in evaluate_real(real_scenes)}
    assert {"arc_input-0", "arc_input-1", "apc_shelf_frame00"} <= set(results)
    for name in ("arc_input-0", "arc_input-1"):
        r = results[name]
        assert r.on_objects == r.grasps, r
        assert r.kept_other < 0.05, r  # the tote from the empty-tote image: not beyond it
    assert all(r.objects == 4 for r in results.values())


@pytest.mark.slow
@pytest.mark.parametrize("scene_type", ["bin", "tote", "tabletop", "shelf"])
def test_the_estimate_keeps_the_objects_of_every_synthetic_scene_type(tmp_path: Path,
                                                                       scene_type: str):
    """Exact instance masks of a generated scene (no empty-bin image: the estimate from the
    cloud): the workspace keeps the objects and drops most of the rest (table, bin, room)."""
    from studio.synth.generate import generate_scene

    scene = generate_scene("typical", 0, (320, 240), camera="realsense-d415",
                           scene_type=scene_type)
    d = save_scene(scene, tmp_path / scene_type)
    (r,) = evaluate_real([d], quality_source=AnalyticQuality(), background=False)
    assert r.kept_objects >= 0.9, r
    assert r.kept_other <= 0.35, r
    assert r.grasps and r.on_objects >= 0.7 * r.grasps, r
