"""The shipped data folders (gripper library, sample scenes): one source, two places.

In a checkout they are the top-level ``footprints/`` and ``sample_scenes/`` (edit them there).
Building a wheel copies them into the package as ``studio/data/footprints`` and
``studio/data/sample_scenes`` (setup.py maps them as package data), so an installed
``studio`` finds them beside its own modules. The package copy wins when it exists; the
checkout never has one (``studio/data/`` in git holds only the network checkpoint).
"""

from __future__ import annotations

from pathlib import Path

from .errors import StudioError

__all__ = ["BUNDLED", "bundled_dir", "footprints_dir", "sample_scenes_dir", "default_scenes"]

#: The shipped data folders: top-level folder of a checkout = subfolder of studio/data/ in a wheel.
BUNDLED = ("footprints", "sample_scenes")
_PACKAGE_DATA = Path(__file__).resolve().parent / "data"
_CHECKOUT = Path(__file__).resolve().parent.parent


def bundled_dir(name: str) -> Path:
    """The shipped folder ``name``: studio/data/<name> when installed, else <checkout>/<name>."""
    if name not in BUNDLED:
        raise StudioError("not a shipped data folder", field="name", expected=BUNDLED, actual=name)
    packaged = _PACKAGE_DATA / name
    return packaged if packaged.is_dir() else _CHECKOUT / name


def footprints_dir() -> Path:
    """The shipped gripper library folder."""
    return bundled_dir("footprints")


def sample_scenes_dir() -> Path:
    """The shipped sample scenes folder."""
    return bundled_dir("sample_scenes")


def default_scenes() -> list[Path]:
    """[the sample scenes folder] when it holds scene folders, else [] (the caller's fallback)."""
    from .scene_io import find_scenes

    folder = sample_scenes_dir()
    return [folder] if folder.is_dir() and find_scenes([folder]) else []
