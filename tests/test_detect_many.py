"""``studio detect`` on several scenes in one process, and ``--watch`` on folders written slowly."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from studio.batch import expand_scenes, output_names
from studio.cli import main
from studio.errors import StudioError
from studio.watch import Watcher
from tests.conftest import REPO, box_scene

FAST = ["--quality", "analytic", "--rotation-step", "30"]


@pytest.fixture(scope="module")
def scenes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of three small valid scenes (a, b, c) and one with a corrupt depth.png (bad)."""
    from studio.scene_io import save_scene

    root = tmp_path_factory.mktemp("many")
    for i, name in enumerate("abc"):
        save_scene(box_scene(box=(30 + 5 * i, 50, 70, 100)), root / name)
    bad = root / "bad"
    shutil.copytree(root / "a", bad)
    (bad / "depth.png").write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    return root


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_several_scenes_one_json_each_a_summary_and_failures_reported(scenes, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["detect", str(scenes / "a"), str(scenes / "bad"), str(scenes / "b"), "--out",
            str(out), *FAST]
    assert main(argv) == 1  # the bad scene fails the run at the end, after the others
    s = _summary(out)
    assert [Path(e["scene"]).name for e in s["scenes"]] == ["a", "bad", "b"]
    assert s["failed"] == 1 and s["count"] == 3
    ok = {Path(e["scene"]).name: e for e in s["scenes"] if e["ok"]}
    for name in ("a", "b"):
        grasps = json.loads((out / f"{name}.json").read_text())
        assert len(grasps) == ok[name]["grasps"] > 0
        assert set(ok[name]["times_ms"]) >= {"preprocess", "geometry", "quality", "matching",
                                             "poses", "total"}
    assert not (out / "bad.json").exists()
    err = capsys.readouterr().err
    assert "bad" in err and "depth.png" in err


def test_a_folder_of_scenes_and_a_quoted_glob(scenes, tmp_path):
    assert [p.name for p in expand_scenes([str(scenes)])] == ["a", "b", "bad", "c"]
    assert [p.name for p in expand_scenes([str(scenes / "[ab]")])] == ["a", "b"]
    assert [p.name for p in expand_scenes([str(scenes / "a"), str(scenes / "?")])] == \
        ["a", "b", "c"]  # duplicates once
    with pytest.raises(StudioError, match="no folders match"):
        expand_scenes([str(scenes / "zz*")])
    out = tmp_path / "o"
    assert main(["detect", str(scenes / "[bc]"), "--out", str(out), "--quiet", *FAST]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["b.json", "c.json", "summary.json"]


def test_output_names_are_distinct_for_equal_folder_names(tmp_path):
    a, b = tmp_path / "x" / "scene", tmp_path / "y" / "scene"
    names = output_names([a, b, tmp_path / "z"])
    assert names[a] == "x__scene" and names[b] == "y__scene" and names[tmp_path / "z"] == "z"


def test_several_scenes_need_an_output_folder(scenes, tmp_path, capsys):
    assert main(["detect", str(scenes / "a"), str(scenes / "b"), *FAST]) == 2
    assert "--out DIR" in capsys.readouterr().err
    f = tmp_path / "file.json"
    f.write_text("[]")
    assert main(["detect", str(scenes), "--out", str(f), *FAST]) == 2
    assert main(["detect", "--watch", str(scenes), str(scenes / "a"), "--out", str(tmp_path)]) == 2


def test_watch_rule_without_detection(scenes, tmp_path):
    """Settle time on the watcher's clock, the .done marker, --require-done, once only."""
    inn, out = tmp_path / "in", tmp_path / "out"
    inn.mkdir()
    calls: list[str] = []

    class Det:  # what detect_one returns, as far as the summary needs it
        grasps: list = []
        timings_ms = {"total": 1.0}
        match = type("M", (), {"backend": "test"})()

    def fake(scene: Path, out_json: Path) -> Det:
        calls.append(scene.name)
        out_json.write_text("[]")
        return Det()

    w = Watcher(inn, out, fake, settle_s=2.0, say=lambda m: None)
    f = inn / "s1"
    f.mkdir()
    shutil.copy(scenes / "a" / "scene.json", f)
    assert w.ready(f, 0.0) is None  # no depth.png yet
    shutil.copy(scenes / "a" / "depth.png", f)
    assert w.ready(f, 1.0) is None  # changed at t=1: not settled
    assert w.ready(f, 2.5) is None
    assert w.ready(f, 3.1) is not None  # unchanged for 2 s
    g = inn / "s2"
    g.mkdir()
    (g / ".done").write_text("")
    assert w.ready(g, 10.0) is not None  # marker: at once
    strict = Watcher(inn, tmp_path / "out2", fake, settle_s=0.0, require_done=True,
                     say=lambda m: None)
    assert strict.ready(f, 100.0) is None and strict.ready(g, 100.0) is not None
    w.settle_s = 0.0
    assert w.poll_once() == 2 and w.poll_once() == 0
    assert calls == ["s1", "s2"]


def _copy_slowly(src: Path, dst: Path, pause_s: float) -> None:
    """Write a scene folder the way a slow writer does: scene.json, half of depth.png, the rest."""
    dst.mkdir()
    shutil.copy(src / "scene.json", dst)
    time.sleep(pause_s)
    data = (src / "depth.png").read_bytes()
    with open(dst / "depth.png", "wb") as f:
        f.write(data[: len(data) // 2])
        f.flush()
        time.sleep(pause_s)
        f.write(data[len(data) // 2 :])
    for extra in ("color.png", "background_depth.png"):
        if (src / extra).exists():
            shutil.copy(src / extra, dst)


def _wait(cond, timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.1)
    return cond()


@pytest.mark.slow
def test_watch_process_detects_complete_folders_once_and_stops_on_sigterm(scenes, tmp_path):
    inn, out = tmp_path / "in", tmp_path / "out"
    inn.mkdir()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-m", "studio", "detect", "--watch", str(inn), "--out", str(out),
         "--settle-s", "2", *FAST], cwd=REPO, env=env, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        assert _wait(lambda: any("watching" in ln for ln in lines), 120), lines
        _copy_slowly(scenes / "a", inn / "a", 0.4)  # each step well inside the settle time
        assert not (out / "a.json").exists()
        assert _wait(lambda: (out / "a.json").exists(), 60), lines
        shutil.copytree(scenes / "bad", inn / "bad")  # complete but corrupt: reported
        _copy_slowly(scenes / "c", inn / ".tmp-c", 0.1)  # a writer's temp folder, then renamed
        os.rename(inn / ".tmp-c", inn / "c")
        assert _wait(lambda: (out / "c.json").exists(), 60), lines
        assert _wait(lambda: len(_summary(out)["scenes"]) == 3, 30), lines
        time.sleep(1.5)  # a few more polls: nothing is detected twice
        s = _summary(out)
        assert sorted(Path(e["scene"]).name for e in s["scenes"]) == ["a", "bad", "c"]
        assert [Path(e["scene"]).name for e in s["scenes"] if not e["ok"]] == ["bad"]
        assert json.loads((out / "a.json").read_text())  # whole JSON, grasps found
        assert not list(out.glob(".*.tmp"))  # atomic writes leave no temp files
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=5)
    assert any("SIGTERM" in ln for ln in lines) and not any("Traceback" in ln for ln in lines)


def test_building_the_cli_imports_no_heavy_module():
    """``studio --help`` (every command's parser) stays light: no torch, viser, open3d, trimesh."""
    code = ("import sys; from studio.cli import build_parser; build_parser(); "
            "print(sorted(m for m in ('torch', 'viser', 'open3d', 'trimesh', 'cv2') "
            "if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                       env=dict(os.environ, PYTHONPATH=str(REPO)), timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def _start_watcher(inn: Path, out: Path) -> tuple[subprocess.Popen, list[str]]:
    """A ``studio detect --watch`` process and the lines of its stderr (read in a thread)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "studio", "detect", "--watch", str(inn), "--out", str(out),
         "--settle-s", "0.5", *FAST], cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)),
        stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True).start()
    return proc, lines


def _stop(proc: subprocess.Popen) -> int:
    """SIGTERM, then the exit status (killed if it does not stop in 30 s)."""
    proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_watch_restart_does_not_redo_finished_scenes_and_continues_the_summary(scenes, tmp_path):
    """A second watcher on the same folders skips what the first finished, retries the scene
    that failed (one summary entry each), keeps running after it and takes new scenes."""
    inn, out = tmp_path / "in", tmp_path / "out"
    inn.mkdir()
    shutil.copytree(scenes / "a", inn / "a")
    shutil.copytree(scenes / "bad", inn / "bad")
    first, lines1 = _start_watcher(inn, out)
    try:
        assert _wait(lambda: (out / "summary.json").exists()
                     and len(_summary(out)["scenes"]) == 2, 180), lines1
        assert first.poll() is None  # the corrupt scene did not stop the watcher
    finally:
        assert _stop(first) == 0
    done = (out / "a.json").stat()
    assert [Path(e["scene"]).name for e in _summary(out)["scenes"] if not e["ok"]] == ["bad"]

    second, lines2 = _start_watcher(inn, out)
    try:
        assert _wait(lambda: any("watching" in ln for ln in lines2), 180), lines2
        shutil.copytree(scenes / "c", inn / "c")
        assert _wait(lambda: (out / "c.json").exists(), 120), lines2
        assert _wait(lambda: any("bad" in ln and "error" in ln for ln in lines2), 30), lines2
        time.sleep(1.5)  # more polls: still nothing detected twice
        assert second.poll() is None
    finally:
        assert _stop(second) == 0
    after = (out / "a.json").stat()
    assert (after.st_mtime_ns, after.st_ino) == (done.st_mtime_ns, done.st_ino)  # not rewritten
    assert not any(ln.startswith("a:") for ln in lines2), lines2
    s = _summary(out)
    assert sorted(Path(e["scene"]).name for e in s["scenes"]) == ["a", "bad", "c"]
    assert [Path(e["scene"]).name for e in s["scenes"] if not e["ok"]] == ["bad"]
    assert s["count"] == 3 and s["failed"] == 1


def test_summary_resume_ignores_a_file_that_is_not_a_summary(tmp_path):
    from studio.batch import SceneOutcome, Summary

    path = tmp_path / "summary.json"
    path.write_text("{not json")
    assert Summary.resume(path).scenes == []
    s = Summary(path)
    s.record(SceneOutcome("x", None, error="bad depth"))
    s.record(SceneOutcome("y", "y.json", 3, {"total": 5.0}, "native"))
    s.record(SceneOutcome("x", "x.json", 2, {"total": 4.0}, "native"))  # the retry replaces it
    s.write()
    back = Summary.resume(path)
    assert [(o.scene, o.ok, o.grasps) for o in back.scenes] == [("y", True, 3), ("x", True, 2)]
    assert back.failed == 0
