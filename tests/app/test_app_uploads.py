"""Scene zip uploads: accepted when well-formed, refused when they could escape or explode."""

from __future__ import annotations

import io
import stat
import zipfile
from pathlib import Path

import pytest

from studio.app.uploads import UploadLimits, extract_scene_zip
from studio.errors import StudioError
from studio.scene_io import load_scene


def _zip(entries: dict[str, bytes], *, symlinks: dict[str, str] | None = None,
         method: int = zipfile.ZIP_DEFLATED) -> bytes:
    """A zip of ``entries`` (name -> bytes), plus symlink entries (name -> target)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
        for name, target in (symlinks or {}).items():
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, target)
    return buf.getvalue()


def _scene_files(folder: Path, prefix: str = "") -> dict[str, bytes]:
    """The files of a scene folder as zip entries under ``prefix``."""
    return {prefix + p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _listing(root: Path) -> list[str]:
    """Every path under ``root`` (relative), to check that nothing was left behind."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def test_scene_folder_zip_is_extracted_and_loads(tmp_path: Path, scenes_root: Path) -> None:
    data = _zip(_scene_files(scenes_root / "bin-a", "my scene/"))
    out = extract_scene_zip(data, tmp_path / "up", name="upload.zip")
    assert [p.name for p in out] == ["my-scene"]
    s = load_scene(out[0])
    assert s.shape == (180, 240) and s.color is not None
    again = extract_scene_zip(data, tmp_path / "up", name="upload.zip")
    assert [p.name for p in again] == ["my-scene-2"]  # never overwrites


def test_top_level_scene_and_extra_files(tmp_path: Path, scenes_root: Path) -> None:
    entries = _scene_files(scenes_root / "bin-b")
    entries["notes/run.sh"] = b"rm -rf /"  # not a scene file: skipped
    entries["__MACOSX/._scene.json"] = b"junk"
    out = extract_scene_zip(_zip(entries), tmp_path / "up", name="Bin B.zip")
    assert [p.name for p in out] == ["bin-b"]
    assert not (out[0] / "run.sh").exists() and not any(tmp_path.rglob("run.sh"))


@pytest.mark.parametrize("bad", ["../evil/scene.json", "/abs/scene.json", "a/../../scene.json",
                                 "C:/x/scene.json", "a\\..\\scene.json"])
def test_path_traversal_refused(tmp_path: Path, scenes_root: Path, bad: str) -> None:
    entries = _scene_files(scenes_root / "bin-a", "ok/")
    entries[bad] = b"{}"
    target = tmp_path / "target" / "up"
    with pytest.raises(StudioError, match="unsafe path"):
        extract_scene_zip(_zip(entries), target, name="t.zip")
    assert _listing(tmp_path / "target") == ["up"]  # nothing written, not even inside


def test_symlink_refused(tmp_path: Path, scenes_root: Path) -> None:
    entries = _scene_files(scenes_root / "bin-a", "s/")
    data = _zip(entries, symlinks={"s/link": "/etc/passwd"})
    with pytest.raises(StudioError, match="symbolic links"):
        extract_scene_zip(data, tmp_path / "up", name="t.zip")
    assert _listing(tmp_path / "up") == []


def test_upload_size_limit(tmp_path: Path, scenes_root: Path) -> None:
    data = _zip(_scene_files(scenes_root / "bin-a"))
    with pytest.raises(StudioError, match="upload too large"):
        extract_scene_zip(data, tmp_path / "up", limits=UploadLimits(max_upload_bytes=1000))


def test_zip_bomb_total_size_refused(tmp_path: Path, scenes_root: Path) -> None:
    entries = _scene_files(scenes_root / "bin-a", "s/")
    entries["s/README.md"] = b"\0" * (3 * 1024 * 1024)  # compresses ~1000x
    limits = UploadLimits(max_total_bytes=2 * 1024 * 1024)
    with pytest.raises(StudioError, match="too much data"):
        extract_scene_zip(_zip(entries), tmp_path / "up", limits=limits)
    with pytest.raises(StudioError, match="compression ratio"):
        extract_scene_zip(_zip(entries), tmp_path / "up")
    assert _listing(tmp_path / "up") == []


def test_too_many_files_refused(tmp_path: Path) -> None:
    entries = {f"s/f{i}.txt": b"x" for i in range(20)}
    with pytest.raises(StudioError, match="too many files"):
        extract_scene_zip(_zip(entries), tmp_path / "up", limits=UploadLimits(max_files=10))


def test_not_a_zip_and_no_scene(tmp_path: Path) -> None:
    with pytest.raises(StudioError, match="not a zip"):
        extract_scene_zip(b"PK\x03\x04 definitely not", tmp_path / "up")
    with pytest.raises(StudioError, match="no scene.json"):
        extract_scene_zip(_zip({"a/readme.txt": b"hi"}), tmp_path / "up")


def test_invalid_scene_names_the_file_in_the_zip(tmp_path: Path, scenes_root: Path) -> None:
    entries = _scene_files(scenes_root / "bin-a", "s/")
    entries["s/scene.json"] = b'{"format": "studio-scene", "version": 1}'
    with pytest.raises(StudioError) as exc:
        extract_scene_zip(_zip(entries), tmp_path / "up", name="bad.zip")
    assert "bad.zip:s/scene.json" in str(exc.value) and "intrinsics" in str(exc.value)
    assert _listing(tmp_path / "up") == []
