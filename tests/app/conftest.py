"""Fixtures of the dashboard tests: small generated bins, the tests' own gripper library, and
the real app on a real viser server (port 0, no browser)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from studio.app.demo_scene import write_demo_scene
from studio.app.launch import matching_threads
from studio.footprints import Gripper
from tests.library_fixture import load_fixture_library, write_library

REPO = Path(__file__).resolve().parents[2]
#: Working resolution of the unit-test app (longer side, pixels).
TEST_SIDE_PX = 240


@pytest.fixture(scope="package", autouse=True)
def eager_matching():
    """Dashboard tests use the eager matching backend (same maths, no multi-second kernel
    compilation); only for this package: the core tests exercise the compiled path, and
    `studio bench dashboard` measures it."""
    before = os.environ.get("STUDIO_MATCH_BACKEND")
    os.environ["STUDIO_MATCH_BACKEND"] = "eager"
    yield
    if before is None:
        del os.environ["STUDIO_MATCH_BACKEND"]
    else:
        os.environ["STUDIO_MATCH_BACKEND"] = before


@pytest.fixture(scope="module", autouse=True)
def dashboard_threads():
    """Torch threads as `studio serve` sets them (half the cores), restored afterwards."""
    import torch

    before = torch.get_num_threads()
    matching_threads()
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def scenes_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two small generated bins (different seeds and sizes) in one folder."""
    root = tmp_path_factory.mktemp("scenes")
    write_demo_scene(root / "bin-a", 240, 180, seed=0)
    write_demo_scene(root / "bin-b", 200, 150, seed=1)
    return root


@pytest.fixture
def library_dir(tmp_path: Path) -> Path:
    """A writable footprint library: the tests' own (tests/library_fixture.py)."""
    return write_library(tmp_path / "footprints")


@pytest.fixture(scope="session")
def fixture_library(tmp_path_factory: pytest.TempPathFactory) -> list[Gripper]:
    """The tests' footprint library, loaded (tests/library_fixture.py)."""
    return load_fixture_library(tmp_path_factory.mktemp("library"))


@pytest.fixture
def make_app(tmp_path: Path, scenes_root: Path, library_dir: Path):
    """Factory: a started StudioApp on a real viser server; everything is stopped afterwards."""
    import viser

    from studio.app.server import StudioApp
    from studio.app.state import AppConfig
    from studio.app.uploads import UploadLimits

    made = []

    def make(scenes: list[Path] | None = None, limits: UploadLimits = UploadLimits(),
             wait: bool = True) -> StudioApp:
        paths = scenes or [scenes_root / "bin-a", scenes_root / "bin-b"]
        config = AppConfig(tuple(paths), library_dir, tmp_path / "uploads",
                           max_side_px=TEST_SIDE_PX, quality="analytic")
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        app = StudioApp(server, config, limits=limits)
        made.append((server, app))
        app.start()
        if wait:
            assert app.wait_ready(120.0, warm=False), "first result not published"
        return app

    yield make
    for server, app in made:
        app.stop()
        server.stop()


@pytest.fixture
def app(make_app):
    """A started app on the two generated bins, first result published."""
    return make_app()
