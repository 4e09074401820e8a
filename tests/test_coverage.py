"""Coverage per gripper and activation group on the bundled sample scenes."""

from __future__ import annotations

import csv
import dataclasses
import io
from pathlib import Path

import numpy as np
import pytest

from studio.app import editing
from studio.coverage import (ALL_GROUPS, coverage, coverage_chart, rows_to_csv, rows_to_markdown,
                             scene_objects)
from studio.evaluation import graspable_objects
from studio.footprints import load_library
from studio.pipeline import DetectParams, match_and_pose, prepare
from studio.scene_io import find_scenes, load_scene

REPO = Path(__file__).resolve().parents[1]
PARAMS = DetectParams(quality="analytic", max_side_px=320)


@pytest.fixture(scope="module")
def preps():
    """Three sample scenes, prepared (analytic Q, 320 px)."""
    dirs = find_scenes([REPO / "sample_scenes"])[::2]
    return [prepare(load_scene(d), PARAMS) for d in dirs]


@pytest.fixture(scope="module")
def lib():
    return load_library()


@pytest.fixture(scope="module")
def rows(preps, lib):
    return coverage(preps, lib, PARAMS)


def test_every_gripper_and_group_has_a_row(rows, lib) -> None:
    want = []
    for g in lib:
        want.append((g.name, ALL_GROUPS))
        if len(g.activation_groups) > 1:
            want += [(g.name, n) for n, _ in g.activation_groups]
    assert [(r.gripper, r.group) for r in rows] == want


def test_figures_are_consistent(rows, preps, lib) -> None:
    n_obj = sum(graspable_objects(p.scene.quality_gt, p.scene.instances) for p in preps)
    for r in rows:
        assert r.total == n_obj
        assert r.objects == pytest.approx(100.0 * r.reached / r.total)
        assert 0 < r.reached <= r.total and r.multi >= 1.0
        assert r.grasps <= PARAMS.poses.top_k * len(preps)
    for g in lib:  # the gripper row is the gripper's detection
        n = sum(len(match_and_pose(p, [g], PARAMS).grasps) for p in preps)
        row = next(r for r in rows if (r.gripper, r.group) == (g.name, ALL_GROUPS))
        assert row.grasps == n


def test_a_huge_cup_scores_lower_on_fewer_grasps(preps, lib, rows) -> None:
    single = next(g for g in lib if g.name == "single-cup")
    big = editing.set_cup(single, single.cups[0].id, x_mm=0, y_mm=0, radius_mm=45.0)
    big_row = coverage(preps, [big], PARAMS)[0]
    base = next(r for r in rows if r.gripper == "single-cup")
    assert big_row.grasps < base.grasps and big_row.mean_score < base.mean_score
    assert big_row.reached <= base.reached


def test_scenes_without_instances_count_clusters(preps, lib) -> None:
    prep = dataclasses.replace(preps[0], scene=dataclasses.replace(
        preps[0].scene, instances=None, quality_gt=None))
    objs = scene_objects(prep, PARAMS)
    assert objs.kind == "clusters" and objs.total == len(np.unique(objs.labels[objs.labels > 0]))
    g = lib[0]
    row = coverage([prep], [g], PARAMS)[0]
    grasps = match_and_pose(prep, [g], PARAMS).grasps
    assert row.total == objs.total and row.reached == len({x.cluster for x in grasps})


def test_instances_without_gt_need_all_cups_on_one_object(preps, lib) -> None:
    prep = dataclasses.replace(preps[0], scene=dataclasses.replace(preps[0].scene,
                                                                   quality_gt=None))
    objs = scene_objects(prep, PARAMS)
    inst = prep.scene.instances
    assert objs.kind == "instances" and objs.total == len(np.unique(inst[inst > 0]))
    row = coverage([prep], [lib[0]], PARAMS)[0]
    assert 0 < row.reached <= objs.total


def test_exports(rows) -> None:
    table = list(csv.reader(io.StringIO(rows_to_csv(rows))))
    assert table[0][:3] == ["Gripper", "Group", "Objects %"] and len(table) == len(rows) + 1
    assert float(table[1][2]) == pytest.approx(rows[0].objects, abs=0.05)
    md = rows_to_markdown(rows).splitlines()
    assert md[0].startswith("| Gripper | Group | Objects % |") and len(md) == len(rows) + 2


def test_coverage_chart_file_colours_each_gripper_and_lists_it(rows, tmp_path: Path) -> None:
    import cv2
    from matplotlib.colors import to_hex

    from studio.coverage import coverage_figure

    p = coverage_chart(rows, tmp_path / "coverage.png")
    img = cv2.imread(str(p))
    assert img is not None and img.std() > 5
    fig = coverage_figure(rows)
    assert img.shape[:2] == tuple(round(v * 100) for v in fig.get_size_inches()[::-1])
    grippers = list(dict.fromkeys(r.gripper for r in rows))
    assert [t.get_text() for t in fig.legends[0].get_texts()] == grippers
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels[0] == rows[0].gripper and len(labels) == len(rows)
    assert all(r.group in lab for r, lab in zip(rows, labels) if r.group != ALL_GROUPS)
    assert "Objects reached (%" in ax.get_xlabel() and ax.get_xlim()[1] > 100
    assert len(ax.get_xticks()) >= 3
    by_gripper: dict[str, set[str]] = {}
    for r, bar in zip(rows, ax.patches):
        assert bar.get_width() == pytest.approx(r.objects)
        by_gripper.setdefault(r.gripper, set()).add(to_hex(bar.get_facecolor()))
    assert all(len(c) == 1 for c in by_gripper.values())  # one colour per gripper
    assert len(set().union(*by_gripper.values())) == len(grippers)  # and each its own


def test_coverage_plotly_has_a_trace_per_gripper_in_table_order(rows) -> None:
    from studio.coverage import coverage_plotly

    fig = coverage_plotly(rows)
    grippers = list(dict.fromkeys(r.gripper for r in rows))
    assert [t.name for t in fig.data] == grippers and all(t.showlegend is not False
                                                          for t in fig.data)
    assert len({t.marker.color[0] for t in fig.data}) == len(grippers)
    ys = [y for t in fig.data for y in t.y]
    assert sorted(ys) == sorted(fig.layout.yaxis.categoryarray) and len(ys) == len(rows)
    assert [float(x) for t in fig.data for x in t.x] == [
        r.objects for g in grippers for r in rows if r.gripper == g]
    assert "Objects reached (%)" in fig.layout.xaxis.title.text
    assert coverage_plotly([]).data == ()


def test_eval_by_gripper_lists_every_gripper_and_group(tmp_path: Path, lib, capsys) -> None:
    from studio.cli import main

    scene = find_scenes([REPO / "sample_scenes"])[0]
    out, table = tmp_path / "cov.md", tmp_path / "cov.csv"
    assert main(["eval", str(scene), "--by-gripper", "--quality", "analytic", "--max-side",
                 "320", "--out", str(out), "--csv", str(table)]) == 0
    printed = capsys.readouterr().out
    assert out.read_text().strip() in printed
    rows = list(csv.reader(io.StringIO(table.read_text())))
    assert rows[0] == ["Gripper", "Group", "Objects %", "Reached", "Of", "Score", "Multi",
                       "Grasps", "Lifts %"]
    listed = {(r[0], r[1]) for r in rows[1:]}
    for g in lib:
        assert (g.name, ALL_GROUPS) in listed
        for name, _ in g.activation_groups:
            assert len(g.activation_groups) == 1 or (g.name, name) in listed
    assert "| Objects % |" in printed and "Multi" in printed


def test_eval_by_gripper_names_a_missing_folder(tmp_path: Path, capsys) -> None:
    from studio.cli import main

    assert main(["eval", str(tmp_path / "nope"), "--by-gripper"]) == 2
    assert "nope" in capsys.readouterr().err


def test_a_stop_request_ends_a_gripper_between_matchings(preps, lib) -> None:
    from studio.coverage import gripper_coverage

    g = next(x for x in lib if len(x.activation_groups) > 1)
    objs = scene_objects(preps[0], PARAMS)
    assert gripper_coverage(preps[0], g, PARAMS, objs, stop=lambda: True) is None
    calls = []

    def stop_after_two() -> bool:
        calls.append(1)
        return len(calls) > 2

    assert gripper_coverage(preps[0], g, PARAMS, objs, stop=stop_after_two) is None
    assert len(calls) == 3  # checked before each matching
    full = gripper_coverage(preps[0], g, PARAMS, objs, stop=lambda: False)
    assert set(full) == {ALL_GROUPS, *(n for n, _ in g.activation_groups)}


# -- Lifts % (issue 31): objects reached that the gripper can also lift ----------------------


def test_lifts_count_scenes_that_say_and_reached_objects_held_by_hand() -> None:
    from studio.coverage import GroupStats, coverage_rows

    held = GroupStats(4, per_object={1: 2, 2: 1}, lifted={1})  # 2 of 4 reached, 1 held
    nothing = GroupStats(6, lifted=set())  # a scene whose objects none is reached: 0 of 6
    unknown = GroupStats(5, per_object={3: 1})  # no masses, no payload asked: left out
    row = coverage_rows(["g"], [{"g": {ALL_GROUPS: s}} for s in (held, nothing, unknown)])[0]
    assert (row.reached, row.total) == (3, 15) and row.objects == pytest.approx(20.0)
    assert row.lifts == pytest.approx(100.0 * 1 / 10)
    assert coverage_rows(["g"], [{"g": {ALL_GROUPS: unknown}}])[0].lifts is None
    assert rows_to_markdown([row]).splitlines()[2].endswith("| 10.0 |")


def test_lifts_follow_the_asked_payload(preps, lib, rows) -> None:
    from studio.evaluation import judge_grasp

    assert {r.lifts for r in rows} == {None}  # payload-blind, no masses: '-'
    assert all(ln.endswith("| - |") for ln in rows_to_markdown(rows).splitlines()[2:])
    params = PARAMS.replace(payload_kg=1.0)
    asked = coverage(preps, lib, params)
    assert all(r.lifts is not None and 0.0 <= r.lifts <= r.objects for r in asked)
    single = next(r for r in asked if r.gripper == "single-cup")
    assert single.lifts == 0.0  # one 20 mm cup pulls 17 N: 0.87 kg with a safety factor of 2
    linear = next(g for g in lib if g.name == "linear-3cup")
    lifted = total = 0
    for p in preps:  # by hand: feasible grasps whose estimate holds 1 kg, objects counted once
        grasps = match_and_pose(p, [linear], params).grasps
        outs = [(judge_grasp(g, p.scene.quality_gt, p.scene.instances), g) for g in grasps]
        lifted += len({o.object_id for o, g in outs if o.feasible and g.payload.max_kg >= 1.0})
        total += graspable_objects(p.scene.quality_gt, p.scene.instances)
    row = next(r for r in asked if (r.gripper, r.group) == ("linear-3cup", ALL_GROUPS))
    assert lifted > 0 and row.lifts == pytest.approx(100.0 * lifted / total)


@pytest.fixture(scope="module")
def heavy():
    """A generated heavy-goods bin (true masses and centres of mass), prepared."""
    from studio.synth import generate_scene

    return prepare(generate_scene("heavy", 0, (256, 160)), PARAMS)


def _with_masses(prep, kg: float):
    """The prepared scene with every object's true mass set to ``kg``."""
    meta = dict(prep.scene.meta, objects=[dict(o, mass_kg=kg) for o in prep.scene.meta["objects"]])
    return dataclasses.replace(prep, scene=dataclasses.replace(prep.scene, meta=meta))


def test_lifts_judge_the_true_masses_where_a_scene_has_them(heavy, lib) -> None:
    from studio.evaluation import judge_grasp
    from studio.payload_eval import judge_payload, scene_truth

    assert scene_objects(heavy, PARAMS).truth is not None
    rows = coverage([heavy], lib, PARAMS)
    assert all(r.lifts is not None and 0.0 <= r.lifts <= r.objects for r in rows)
    truth, sc = scene_truth(heavy.scene.meta), heavy.scene
    for g in lib:  # by hand: feasible grasps that hold their object's true mass at its true CoM
        held = set()
        for x in match_and_pose(heavy, [g], PARAMS).grasps:
            o = judge_grasp(x, sc.quality_gt, sc.instances)
            out = judge_payload(x, o.object_id, truth) if o.feasible else None
            if out is not None and out.holds:
                held.add(o.object_id)
        row = next(r for r in rows if (r.gripper, r.group) == (g.name, ALL_GROUPS))
        assert row.lifts == pytest.approx(100.0 * len(held) / row.total)
    assert any(r.lifts > 0 for r in rows) and any(r.lifts < r.objects for r in rows)
    # the true masses decide, not the payload asked for: 1 t is lifted by none, 1 g by most
    ton = coverage([_with_masses(heavy, 1000.0)], lib, PARAMS.replace(payload_kg=0.001))
    assert {r.lifts for r in ton} == {0.0}
    gram = coverage([_with_masses(heavy, 0.001)], lib, PARAMS)
    assert all(r.lifts == pytest.approx(r.objects) for r in gram if r.reached)


def test_coverage_charts_draw_lifts_inside_the_objects_bars(preps, lib) -> None:
    from matplotlib.colors import to_hex

    from studio.coverage import LIFTS_LABEL, coverage_figure, coverage_plotly

    asked = coverage(preps, lib, PARAMS.replace(payload_kg=1.0))
    fig = coverage_figure(asked)
    assert [t.get_text() for t in fig.legends[0].get_texts()][-1] == LIFTS_LABEL
    bars = fig.axes[0].patches
    assert len(bars) == 2 * len(asked)  # an Objects bar and a Lifts bar inside it per row
    for r, outer, inner in zip(asked, bars[:len(asked)], bars[len(asked):]):
        assert outer.get_width() == pytest.approx(r.objects)
        assert inner.get_width() == pytest.approx(r.lifts) and inner.get_height() < 0.5
        assert inner.get_y() > outer.get_y() and to_hex(inner.get_facecolor()) == "#262626"
    plot = coverage_plotly(asked)
    trace = plot.data[-1]
    assert trace.name == LIFTS_LABEL and [float(x) for x in trace.x] == [r.lifts for r in asked]
    assert list(trace.y) == list(plot.layout.yaxis.categoryarray) and trace.width == 0.3


def test_eval_by_gripper_lifts_with_payload_kg(tmp_path: Path, capsys) -> None:
    from studio.cli import main

    scene = find_scenes([REPO / "sample_scenes"])[0]
    table = tmp_path / "cov.csv"
    assert main(["eval", str(scene), "--by-gripper", "--quality", "analytic", "--max-side",
                 "320", "--payload-kg", "1", "--csv", str(table)]) == 0
    assert "payload to hold (1 kg)" in capsys.readouterr().out
    rows = {(r[0], r[1]): r for r in csv.reader(io.StringIO(table.read_text()))}
    assert rows[("single-cup", ALL_GROUPS)][-1] == "0.0"
    assert 0 <= float(rows[("linear-3cup", ALL_GROUPS)][-1]) <= float(
        rows[("linear-3cup", ALL_GROUPS)][2])
    assert main(["eval", str(scene), "--payload-kg", "1"]) == 2
    assert "--payload-kg needs --by-gripper" in capsys.readouterr().err
