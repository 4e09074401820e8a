"""Public entry points: determinism, the scene folder format, categories, errors."""

from __future__ import annotations

import numpy as np
import pytest

from studio.errors import StudioError
from studio.scene_io import load_scene, save_scene
from studio.synth.camera import zivid_two_intrinsics
from studio.synth.catalogue import CATEGORIES, sample_objects
from studio.synth.generate import generate_scene, parse_size, synthesize
from studio.synth.parallel import generate_dataset

SMALL = (160, 100)


@pytest.fixture(scope="module")
def complex_scene():
    return synthesize("complex", 3, SMALL)


@pytest.mark.slow
def test_deterministic(complex_scene):
    again = generate_scene("complex", 3, SMALL)
    a = complex_scene.scene
    for name in ("depth_m", "color", "background_depth_m", "instances", "quality_gt"):
        np.testing.assert_array_equal(getattr(a, name), getattr(again, name), err_msg=name)
    assert a.meta == again.meta


@pytest.mark.slow
def test_seed_changes_the_scene(complex_scene):
    other = generate_scene("complex", 4, SMALL)
    assert not np.array_equal(complex_scene.scene.depth_m, other.depth_m)


@pytest.mark.slow
def test_layout_does_not_depend_on_size(complex_scene):
    """Objects and camera pose come from (category, seed) only."""
    bigger = generate_scene("complex", 3, (320, 200))
    a, b = complex_scene.scene.meta, bigger.meta
    assert [o["T_bin_object"] for o in a["objects"]] == [o["T_bin_object"] for o in b["objects"]]
    assert a["T_bin_camera"] == b["T_bin_camera"]
    assert bigger.intrinsics.fx == pytest.approx(2 * complex_scene.scene.intrinsics.fx)


def test_intrinsics_scale_with_size():
    """Zivid Two-like: fx = fy = 1750 px at 1944 x 1200, principal point at the centre."""
    full = zivid_two_intrinsics()
    assert (full.fx, full.fy, full.cx, full.cy) == (1750.0, 1750.0, 971.5, 599.5)
    half = zivid_two_intrinsics((972, 600))
    assert half.fx == pytest.approx(875.0) and half.fy == pytest.approx(875.0)
    assert half.cx == pytest.approx(485.5) and half.cy == pytest.approx(299.5)
    s = generate_scene("simple", 0, (97, 60))
    assert s.depth_m.shape == (60, 97)
    assert s.intrinsics == zivid_two_intrinsics((97, 60))


@pytest.mark.slow
def test_round_trip_through_the_scene_format(tmp_path, complex_scene):
    scene = complex_scene.scene
    path = save_scene(scene, tmp_path / "complex_0000")
    for f in ("scene.json", "depth.png", "color.png", "background_depth.png", "instances.png",
              "quality_gt.png"):
        assert (path / f).is_file(), f
    back = load_scene(path)
    valid = scene.depth_m > 0
    np.testing.assert_array_equal(back.depth_m > 0, valid)
    np.testing.assert_allclose(back.depth_m[valid], scene.depth_m[valid], atol=0.6e-4)
    np.testing.assert_allclose(back.background_depth_m, scene.background_depth_m, atol=0.6e-4)
    np.testing.assert_array_equal(back.instances, scene.instances)
    np.testing.assert_array_equal(back.color, scene.color)
    np.testing.assert_allclose(back.quality_gt, scene.quality_gt, atol=1 / 65535)
    meta = back.meta
    assert meta["camera"] == "synthetic (Zivid Two-like)"
    assert meta["source"] == "studio synth" and meta["license"] == "CC0-1.0"
    assert meta["category"] == "complex" and meta["seed"] == 3
    n = len(meta["objects"])
    assert meta["description"] == f"complex bin scene, {n} objects (synthetic)"
    for o in meta["objects"]:
        assert {"id", "kind", "transparent"} <= set(o)
    ids = {o["id"] for o in meta["objects"]}
    assert set(np.unique(back.instances)) - {0} <= ids


def test_scene_contents_are_consistent(complex_scene):
    r = complex_scene
    s = r.scene
    # Ground truth only on objects, never on bin or floor, never on transparent objects.
    assert np.all(s.quality_gt[s.instances == 0] == 0)
    for o in s.meta["objects"]:
        px = s.instances == o["id"]
        if o["transparent"] or o["buried"]:
            assert np.all(s.quality_gt[px] == 0)
        assert o["graspable_px"] == int((px & (s.quality_gt > 0)).sum())
    # The empty bin lies behind every object.
    obj = (s.instances > 0) & (s.depth_m > 0) & (s.background_depth_m > 0) & ~r.render.transparent
    assert np.median(s.background_depth_m[obj] - s.depth_m[obj]) > 0.01


@pytest.mark.slow
@pytest.mark.parametrize("category", list(CATEGORIES))
def test_categories(category):
    cfg = CATEGORIES[category]
    scene = generate_scene(category, 1, (96, 60))
    meta = scene.meta
    # A plausible hole fraction: real scenes hold 16-37 % (RealSense), a Zivid far fewer.
    holes = float((scene.depth_m == 0).mean())
    assert 0.03 < holes < 0.4, holes
    n = len(meta["objects"])
    lo, hi = cfg.count
    assert lo <= n <= hi, (category, n)
    assert {o["kind"] for o in meta["objects"]} <= set(cfg.kinds)


def test_complex_scenes_hold_challenging_objects():
    kinds: set[str] = set()
    for seed in range(3):
        specs = sample_objects(CATEGORIES["complex"], np.random.default_rng(seed))
        kinds |= {s.info["kind_name"] for s in specs}
    assert {"plain_box", "blister", "narrow_cylinder", "bag"} <= kinds
    assert kinds & {"clear_box", "bottle"}


@pytest.mark.slow
def test_dataset_folders(tmp_path):
    paths = generate_dataset(tmp_path / "out", "simple", 2, seed=5, size=(64, 40))
    assert [p.name for p in paths] == ["simple_0000", "simple_0001"]
    assert [load_scene(p).meta["seed"] for p in paths] == [5, 6]
    with pytest.raises(StudioError, match="exists"):
        generate_dataset(tmp_path / "out", "simple", 1, seed=5, size=(64, 40))
    generate_dataset(tmp_path / "out", "simple", 1, seed=9, size=(64, 40), overwrite=True)
    assert load_scene(paths[0]).meta["seed"] == 9


@pytest.mark.parametrize("call, field", [
    (lambda: generate_scene("easy", 0, SMALL), "category"),
    (lambda: generate_scene("simple", -1, SMALL), "seed"),
    (lambda: generate_scene("simple", 0, (8, 8)), "size"),
    (lambda: generate_dataset("x", "simple", 0), "count"),
    (lambda: parse_size("640by400"), "--size"),
])
def test_errors_name_the_field(call, field):
    with pytest.raises(StudioError) as err:
        call()
    assert err.value.field == field


def test_parse_size():
    assert parse_size("640x400") == (640, 400)
    assert parse_size("1944X1200") == (1944, 1200)
