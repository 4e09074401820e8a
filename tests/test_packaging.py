"""The wheel: built from a copy of the checkout, installed into a fresh venv, run from elsewhere.

The fresh venv has only the installed wheel of its own; its dependencies (torch, open3d, viser,
...) come from the test interpreter's site-packages through a .pth path line, which adds that
folder to sys.path but does not run the .pth files in it, so the checkout's editable install
there stays off. Every command runs in a temporary folder without PYTHONPATH: what runs is the
installed package, and each test checks that.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import sysconfig
import time
import urllib.request
import zipfile
from pathlib import Path

import pytest

from studio.scene_io import find_scenes
from tests.conftest import REAL_SCENES

REPO = Path(__file__).resolve().parents[1]
#: Checkout entries a CI build never sees (local state, build outputs).
_NOT_BUILT = {".git", ".venv", "build", "dist", "out", "runs", "data", ".pytest_cache",
              ".hypothesis"}

pytestmark = pytest.mark.slow


def _ignore(folder: str, names: list[str]) -> set[str]:
    """shutil.copytree filter: local state at the top level, caches and egg-info anywhere."""
    top = set(names) & _NOT_BUILT if Path(folder) == REPO else set()
    return top | {n for n in names if n == "__pycache__" or n.endswith(".egg-info")}


def _run(cmd: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run without PYTHONPATH in ``cwd``; fail the test with the output on a non-zero status."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "STUDIO_FOOTPRINTS")}
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{cmd} failed ({res.returncode}):\n{res.stdout}\n{res.stderr}"
    return res


def _inside(path: str | Path, folder: Path) -> bool:
    """True if ``path`` lies in ``folder``."""
    return Path(path).resolve().is_relative_to(folder.resolve())


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the wheel built from a copy of this checkout installed (no editable)."""
    root = tmp_path_factory.mktemp("pkg")
    src = root / "src"
    shutil.copytree(REPO, src, ignore=_ignore)
    _run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation",
          "-w", str(root / "wheels"), "-q"], root)
    wheel = next((root / "wheels").glob("suction_studio-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for must in ("studio/data/footprints/linear-3cup.yaml", "studio/data/quality_unet.pt",
                 "studio/data/quality_unet_int8.json",  # int8 on CPUs without native bf16
                 "studio/data/sample_scenes/typical_0000/scene.json",
                 "studio/data/sample_scenes/typical_0000/depth.png",
                 # the code package studio.footprints beside the data package studio.data.footprints
                 "studio/footprints/__init__.py", "studio/footprints/raster.py"):
        assert must in names, f"{must} is not in the wheel"
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names), "no LICENSE in the wheel"
    env = root / "venv"
    base = getattr(sys, "_base_executable", sys.executable)
    _run([base, "-m", "venv", "--without-pip", str(env)], root)
    py = env / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index",
          "-q", str(wheel)], root)
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     root).stdout.strip())
    (site / "_dev_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return env


def test_installed_package_and_data_are_the_venvs(venv: Path, tmp_path: Path) -> None:
    """``import studio`` and its footprints / sample scenes resolve inside the venv."""
    out = _run([str(venv / "bin" / "python"), "-c",
                "import json, studio, studio.resources as r, studio.footprints as f, "
                "studio.quality.network as n; print(json.dumps([studio.__file__, "
                "str(f.default_library_dir()), str(r.sample_scenes_dir()), "
                "str(n.default_checkpoint())]))"], tmp_path).stdout
    paths = json.loads(out.strip().splitlines()[-1])
    for p in paths:
        assert _inside(p, venv) and not _inside(p, REPO), p
        assert Path(p).exists(), p


def test_installed_detect_on_a_real_scene(venv: Path, tmp_path: Path) -> None:
    """``studio detect`` of the installed package, default footprints and checkpoint, real scene."""
    scene = REAL_SCENES / "arc_test-image"
    if not (scene / "scene.json").is_file():
        pytest.skip(f"shared real scene not found: {scene} (set STUDIO_REAL_SCENES)")
    (tmp_path / "pose.json").write_text('{"xyz": [0.5, 0, 1.2], "quaternion_xyzw": [1, 0, 0, 0]}')
    res = _run([str(venv / "bin" / "studio"), "detect", str(scene), "--max-side", "320",
                "--top", "5", "--out", "grasps.json", "--camera-pose", "pose.json"], tmp_path)
    grasps = json.loads((tmp_path / "grasps.json").read_text())
    assert grasps and all(len(g["position"]) == 3 and len(g["quaternion"]) == 4 for g in grasps)
    assert all(len(g["position_base"]) == 3 and "pre_grasp" in g for g in grasps)
    assert "network" in res.stderr, res.stderr  # the packaged checkpoint was found


def _free_port() -> int:
    """A TCP port that was free a moment ago on 127.0.0.1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_installed_serve_answers_http(venv: Path, tmp_path: Path) -> None:
    """``studio serve`` of the installed package: packaged scenes and footprints, HTTP 200."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "STUDIO_FOOTPRINTS")}
    proc = subprocess.Popen([str(venv / "bin" / "studio"), "serve", "--port", str(_free_port()),
                             "--max-side", "160", "--quality", "analytic"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines, deadline = [], time.monotonic() + 240
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
            lines.append(line)
            if "Suction Studio dashboard:" in line:
                break
        text = "".join(lines)
        m = re.search(r"dashboard: (http://\S+)\s+\((\d+) scene\(s\), footprints from (.+)\)", text)
        assert m, f"no dashboard URL printed:\n{text}"
        shipped = len(find_scenes([REPO / "sample_scenes"]))
        assert int(m.group(2)) == shipped, text  # the wheel's sample scenes, not a demo bin
        assert _inside(m.group(3).strip(), venv), text
        with urllib.request.urlopen(m.group(1), timeout=30) as r:
            assert r.status == 200
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
