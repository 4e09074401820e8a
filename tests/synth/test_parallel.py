"""Writing datasets: process pool, per-scene failures with their seed, atomic folders, resume."""

from __future__ import annotations

import numpy as np
import pytest

from studio.cli import main
from studio.errors import StudioError
from studio.scene_io import load_scene
from studio.synth import parallel
from studio.synth.options import SynthOptions
from studio.synth.parallel import generate_dataset

SIZE = (64, 48)


@pytest.mark.slow
def test_two_workers_write_the_same_scenes_as_one(tmp_path):
    opts = SynthOptions(camera="realsense-d435", scene="tote")
    one = parallel.write_dataset(tmp_path / "a", "simple", 3, 10, SIZE, options=opts, workers=1)
    two = parallel.write_dataset(tmp_path / "b", "simple", 3, 10, SIZE, options=opts, workers=2)
    assert [p.name for p in one.paths] == [p.name for p in two.paths] == [
        "simple_0000", "simple_0001", "simple_0002"]
    for a, b in zip(one.paths, two.paths):
        np.testing.assert_array_equal(load_scene(a).depth_m, load_scene(b).depth_m)
    assert not list((tmp_path / "b").glob(".tmp-*"))


@pytest.mark.slow
def test_a_failing_scene_is_reported_with_its_seed(tmp_path, monkeypatch):
    gen = parallel  # the writer calls the generate_scene it imported

    real = gen.generate_scene

    def flaky(category, seed, size, **kw):
        if seed == 6:
            raise RuntimeError("boom")
        return real(category, seed, size, **kw)

    monkeypatch.setattr(gen, "generate_scene", flaky)
    report = parallel.write_dataset(tmp_path, "simple", 3, 5, SIZE, workers=1)
    assert report.failed == [("simple_0001", 6, "RuntimeError: boom")]
    assert [p.name for p in report.written] == ["simple_0000", "simple_0002"]
    assert not (tmp_path / "simple_0001").exists() and not list(tmp_path.glob(".tmp-*"))
    with pytest.raises(StudioError, match=r"seed 6"):
        generate_dataset(tmp_path / "x", "simple", 2, 5, SIZE)


@pytest.mark.slow
def test_resume_keeps_complete_scenes_and_redoes_broken_ones(tmp_path):
    first = parallel.write_dataset(tmp_path, "typical", 2, 0, SIZE)
    (tmp_path / ".tmp-typical_0002-999").mkdir()  # an interrupted run's half-written folder
    (first.paths[1] / "depth.png").unlink()  # e.g. a folder written by hand, not by us
    stamp = (first.paths[0] / "scene.json").stat().st_mtime_ns
    again = parallel.write_dataset(tmp_path, "typical", 3, 0, SIZE, resume=True)
    assert [p.name for p in again.skipped] == ["typical_0000"]
    assert [p.name for p in again.written] == ["typical_0001", "typical_0002"]
    assert (first.paths[0] / "scene.json").stat().st_mtime_ns == stamp
    assert parallel.is_complete(first.paths[1]) and not list(tmp_path.glob(".tmp-*"))
    with pytest.raises(StudioError, match="--resume"):
        parallel.write_dataset(tmp_path, "typical", 1, 0, SIZE)


@pytest.mark.parametrize("bad", [0, -2, 1.5, True])
def test_bad_workers(bad):
    with pytest.raises(StudioError, match="--workers"):
        parallel.check_workers(bad)
    assert parallel.check_workers(None) >= 1


@pytest.mark.slow
def test_cli_workers_resume_and_presets(tmp_path, capsys):
    out = tmp_path / "o"
    args = ["synth", str(out), "--count", "2", "--size", "64x48", "--camera", "kinect-v1",
            "--scene", "tabletop", "--workers", "1"]
    assert main(args) == 0
    assert main(args + ["--resume"]) == 0
    assert "kept 2 complete scene(s)" in capsys.readouterr().out
    s = load_scene(out / "simple_0001")
    assert s.meta["synth"]["camera_preset"] == "kinect-v1" and s.meta["synth"]["scene_type"] == "tabletop"
    assert main(["synth", str(tmp_path / "c"), "--category", "closerange", "--size", "64x48"]) == 0
    assert (tmp_path / "c" / "closerange_0000" / "scene.json").is_file()


class _KillsTheWorker:
    """Unpickling this in a worker process ends that process at once (like an OOM kill)."""

    def __reduce__(self):
        import os

        return (os._exit, (3,))


def test_a_dead_worker_process_is_reported_not_raised(tmp_path):
    report = parallel.write_dataset(tmp_path, "simple", 2, 0, SIZE, options=_KillsTheWorker(), workers=2)
    assert not report.written and len(report.failed) == 2
    assert {s for _, s, _ in report.failed} == {0, 1}
    assert all("worker process failed" in e for _, _, e in report.failed)
