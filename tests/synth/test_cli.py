"""``studio synth`` and ``studio synth-stats`` (studio/commands/synth.py), run in-process."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from studio.cli import build_parser, main
from studio.scene_io import load_scene

from .conftest import real_scene_dirs

REPO = Path(__file__).resolve().parents[2]


def test_help_documents_every_flag():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    synth = sub.choices["synth"]
    text = synth.format_help()
    for flag in ("--category", "--count", "--seed", "--size", "--overwrite", "--stats", "--real",
                 "--samples", "OUT", "--camera", "--scene", "--pose", "--distance", "--max-tilt",
                 "--objects", "--meshes", "--workers", "--resume", "closerange"):
        assert flag in text
    for action in synth._actions:
        assert action.help, action.dest
    assert "synth-stats" in sub.choices


@pytest.mark.slow
def test_generates_named_scene_folders(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["synth", str(out), "--category", "simple", "--count", "2", "--seed", "3",
               "--size", "96x60"])
    assert rc == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["simple_0000", "simple_0001"]
    scene = load_scene(out / "simple_0001")
    assert scene.depth_m.shape == (60, 96) and scene.meta["seed"] == 4
    assert "wrote 2 scene(s)" in capsys.readouterr().out
    # Existing folders are refused unless --overwrite.
    assert main(["synth", str(out), "--count", "1", "--size", "96x60"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["synth", str(out), "--count", "1", "--size", "96x60", "--overwrite"]) == 0


@pytest.mark.parametrize("args, message", [
    (["--size", "big"], "WIDTHxHEIGHT"),
    (["--count", "0"], "--count"),
    (["--seed", "-2"], "--seed"),
    (["--camera", "zivid-three"], "--camera"),
    (["--scene", "garden"], "--scene"),
    (["--distance", "0.8:0.5"], "--distance"),
    (["--camera", "phoxi-s", "--distance", "1.0:1.5"], "--distance"),
    (["--workers", "0"], "--workers"),
    (["--category", "closeup"], "--category"),
    (["--max-tilt", "120", "--pose", "random"], "--max-tilt"),
])
def test_bad_arguments_are_one_line_errors(tmp_path, capsys, args, message):
    assert main(["synth", str(tmp_path / "o")] + args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.slow
def test_stats_table_next_to_real_scenes(tmp_path, capsys):
    real = real_scene_dirs()
    extra = ["--real", str(real[0])] if real else []
    rc = main(["synth", str(tmp_path), "--category", "simple", "--count", "1", "--size", "96x60",
               "--stats"] + extra)
    assert rc == 0
    out = capsys.readouterr().out
    assert "| scene | camera |" in out and "| simple_0000 | synthetic (Zivid Two-like) | 96x60 |" in out
    if real:
        assert f"| {real[0].name} |" in out


def test_synth_stats_command(tmp_path, capsys):
    main(["synth", str(tmp_path), "--count", "1", "--size", "64x40"])
    capsys.readouterr()
    assert main(["synth-stats", str(tmp_path)]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| simple_")]
    assert len(lines) == 1
    assert main(["synth-stats", str(tmp_path / "missing")]) == 2


def test_module_entry_point(tmp_path):
    """``python -m studio synth`` works (heavy imports only inside run)."""
    res = subprocess.run([sys.executable, "-m", "studio", "synth", "--help"], cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "--category" in res.stdout
