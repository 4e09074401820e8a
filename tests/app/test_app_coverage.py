"""The Coverage tab on the real app (viser server, no browser): the table follows edits, the
latest edit wins, the file and the edit are compared, exports."""

from __future__ import annotations

import csv
import time
import dataclasses
import io

import pytest

from studio.app.coverage_panel import file_label
from studio.coverage import ALL_GROUPS


def _edit_radius(app, delta_mm: float) -> int:
    """Change the edited gripper's first cup radius as a browser edit does; its generation."""
    app.editor.radius.value = float(app.editor.radius.value) + delta_mm
    return app.state.generation


def test_the_table_lists_the_library_and_follows_an_edit(app) -> None:
    cov = app.coverage
    assert cov.wait(app.state.generation, 60.0)
    names = [g.name for g in app.state.library]
    assert [r.gripper for r in cov.rows if r.group == ALL_GROUPS] == names
    assert "| Gripper | Group | Objects % |" in cov.table.content
    before = {(r.gripper, r.group): r for r in cov.rows}
    gen = _edit_radius(app, 6.0)
    assert cov.wait(gen, 60.0)
    edited = app.state.edited.name
    rows = {(r.gripper, r.group): r for r in cov.rows}
    assert (file_label(edited), ALL_GROUPS) in rows  # the file beside the edit
    file_row = rows[(file_label(edited), ALL_GROUPS)]
    assert dataclasses.replace(file_row, gripper=edited) == before[(edited, ALL_GROUPS)]
    changed = [k for k in before if k[0] == edited and rows[k] != before[k]]
    assert changed, "the edited gripper's rows did not change"
    for k in before:  # the other grippers' rows come from the cache, unchanged
        if k[0] != edited:
            assert rows[k] == before[k]
    assert cov.refresh_s is not None and cov.progress.value == pytest.approx(100.0)


def test_the_latest_edit_wins(app) -> None:
    cov = app.coverage
    gens = [_edit_radius(app, d) for d in (1.0, 2.0, 3.0)]
    assert cov.wait(gens[-1], 60.0)
    assert cov.done_generation >= gens[-1]
    # three edits well within the debounce: only the last one's table is computed
    assert cov.published[-1] == gens[-1]
    assert gens[0] not in cov.published and gens[1] not in cov.published


def test_downloads_are_the_table(app) -> None:
    from studio.coverage import rows_to_csv, rows_to_markdown

    cov = app.coverage
    assert cov.wait(app.state.generation, 60.0)
    table = list(csv.reader(io.StringIO(rows_to_csv(cov.rows))))
    assert len(table) == len(cov.rows) + 1
    assert rows_to_markdown(cov.rows) == cov.table.content


def test_a_scene_folder_replaces_the_loaded_scenes(app, scenes_root) -> None:
    from studio.errors import StudioError

    cov = app.coverage
    assert cov.wait(app.state.generation, 60.0) and cov.scene_count == 2
    total_loaded = cov.rows[0].total

    def wait_scenes(n: int) -> None:
        for _ in range(600):
            if cov.scene_count == n:
                return
            time.sleep(0.1)
        raise AssertionError(f"no table of {n} scene(s)")

    cov.set_folder(str(scenes_root / "bin-b"))
    wait_scenes(1)
    assert 0 < cov.rows[0].total < total_loaded  # one of the two loaded bins
    assert "of 1 scene(s)" in cov.status.content
    with pytest.raises(StudioError, match="not a scene folder"):
        cov.set_folder(str(scenes_root / "nope"))
    cov.set_folder("")
    wait_scenes(2)
    assert cov.rows[0].total == total_loaded
