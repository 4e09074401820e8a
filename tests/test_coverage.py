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
                       "Grasps"]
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
