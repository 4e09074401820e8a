"""The bundled sample_scenes/: present, small, loadable, and what the documented command makes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from studio.scene_io import load_scene
from studio.synth.generate import generate_scene
from studio.synth.samples import SAMPLE_SIZE, sample_names

SAMPLES = Path(__file__).resolve().parents[2] / "sample_scenes"


def test_all_samples_present_and_small():
    names = [n for n, _, _ in sample_names()]
    assert len(names) == 6
    for name in names:
        assert (SAMPLES / name / "scene.json").is_file(), name
    total = sum(f.stat().st_size for f in SAMPLES.rglob("*") if f.is_file())
    assert total < 5 * 1024 * 1024
    assert "python -m studio synth sample_scenes --samples" in (SAMPLES / "README.md").read_text()


@pytest.mark.parametrize("name, category, seed", sample_names())
def test_sample_loads_with_ground_truth(name, category, seed):
    s = load_scene(SAMPLES / name)
    assert (s.shape[1], s.shape[0]) == SAMPLE_SIZE
    for attr in ("color", "background_depth_m", "instances", "quality_gt"):
        assert getattr(s, attr) is not None, attr
    assert s.meta["category"] == category and s.meta["seed"] == seed
    assert s.meta["license"] == "CC0-1.0"
    assert (s.quality_gt > 0).any()


def test_regenerating_reproduces_a_sample():
    """The committed files are what the generator makes today (up to the 0.1 mm encoding, and
    colour rounding: on another CPU a handful of pixels may differ by one 8-bit level). The
    first sample only: across CPUs some seeds give another layout (complex_0000 does on an AVX2
    machine; docs/synth.md, "Same seed, another CPU")."""
    name, category, seed = sample_names()[0]
    saved = load_scene(SAMPLES / name)
    fresh = generate_scene(category, seed, SAMPLE_SIZE)
    np.testing.assert_array_equal(saved.instances, fresh.instances)
    colour_diff = np.abs(saved.color.astype(np.int16) - fresh.color.astype(np.int16))
    assert colour_diff.max() <= 1 and (colour_diff > 0).mean() < 1e-4
    np.testing.assert_allclose(saved.quality_gt, fresh.quality_gt, atol=1 / 65535)
    same = np.abs(saved.depth_m - fresh.depth_m) <= 0.6e-4
    assert same.mean() > 0.999


def test_the_cli_spells_the_paper_categories_as_the_catalogue_does():
    """`studio synth --category all` names them without importing numpy at parse time."""
    from studio.commands.synth import _CATEGORIES
    from studio.synth.catalogue import CATEGORIES, PAPER_CATEGORIES

    assert _CATEGORIES == PAPER_CATEGORIES
    assert list(CATEGORIES)[:3] == list(PAPER_CATEGORIES)  # first: their places seed their scenes
