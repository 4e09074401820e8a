"""Property-based tests (hypothesis): the scene loader and the footprint parser either accept
their input or raise StudioError naming the file; nothing else escapes, nothing crashes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import pytest

from studio.errors import StudioError
from studio.footprints import dump_gripper_yaml, load_gripper, parse_gripper
from studio.scene_io import load_scene, save_scene
from tests.conftest import box_scene

SETTINGS = settings(max_examples=int(__import__("os").environ.get("STUDIO_FUZZ_EXAMPLES", "60")), deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

json_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.just(10**400),
                         st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12))
json_values = st.recursive(json_scalars, lambda c: st.one_of(st.lists(c, max_size=4),
                                                             st.dictionaries(st.text(max_size=8), c, max_size=4)),
                           max_leaves=12)


def _base_scene(tmp: Path) -> Path:
    return save_scene(box_scene(h=24, w=32), tmp)


@pytest.mark.slow
@SETTINGS
@given(key=st.sampled_from(["format", "version", "intrinsics", "depth_scale_m", "camera"]),
       value=json_values)
def test_scene_json_fields_never_crash(tmp_path_factory, key, value):
    d = _base_scene(tmp_path_factory.mktemp("s"))
    meta = json.loads((d / "scene.json").read_text())
    meta[key] = value
    (d / "scene.json").write_text(json.dumps(meta))
    try:
        s = load_scene(d)
    except StudioError as e:
        assert str(d) in str(e)
    else:
        assert s.depth_m.shape == (24, 32) and math.isfinite(s.intrinsics.fx)


@pytest.mark.slow
@SETTINGS
@given(intr=st.dictionaries(st.sampled_from(["fx", "fy", "cx", "cy", "k1"]),
                            st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                      st.integers(-10**9, 10**9), st.just(-10**400),
                                      st.text(max_size=3)), max_size=5))
def test_intrinsics_never_crash(tmp_path_factory, intr):
    d = _base_scene(tmp_path_factory.mktemp("s"))
    meta = json.loads((d / "scene.json").read_text())
    meta["intrinsics"] = intr
    (d / "scene.json").write_text(json.dumps(meta))
    try:
        s = load_scene(d)
    except StudioError as e:
        assert "scene.json" in str(e)
    else:
        assert 1 <= s.intrinsics.fx <= 1e5 and 1 <= s.intrinsics.fy <= 1e5


@pytest.mark.slow
@SETTINGS
@given(name=st.sampled_from(["depth.png", "color.png", "background_depth.png", "instances.png",
                             "quality_gt.png", "scene.json"]),
       cut=st.floats(0.0, 1.0), junk=st.binary(max_size=64))
def test_truncated_or_garbled_files_are_clear_errors(tmp_path_factory, name, cut, junk):
    d = _base_scene(tmp_path_factory.mktemp("s"))
    sc = box_scene(h=24, w=32)
    sc.quality_gt = np.full((24, 32), 0.5, np.float32)
    save_scene(sc, d)
    f = d / name
    raw = f.read_bytes()
    f.write_bytes(raw[: int(len(raw) * cut)] + junk)
    try:
        load_scene(d)
    except StudioError as e:
        assert name in str(e) or str(d) in str(e)


@pytest.mark.slow
@SETTINGS
@given(h=st.integers(1, 40), w=st.integers(1, 40), dtype=st.sampled_from([np.uint8, np.uint16]),
       channels=st.sampled_from([1, 3, 4]), target=st.sampled_from(["depth.png", "color.png",
                                                                    "instances.png"]))
def test_wrong_sizes_and_dtypes(tmp_path_factory, h, w, dtype, channels, target):
    d = _base_scene(tmp_path_factory.mktemp("s"))
    img = np.random.default_rng(0).integers(0, 200, (h, w, channels) if channels > 1 else (h, w)).astype(dtype)
    cv2.imwrite(str(d / target), img)
    try:
        s = load_scene(d)
    except StudioError as e:  # the file itself, or scene.json when the size breaks the intrinsics
        assert target in str(e) or "scene.json" in str(e)
    else:  # accepted only if it really fits the contract
        assert s.depth_m.shape == s.color.shape[:2]
        if target == "depth.png":
            assert dtype == np.uint16 and channels == 1


VALID = {"name": "g", "units": "mm", "symmetry_deg": 180,
         "cups": [{"id": "a", "x": -30, "y": 0, "radius": 10},
                  {"id": "b", "x": 30, "y": 0, "radius": 10}],
         "activation_groups": {"all": ["a", "b"], "one": ["a"]}}


@SETTINGS
@given(path=st.sampled_from([("name",), ("units",), ("symmetry_deg",), ("cups",), ("cups", 0),
                             ("cups", 0, "radius"), ("cups", 1, "x"), ("cups", 0, "id"),
                             ("cups", 0, "shape"), ("activation_groups",),
                             ("activation_groups", "all"), ("body",)]),
       value=json_values)
def test_footprint_parser_never_crashes(path, value):
    data = json.loads(json.dumps(VALID))
    node = data
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    try:
        g = parse_gripper(data, "fuzz.yaml")
    except StudioError as e:
        assert "fuzz.yaml" in str(e)
    else:  # whatever is accepted is valid and round-trips through YAML
        back = parse_gripper(yaml.safe_load(dump_gripper_yaml(g)))
        assert back.same_as(g)
        assert all(c.radius_mm > 0 or c.shape != "circle" for c in g.cups)


@SETTINGS
@given(text=st.text(max_size=200))
def test_arbitrary_yaml_text(tmp_path_factory, text):
    f = tmp_path_factory.mktemp("y") / "g.yaml"
    f.write_text(text, encoding="utf-8")
    try:
        load_gripper(f)
    except StudioError as e:
        assert str(f) in str(e)


# ----------------------------------------------------------------------------------------------
# in-memory scenes: studio.detect / prepare on a Scene object with arbitrary arrays


#: The contract of each Scene array: dtype and shape (of a 48x64 scene).
GOOD_ARRAYS = {"depth_m": (np.float32, (48, 64)), "color": (np.uint8, (48, 64, 3)),
               "background_depth_m": (np.float32, (48, 64)), "instances": (np.int32, (48, 64)),
               "quality_gt": (np.float32, (48, 64))}
odd_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 70000),
                       st.sampled_from([np.nan, np.inf, -np.inf, 0.0, 1e30, -1.0, 1e-30]))


def _fuzz_array(attr, good, dtype, shape, fill, rng_seed):
    """A valid array with a patch of odd values (good), or an arbitrary one."""
    ok_dtype, ok_shape = GOOD_ARRAYS[attr]
    rng = np.random.default_rng(rng_seed)
    with np.errstate(invalid="ignore", over="ignore"):
        if good:
            arr = box_scene(h=48, w=64, box=(10, 30, 15, 45), f=80.0).__dict__[attr]
            arr = (arr if arr is not None else np.full(ok_shape, 0.9)).astype(ok_dtype)
            mask = rng.random(ok_shape[:2]) < rng.random()
            arr[mask] = np.asarray(fill).astype(ok_dtype)
            return arr
        return np.full(shape, fill).astype(dtype)


@SETTINGS
@given(attr=st.sampled_from(sorted(GOOD_ARRAYS)), good=st.booleans(),
       dtype=st.sampled_from([np.uint8, np.uint16, np.int32, np.float32, np.float64, np.bool_]),
       shape=st.sampled_from([(48, 64), (48, 64, 3), (20, 30), (48, 64, 1), (0, 64), (1, 64)]),
       fill=odd_values, seed=st.integers(0, 2**16))
def test_in_memory_scene_arrays_never_crash(attr, good, dtype, shape, fill, seed):
    from studio.pipeline import DetectParams, prepare

    s = box_scene(h=48, w=64, box=(10, 30, 15, 45), f=80.0)
    setattr(s, attr, _fuzz_array(attr, good, dtype, shape, fill, seed))
    try:
        prep = prepare(s, DetectParams(quality="analytic"))
    except StudioError as e:
        event("refused")
        assert f"Scene.{attr}" in str(e) or "depth" in str(e) or "px_per_mm" in str(e), str(e)
    else:  # accepted: every map the later stages use is finite
        event("accepted")
        assert np.isfinite(prep.prep.depth_m).all() and np.isfinite(prep.quality).all()
        assert np.isfinite(prep.geometry.normals).all()


focal = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(0.5, 2e5),
                  st.integers(-10, 10**6))
centre = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-100, 200))


@SETTINGS
@given(fx=focal, fy=focal, cx=centre, cy=centre)
def test_in_memory_intrinsics_never_crash(fx, fy, cx, cy):
    from studio.pipeline import DetectParams, prepare
    from studio.scene_io import Intrinsics

    s = box_scene(h=48, w=64, box=(10, 30, 15, 45), f=80.0)
    s.intrinsics = Intrinsics(fx, fy, cx, cy)
    try:
        prep = prepare(s, DetectParams(quality="analytic"))
    except StudioError as e:
        event("refused")
        assert "intrinsics" in str(e) or "px_per_mm" in str(e), str(e)
    else:
        event("accepted")
        assert np.isfinite(prep.geometry.points_m).all() and np.isfinite(prep.quality).all()
