"""Footprints: the shipped library, YAML validation errors, round trips, saving, rasterisation."""

from __future__ import annotations

import math
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from studio.errors import StudioError
from studio.footprints import (
    Cup, cup_offset_px, dump_gripper_yaml, footprint_kernel, footprint_preview,
    gripper_from_image, gripper_to_dict, load_gripper, load_library, parse_gripper,
    rasterise_cup, sanitize_name, save_gripper, scan_library,
)
from tests.conftest import REPO

BASE = {
    "name": "t", "units": "mm", "symmetry_deg": 180,
    "cups": [{"id": "a", "x": -30, "y": 0, "radius": 10}, {"id": "b", "x": 30, "y": 0, "radius": 10}],
    "activation_groups": {"all": ["a", "b"], "one": ["a"]},
}


def with_(**kw):
    d = yaml.safe_load(yaml.safe_dump(BASE))
    d.update(kw)
    return d


def test_shipped_library_has_two_multi_cup_grippers_and_a_single_cup():
    lib = {g.name: g for g in load_library(REPO / "footprints")}
    assert {"linear-3cup", "quad-4cup", "single-cup"} <= set(lib)
    lin = lib["linear-3cup"]
    assert [f.group for f in lin.footprints()] == ["all", "centre", "left-pair", "right-pair"]
    assert lin.groups["left-pair"] == ("a", "b") and lin.symmetry_deg == 180
    assert len(lib["quad-4cup"].footprints()) >= 2 and len(lib["quad-4cup"].cups) == 4
    assert sum(len(g.footprints()) for g in lib.values()) >= 4
    for g in lib.values():
        for c in g.cups:
            assert 5 <= c.radius_mm <= 40  # realistic suction cup sizes (mm)


def test_extra_rect_pad_gripper_loads():
    g = load_gripper(REPO / "footprints" / "extra" / "foam-pad.yaml")
    pad = g.cup("pad")
    assert pad.shape == "rect" and pad.area_mm2 == 60 * 30


@pytest.mark.parametrize("data,field,words", [
    (with_(activation_groups={"all": ["a", "zz"]}), "activation_groups.all", "unknown cup id"),
    (with_(activation_groups={"all": []}), "activation_groups.all", "empty activation group"),
    (with_(cups=[{"id": "a", "x": 0, "y": 0, "radius": 0}]), "cups[0].radius", "must be positive"),
    (with_(cups=[{"id": "a", "x": 0, "y": 0, "radius": -3}]), "cups[0].radius", "must be positive"),
    (with_(cups=[{"id": "a", "x": 0, "y": 0, "radius": 10}, {"id": "b", "x": 15, "y": 0, "radius": 10}],
           activation_groups=None), "cups[0]/cups[1]", "cups overlap"),
    (with_(cups=[{"id": "a", "x": 0, "y": 0, "radius": 10}, {"id": "a", "x": 50, "y": 0, "radius": 10}],
           activation_groups=None), "cups[1].id", "duplicate cup id"),
    (with_(units="furlong"), "units", "unknown units"),
    (with_(name="Bad Name!"), "name", "[a-z0-9-]"),
    (with_(symmetry_deg=400), "symmetry_deg", "(0, 360]"),
    (with_(cups=[{"id": "a", "x": 0, "y": 0, "shape": "hexagon"}]), "cups[0].shape", "unknown cup shape"),
    (with_(cups=[{"id": "a", "x": 0, "y": 0, "radius": float("nan")}]), "cups[0].radius", "finite"),
    (with_(cups=[{"id": "a", "x": 5000, "y": 0, "radius": 10}], activation_groups=None), "cups[0]", "far"),
    (with_(colour="red"), "colour", "unknown key"),
    (with_(cups=[]), "cups", "at least one cup"),
])
def test_validation_errors_name_file_field_and_value(tmp_path, data, field, words):
    f = tmp_path / "g.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(StudioError) as e:
        load_gripper(f)
    msg = str(e.value)
    assert str(f) in msg and field in msg and words in msg, msg


def test_rect_and_circle_overlap_detected():
    d = with_(cups=[{"id": "p", "x": 0, "y": 0, "shape": "rect", "width": 40, "height": 20},
                    {"id": "c", "x": 25, "y": 0, "radius": 6}], activation_groups=None)
    with pytest.raises(StudioError, match="cups overlap"):
        parse_gripper(d)
    d["cups"][1]["x"] = 27  # 27 - 20 = 7 > 6: disjoint
    assert len(parse_gripper(d).cups) == 2


def test_yaml_syntax_error_names_line(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("name: g\ncups: [\n  {id: a, x: 0\n")
    with pytest.raises(StudioError, match=r"invalid YAML at line \d+"):
        load_gripper(f)


def test_units_are_converted_to_mm():
    g = parse_gripper(with_(units="cm", cups=[{"id": "a", "x": 1, "y": 0, "radius": 1.2}],
                            activation_groups=None))
    assert g.cups[0].x_mm == 10 and g.cups[0].radius_mm == pytest.approx(12)


def test_dump_parse_round_trip_of_the_library():
    for g in load_library(REPO / "footprints"):
        back = parse_gripper(yaml.safe_load(dump_gripper_yaml(g)))
        assert back.same_as(g), g.name
        assert gripper_to_dict(back) == gripper_to_dict(g)


def test_save_is_atomic_and_keeps_previous_version(tmp_path):
    g = parse_gripper(BASE)
    p = save_gripper(g, tmp_path)
    assert p == tmp_path / "t.yaml" and not (tmp_path / "t.yaml.bak").exists()
    first = p.read_text()
    g2 = parse_gripper(with_(symmetry_deg=90))
    save_gripper(g2, tmp_path)
    assert (tmp_path / "t.yaml.bak").read_text() == first
    assert load_gripper(p).symmetry_deg == 90
    assert not list(tmp_path.glob(".*.tmp"))


def test_scan_library_reports_bad_files_and_duplicates(tmp_path):
    (tmp_path / "a.yaml").write_text(yaml.safe_dump(BASE))
    (tmp_path / "b.yaml").write_text(yaml.safe_dump(BASE))  # same name "t"
    (tmp_path / "c.yaml").write_text("name: [oops")
    grippers, errors = scan_library(tmp_path)
    assert [g.name for g in grippers] == ["t"]
    assert len(errors) == 2
    assert any("duplicate gripper name" in str(e) for e in errors)
    with pytest.raises(StudioError):
        load_library(tmp_path)


def test_sanitize_name():
    assert sanitize_name("../../etc/Passwd  v2") == "etc-passwd-v2"
    assert sanitize_name("###") == "gripper"


def test_disc_rasterisation_and_offsets():
    c = Cup("a", 50.0, 0.0, radius_mm=10.0)
    rc = rasterise_cup(c, 1.0, 0.0)
    assert rc.mask.shape == (21, 21)
    assert abs(rc.area_px - math.pi * 100) < 0.02 * math.pi * 100
    assert (rc.dy, rc.dx) == (0, 50)
    # yaw +90 deg turns the tool x axis to the image's +v (down)
    assert cup_offset_px(c, 1.0, math.pi / 2) == (50, 0)
    assert cup_offset_px(c, 2.0, math.pi) == (0, -100)
    assert rasterise_cup(c, 1.0, 0.3).key == rc.key  # discs do not depend on yaw


def test_rect_rasterisation_rotates():
    c = Cup("p", 0.0, 0.0, "rect", width_mm=21, height_mm=5)
    m0 = rasterise_cup(c, 1.0, 0.0).mask
    m90 = rasterise_cup(c, 1.0, math.pi / 2).mask
    assert m0.shape == (5, 21) and m90.shape == (21, 5)
    assert m0.sum() == m90.sum() == 105


def test_footprint_kernel_is_sum_of_cups():
    g = parse_gripper(BASE)
    k, (oy, ox), rcs = footprint_kernel(g.cups, 0.5, 0.0)
    assert k.sum() == sum(r.area_px for r in rcs)
    assert k[oy, ox] == 0 and k[oy, ox - 15] == 1 and k[oy, ox + 15] == 1


def test_footprint_image_import(tmp_path):
    img = np.zeros((60, 100), np.uint8)
    cv2.circle(img, (25, 30), 10, 255, -1)
    cv2.rectangle(img, (60, 20), (89, 39), 255, -1)
    f = tmp_path / "pad.png"
    cv2.imwrite(str(f), img)
    g = gripper_from_image(f, mm_per_px=0.5)
    assert len(g.cups) == 2 and g.groups["all"] == ("c1", "c2")
    c1, c2 = sorted(g.cups, key=lambda c: c.x_mm)
    # centres relative to the image centre (49.5, 29.5) px, in mm
    assert c1.x_mm == pytest.approx((25 - 49.5) * 0.5) and c1.y_mm == pytest.approx(0.25, abs=0.3)
    assert c2.area_mm2 == pytest.approx(30 * 20 * 0.25)
    # rasterised at 1 px/mm the circle of radius 5 mm covers ~78.5 px
    assert abs(rasterise_cup(c1, 1.0, 0.0).area_px - 78.5) < 8
    # the same through a YAML file next to the PNG
    y = tmp_path / "pad.yaml"
    y.write_text("name: pad\nimage: {file: pad.png, mm_per_px: 0.5}\n")
    assert len(load_gripper(y).cups) == 2
    y.write_text("name: pad\nimage: {file: ../pad.png, mm_per_px: 0.5}\n")
    with pytest.raises(StudioError, match="folder"):
        load_gripper(y)


def test_preview_marks_active_cups():
    g = load_gripper(REPO / "footprints" / "linear-3cup.yaml")
    centre = next(f for f in g.footprints() if f.group == "centre")
    img = footprint_preview(centre, 0.0, size_px=200)
    assert img.shape == (200, 200, 3)
    assert (img == 245).all(-1).sum() > 0 and (img == 90).all(-1).sum() > 0


# ----------------------------------------------------------------------------------------------
# hostile footprint files


def _alias_bomb(levels: int = 9) -> str:
    """A flow list of nested aliases: a few hundred bytes that expand to 9**levels strings."""
    parts = ["&a0 [" + ", ".join(["lol"] * 9) + "]"]
    parts += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


@pytest.mark.parametrize("template", [
    "name: g\ncups: [{{id: a, radius: 5}}]\ndescription: {bomb}\n",
    "name: g\ncups: [{{id: a, radius: 5}}]\nactivation_groups: {{all: {bomb}}}\n",
    "name: {bomb}\ncups: [{{id: a, radius: 5}}]\n",
    "name: g\ncups: [{{id: a, x: {bomb}, radius: 5}}]\n",
])
def test_yaml_alias_bomb_is_refused_at_once(tmp_path, template):
    f = tmp_path / "bomb.yaml"
    f.write_text(template.format(bomb=_alias_bomb()))
    assert f.stat().st_size < 1000
    t0 = time.perf_counter()
    with pytest.raises(StudioError, match=r"bomb\.yaml: invalid YAML at line \d+ .*aliases"):
        load_gripper(f)
    assert time.perf_counter() - t0 < 1.0  # before the fix: 30-60 s and 700 MB at 8 levels


def test_saved_files_never_contain_aliases(tmp_path):
    g = parse_gripper(with_(activation_groups={"all": ["a", "b"], "same": ["a", "b"]}))
    assert "*" not in dump_gripper_yaml(g) and "&" not in dump_gripper_yaml(g)
    assert load_gripper(save_gripper(g, tmp_path)).same_as(g)


def test_deeply_nested_yaml(tmp_path):
    f = tmp_path / "deep.yaml"
    f.write_text("name: g\ncups: " + "[" * 50_000 + "]" * 50_000)
    with pytest.raises(StudioError, match=r"deep\.yaml: invalid YAML: nested too deeply"):
        load_gripper(f)


@pytest.mark.parametrize("data,field,words", [
    (with_(description={"a": 1}), "description", "must be text"),
    (with_(activation_groups={"all": [["a"]]}), "activation_groups.all", "cup ids must be names"),
    (with_(activation_groups={"all": ["a", "zz"]}), "activation_groups.all", "unknown cup id"),
    (with_(activation_groups={"all": []}), "activation_groups.all", "empty activation group"),
    (with_(cups=[{"id": "a", "x": 0, "y": 0, "radius": 1e-300}]), "cups[0]", "absurdly small"),
    (with_(cups=[{"id": "a", "x": 0, "y": 0, "shape": "rect", "width": 0.01, "height": 5}],
           activation_groups=None), "cups[0]", "absurdly small"),
])
def test_more_validation_errors(data, field, words):
    with pytest.raises(StudioError) as e:
        parse_gripper(data, "g.yaml")
    msg = str(e.value)
    assert "g.yaml" in msg and field in msg and words in msg, msg


def _blob_png(path: Path) -> bytes:
    """A valid two-blob footprint PNG; returns its bytes."""
    img = np.zeros((41, 81), np.uint8)
    cv2.circle(img, (20, 20), 10, 255, -1)
    cv2.circle(img, (60, 20), 10, 255, -1)
    cv2.imwrite(str(path), img)
    return path.read_bytes()


@pytest.mark.parametrize("mangle,words", [
    (lambda raw: raw[: len(raw) // 2], "truncated PNG"),
    (lambda raw: b"", "file is empty"),
    (lambda raw: b"GIF89a" + raw[6:], "not a PNG file"),
    (lambda raw: raw[:12] + b"JUNK" + raw[16:], "no IHDR"),
    (lambda raw: raw[:16] + (50_000).to_bytes(4, "big") * 2 + raw[24:], "image size out of range"),
])
def test_corrupt_footprint_png_names_the_file(tmp_path, mangle, words):
    f = tmp_path / "fp.png"
    f.write_bytes(mangle(_blob_png(f)))
    with pytest.raises(StudioError) as e:
        gripper_from_image(f, 0.5)
    assert str(f) in str(e.value) and words in str(e.value), str(e.value)
    (tmp_path / "g.yaml").write_text("name: g\nimage: {file: fp.png, mm_per_px: 0.5}\n")
    with pytest.raises(StudioError, match=words):  # the same through a YAML image entry
        load_gripper(tmp_path / "g.yaml")


def test_footprint_png_scale_is_validated_like_yaml_cups(tmp_path):
    f = tmp_path / "fp.png"
    _blob_png(f)
    with pytest.raises(StudioError, match=r"fp\.png: cups\[0\]: cup lies absurdly far"):
        gripper_from_image(f, 1e6)
    with pytest.raises(StudioError, match=r"mm_per_px: absurdly fine"):
        gripper_from_image(f, 1e-300)


def test_huge_cup_is_a_clear_error_at_detection():
    import studio
    from tests.conftest import box_scene

    huge = parse_gripper({"name": "huge", "cups": [{"id": "a", "x": 0, "y": 0, "radius": 1000}]})
    with pytest.raises(StudioError, match="larger than the image|too large at this scale"):
        studio.detect(box_scene(), [huge], quality="analytic", rotation_step_deg=90)
    with pytest.raises(StudioError, match="too large at this scale"):
        studio.detect(box_scene(), [huge], quality="analytic", rotation_step_deg=90, px_per_mm=5)


@pytest.mark.parametrize("cup", [Cup("a", 0, 0, "circle", radius_mm=50),
                                 Cup("a", 0, 0, "rect", width_mm=60, height_mm=40)])
def test_huge_kernel_is_refused_before_it_is_allocated(cup):
    import tracemalloc

    tracemalloc.start()
    try:
        with pytest.raises(StudioError, match="cup a: cup too large at this scale"):
            rasterise_cup(cup, 100.0, 0.3)  # 5000 px radius: a 10001^2 grid (1.6 GB) before
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5 * 2**20, f"{peak / 2**20:.0f} MB allocated"


@pytest.mark.parametrize("text", [
    "!!python/object/apply:os.system ['touch pwned']\n",
    "name: !!python/object/new:subprocess.Popen [['touch', 'pwned']]\ncups: []\n",
    "name: g\ncups: [{id: a, radius: !!python/name:os.getcwd }]\n",
])
def test_python_tags_are_never_constructed(tmp_path, text, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "evil.yaml"
    f.write_text(text)
    with pytest.raises(StudioError, match=r"evil\.yaml: invalid YAML .*could not determine a "
                                          r"constructor for the tag .*python"):
        load_gripper(f)
    assert not (tmp_path / "pwned").exists()


@pytest.mark.parametrize("field, value", [(("cups", 0, "radius"), 0.3125),
                                          (("cups", 1, "x"), 30.0004),
                                          (("symmetry_deg",), 0.0625)])
def test_saved_yaml_keeps_every_accepted_value_exactly(field, value):
    """Found by the fuzz test: saving rounded to 1 um / 0.001 degree and changed the gripper."""
    data = {"name": "g", "units": "mm", "symmetry_deg": 180,
            "cups": [{"id": "a", "x": -30, "y": 0, "radius": 10},
                     {"id": "b", "x": 30, "y": 0, "radius": 10}],
            "activation_groups": {"all": ["a", "b"]}}
    node = data
    for key in field[:-1]:
        node = node[key]
    node[field[-1]] = value
    g = parse_gripper(data, "g.yaml")
    assert parse_gripper(yaml.safe_load(dump_gripper_yaml(g))).same_as(g)


def test_non_text_yaml_key_is_a_clear_error(tmp_path):
    """Found by the fuzz test: an int key (`1:`) broke the error message itself (TypeError)."""
    p = tmp_path / "int-key.yaml"
    p.write_text("1:\n")
    with pytest.raises(StudioError, match=r"int-key\.yaml: 1: unknown key"):
        load_gripper(p)


@pytest.mark.parametrize("kw, fld", [
    (dict(shape="hexagon"), "shape"), (dict(radius_mm=float("nan")), "radius_mm"),
    (dict(radius_mm=0.0), "radius_mm"), (dict(x_mm=float("inf"), radius_mm=5.0), "x_mm"),
    (dict(shape="rect", width_mm=5.0), "height_mm"), (dict(shape="mask", mm_per_px=0.5), "mask"),
    (dict(radius_mm="5"), "radius_mm"),
])
def test_a_cup_is_validated_when_built(kw, fld):
    """A cup built in code with a bad shape or size is a StudioError naming the field, never an
    AssertionError later (``Cup('a', 0, 0, 'hexagon').area_mm2`` used to be one)."""
    args = dict(id="a", x_mm=0.0, y_mm=0.0, shape="circle")
    args.update(kw)
    with pytest.raises(StudioError, match=fld):
        Cup(**args)


def test_footprints_package_keeps_every_public_name():
    """``studio.footprints`` is a package (model, parse, io, raster) that re-exports them all."""
    import studio.footprints as fp
    from studio.footprints import io, model, parse, raster

    for mod in (model, parse, io, raster):
        for name in mod.__all__:
            assert getattr(fp, name) is getattr(mod, name), name
        assert len(Path(mod.__file__).read_text().splitlines()) <= 500


def test_numbers_beyond_the_float_range_are_studio_errors(tmp_path):
    """A 400-digit integer in a footprint file (YAML reads it as an int) used to raise a bare
    OverflowError from math.isfinite; so did one passed to Cup or gripper_from_image."""
    big = 10**400
    with pytest.raises(StudioError, match=r"cups\[0\]\.x: must be finite"):
        parse_gripper(with_(cups=[{"id": "a", "x": big, "y": 0, "radius": 10}],
                            activation_groups=None))
    with pytest.raises(StudioError, match="x_mm"):
        Cup("a", big, 0.0, radius_mm=1.0)
    png = tmp_path / "fp.png"
    img = np.zeros((21, 21), np.uint8)
    img[5:16, 5:16] = 255
    cv2.imwrite(str(png), img)
    for kw, fld in ((dict(mm_per_px=big), "mm_per_px"), (dict(mm_per_px=1.0, symmetry_deg=720),
                                                         "symmetry_deg"),
                    (dict(mm_per_px=1.0, symmetry_deg=float("nan")), "symmetry_deg")):
        with pytest.raises(StudioError, match=fld):
            gripper_from_image(png, **kw)
    assert gripper_from_image(png, 1.0).cups[0].area_mm2 == pytest.approx(121.0)
