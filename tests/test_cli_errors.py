"""Every command turns bad input into one line ``studio <cmd>: error: ...`` and exit status 2.

The commands run in this process through :func:`studio.cli.main` (what the console script
calls); ``tests/test_pipeline.py`` also runs one in a subprocess to show that no traceback
reaches the terminal.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from studio.cli import main
from tests.conftest import box_scene

#: An address reserved for documentation (RFC 5737): never assigned to this machine.
FOREIGN_IP = "192.0.2.1"


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small valid scene folder."""
    from studio.scene_io import save_scene

    return save_scene(box_scene(), tmp_path_factory.mktemp("cli") / "box")


def _fails(capsys, argv: list[str], *words: str, within_s: float = 30.0) -> str:
    """Run ``studio argv``: exit 2, one error line naming ``words``, no traceback, quickly."""
    t0 = time.perf_counter()
    assert main(argv) == 2
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith(f"studio {argv[0]}: error: ") and "Traceback" not in line, line
    assert all(w in line for w in words), line
    assert elapsed < within_s, f"{elapsed:.1f} s before the error"
    return line


def test_detect_missing_folder(capsys, tmp_path: Path) -> None:
    _fails(capsys, ["detect", str(tmp_path / "nope")], "nope", "scene folder not found")


def test_detect_broken_footprint_yaml(capsys, scene_dir: Path, tmp_path: Path) -> None:
    bad = tmp_path / "broken.yaml"
    bad.write_text("name: g\ncups: [{id: a, radius: 5}\n")
    _fails(capsys, ["detect", str(scene_dir), "--footprints", str(bad)], str(bad), "invalid YAML")
    folder = tmp_path / "lib"
    folder.mkdir()
    (folder / "g.yaml").write_text("name: g\ncups: [{id: a, radius: 5}]\nactivation_groups: "
                                   "{all: [a, z]}\n")
    _fails(capsys, ["detect", str(scene_dir), "--footprints", str(folder)], "g.yaml",
           "activation_groups.all", "unknown cup id", "got z")


@pytest.mark.parametrize("args,words", [
    (["--top", "0"], ["top_k", "1..1000", "got 0"]),
    (["--rotation-step", "-5"], ["rotation_step_deg", "got -5"]),
    (["--rotation-step", "0"], ["rotation_step_deg", "0.1..360"]),
    (["--px-per-mm", "nan"], ["px_per_mm", "got nan"]),
    (["--edge-sigma", "-1"], ["edge_sigma"]),
    (["--preference", "1e9"], ["footprint_preference", "0..10"]),
    (["--max-side", "0"], ["max_side_px", "32..8192"]),
])
def test_detect_arguments_out_of_range(capsys, scene_dir: Path, args: list[str],
                                       words: list[str]) -> None:
    # refused before any pipeline stage runs (not after the matching)
    _fails(capsys, ["detect", str(scene_dir), "--quality", "analytic", *args], *words,
           within_s=10.0)


def test_detect_unwritable_output(capsys, scene_dir: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    out = blocker / "grasps.json"
    _fails(capsys, ["detect", str(scene_dir), "--quality", "analytic", "--rotation-step", "45",
                    "--out", str(out)], str(out), "cannot write file")


def test_detect_argument_of_the_wrong_type(capsys, scene_dir: Path) -> None:
    with pytest.raises(SystemExit) as e:  # argparse: usage line + one error line, exit 2
        main(["detect", str(scene_dir), "--top", "many"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "invalid int value: 'many'" in err and "Traceback" not in err


def test_eval_parameters_are_checked_first(capsys, scene_dir: Path) -> None:
    _fails(capsys, ["eval", str(scene_dir), "--top", "0", "--quality", "analytic"], "top_k",
           within_s=10.0)


@pytest.mark.parametrize("args,words", [
    (["--width", "0"], ["--width", "16..8192", "got 0"]),
    (["--repeats", "0"], ["--repeats"]),
    (["--rotation-step", "-5"], ["rotation_step_deg"]),
    (["--footprint", "/nonexistent/g.yaml"], ["/nonexistent/g.yaml", "not found"]),
])
def test_bench_matching_arguments(capsys, args: list[str], words: list[str]) -> None:
    # checked in this process: before, the spawned child died and the parent got an EOFError
    _fails(capsys, ["bench", "matching", "--no-reference", *args], *words, within_s=10.0)


@pytest.mark.parametrize("args,words", [
    (["--port", "99999"], ["--port", "0..65535", "99999"]),
    (["--host", FOREIGN_IP, "--port", "0"], ["--host", "cannot listen", FOREIGN_IP]),
    (["--host", "no-such-host.invalid", "--port", "0"], ["--host", "cannot listen"]),
    (["--max-side", "5"], ["--max-side"]),
    (["--threads", "0"], ["--threads"]),
    (["--max-points", "500"], ["--max-points", ">= 10000", "500"]),
])
def test_serve_arguments(capsys, scene_dir: Path, args: list[str], words: list[str]) -> None:
    # an address of another machine made viser retry 1000 ports and then hang forever
    _fails(capsys, ["serve", str(scene_dir), *args], *words, within_s=20.0)


def test_serve_missing_inputs(capsys, tmp_path: Path, scene_dir: Path) -> None:
    _fails(capsys, ["serve", str(tmp_path / "nope")], "not a scene folder")
    _fails(capsys, ["serve", str(scene_dir), "--footprints", str(tmp_path / "nofp")],
           "footprint folder not found")
