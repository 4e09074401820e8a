"""Scene folder I/O: every real scene loads; round trips; bad input names the file and problem."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

import studio
from studio.errors import StudioError
from studio.pipeline import DetectParams, prepare
from studio.scene_io import Intrinsics, Scene, find_scenes, load_scene, save_scene, validate_scene
from tests.conftest import box_scene


def test_every_real_scene_loads(real_scenes):
    for d in real_scenes:
        s = load_scene(d)
        assert s.depth_m.dtype == np.float32 and s.depth_m.ndim == 2
        assert s.color is not None and s.color.shape == (*s.shape, 3)
        meta = json.loads((d / "scene.json").read_text())
        # 0.1 mm units: the raw value times the scale, exactly
        raw = cv2.imread(str(d / "depth.png"), cv2.IMREAD_UNCHANGED)
        np.testing.assert_allclose(s.depth_m, raw.astype(np.float32) * np.float32(meta["depth_scale_m"]))
        assert s.intrinsics.fx == pytest.approx(meta["intrinsics"]["fx"])
        assert (s.depth_m == 0).any(), "real scenes have holes: they must stay 0 (no measurement)"
        if (d / "background_depth.png").exists():
            assert s.background_depth_m is not None and s.background_depth_m.shape == s.shape


def test_round_trip_keeps_arrays_and_unknown_keys(tmp_path):
    sc = box_scene()
    sc.meta["my_extra_key"] = {"kept": True}
    sc.quality_gt = np.linspace(0, 1, sc.depth_m.size, dtype=np.float32).reshape(sc.shape)
    save_scene(sc, tmp_path / "s")
    back = load_scene(tmp_path / "s")
    np.testing.assert_allclose(back.depth_m, sc.depth_m, atol=0.5e-4)
    np.testing.assert_array_equal(back.color, sc.color)
    np.testing.assert_array_equal(back.instances, sc.instances)
    np.testing.assert_allclose(back.quality_gt, sc.quality_gt, atol=1 / 65535)
    assert back.meta["my_extra_key"] == {"kept": True}
    assert back.intrinsics == sc.intrinsics
    assert find_scenes(tmp_path) == [tmp_path / "s"]


def test_find_scenes_searches_subfolders_when_recursive(tmp_path):
    from tests.conftest import box_scene

    for rel in ("simple/a", "typical/b", "typical/deep/c", "typical/b/inner", ".tmp/d"):
        save_scene(box_scene(24, 32), tmp_path / rel)
    assert find_scenes(tmp_path) == []  # one level only: no scene directly in tmp_path
    assert find_scenes(tmp_path, recursive=True) == [
        tmp_path / "simple/a", tmp_path / "typical/b", tmp_path / "typical/deep/c"]
    assert find_scenes(tmp_path / "typical" / "b", recursive=True) == [tmp_path / "typical/b"]


def test_depth_only_scene_loads(tmp_path):
    sc = box_scene()
    sc.color = None
    save_scene(sc, tmp_path / "s")
    back = load_scene(tmp_path / "s")
    assert back.color is None and back.gray is None


def test_resized_scales_intrinsics():
    sc = box_scene(h=120, w=160)
    small = sc.resized(80, 60)
    assert small.shape == (60, 80)
    assert small.intrinsics.fx == pytest.approx(sc.intrinsics.fx / 2)
    # the principal point stays at the image centre (pixel-centre convention)
    assert small.intrinsics.cx == pytest.approx((80 - 1) / 2)


def _scene(tmp_path: Path) -> Path:
    return save_scene(box_scene(), tmp_path / "s")


def _expect(path: Path, *words: str) -> None:
    with pytest.raises(StudioError) as e:
        load_scene(path)
    msg = str(e.value)
    for w in words:
        assert w in msg, msg


def test_missing_scene_json(tmp_path):
    d = _scene(tmp_path)
    (d / "scene.json").unlink()
    _expect(d, "scene.json", "missing required file")


def test_invalid_json_names_line(tmp_path):
    d = _scene(tmp_path)
    (d / "scene.json").write_text('{"format": "studio-scene",\n "version": 1,\n oops}')
    _expect(d, "scene.json", "invalid JSON at line 3")


@pytest.mark.parametrize("key", ["format", "version", "intrinsics", "depth_scale_m"])
def test_missing_required_key_is_named(tmp_path, key):
    d = _scene(tmp_path)
    meta = json.loads((d / "scene.json").read_text())
    del meta[key]
    (d / "scene.json").write_text(json.dumps(meta))
    _expect(d, "scene.json", key, "missing required key")


@pytest.mark.parametrize("field,value,words", [
    ("depth_scale_m", 5.0, ["unknown depth units"]),
    ("depth_scale_m", "0.001", ["must be a number"]),
    ("format", "other", ["unknown format"]),
    ("version", 7, ["unsupported version"]),
])
def test_bad_values(tmp_path, field, value, words):
    d = _scene(tmp_path)
    meta = json.loads((d / "scene.json").read_text())
    meta[field] = value
    (d / "scene.json").write_text(json.dumps(meta))
    _expect(d, field, *words)


def test_absurd_focal_length(tmp_path):
    d = _scene(tmp_path)
    meta = json.loads((d / "scene.json").read_text())
    meta["intrinsics"]["fx"] = -5
    (d / "scene.json").write_text(json.dumps(meta))
    _expect(d, "intrinsics.fx", "out of range")


def test_truncated_depth_png(tmp_path):
    d = _scene(tmp_path)
    raw = (d / "depth.png").read_bytes()
    (d / "depth.png").write_bytes(raw[: len(raw) // 2])
    _expect(d, "depth.png", "truncated")


def test_corrupt_depth_png(tmp_path):
    d = _scene(tmp_path)
    (d / "depth.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 100 + b"IEND")
    _expect(d, "depth.png")


def test_8bit_depth_refused(tmp_path):
    d = _scene(tmp_path)
    cv2.imwrite(str(d / "depth.png"), np.full((120, 160), 9, np.uint8))
    _expect(d, "depth.png", "16-bit", "uint8")


def test_all_zero_depth(tmp_path):
    d = _scene(tmp_path)
    cv2.imwrite(str(d / "depth.png"), np.zeros((120, 160), np.uint16))
    _expect(d, "depth.png", "no valid measurement")


def test_color_size_mismatch(tmp_path):
    d = _scene(tmp_path)
    cv2.imwrite(str(d / "color.png"), np.zeros((60, 80, 3), np.uint8))
    _expect(d, "color.png", "80x60", "160x120")


def test_background_size_mismatch(tmp_path):
    d = _scene(tmp_path)
    cv2.imwrite(str(d / "background_depth.png"), np.ones((10, 10), np.uint16))
    _expect(d, "background_depth.png", "size differs")


def test_not_a_folder(tmp_path):
    _expect(tmp_path / "nope", "scene folder not found")


def test_save_refuses_depth_beyond_uint16(tmp_path):
    sc = box_scene()
    sc.depth_m[0, 0] = 9.0  # 9 m at 0.1 mm = 90000 units
    with pytest.raises(StudioError, match="uint16 range"):
        save_scene(sc, tmp_path / "s", depth_scale_m=1e-4)
    assert save_scene(sc, tmp_path / "t", depth_scale_m=1e-3)


def test_real_scene_copy_with_gray_color(tmp_path, real_scenes):
    src = real_scenes[0]
    d = tmp_path / "g"
    shutil.copytree(src, d)
    col = cv2.imread(str(d / "color.png"))
    cv2.imwrite(str(d / "color.png"), cv2.cvtColor(col, cv2.COLOR_BGR2GRAY))
    s = load_scene(d)
    assert s.color.shape == (*s.shape, 3)
    assert np.array_equal(s.color[..., 0], s.color[..., 1])


def test_intrinsics_matrix():
    K = Intrinsics(500, 400, 320, 240).K
    assert K[0, 0] == 500 and K[1, 1] == 400 and K[0, 2] == 320 and K[1, 2] == 240 and K[2, 2] == 1


def test_written_files_follow_the_umask(tmp_path):
    import os
    import stat

    d = save_scene(box_scene(), tmp_path / "s")
    umask = os.umask(0)
    os.umask(umask)
    for f in d.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~umask, f


# ----------------------------------------------------------------------------------------------
# in-memory scenes (studio.detect / prepare on a Scene object) and hostile files


def _broken(**changes) -> Scene:
    """A valid box scene with some attributes replaced."""
    s = box_scene()
    for k, v in changes.items():
        setattr(s, k, v)
    return s


@pytest.mark.parametrize("attr,value,words", [
    ("depth_m", np.ones((120, 160), np.uint16), ["Scene.depth_m", "wrong dtype", "uint16"]),
    ("depth_m", np.ones((120, 160, 1), np.float32), ["Scene.depth_m", "2-D", "(120, 160, 1)"]),
    ("depth_m", np.zeros((0, 0), np.float32), ["Scene.depth_m", "(0, 0)"]),
    ("depth_m", [[1.0, 1.0]], ["Scene.depth_m", "numpy array", "list"]),
    ("color", np.zeros((60, 80, 3), np.uint8), ["Scene.color", "pixel-aligned", "(60, 80, 3)"]),
    ("color", np.zeros((120, 160), np.uint8), ["Scene.color", "(120, 160, 3)"]),
    ("color", np.zeros((120, 160, 3), np.float32), ["Scene.color", "wrong dtype", "float32"]),
    ("background_depth_m", np.ones((50, 160), np.float32),
     ["Scene.background_depth_m", "shapes differ"]),
    ("background_depth_m", np.ones((120, 160), np.uint16), ["Scene.background_depth_m", "dtype"]),
    ("instances", np.zeros((120, 160), np.float32), ["Scene.instances", "integer"]),
    ("quality_gt", np.zeros((5, 5), np.float32), ["Scene.quality_gt", "(5, 5)"]),
])
def test_in_memory_scene_arrays_are_checked(attr, value, words):
    with pytest.raises(StudioError) as e:
        validate_scene(_broken(**{attr: value}))
    assert all(w in str(e.value) for w in words), str(e.value)


@pytest.mark.parametrize("intr,words", [
    (Intrinsics(float("nan"), 200, 80, 60), ["intrinsics.fx", "finite", "nan"]),
    (Intrinsics(200, 200, float("inf"), 60), ["intrinsics.cx", "finite", "inf"]),
    (Intrinsics(-200, 200, 80, 60), ["intrinsics.fx", "out of range", "-200"]),
    (Intrinsics(1e9, 1e9, 80, 60), ["intrinsics.fx", "out of range"]),
    (Intrinsics(200, 200, 5000, 60), ["principal point", "160x120"]),
])
def test_in_memory_intrinsics_are_checked(intr, words):
    with pytest.raises(StudioError) as e:
        studio.detect(_broken(intrinsics=intr), quality="analytic")
    assert all(w in str(e.value) for w in words), str(e.value)


def test_loaded_scene_errors_name_the_file(tmp_path):
    s = load_scene(_scene(tmp_path))
    s.color = s.color[:, :80]
    with pytest.raises(StudioError, match=r"s/color\.png: Scene\.color"):
        validate_scene(s)


def test_nan_and_inf_depth_count_as_missing():
    s = box_scene()
    s.depth_m = s.depth_m.copy()
    s.depth_m[50:60, 70:90] = np.nan
    s.depth_m[0, :] = np.inf
    s.depth_m[1, :] = -1.0
    prep = prepare(s, DetectParams(quality="analytic"))
    assert not prep.prep.measured[50:60, 70:90].any() and not prep.prep.measured[:2].any()
    assert np.isfinite(prep.prep.depth_m).all() and np.isfinite(prep.quality).all()
    assert np.isfinite(prep.geometry.normals).all()


@pytest.mark.parametrize("fill", [np.nan, np.inf, 0.0, -1.0])
def test_depth_without_any_measurement_is_a_clear_error(fill):
    s = _broken(depth_m=np.full((120, 160), fill, np.float32))
    with pytest.raises(StudioError, match="no valid measurement.*no finite positive value"):
        studio.detect(s, quality="analytic")


def test_plausible_but_wrong_depth_scale_names_depth_png(tmp_path):
    d = _scene(tmp_path)  # saved at 1e-4 m per unit: 1 m is 10000 units
    meta = json.loads((d / "scene.json").read_text())
    meta["depth_scale_m"] = 1e-2  # accepted units, but now the floor is 100 m away
    (d / "scene.json").write_text(json.dumps(meta))
    with pytest.raises(StudioError) as e:
        studio.detect(d, quality="analytic")
    msg = str(e.value)
    assert "depth.png" in msg and "no valid measurement" in msg and "100 m" in msg, msg


def test_absurd_image_scale_is_refused_before_filtering():
    # fx 1e5 px at 5 cm: 2000 px/mm, normal filters of thousands of pixels
    s = _broken(intrinsics=Intrinsics(1e5, 1e5, 79.5, 59.5),
                depth_m=np.full((120, 160), 0.06, np.float32), background_depth_m=None)
    with pytest.raises(StudioError, match="px_per_mm: image scale fx / working depth out of range"):
        studio.detect(s, quality="analytic")


def test_deeply_nested_scene_json(tmp_path):
    d = _scene(tmp_path)
    (d / "scene.json").write_text("[" * 100_000 + "]" * 100_000)
    _expect(d, "scene.json", "nested too deeply")


def test_png_header_claiming_a_huge_image_is_refused_before_decoding(tmp_path):
    d = _scene(tmp_path)
    raw = bytearray((d / "depth.png").read_bytes())
    raw[16:24] = (100_000).to_bytes(4, "big") + (100_000).to_bytes(4, "big")  # IHDR width, height
    (d / "depth.png").write_bytes(bytes(raw))
    _expect(d, "depth.png", "image size out of range", "100000x100000")


def test_png_without_ihdr_chunk(tmp_path):
    d = _scene(tmp_path)
    raw = bytearray((d / "color.png").read_bytes())
    raw[12:16] = b"JUNK"
    (d / "color.png").write_bytes(bytes(raw))
    _expect(d, "color.png", "no IHDR")
