"""Atomic file writes: a crash mid-write never leaves a half-written file, and the previous
version can be kept as ``<name>.bak``. A failed write (disk full, no permission) raises
StudioError naming the file and leaves the old file and no temp file behind. Also the one
guarded JSON reader of the small description files (scene.json, workspace.json)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from .errors import StudioError

__all__ = ["atomic_write_bytes", "atomic_write_text", "read_json_object"]

_UMASK = os.umask(0)
os.umask(_UMASK)  # read once at import (single-threaded): mkstemp ignores the umask


def _temp_beside(target: Path) -> Path:
    """A new, empty temp file in the target's folder (same file system: rename is atomic)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    return Path(tmp)


def _write_synced(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` and fsync it, with the usual permissions (0666 - umask)."""
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.chmod(path, 0o666 & ~_UMASK)


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (best effort: not every file system allows it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, keep_backup: bool = False) -> Path:
    """Write ``data`` to ``path`` via a temp file in the same folder, fsync, then rename.

    With ``keep_backup`` an existing file is first copied to ``<path>.bak`` (also through a temp
    file, so the backup is never half-written either). The file gets the usual permissions
    (0666 minus the umask). At every instant ``path`` holds either the old or the new bytes.
    """
    p = Path(path)
    temps: list[Path] = []
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        temps.append(_temp_beside(p))
        _write_synced(temps[-1], data)
        if keep_backup and p.exists():
            bak = p.with_name(p.name + ".bak")
            temps.append(_temp_beside(bak))
            shutil.copy2(p, temps[-1])
            os.replace(temps[-1], bak)
        os.replace(temps[0], p)
        temps.clear()
        _fsync_dir(p.parent)
    except OSError as exc:  # disk full, quota, permissions: the old file is untouched
        raise StudioError(f"cannot write file: {exc.strerror or exc}", file=p) from exc
    finally:
        for t in temps:
            t.unlink(missing_ok=True)
    return p


def atomic_write_text(path: str | os.PathLike[str], text: str, *, keep_backup: bool = False) -> Path:
    """:func:`atomic_write_bytes` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"), keep_backup=keep_backup)


def read_json_object(path: Path, max_bytes: int, what: str) -> dict:
    """Parse a small JSON file whose top level is an object; every failure is a StudioError
    naming the file (missing, unreadable, larger than ``max_bytes``, not UTF-8, bad JSON)."""
    if not path.is_file():
        raise StudioError("missing required file", file=path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise StudioError(f"cannot read file: {exc.strerror}", file=path) from exc
    if len(raw) > max_bytes:
        raise StudioError(f"file too large for {what}", file=path,
                          expected=f"<= {max_bytes} bytes", actual=f"{len(raw)} bytes")
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise StudioError("not UTF-8 text", file=path) from exc
    except json.JSONDecodeError as exc:
        raise StudioError(f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}",
                          file=path) from exc
    except RecursionError as exc:
        raise StudioError("invalid JSON: nested too deeply", file=path) from exc
    if not isinstance(data, dict):
        raise StudioError("top level must be a JSON object", file=path,
                          actual=type(data).__name__)
    return data
