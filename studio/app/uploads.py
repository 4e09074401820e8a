"""Safe extraction of an uploaded scene zip (a scene folder, or a folder of scene folders).

Nothing in the archive may write outside the target folder: absolute names, ``..`` parts,
backslashes and drive letters are refused, and so are symlinks and other special files. Zip
bombs are stopped by caps on the upload size, the number of files, the declared and the actually
decompressed total size, and the compression ratio. Only the files of the scene format are
extracted; each scene lands in a fresh, uniquely named folder (moved there atomically) and is
validated with :func:`load_scene` before it is accepted.
"""

from __future__ import annotations

import io
import os
import shutil
import stat
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..errors import StudioError
from ..footprints import sanitize_name
from ..scene_io import load_scene

__all__ = ["UploadLimits", "extract_scene_zip", "SCENE_FILES"]

#: Files of a scene folder that an upload may contain (anything else is skipped).
SCENE_FILES = frozenset({"scene.json", "depth.png", "color.png", "background_depth.png",
                         "instances.png", "quality_gt.png", "LICENSE", "LICENSE.txt", "README.md"})
MIB = 1024 * 1024


@dataclass(frozen=True)
class UploadLimits:
    """Caps on an uploaded zip."""

    max_upload_bytes: int = 200 * MIB
    """Largest zip accepted (bytes)."""
    max_total_bytes: int = 1024 * MIB
    """Largest total uncompressed size of the extracted files (bytes)."""
    max_files: int = 256
    """Most entries (files and folders) in the archive."""
    max_ratio: float = 200.0
    """Largest uncompressed / compressed size of an entry over 1 MiB."""
    max_scenes: int = 32
    """Most scene folders in one upload."""


def _member_path(info: zipfile.ZipInfo, upload: str) -> PurePosixPath:
    """The entry's relative path, or StudioError if it could leave the target folder."""
    name = info.filename
    bad = (not name or name.startswith("/") or "\\" in name or "\x00" in name
           or (len(name) > 1 and name[1] == ":"))
    parts = PurePosixPath(name).parts
    if bad or any(p in ("..", "") for p in parts):
        raise StudioError("unsafe path in zip (absolute or with '..')", file=upload,
                          field="entry", actual=name)
    return PurePosixPath(*parts)


def _check_entry_type(info: zipfile.ZipInfo, upload: str) -> None:
    """Refuse symlinks and special files (only plain files and folders may be extracted)."""
    mode = (info.external_attr >> 16) & 0xFFFF
    kind = stat.S_IFMT(mode)
    if kind == stat.S_IFLNK:
        raise StudioError("symbolic links are not allowed in an upload", file=upload,
                          field="entry", actual=info.filename)
    if kind not in (0, stat.S_IFREG, stat.S_IFDIR):
        raise StudioError("special files are not allowed in an upload", file=upload,
                          field="entry", actual=info.filename)


def _open_zip(data: bytes, upload: str, limits: UploadLimits) -> zipfile.ZipFile:
    """Open the archive after the size check; a non-zip raises StudioError."""
    if len(data) > limits.max_upload_bytes:
        raise StudioError("upload too large", file=upload,
                          expected=f"<= {limits.max_upload_bytes // MIB} MiB",
                          actual=f"{len(data) / MIB:.1f} MiB")
    try:
        return zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise StudioError("not a zip archive", file=upload, expected="a .zip of a scene folder") \
            from exc


def _plan(zf: zipfile.ZipFile, upload: str, limits: UploadLimits):
    """Check every entry; return [(info, relative path)] of the scene files to extract."""
    infos = zf.infolist()
    if len(infos) > limits.max_files:
        raise StudioError("too many files in the zip", file=upload,
                          expected=f"<= {limits.max_files}", actual=len(infos))
    total = 0
    members = []
    for info in infos:
        path = _member_path(info, upload)
        _check_entry_type(info, upload)
        if info.is_dir():
            continue
        total += info.file_size
        if total > limits.max_total_bytes:
            raise StudioError("zip expands to too much data", file=upload,
                              expected=f"<= {limits.max_total_bytes // MIB} MiB uncompressed",
                              actual=f"> {total // MIB} MiB")
        if info.file_size > MIB and info.file_size > limits.max_ratio * max(info.compress_size, 1):
            raise StudioError("suspicious compression ratio (zip bomb?)", file=upload,
                              field="entry", expected=f"<= {limits.max_ratio:g}x",
                              actual=f"{info.filename}: "
                                     f"{info.file_size / max(info.compress_size, 1):.0f}x")
        if any(p.startswith(".") or p == "__MACOSX" for p in path.parts):
            continue
        if path.name in SCENE_FILES:
            members.append((info, path))
    return members


def _copy_capped(zf: zipfile.ZipFile, info: zipfile.ZipInfo, dest: Path, budget: list[int],
                 upload: str) -> None:
    """Stream one entry to ``dest`` (new file), stopping if it exceeds its size or the budget."""
    written = 0
    with zf.open(info) as src, open(dest, "xb") as out:
        while True:
            chunk = src.read(MIB)
            if not chunk:
                break
            written += len(chunk)
            budget[0] -= len(chunk)
            if written > info.file_size or budget[0] < 0:
                raise StudioError("zip entry larger than declared (zip bomb?)", file=upload,
                                  field="entry", actual=info.filename)
            out.write(chunk)


def _unique_dir(root: Path, name: str) -> Path:
    """``root/name``, or ``root/name-2`` ... if taken."""
    base = sanitize_name(name)
    cand, k = root / base, 2
    while cand.exists():
        cand, k = root / f"{base}-{k}", k + 1
    return cand


def _validate(folder: Path, upload: str, rel: PurePosixPath) -> None:
    """Load the staged scene once; errors name the file inside the zip, not the staging path."""
    try:
        load_scene(folder)
    except StudioError as exc:
        inner = PurePosixPath(rel, exc.file.name) if exc.file is not None else rel
        raise StudioError(f"invalid scene: {exc.problem}", file=f"{upload}:{inner}",
                          field=exc.field, expected=exc.expected, actual=exc.actual) from exc


def extract_scene_zip(data: bytes, target_dir: str | os.PathLike[str], *, name: str = "upload.zip",
                      limits: UploadLimits = UploadLimits()) -> list[Path]:
    """Extract the scene folders of a zip into ``target_dir``; return their new paths.

    The zip holds ``scene.json`` (and the other scene files) at its top level or in folders;
    each folder with a scene.json becomes one scene. Every scene is loaded once to validate it;
    on any error nothing is left behind and StudioError is raised.
    """
    root = Path(target_dir)
    root.mkdir(parents=True, exist_ok=True)
    with _open_zip(data, name, limits) as zf:
        members = _plan(zf, name, limits)
        scene_dirs = sorted({p.parent for _, p in members if p.name == "scene.json"},
                            key=lambda p: (len(p.parts), str(p)))
        if not scene_dirs:
            raise StudioError("no scene.json in the zip", file=name,
                              expected="a zip of a scene folder (scene.json, depth.png, ...)")
        if len(scene_dirs) > limits.max_scenes:
            raise StudioError("too many scenes in one upload", file=name,
                              expected=f"<= {limits.max_scenes}", actual=len(scene_dirs))
        staging = Path(tempfile.mkdtemp(prefix=".upload-", dir=root))
        out: list[Path] = []
        try:
            budget = [limits.max_total_bytes]
            staged = staging.resolve()
            for info, rel in members:
                if rel.parent not in scene_dirs:
                    continue
                dest = staging / "s" / rel
                if staged not in dest.resolve().parents:  # defence in depth
                    raise StudioError("unsafe path in zip", file=name, actual=info.filename)
                dest.parent.mkdir(parents=True, exist_ok=True)
                _copy_capped(zf, info, dest, budget, name)
            for rel in scene_dirs:
                src = staging / "s" / rel
                _validate(src, name, rel)
                label = rel.name if rel.parts else Path(name).stem
                final = _unique_dir(root, label)
                os.replace(src, final)
                out.append(final)
            return out
        except BaseException:
            for p in out:
                shutil.rmtree(p, ignore_errors=True)
            raise
        finally:
            shutil.rmtree(staging, ignore_errors=True)
