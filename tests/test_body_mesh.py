"""Gripper body meshes: loaded with trimesh, turned into columns, checked like the body box."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from studio.errors import StudioError
from studio.footprints import load_gripper
from studio.footprints.io import dump_gripper_yaml
from tests.test_collision import _check, _cloud

CUPS = "cups:\n  - {id: a, x: 0, y: 0, radius: 10}\nactivation_groups:\n  all: [a]\n"


def _write_mesh(path: Path, lo, hi) -> Path:
    """An STL box from corner ``lo`` to ``hi`` (mm, flange frame)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo)
    m.apply_translation((lo + hi) / 2)
    m.export(path)
    return path


def _gripper(tmp_path: Path, body: str, name: str = "meshy"):
    f = tmp_path / f"{name}.yaml"
    f.write_text(f"name: {name}\nunits: mm\nbody: {body}\n{CUPS}")
    return load_gripper(f)


def test_a_box_mesh_checks_like_the_same_body_box(tmp_path):
    _write_mesh(tmp_path / "housing.stl", (-15, -15, -80), (15, 15, 0))
    mesh = _gripper(tmp_path, "{mesh: housing.stl}")
    box = _gripper(tmp_path, "{length: 30, width: 30, height: 80}", "boxy")
    assert (mesh.body.length_mm, mesh.body.width_mm, mesh.body.height_mm) == \
        pytest.approx((30, 30, 80), abs=1e-6)
    for x0 in (0.010, 0.018, 0.025, 0.045):
        cloud = _cloud((x0, x0 + 0.04))
        ok_m, c_m = _check(*cloud, fp=mesh.footprints()[0])
        ok_b, c_b = _check(*cloud, fp=box.footprints()[0])
        assert ok_m[0] == ok_b[0], x0
        assert c_m[0] == pytest.approx(c_b[0], abs=1.0), x0


def test_an_offset_housing_collides_on_its_side_only(tmp_path):
    # the housing reaches 70 mm to +x of the tool axis (a side-mounted valve block)
    _write_mesh(tmp_path / "side.stl", (-15, -15, -80), (70, 15, 0))
    fp = _gripper(tmp_path, "{mesh: side.stl}").footprints()[0]
    ok_right, _ = _check(*_cloud((0.040, 0.080)), fp=fp)
    ok_left, _ = _check(*_cloud((-0.080, -0.040)), fp=fp)
    assert not ok_right[0] and ok_left[0]


def test_mesh_units_and_round_trip(tmp_path):
    _write_mesh(tmp_path / "m.stl", (-0.02, -0.01, -0.05), (0.02, 0.01, 0.0))  # metres
    g = _gripper(tmp_path, "{mesh: m.stl, mesh_units: m}")
    assert g.body.length_mm == pytest.approx(40) and g.body.height_mm == pytest.approx(50)
    again = tmp_path / "again.yaml"
    again.write_text(dump_gripper_yaml(g))
    back = load_gripper(again)
    assert yaml.safe_load(again.read_text())["body"]["mesh"] == "m.stl"
    assert back.body.columns == g.body.columns


@pytest.mark.parametrize("make,message", [
    (lambda d: None, "not found"),
    (lambda d: (d / "housing.stl").write_bytes(b"solid x\nfacet garbage\n"), "does not load|no "
                                                                            "triangles"),
    (lambda d: _write_mesh(d / "housing.stl", (-10, -10, -50), (10, 10, 20)), "below the flange"),
    (lambda d: _write_mesh(d / "housing.stl", (-3000, -10, -50), (3000, 10, 0)), "larger than"),
])
def test_a_bad_mesh_names_the_file_and_field(tmp_path, make, message):
    make(tmp_path)
    with pytest.raises(StudioError, match=message) as err:
        _gripper(tmp_path, "{mesh: housing.stl}")
    assert err.value.field == "body.mesh"
    assert err.value.file is not None and err.value.file.name in ("housing.stl", "meshy.yaml")
