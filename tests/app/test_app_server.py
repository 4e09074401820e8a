"""The dashboard on a real viser server, driven by setting GUI handle values (no browser).

Setting ``handle.value`` fires the handle's callbacks synchronously, like a browser edit; the
recompute then runs on the app's worker, so each test waits for the published generation.
"""

from __future__ import annotations

import io
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from studio.app import editing
from studio.app.launch import is_loopback, resolve_scenes
from studio.app.recompute import edge_wrap_changes
from studio.errors import StudioError
from studio.footprints import load_gripper, parse_gripper


def settle(app, timeout_s: float = 60.0) -> None:
    """Wait until the latest requested state is published (or failed)."""
    assert app.state.wait_generation(app.state.generation, timeout_s), "no result in time"


def signature(app) -> list[tuple]:
    """What the grasps are: gripper, group, pixel, yaw, score (rounded)."""
    return [(g.gripper, g.activation_group, tuple(g.pixel), round(g.yaw_deg, 1),
             round(g.score, 4)) for g in app.state.good.grasps]


def edit_cup(app, cup: str, **values: float) -> None:
    """Choose a cup in the editor and set its fields through the GUI handles."""
    ed = app.editor
    ed.cup.value = cup
    for name, v in values.items():
        getattr(ed, name).value = v
    settle(app)


def test_first_result_is_shown(app) -> None:
    good = app.state.good
    assert good is not None and good.grasps, "the generated bin has graspable boxes"
    assert good.prepared.scene.shape == (180, 240)
    status = app.status.text.content
    assert f"**{len(good.grasps)} grasps**" in status and "matching" in status
    assert "no measurement" not in status  # its depth is complete
    cloud = app.view._cloud
    assert cloud is not None and len(cloud.points) == int(good.prepared.prep.measured.sum())
    owners = app.view.instance_owners("/grasps/cups")
    assert set(owners.tolist()) == set(range(len(good.grasps)))  # every grasp has cups drawn


def test_mostly_unmeasured_depth_is_said_in_the_status(make_app, real_scenes) -> None:
    """apc_shelf_frame00's depth is 74 % holes: the status line says so; a generated bin's not."""
    apc = next(p for p in real_scenes if p.name == "apc_shelf_frame00")
    status = make_app([apc]).status.text.content
    assert "depth: 7" in status and "no measurement" in status


def test_cup_radius_edit_changes_the_grasps(app) -> None:
    before = signature(app)
    gen = app.state.published_generation
    edit_cup(app, "b", radius=22.0)
    assert app.state.published_generation > gen and app.state.error is None
    assert app.state.edited.cup("b").radius_mm == 22.0
    assert signature(app) != before
    assert "**Grasp #1**" in app.inspector.text.content


def test_bad_edit_keeps_the_last_good_state(app) -> None:
    good, edited, gen = app.state.good, app.state.edited, app.state.generation
    edit_cup(app, "a", x=-20.0)  # a (r 12) at -20 overlaps b (r 12) at 0
    assert app.state.good is good and app.state.edited is edited
    assert app.state.generation == gen  # nothing was submitted
    title, body = app.notices[-1]
    assert title == "Not applied" and "cups overlap" in body and "a and b" in body
    assert "cups overlap" in app.status.text.content
    edit_cup(app, "a", x=-60.0)  # a valid value recovers
    assert app.state.error is None and app.state.edited.cup("a").x_mm == -60.0


def test_recompute_error_keeps_the_last_good_result(app) -> None:
    ed = app.editor
    ed.auto_scale.value = False
    settle(app)
    good = app.state.good
    ed.scale.value = 90.0  # valid for MatchParams, but the cups exceed the kernel size limit
    settle(app)
    assert app.state.good is good
    assert "too large at this scale" in app.notices[-1][1]
    assert app.state.failed_generation == app.state.generation


def test_internal_errors_never_reach_the_browser(app, monkeypatch) -> None:
    good = app.state.good

    def broken(req):
        raise RuntimeError("secret internals /etc/shadow")

    monkeypatch.setattr(app.recomputer, "run", broken)
    app.editor.sigma.value = 0.2
    settle(app)
    title, body = app.notices[-1]
    assert "internal error" in body and "secret" not in body and "Traceback" not in body
    assert app.state.good is good


def test_save_writes_valid_yaml_and_keeps_the_previous_version(app, library_dir: Path) -> None:
    target = library_dir / "linear-3cup.yaml"
    old_text = target.read_text()
    edit_cup(app, "b", radius=14.0)
    app.editor.save.value = True  # click
    saved = load_gripper(target)
    assert saved.cup("b").radius_mm == 14.0
    assert (library_dir / "linear-3cup.yaml.bak").read_text() == old_text
    assert app.state.edited.source == target
    assert not list(library_dir.glob("*.tmp")) and not list(library_dir.glob(".*"))


def test_save_as_sanitised_name_and_taken_names(app, library_dir: Path) -> None:
    app.editor.name.value = "My Gripper!"
    app.editor.save.value = True
    assert (library_dir / "my-gripper.yaml").is_file()
    assert "my-gripper" in app.state.gripper_names()
    app.editor.name.value = "quad-4cup"  # another gripper's name: refused, nothing overwritten
    before = (library_dir / "quad-4cup.yaml").read_text()
    app.editor.save.value = True
    assert "has this name" in app.notices[-1][1]
    assert (library_dir / "quad-4cup.yaml").read_text() == before


def test_yaml_and_grasp_downloads(app) -> None:
    name, data = app.gripper_yaml()
    assert name == "linear-3cup.yaml"
    assert parse_gripper(yaml.safe_load(data)).same_as(app.state.edited)
    name, data = app.grasp_json()
    import json

    grasps = json.loads(data)
    assert name == "bin-a-grasps.json" and len(grasps) == len(app.state.good.grasps)
    assert set(grasps[0]) >= {"position", "quaternion", "gripper", "activation_group", "score"}


def test_switching_scenes(app, scenes_root: Path) -> None:
    app.scene_panel.scene.value = "bin-b"
    settle(app)
    assert app.state.good.prepared.scene.path == scenes_root / "bin-b"
    assert app.state.good.prepared.scene.shape == (150, 200)
    assert len(app.view._cloud.points) == int(app.state.good.prepared.prep.measured.sum())
    assert "bin-b" in app.status.text.content


def test_colour_modes_change_only_colours(app) -> None:
    cloud = app.view._cloud
    n = len(cloud.points)
    seen = []
    for mode in ("Q", "O_Q", "best gripper", "RGB"):
        app.scene_panel.color.value = mode
        assert len(app.view._cloud.points) == n and app.view._cloud is cloud
        seen.append(np.array(cloud.colors).copy())
    assert all(not np.array_equal(seen[i], seen[i + 1]) for i in range(3))
    app.scene_panel.normals.value = True
    assert app.view._normals.visible


def test_upload_adds_and_shows_a_scene(app, scenes_root: Path) -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for p in (scenes_root / "bin-b").iterdir():
            zf.write(p, f"uploaded/{p.name}")
    paths = app.upload_zip("mine.zip", buf.getvalue())
    settle(app)
    assert [p.name for p in paths] == ["uploaded"]
    assert app.state.scene.label == "uploaded" and app.scene_panel.scene.value == "uploaded"
    assert app.state.good.prepared.scene.path == paths[0]


def test_bad_upload_is_refused_and_nothing_changes(app) -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("../../escape/scene.json", "{}")
    scenes = list(app.state.scenes)
    callback = app.gui_callback(lambda e: app.upload_zip("evil.zip", buf.getvalue()),
                                locked=False)
    callback(None)
    assert "unsafe path" in app.notices[-1][1] and app.state.scenes == scenes


def test_upload_size_limit(make_app) -> None:
    from studio.app.uploads import UploadLimits

    app = make_app(limits=UploadLimits(max_upload_bytes=10_000))
    with pytest.raises(StudioError, match="upload too large"):
        app.upload_zip("big.zip", b"0" * 20_000)


def test_selecting_and_clicking_grasps(app) -> None:
    n = len(app.state.good.grasps)
    assert n >= 2
    app.inspector.rank.value = 2
    assert app.state.selected == 1 and "**Grasp #2**" in app.inspector.text.content
    g = app.state.good.grasps[1]
    assert tuple(app.view._selected.position) == pytest.approx(tuple(g.position), abs=1e-6)
    app.view.on_pick(0)  # what a click on an instance of grasp #1 calls
    assert app.state.selected == 0 and app.inspector.rank.value == 1


def test_edge_wrapping_debug_mode(app) -> None:
    app.editor.sigma.value = 0.02  # a strong penalty: some grasps of the bins must change
    app.inspector.debug.value = True
    settle(app)
    out = app.state.good
    assert out.no_penalty is not None
    changes = edge_wrap_changes(out.detection, out.no_penalty)
    assert changes, "the penalty changed no grasp: the test would check nothing"
    text = app.inspector.debug_text.content
    assert f"**{len(changes)} grasp(s) would differ without the F_Std penalty**" in text
    alts = app.view.instance_owners("/debug/cups")
    assert sorted(set(alts.tolist())) == list(range(len(changes)))  # magenta cups of each one
    app.inspector.debug.value = False
    settle(app)
    assert app.state.good.no_penalty is None and len(app.view.instance_owners("/debug/cups")) == 0


def test_groups_symmetry_and_cups_through_the_gui(app) -> None:
    ed = app.editor
    ed.groups.value = "all: a b c\nends: a c"
    settle(app)
    assert app.state.edited.groups == {"all": ("a", "b", "c"), "ends": ("a", "c")}
    assert tuple(ed.preview_group.options) == ("all", "ends")
    ed.symmetry.value = 90.0
    settle(app)
    assert app.state.edited.symmetry_deg == 90.0
    ed.add.value = True
    settle(app)
    assert ed.cup.value == "d" and [c.id for c in app.state.edited.cups] == ["a", "b", "c", "d"]
    ed.remove.value = True  # removes the chosen cup (d)
    settle(app)
    assert [c.id for c in app.state.edited.cups] == ["a", "b", "c"]
    ed.gripper.value = "quad-4cup"
    assert ed.cup.options == ("a", "b", "c", "d") and ed.radius.value == 10.0


def test_match_scope_and_parameters(app) -> None:
    ed = app.editor
    ed.scope.value = "edited gripper only"
    settle(app)
    assert {g.gripper for g in app.state.good.grasps} <= {"linear-3cup"}
    ed.per_cup.value = True
    ed.step.value = 10.0
    settle(app)
    mp = app.state.good.detection.match.params
    assert mp.per_cup and mp.rotation_step_deg == 10.0
    ed.auto_scale.value = False
    ed.scale.value = 0.5
    settle(app)
    assert app.state.good.detection.match.params.px_per_mm == pytest.approx(0.5)


def test_two_tabs_editing_and_saving_at_once(app, library_dir: Path) -> None:
    """Concurrent callbacks (as from two browser tabs) never corrupt state or files."""
    errors: list[BaseException] = []
    radius_cb = app.gui_callback(lambda r: app.edit_gripper(
        lambda g: editing.set_cup(g, "b", x_mm=0.0, y_mm=0.0, radius_mm=r)))
    save_cb = app.gui_callback(lambda e: app.save_gripper())

    def tab(k: int) -> None:
        try:
            for i in range(6):
                radius_cb(10.0 + (k * 6 + i) % 8)
                save_cb(None)
        except BaseException as exc:  # pragma: no cover - the assertion reports it
            errors.append(exc)

    threads = [threading.Thread(target=tab, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    settle(app)
    assert not errors and not any(t == "Not applied" for t, _ in app.notices)
    # Every operation held the lock and each tab ended with a save: the file is the final state.
    assert load_gripper(library_dir / "linear-3cup.yaml").same_as(app.state.edited)
    load_gripper(library_dir / "linear-3cup.yaml.bak")  # the backup is a valid file too
    assert sorted(app.state.gripper_names()) == ["linear-3cup", "quad-4cup", "single-cup"]


def test_loopback_and_scene_fallback(tmp_path: Path, capsys) -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")
    with pytest.raises(StudioError, match="not a scene folder"):
        resolve_scenes([tmp_path / "nope"], tmp_path)
    import io as _io

    out = _io.StringIO()
    import studio.app.launch as launch

    real = launch.sample_scenes_dir
    try:
        launch.sample_scenes_dir = lambda: tmp_path / "missing"
        scenes = resolve_scenes([], tmp_path, out=out)
    finally:
        launch.sample_scenes_dir = real
    assert [p.name for p in scenes] == ["demo-bin"] and "is missing" in out.getvalue()


def test_serve_command_is_registered() -> None:
    from studio.cli import build_parser

    args = build_parser().parse_args(["serve", "a", "b", "--port", "9000", "--host", "0.0.0.0"])
    assert args.scenes == ["a", "b"] and args.port == 9000 and args.host == "0.0.0.0"
    assert build_parser().parse_args(["serve"]).host == "127.0.0.1"


def test_max_points_thins_the_cloud_sent_to_the_browser(tmp_path: Path, scenes_root: Path,
                                                       library_dir: Path) -> None:
    import torch

    from studio.app.launch import start_dashboard
    from studio.cli import build_parser

    assert build_parser().parse_args(["serve", "--max-points", "12000"]).max_points == 12_000
    threads = torch.get_num_threads()  # start_dashboard sets the matching threads
    server, app, url = start_dashboard([scenes_root / "bin-a"], footprints=library_dir, port=0,
                                       max_side_px=240, quality="analytic", max_points=12_000,
                                       upload_dir=tmp_path / "uploads", out=io.StringIO())
    try:
        assert app.wait_ready(120.0, warm=False) and url.startswith("http://127.0.0.1:")
        measured = int(app._shown_prepared.prep.measured.sum())
        sent = len(app.view._cloud.points)
        assert measured > 30_000 and 6_000 < sent <= 12_000, (measured, sent)  # every 4th pixel
    finally:
        app.stop()
        server.stop()
        torch.set_num_threads(threads)


def test_oversized_upload_is_dropped_when_it_starts(make_app) -> None:
    """viser buffers an upload's parts before on_upload fires: the app drops big ones early."""
    import asyncio

    from viser import _messages

    from studio.app.uploads import UploadLimits

    app = make_app(limits=UploadLimits(max_upload_bytes=1000))
    ws = app.server._websock_server
    uuid = app.scene_panel.upload._impl.uuid
    states = app.server.gui._current_file_upload_states

    def start(transfer: str, size: int) -> None:
        msg = _messages.FileTransferStartUpload(uuid, transfer, "scene.zip", "application/zip",
                                                2, size)
        asyncio.run(ws._handle_incoming_message(0, msg))

    start("small", 900)
    assert "small" in states  # accepted: viser will collect its parts
    start("big", 10**9)
    assert "big" not in states  # dropped before any part is buffered
    assert app.notices[-1][0] == "Upload refused" and "too large" in app.notices[-1][1]


def test_notice_listeners_hear_every_notification(app) -> None:
    heard = []

    def broken(title: str, body: str, error: bool) -> None:
        raise RuntimeError("listener bug")

    app.notice_listeners += [broken, lambda *a: heard.append(a)]
    app.editor.radius.value = -3.0  # refused: an error notification
    settle(app)
    app.notify("Saved", "ok")
    assert heard[0][2] is True and "radius" in heard[0][1]
    assert heard[-1] == ("Saved", "ok", False) and app.notices[-1] == ("Saved", "ok")
