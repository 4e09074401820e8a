"""Evaluation metrics: hand-worked judgements and aggregates; `studio eval` end to end."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from studio.evaluation import (
    GraspOutcome, SceneResult, aggregate, bar_chart, bar_chart_figure, evaluate, judge_grasp,
    markdown_report, scene_metrics,
)
from studio.errors import StudioError
from studio.poses import Grasp
from studio.scene_io import save_scene
from tests.conftest import REPO, box_scene


def grasp(cups, pixel=None):
    pixel = pixel or cups[len(cups) // 2]
    return Grasp([0, 0, 1], [0, 0, 0, 1], list(pixel), "g", "all", [str(i) for i in range(len(cups))],
                 0.0, 0.9, 0.9, cup_pixels=[list(c) for c in cups])


def two_boxes_gt():
    gt = np.zeros((40, 80), np.float32)
    inst = np.zeros((40, 80), np.int32)
    gt[10:30, 5:35], inst[10:30, 5:35] = 0.8, 1
    gt[10:30, 40:75], inst[10:30, 40:75] = 0.6, 2
    inst[10:30, 35:40] = 1  # the edge of box 1: on the object, not graspable
    return gt, inst


def test_judge_single_and_multi_cup_grasps():
    gt, inst = two_boxes_gt()
    ok = judge_grasp(grasp([(20, 20)]), gt, inst)
    assert ok == GraspOutcome(True, pytest.approx(0.8), 1, 1, False)
    on_bin = judge_grasp(grasp([(2, 2)]), gt, inst)
    assert not on_bin.feasible and on_bin.object_id == 0
    pair = judge_grasp(grasp([(10, 20), (30, 20)]), gt, inst)
    assert pair.feasible and not pair.wrapped and pair.n_cups == 2
    span = judge_grasp(grasp([(30, 20), (50, 20)]), gt, inst)  # one cup per box: infeasible
    assert not span.feasible and span.wrapped
    off = judge_grasp(grasp([(60, 20), (90, 20)]), gt, inst)   # a cup outside the image
    assert not off.feasible
    edge = judge_grasp(grasp([(25, 20), (37, 20)]), gt, inst)  # second cup on box 1's edge
    assert not edge.feasible and edge.wrapped
    gt2 = gt.copy()
    gt2[inst == 2] = 0  # box 2 buried: no graspable surface at all
    buried = judge_grasp(grasp([(45, 20), (65, 20)]), gt2, inst)
    assert not buried.feasible and not buried.wrapped


def test_scene_metrics_by_hand():
    o = lambda f, q, oid, n=1, w=False: GraspOutcome(f, q, oid, n, w)
    r1 = SceneResult("a", "simple", "m", [o(True, 0.8, 1), o(True, 0.6, 1), o(True, 0.5, 2),
                                          o(False, 0, 0, 2, True)], graspable_objects=3)
    r2 = SceneResult("b", "simple", "m", [o(False, 0, 0)], graspable_objects=2)
    m = scene_metrics([r1, r2])
    assert m["quality"] == pytest.approx((0.8 + 0.6 + 0.5) / 3)
    assert m["success"] == pytest.approx(100 * 3 / 5)
    assert m["objects"] == pytest.approx(100 * 2 / 5)    # 2 of 3 + 0 of 2
    assert m["multi"] == pytest.approx(1.5)              # object 1 twice, object 2 once
    assert m["none"] == pytest.approx(50.0)
    assert m["multi_cup_grasps"] == 1 and m["edge_wrapping"] == 100.0
    t = aggregate([r1, r2])
    assert list(t) == ["simple"] and "m" in t["simple"]
    md = markdown_report(t)
    assert "| m | 0.633 | 60.0% | 40.0% | 1.50 | 50% |" in md


#: The nine rows of `studio eval` (Table I): every method with the collision check on and off,
#: top-k-pixels without a check of its own.
NINE = ["ours", "ours, no check", "single-cup", "single-cup, no check", "analytic",
        "analytic, no check", "top-k-pixels", "ours-no-penalty", "ours-no-penalty, no check"]


def _nine_method_table() -> dict:
    """Table I's shape: three categories, nine methods, made-up but distinct values."""
    return {c: {m: {"success": 90.0 - 5 * i - k, "objects": 40.0 + 6 * i + k,
                    "quality": 0.6 + 0.03 * i}
                for i, m in enumerate(NINE)}
            for k, c in enumerate(["simple", "typical", "complex"])}


def test_bar_chart_gives_each_of_nine_methods_its_colour_and_legend_entry(tmp_path):
    from matplotlib.colors import to_hex

    t = _nine_method_table()
    fig = bar_chart_figure(t)
    assert [x.get_text() for x in fig.legends[0].get_texts()] == NINE
    panels = fig.axes
    assert [ax.get_ylabel() for ax in panels] == [
        "Success (% of grasps feasible)", "Objects (% with a feasible grasp)",
        "Quality (mean GT quality, 0-1)"]
    for ax in panels:
        assert [x.get_text() for x in ax.get_xticklabels()] == ["Simple", "Typical", "Complex"]
        assert len(ax.get_yticks()) >= 3  # the value axis is labelled
        colours = {to_hex(b.get_facecolor()) for b in ax.patches}
        assert len(colours) == 9 and len(ax.patches) == 27  # one colour per method
    assert panels[2].get_ylim() == (0.0, 1.0) and panels[0].get_ylim() == (0.0, 100.0)
    bars = panels[0].patches  # method-major: the first method's three categories first
    assert bars[0].get_height() == 90.0 and bars[3].get_height() == 85.0


def test_bar_chart_file_has_the_figure_size(tmp_path):
    import cv2

    p = bar_chart(_nine_method_table(), tmp_path / "sub" / "c.png", title="bench")
    img = cv2.imread(str(p))
    assert img is not None and img.std() > 5
    w, h = bar_chart_figure(_nine_method_table()).get_size_inches() * 100
    assert img.shape[:2] == (round(h), round(w))
    with pytest.raises(StudioError, match="cannot write chart"):
        bar_chart(_nine_method_table(), p / "below_a_file.png")


def scene_with_gt(tmp_path):
    sc = box_scene(h=160, w=220, box=(40, 120, 50, 170), f=300.0)
    sc.meta["category"] = "simple"
    gt = np.zeros(sc.shape, np.float32)
    gt[48:112, 58:162] = 0.9
    sc.quality_gt = gt
    return save_scene(sc, tmp_path / "simple_0000")


def test_evaluate_all_methods_on_a_hand_built_scene(tmp_path):
    d = scene_with_gt(tmp_path)
    res = evaluate([d], params=__import__("studio").DetectParams(quality="analytic").replace(
                                                                 rotation_step_deg=30))
    t = aggregate(res)["simple"]
    assert set(t) == {"ours", "single-cup", "analytic", "top-k-pixels", "ours-no-penalty"}
    assert t["ours"]["success"] == 100.0 and t["ours"]["objects"] == 100.0
    assert t["ours"]["multi"] == 1.0                 # one graspable area, one grasp
    assert t["top-k-pixels"]["multi"] > 1.0          # no clustering: many grasps on the box
    assert t["ours"]["multi_cup_grasps"] >= 1


@pytest.mark.slow
def test_eval_cli_writes_report_and_chart(tmp_path):
    """`studio eval DIR` finds the scenes in DIR's subfolders (as `studio synth` lays them out)."""
    scene_with_gt(tmp_path / "set" / "simple")
    out = tmp_path / "r.md"
    scene_with_gt(tmp_path / "set" / "other" / "simple")  # a second scene of the same name
    r = subprocess.run([sys.executable, "-m", "studio", "eval", str(tmp_path / "set"), "--quality",
                        "analytic", "--methods", "ours,top-k-pixels", "--out", str(out)],
                       capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stderr
    text = out.read_text()
    assert "| **Simple** |" in text and "| ours |" in text and "| top-k-pixels |" in text
    assert "2 scenes, top 20 grasps" in text  # scenes of one name in two sets both count
    assert out.with_suffix(".png").is_file()
