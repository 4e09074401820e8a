"""The label cache: a second labelling of the same scene folders reads the stored samples back
(identical arrays, no labelling); a changed scene file or setting is labelled afresh; a broken
entry is written again."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from studio.errors import StudioError
from studio.quality import dataset, label_cache
from studio.quality.dataset import load_samples
from studio.quality.train_config import TrainConfig
from studio.scene_io import save_scene
from tests.conftest import REPO
from tests.quality.conftest import boxes_scene


def _same(a, b) -> None:
    assert a.name == b.name and a.px_per_mm == b.px_per_mm and a.has_color == b.has_color
    for f in ("image", "label", "mask"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert (a.loss_mask is None) == (b.loss_mask is None)
    if a.loss_mask is not None:
        np.testing.assert_array_equal(a.loss_mask, b.loss_mask)


@pytest.fixture
def scenes(tmp_path: Path) -> list[Path]:
    """Two scene folders on disk: a sample scene and a hand-built one."""
    a = shutil.copytree(REPO / "sample_scenes" / "simple_0000", tmp_path / "scenes" / "a")
    b = save_scene(boxes_scene(), tmp_path / "scenes" / "b")
    return [Path(a), Path(b)]


def _labelled_calls(monkeypatch) -> list[str]:
    """Record every scene that is really labelled (make_sample runs)."""
    calls: list[str] = []
    real = dataset.make_sample

    def spy(scene, *a, **k):
        calls.append(scene.name)
        return real(scene, *a, **k)

    monkeypatch.setattr(dataset, "make_sample", spy)
    return calls


def test_a_second_run_reads_the_cache_and_gets_the_same_samples(scenes, tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    calls = _labelled_calls(monkeypatch)
    first = load_samples(scenes, px_per_mm=0.5, loss_region="workspace", cache_dir=cache)
    assert len(calls) == 2 and len(list(cache.glob("*.npz"))) == 2
    again = load_samples(scenes, px_per_mm=0.5, loss_region="workspace", cache_dir=cache)
    assert len(calls) == 2, "the second run labelled again"
    for a, b in zip(first, again):
        _same(a, b)
    uncached = load_samples(scenes, px_per_mm=0.5, loss_region="workspace")
    for a, b in zip(first, uncached):
        _same(a, b)


def test_a_changed_scene_or_setting_is_labelled_again(scenes, tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    calls = _labelled_calls(monkeypatch)
    load_samples(scenes, px_per_mm=0.5, cache_dir=cache)
    depth = scenes[0] / "depth.png"
    st = depth.stat()
    os.utime(depth, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a new capture
    load_samples(scenes, px_per_mm=0.5, cache_dir=cache)
    assert calls[2:] == [scenes[0].name]
    load_samples(scenes, px_per_mm=0.4, cache_dir=cache)  # another training scale
    assert len(calls) == 5


def test_a_broken_entry_is_labelled_and_written_again(scenes, tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    first = load_samples(scenes[:1], px_per_mm=0.5, cache_dir=cache)
    (entry,) = cache.glob("*.npz")
    entry.write_bytes(entry.read_bytes()[:100])  # truncated
    calls = _labelled_calls(monkeypatch)
    again = load_samples(scenes[:1], px_per_mm=0.5, cache_dir=cache)
    assert calls == [scenes[0].name]
    _same(first[0], again[0])
    assert label_cache.load_cached(cache, entry.stem) is not None


def test_the_key_follows_the_labelling_code(scenes, monkeypatch):
    k = label_cache.sample_key(scenes[0], {"px_per_mm": 0.5})
    assert k == label_cache.sample_key(scenes[0], {"px_per_mm": 0.5})
    monkeypatch.setattr(label_cache, "code_fingerprint", lambda: "other code")
    assert label_cache.sample_key(scenes[0], {"px_per_mm": 0.5}) != k


def test_a_file_as_cache_folder_is_refused(tmp_path):
    f = tmp_path / "not-a-folder"
    f.write_text("x")
    with pytest.raises(StudioError, match="label_cache"):
        TrainConfig(scenes=("x",), label_cache=str(f)).validate()
