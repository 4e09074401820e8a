"""New object shapes, the extended mix and the optional pybullet mesh source."""

from __future__ import annotations

import logging
import sys

import numpy as np
import open3d as o3d
import pytest

from studio.errors import StudioError
from studio.synth.catalogue import CATEGORIES, sample_objects
from studio.synth.scenes import EXTENDED_KINDS, extended_category
from studio.synth.shapes import EXTRA_KINDS, bevelled_box_mesh, random_extra_object, revolved_mesh


@pytest.mark.parametrize("kind", EXTRA_KINDS)
def test_extra_objects_are_closed_and_centred(kind):
    for seed in range(3):
        spec = random_extra_object(kind, np.random.default_rng(seed))
        assert all(p.mesh.is_watertight for p in spec.parts), kind
        ext = spec.combined_mesh().extents * 1000
        assert 5 < ext.min() and ext.max() < 350, (kind, ext)
        assert spec.info["kind_name"] == kind


def _cast_down(mesh, x: float, y: float) -> float:
    """z of the first surface hit by a ray straight down at (x, y) (metres)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    ray = o3d.core.Tensor([[x, y, 1.0, 0.0, 0.0, -1.0]], dtype=o3d.core.Dtype.Float32)
    return 1.0 - float(scene.cast_rays(ray)["t_hit"].numpy()[0])


def test_revolved_cup_is_open():
    mesh = revolved_mesh([(0, 0), (0.03, 0), (0.035, 0.1), (0.032, 0.1), (0.027, 0.006), (0, 0.006)])
    assert _cast_down(mesh, 0.0, 0.0) == pytest.approx(0.006, abs=1e-4)  # the inner bottom
    assert _cast_down(mesh, 0.0335, 0.0) == pytest.approx(0.1, abs=2e-3)  # the rim


def test_bevelled_box_has_cut_edges():
    mesh = bevelled_box_mesh(0.2, 0.1, 0.05, 0.01)
    np.testing.assert_allclose(mesh.extents, [0.2, 0.1, 0.05], atol=1e-9)
    corner = np.array([0.1, 0.05, 0.025])
    assert np.min(np.linalg.norm(mesh.vertices - corner, axis=1)) > 0.009  # the corner is cut
    assert mesh.volume < 0.2 * 0.1 * 0.05


def test_extended_mix_samples_new_kinds_and_keeps_the_original():
    from studio.synth.generate import _maker

    cat = extended_category(CATEGORIES["typical"])
    assert cat.kinds == EXTENDED_KINDS["typical"] and CATEGORIES["typical"].kinds != cat.kinds
    kinds = set()
    for seed in range(6):
        specs = sample_objects(cat, np.random.default_rng(seed), _maker("none"))
        kinds |= {s.info.get("kind_name", s.kind) for s in specs}
    assert len(kinds & set(EXTRA_KINDS)) >= 4


def test_pybullet_missing_is_a_clear_error(monkeypatch):
    from studio.synth import meshes

    monkeypatch.setitem(sys.modules, "pybullet_data", None)  # import fails as if not installed
    meshes.mesh_paths.cache_clear()
    with pytest.raises(StudioError, match="--meshes"):
        meshes.pybullet_mesh_dir()
    meshes.mesh_paths.cache_clear()


def test_pybullet_meshes_skip_broken_ones(caplog):
    pytest.importorskip("pybullet_data")
    from studio.synth.meshes import load_mesh, mesh_paths, random_mesh_object

    paths = mesh_paths()
    assert len(paths) == 1000
    broken = next(p for p in paths if p.parent.name == "168")
    with caplog.at_level(logging.WARNING, logger="studio.synth.meshes"):
        assert load_mesh(str(broken)) is None
    assert "skipping mesh" in caplog.text and "168" in caplog.text
    spec = random_mesh_object(np.random.default_rng(0))
    assert spec is not None and spec.kind == "mesh"
    assert 0.005 < spec.combined_mesh().extents.max() < 0.3


def test_pybullet_meshes_in_a_scene():
    pytest.importorskip("pybullet_data")
    from studio.synth.generate import generate_scene
    from studio.synth.options import SynthOptions

    s = generate_scene("typical", 0, (96, 72), options=SynthOptions(scene="tote", meshes="pybullet"))
    assert any(o["kind"] == "pybullet_mesh" for o in s.meta["objects"])
