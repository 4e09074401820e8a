"""Mesh factories and the object catalogue."""

from __future__ import annotations

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from studio.synth.catalogue import CATEGORIES, OBJECT_KINDS, random_object, sample_objects
from studio.synth.objects import (BinConfig, Material, bin_parts, cylinder_mesh, make_object,
                                  pillow_mesh, spherical_cap_mesh)
from studio.synth.textures import albedo, texture_coordinates_mm, value_noise

REPO = Path(__file__).resolve().parents[2]
M = Material((0.5, 0.5, 0.5))


def test_cylinder_volume_and_normals():
    mesh, normals = cylinder_mesh(0.03, 0.1, sections=128)
    assert mesh.volume == pytest.approx(math.pi * 0.03**2 * 0.1, rel=1e-3)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    # Caps are flat (axial normals), the mantle radial.
    cap = np.abs(mesh.vertices[:, 2]) > 0.0499
    axial = np.abs(normals[:, 2]) > 0.99
    assert axial.sum() == 2 * 129 and np.all(cap[axial])


def test_spherical_cap_volume():
    a, h = 0.02, 0.01
    mesh, normals = spherical_cap_mesh(a, h, rings=40, sections=128)
    assert mesh.volume == pytest.approx(math.pi * h / 6 * (3 * a * a + h * h), rel=2e-3)
    assert mesh.bounds[1, 2] == pytest.approx(h) and mesh.bounds[0, 2] == pytest.approx(0.0)


def test_pillow_is_a_closed_bag():
    mesh = pillow_mesh(0.2, 0.15, 0.04, 0.003, 0.03, np.random.default_rng(0))
    assert mesh.is_watertight and mesh.volume > 0
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(0.0) and 0.03 < hi[2] < 0.05
    np.testing.assert_allclose(hi[:2] - lo[:2], [0.2, 0.15])


def test_objects_are_centred_on_their_com():
    for kind in OBJECT_KINDS:
        spec = random_object(kind, np.random.default_rng(1))
        w = np.array([p.mass_weight * p.mesh.volume for p in spec.parts])
        c = np.array([p.mesh.center_mass for p in spec.parts])
        np.testing.assert_allclose((w[:, None] * c).sum(0) / w.sum(), 0.0, atol=1e-9)


def test_lying_cylinder_texture_frame_follows():
    spec = make_object("cylinder", {"radius": 30, "length": 100, "lying": 1}, [M])
    part = spec.parts[0]
    lo, hi = part.mesh.bounds
    np.testing.assert_allclose(hi - lo, [0.1, 0.06, 0.06], atol=1e-9)
    # In the texture frame the axis is z again: a point on the mantle has radius 30 mm.
    p = np.array([0.02, 0.0, 0.03, 1.0])
    q = part.T_texture_object @ p
    assert np.hypot(q[0], q[1]) == pytest.approx(0.03) and q[2] == pytest.approx(0.02)


def test_blister_has_transparent_domes():
    clear = Material((0.9, 0.9, 0.9), transparent=True)
    spec = make_object("blister", {"length": 120, "width": 90, "dome_radius": 15,
                                   "dome_height": 10, "rows": 2, "cols": 3}, [M, clear])
    assert len(spec.parts) == 1 + 6
    assert spec.partly_transparent and not spec.transparent


def test_bin_dimensions():
    cfg = BinConfig()
    mesh = bin_parts(cfg, M)[0].mesh
    lo, hi = mesh.bounds
    outer = 2 * (cfg.inner_length_mm / 2 + cfg.wall_mm + cfg.rim_mm) / 1000
    assert hi[0] - lo[0] == pytest.approx(outer)
    assert hi[2] == pytest.approx(0.2) and lo[2] == pytest.approx(-0.008)
    fx, fy = cfg.floor_half_extents_m
    inset = 0.2 * math.tan(math.radians(2.0))
    assert fx == pytest.approx(0.3 - inset) and fy == pytest.approx(0.2 - inset)


def test_categories_draw_their_kinds():
    for name, cat in CATEGORIES.items():
        specs = sample_objects(cat, np.random.default_rng(0))
        assert cat.count[0] <= len(specs) <= cat.count[1]
        assert {s.info["kind_name"] for s in specs} <= set(cat.kinds)


def test_unknown_kind():
    with pytest.raises(ValueError, match="unknown object kind"):
        random_object("teapot", np.random.default_rng(0))


class TestTextures:
    def test_value_noise_range_and_smoothness(self):
        u = np.linspace(0, 100, 2001, dtype=np.float32)
        n = value_noise(u, np.zeros_like(u), 10.0, 3)
        assert n.min() >= 0 and n.max() < 1
        assert np.abs(np.diff(n)).max() < 0.02  # smooth at 0.05 mm steps

    def test_box_faces_get_their_own_coordinates(self):
        p = np.array([[0.01, 0.02, 0.05], [0.05, 0.01, 0.02]], np.float32)
        n = np.array([[0, 0, 1], [1, 0, 0]], np.float32)
        u, v, key = texture_coordinates_mm(p, n, "box")
        np.testing.assert_allclose(u, [10, 10], atol=1e-4)
        np.testing.assert_allclose(v, [20, 20], atol=1e-4)
        assert list(key) == [5, 1]

    def test_every_texture_is_deterministic(self):
        u = np.linspace(-50, 50, 500, dtype=np.float32)
        key = np.full(500, 5)
        for tex in ("plain", "carton", "label", "stripes", "mottled"):
            m = Material((0.6, 0.4, 0.2), tex, texture_seed=7)
            a, b = albedo(m, u, u[::-1].copy(), key), albedo(m, u, u[::-1].copy(), key)
            np.testing.assert_array_equal(a, b)
            assert a.shape == (500, 3) and a.min() >= 0 and a.max() <= 1


def test_synth_does_not_import_scipy():
    """scipy is no runtime dependency: no module of studio.synth imports it..."""
    for path in (REPO / "studio" / "synth").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            assert not any(n.split(".")[0] == "scipy" for n in names), path


def test_meshes_build_without_scipy():
    """... and the trimesh calls the mesh factories make work when scipy is missing."""
    code = (
        "import sys, importlib.abc\n"
        "class B(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path, target=None):\n"
        "        if name.split('.')[0] == 'scipy': raise ImportError('blocked')\n"
        "sys.meta_path.insert(0, B())\n"
        "import numpy as np\n"
        "from studio.synth.catalogue import CATEGORIES, sample_objects, scene_environment\n"
        "from studio.synth.objects import BinConfig\n"
        "for c in CATEGORIES.values():\n"
        "    for s in sample_objects(c, np.random.default_rng(0)):\n"
        "        [p.vertex_normals for p in s.parts]\n"
        "scene_environment(np.random.default_rng(0), BinConfig())\n"
        "assert not any(m.split('.')[0] == 'scipy' for m in sys.modules)\n"
        "print('ok')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "ok"
    assert "falling back" not in res.stderr  # no slow scipy-less fallback inside trimesh
