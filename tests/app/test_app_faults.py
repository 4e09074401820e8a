"""The dashboard under injected faults: a failing recompute, a scene broken on disk, a full disk
while saving, hostile footprint names and absurd values typed into the controls.

Each test drives the real app on a real viser server through its GUI handles and checks three
things: a notification says what went wrong (never a traceback), the last good result stays on
screen, and the next valid edit works again.
"""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

import pytest

from studio.footprints import NAME_RE, load_gripper, scan_library


def settle(app, timeout_s: float = 60.0) -> None:
    """Wait until the latest requested state is published (or failed)."""
    assert app.state.wait_generation(app.state.generation, timeout_s), "no result in time"


def grasps_of(app) -> list[tuple]:
    """What the shown grasps are: gripper, group, pixel, yaw, score."""
    return [(g.gripper, g.activation_group, tuple(g.pixel), g.yaw_deg, g.score)
            for g in app.state.good.grasps]


@pytest.mark.parametrize("fault,shown", [
    (RuntimeError("boom /secret/path"), "internal error while matching (RuntimeError)"),
    (MemoryError(), "internal error while matching (MemoryError)"),
])
def test_failing_recompute_keeps_the_last_grasps_and_the_next_edit_recovers(app, monkeypatch,
                                                                            fault, shown) -> None:
    real = app.recomputer.matcher.match_and_pose
    calls = {"n": 0}

    def fail_once(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 1:
            raise fault
        return real(*args, **kwargs)

    monkeypatch.setattr(app.recomputer.matcher, "match_and_pose", fail_once)
    good, before, updates = app.state.good, grasps_of(app), app.updates
    app.editor.cup.value = "b"
    app.editor.radius.value = 15.0
    settle(app)
    title, body = app.notices[-1]
    assert title == "Not applied" and body.startswith(shown)
    assert "secret" not in body and "Traceback" not in body
    assert app.state.good is good and grasps_of(app) == before and app.updates == updates
    assert "Not applied" in app.status.text.content
    app.editor.radius.value = 16.0  # the next edit recovers
    settle(app)
    assert app.state.error is None and app.updates == updates + 1
    matched = {g.name: g for g in app.state.good.request.grippers}
    assert matched["linear-3cup"].cup("b").radius_mm == 16.0
    assert "Not applied" not in app.status.text.content


def test_scene_broken_on_disk_is_reported_and_the_shown_scene_stays(make_app, scenes_root: Path,
                                                                     tmp_path: Path) -> None:
    copy = tmp_path / "bin-c"
    shutil.copytree(scenes_root / "bin-b", copy)
    app = make_app([scenes_root / "bin-a", copy])
    good = app.state.good
    raw = (copy / "depth.png").read_bytes()
    (copy / "depth.png").write_bytes(raw[: len(raw) // 3])  # truncated after `studio serve` began
    app.scene_panel.scene.value = "bin-c"
    settle(app)
    title, body = app.notices[-1]
    assert title == "Not applied" and "bin-c/depth.png: truncated PNG" in body
    assert app.state.good is good and good.prepared.scene.path == scenes_root / "bin-a"
    shutil.rmtree(copy)  # and gone altogether
    app.editor.sigma.value = 0.2
    settle(app)
    assert "bin-c: scene folder not found" in app.notices[-1][1] and app.state.good is good
    app.scene_panel.scene.value = "bin-a"  # switching back works
    settle(app)
    assert app.state.error is None and app.state.good.prepared.scene.path == scenes_root / "bin-a"
    assert app.state.good.detection.match.params.edge_sigma == 0.2


class _FullDisk:
    """A writable file that takes 100 bytes and then fails like a full disk."""

    def __init__(self, path: str, mode: str = "wb") -> None:
        self.f = open(path, mode)  # noqa: SIM115 - closed in __exit__

    def __enter__(self) -> "_FullDisk":
        return self

    def __exit__(self, *exc: object) -> None:
        self.f.close()

    def write(self, data: bytes) -> int:
        self.f.write(data[:100])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name: str):
        return getattr(self.f, name)


def test_save_on_a_full_disk_loses_neither_the_file_nor_the_edit(app, library_dir: Path,
                                                                 monkeypatch) -> None:
    target = library_dir / "linear-3cup.yaml"
    before = target.read_bytes()
    app.editor.cup.value = "b"
    app.editor.radius.value = 14.0
    settle(app)
    monkeypatch.setattr("studio.fileio.open", _FullDisk, raising=False)
    app.editor.save.value = True  # click
    title, body = app.notices[-1]
    assert title == "Not applied" and f"{target}: cannot write file: No space left" in body
    assert target.read_bytes() == before
    assert sorted(p.name for p in library_dir.iterdir()) == sorted(
        ["linear-3cup.yaml", "quad-4cup.yaml", "single-cup.yaml"])  # no temp file, no .bak
    assert app.state.edited.cup("b").radius_mm == 14.0  # the unsaved edit is still there
    monkeypatch.undo()
    app.editor.save.value = True  # space again: the same edit saves
    assert load_gripper(target).cup("b").radius_mm == 14.0
    assert (library_dir / "linear-3cup.yaml.bak").read_bytes() == before


@pytest.mark.parametrize("name", ["../../../etc/passwd", "/tmp/abs", "..", "a\\..\\b", "CON",
                                  "näme ünïcode", "x" * 300, "a\x00b", "-", "..yaml",
                                  "<script>"])
def test_footprint_names_are_sanitised_and_stay_in_the_library(app, library_dir: Path,
                                                               tmp_path: Path, name: str) -> None:
    outside = {p for p in tmp_path.rglob("*") if not p.is_relative_to(library_dir)}
    app.editor.name.value = name
    app.editor.save.value = True
    saved = app.state.edited
    assert NAME_RE.match(saved.name), saved.name
    assert saved.source == library_dir / f"{saved.name}.yaml" and saved.source.is_file()
    assert {p for p in tmp_path.rglob("*") if not p.is_relative_to(library_dir)} == outside
    assert all(p.parent == library_dir for p in library_dir.rglob("*"))
    grippers, errors = scan_library(library_dir)
    assert not errors and saved.name in {g.name for g in grippers}


@pytest.mark.parametrize("handle,value,words", [
    ("radius", -5.0, "must be positive"),
    ("radius", float("nan"), "must be finite"),
    ("radius", 1e9, "absurdly far from the tool centre"),
    ("x", float("inf"), "must be finite"),
    ("symmetry", 0.0, "must be positive"),
    ("symmetry", 720.0, "(0, 360]"),
    ("step", 0.0, "rotation_step_deg"),
    ("sigma", -1.0, "edge_sigma"),
    ("preference", 50.0, "footprint_preference"),
    ("groups", "all: a zz", "unknown cup id"),
    ("groups", "all:", "empty activation group"),
    ("groups", "just words", "group-name: cup ids"),
])
def test_absurd_values_typed_into_the_controls_are_refused(app, handle: str, value,
                                                           words: str) -> None:
    """viser does not enforce a number field's min/max on the server: the app does."""
    good, edited = app.state.good, app.state.edited
    getattr(app.editor, handle).value = value
    settle(app)
    title, body = app.notices[-1]
    assert title == "Not applied" and words in body, body
    assert app.state.good is good and app.state.edited.same_as(edited)


def test_huge_kernels_from_the_controls_are_refused_without_allocating(app) -> None:
    import resource

    app.editor.gripper.value = "single-cup"
    app.editor.scope.value = "edited gripper only"
    app.editor.auto_scale.value = False
    app.editor.scale.value = 20.0
    settle(app)
    good = app.state.good
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    app.editor.scale.value = 100.0  # the control's maximum
    app.editor.radius.value = 50.0  # a 10001 px disc: a 1.6 GB grid before the fix
    settle(app)
    assert "too large at this scale" in app.notices[-1][1]
    assert app.state.good is good
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    assert grown_mb < 200, f"peak memory grew by {grown_mb:.0f} MB"
    app.editor.scale.value = 0.5  # back to a sane scale: matching works again
    settle(app)
    assert app.state.error is None and app.state.good is not good


def test_colour_change_while_a_new_scene_is_being_matched(app, monkeypatch) -> None:
    """Found by the soak: the new scene's cloud is shown before its matching finishes; a colour
    change in between coloured it with the previous scene's result (IndexError when the new
    scene has more points, wrong colours when it has as many)."""
    import threading
    import time

    app.scene_panel.scene.value = "bin-b"  # 200x150
    settle(app)
    release, entered = threading.Event(), threading.Event()
    real = app.recomputer.run

    def held(req):
        entered.set()
        release.wait(30)
        return real(req)

    monkeypatch.setattr(app.recomputer, "run", held)
    app.scene_panel.scene.value = "bin-a"  # 240x180: more points than bin-b
    assert entered.wait(30)
    deadline = time.monotonic() + 60  # a liveness bound: prepare a 240x180 scene
    while app.view._cloud is None or len(app.view._cloud.points) == 0 or \
            app._shown_prepared.scene.path.name != "bin-a":
        assert time.monotonic() < deadline
        time.sleep(0.01)
    for mode in ("O_Q", "best gripper", "Q", "RGB"):
        app.scene_panel.color.value = mode
        assert not any("internal error" in b for _, b in app.notices), app.notices[-1]
        assert len(app.view._cloud.colors) == len(app.view._cloud.points)
    app.scene_panel.color.value = "O_Q"
    release.set()
    settle(app)
    assert app.state.good.prepared.scene.path.name == "bin-a" and app.state.error is None
    assert not any("internal error" in b for _, b in app.notices)
