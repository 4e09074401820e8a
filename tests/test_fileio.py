"""Atomic writes under real faults: a process SIGKILLed mid-save, a full disk, a failed backup.

The crash tests run ``save_gripper`` / ``atomic_write_bytes`` in a child process that is held
at a chosen point of the write (half the bytes written, data written but not yet renamed,
backup half-copied) and then killed with SIGKILL: no cleanup code runs, as in a power cut of
the process. The file must still hold its previous version, complete and loadable.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from studio.errors import StudioError
from studio.fileio import atomic_write_bytes
from studio.footprints import load_gripper, parse_gripper, save_gripper, scan_library
from tests.conftest import REPO

GRIPPER = {"name": "crash", "units": "mm", "symmetry_deg": 180,
           "cups": [{"id": "a", "x": -30, "y": 0, "radius": 10},
                    {"id": "b", "x": 30, "y": 0, "radius": 10}],
           "activation_groups": {"all": ["a", "b"]}}

#: Child process: hold the write at PHASE (write a marker file), then wait to be killed.
CHILD = textwrap.dedent('''
    import os, shutil, sys, time
    from pathlib import Path
    import studio.fileio as fio
    from studio.footprints import parse_gripper, save_gripper

    phase, folder, marker = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])

    def hold():
        marker.write_text(phase)
        time.sleep(120)  # SIGKILLed here

    class HalfWriter:
        """A file whose write() stores half the data, then the process is killed."""
        def __init__(self, f):
            self.f = f
        def __enter__(self):
            return self
        def __exit__(self, *exc):
            self.f.close()
        def write(self, data):
            self.f.write(data[: len(data) // 2])
            self.f.flush()
            os.fsync(self.f.fileno())
            hold()
        def __getattr__(self, name):
            return getattr(self.f, name)

    if phase == "write":
        real_open = open
        fio.open = lambda p, mode="r": HalfWriter(real_open(p, mode))
    elif phase == "rename":
        real_replace = os.replace
        def replace(src, dst):
            if Path(dst).suffix != ".bak":
                hold()
            real_replace(src, dst)
        fio.os.replace = replace
    elif phase == "backup":
        def copy_half(src, dst):
            data = Path(src).read_bytes()
            Path(dst).write_bytes(data[: len(data) // 2])
            hold()
        fio.shutil.copy2 = copy_half
    if phase == "bytes":
        fio.os.fsync = lambda fd: hold()
        fio.atomic_write_bytes(folder / "big.bin", b"N" * (64 << 20), keep_backup=True)
    else:
        g = dict(name="crash", units="mm", symmetry_deg=90, description="x" * 600_000,
                 cups=[dict(id="a", x=-40, y=0, radius=10), dict(id="b", x=40, y=0, radius=10)])
        save_gripper(parse_gripper(g), folder)
    print("finished without being killed", flush=True)
''')


def _crash_during(phase: str, folder: Path) -> None:
    """Run the child until it reaches ``phase``, then SIGKILL it."""
    marker = folder.parent / f"{phase}.marker"
    env = dict(os.environ,
               PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", CHILD, phase, str(folder), str(marker)],
                            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while not marker.exists():
            if proc.poll() is not None or time.monotonic() > deadline:
                out, err = proc.communicate(timeout=5)
                pytest.fail(f"child never reached {phase}: {out.decode()} {err.decode()}")
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(10) == -signal.SIGKILL
    finally:
        if proc.poll() is None:  # pragma: no cover - only if an assertion above failed
            proc.kill()
            proc.wait(10)


@pytest.mark.parametrize("phase", ["write", "rename", "backup"])
def test_sigkill_mid_save_loses_nothing(tmp_path: Path, phase: str) -> None:
    folder = tmp_path / "footprints"
    target = save_gripper(parse_gripper(GRIPPER), folder)  # version 1
    v2 = parse_gripper({**GRIPPER, "symmetry_deg": 360})
    save_gripper(v2, folder)  # version 2; .bak = version 1
    before, bak_before = target.read_bytes(), (folder / "crash.yaml.bak").read_bytes()
    _crash_during(phase, folder)
    assert target.read_bytes() == before  # not one byte of the killed save reached the file
    assert load_gripper(target).same_as(v2)
    bak = (folder / "crash.yaml.bak").read_bytes()
    assert bak in (bak_before, before)  # the backup is a whole previous version, never half
    grippers, errors = scan_library(folder)  # a stray temp file of the killed process is ignored
    assert [g.name for g in grippers] == ["crash"] and not errors
    leftovers = [p.name for p in folder.iterdir() if p.name not in ("crash.yaml", "crash.yaml.bak")]
    assert all(n.startswith(".") and n.endswith(".tmp") for n in leftovers), leftovers
    v3 = parse_gripper({**GRIPPER, "symmetry_deg": 45})
    assert load_gripper(save_gripper(v3, folder)).same_as(v3)  # the next save works


def test_sigkill_mid_write_of_a_large_payload(tmp_path: Path) -> None:
    folder = tmp_path / "data"
    folder.mkdir()
    (folder / "big.bin").write_bytes(b"old" * 1000)
    _crash_during("bytes", folder)  # killed after 64 MB were written, before the rename
    assert (folder / "big.bin").read_bytes() == b"old" * 1000
    temps = list(folder.glob(".big.bin.*.tmp"))
    assert len(temps) == 1 and temps[0].stat().st_size == 64 << 20  # the data never replaced it


class _FullDisk:
    """A writable file that accepts ``room`` bytes, then fails like a full disk."""

    def __init__(self, path: str, mode: str = "wb", room: int = 100) -> None:
        self.f = open(path, mode)  # noqa: SIM115 - closed in __exit__
        self.room = room

    def __enter__(self) -> "_FullDisk":
        return self

    def __exit__(self, *exc: object) -> None:
        self.f.close()

    def write(self, data: bytes) -> int:
        self.f.write(data[: self.room])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name: str):
        return getattr(self.f, name)


def test_disk_full_keeps_the_old_file_and_leaves_no_temp(tmp_path: Path, monkeypatch) -> None:
    target = save_gripper(parse_gripper(GRIPPER), tmp_path)
    before = target.read_bytes()
    monkeypatch.setattr("studio.fileio.open", _FullDisk, raising=False)
    with pytest.raises(StudioError) as e:
        save_gripper(parse_gripper({**GRIPPER, "symmetry_deg": 90}), tmp_path)
    assert str(target) in str(e.value) and "No space left on device" in str(e.value)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crash.yaml"]


def test_failed_backup_keeps_both_versions_and_leaves_no_temp(tmp_path: Path,
                                                              monkeypatch) -> None:
    target = tmp_path / "f.txt"
    atomic_write_bytes(target, b"one")
    atomic_write_bytes(target, b"two", keep_backup=True)

    def copy_then_fail(src: str, dst: str) -> None:
        Path(dst).write_bytes(b"t")
        raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT))

    monkeypatch.setattr("studio.fileio.shutil.copy2", copy_then_fail)
    with pytest.raises(StudioError, match="f.txt: cannot write file: Disk quota exceeded"):
        atomic_write_bytes(target, b"three", keep_backup=True)
    assert target.read_bytes() == b"two" and (tmp_path / "f.txt.bak").read_bytes() == b"one"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt", "f.txt.bak"]


def test_unwritable_folder_is_a_clear_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(StudioError, match=r"file/out\.json: cannot write file"):
        atomic_write_bytes(blocker / "out.json", b"{}")

