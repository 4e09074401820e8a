"""studio.resources: the package copy of a shipped folder wins, else the checkout's top level."""

from __future__ import annotations

from pathlib import Path

import pytest

from studio import resources
from studio.errors import StudioError
from studio.footprints import default_library_dir

REPO = Path(__file__).resolve().parents[1]


def test_checkout_uses_the_top_level_folders() -> None:
    """In a checkout (no studio/data/footprints) the editable top-level folders are used."""
    assert resources.footprints_dir() == REPO / "footprints"
    assert resources.sample_scenes_dir() == REPO / "sample_scenes"
    assert resources.default_scenes() == [REPO / "sample_scenes"]


def test_package_copy_wins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With studio/data/<name> present (an installed wheel) that copy is used."""
    (tmp_path / "footprints").mkdir()
    monkeypatch.setattr(resources, "_PACKAGE_DATA", tmp_path)
    monkeypatch.delenv("STUDIO_FOOTPRINTS", raising=False)
    assert default_library_dir() == tmp_path / "footprints"
    assert resources.sample_scenes_dir() == REPO / "sample_scenes"  # no package copy of this one


def test_empty_sample_folder_gives_no_default_scenes(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """An empty sample folder: no default scenes (serve falls back to its demo bin)."""
    (tmp_path / "sample_scenes").mkdir()
    monkeypatch.setattr(resources, "_PACKAGE_DATA", tmp_path)
    assert resources.default_scenes() == []


def test_unknown_folder_is_refused() -> None:
    """Only the shipped folders can be asked for."""
    with pytest.raises(StudioError, match="not a shipped data folder"):
        resources.bundled_dir("../etc")
