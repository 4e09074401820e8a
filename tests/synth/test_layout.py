"""The heightmap drop: exact rest heights, no floating, no interpenetration, stable supports."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from studio.synth.catalogue import CATEGORIES, sample_objects
from studio.synth.layout import (LayoutConfig, PlacedObject, ProfileCaster, drop_at, object_profile,
                                 place_objects, rotation_matrix, settle_slope)
from studio.synth.objects import BinConfig

from .conftest import box

CELL = 0.002


def _world_mesh(obj: PlacedObject) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (bin frame) and triangles of a placed object."""
    mesh = obj.spec.combined_mesh()
    R, t = obj.T_bin_object[:3, :3], obj.T_bin_object[:3, 3]
    return (np.asarray(mesh.vertices) @ R.T + t).astype(np.float32), np.asarray(mesh.faces, np.uint32)


def _surface_samples(verts: np.ndarray, faces: np.ndarray, per_face: int = 6) -> np.ndarray:
    """Deterministic points on a mesh: vertices plus barycentric samples of every face."""
    rng = np.random.default_rng(0)
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    w = rng.dirichlet((1, 1, 1), size=(len(faces), per_face)).astype(np.float32)
    pts = w[..., 0:1] * a[:, None] + w[..., 1:2] * b[:, None] + w[..., 2:3] * c[:, None]
    return np.concatenate([verts, pts.reshape(-1, 3)])


@pytest.fixture(scope="module", params=[("typical", 0), ("complex", 1)])
def heap(request) -> list[PlacedObject]:
    """A randomly dropped heap."""
    name, seed = request.param
    rng = np.random.default_rng(seed)
    cat = CATEGORIES[name]
    specs = sample_objects(cat, rng)
    return place_objects(specs, BinConfig(), rng, cat.style, cat.tilt_probability)


@pytest.mark.slow
def test_heap_has_many_objects(heap):
    assert len(heap) >= 8
    assert [o.id for o in heap] == list(range(1, len(heap) + 1))


def _part_meshes(obj: PlacedObject) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each closed part of a placed object (bin frame): occupancy needs closed meshes."""
    R, t = obj.T_bin_object[:3, :3], obj.T_bin_object[:3, 3]
    return [((np.asarray(p.mesh.vertices) @ R.T + t).astype(np.float32),
             np.asarray(p.mesh.faces, np.uint32)) for p in obj.spec.parts]


@pytest.mark.slow
def test_no_interpenetration(heap):
    """No surface point of an object lies more than 0.2 mm inside another object."""
    meshes = [_world_mesh(o) for o in heap]
    for j, obj in enumerate(heap):
        for vj, fj in _part_meshes(obj):
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.core.Tensor(vj), o3d.core.Tensor(fj))
            lo, hi = vj.min(0) - 0.001, vj.max(0) + 0.001
            for i, (vi, fi) in enumerate(meshes):
                if i == j:
                    continue
                pts = _surface_samples(vi, fi)
                pts = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
                if len(pts) == 0:
                    continue
                inside = scene.compute_occupancy(o3d.core.Tensor(pts), nsamples=3).numpy() > 0.5
                if not inside.any():
                    continue
                depth = scene.compute_distance(o3d.core.Tensor(pts[inside])).numpy().max()
                assert depth < 2e-4, f"object {i + 1} enters object {j + 1} by {depth * 1e3:.2f} mm"


@pytest.mark.slow
def test_nothing_floats(heap):
    """Every object touches the floor or an object placed before it (within the 1.5 mm contact
    tolerance of the layout). Distances are measured both ways between dense surface samples
    and meshes, so that a sparse big face does not hide its contact point."""
    meshes = [_world_mesh(o) for o in heap]
    for k, obj in enumerate(heap):
        v, f = meshes[k]
        low = float(v[:, 2].min())
        gaps = [low]  # the bin floor is z = 0
        if k:
            below = o3d.t.geometry.RaycastingScene()
            for vj, fj in meshes[:k]:
                below.add_triangles(o3d.core.Tensor(vj), o3d.core.Tensor(fj))
            mine = _surface_samples(v, f, 2)
            gaps.append(float(below.compute_distance(o3d.core.Tensor(mine)).numpy().min()))
            me = o3d.t.geometry.RaycastingScene()
            me.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
            pts = np.concatenate([_surface_samples(vj, fj, 2) for vj, fj in meshes[:k]])
            gaps.append(float(me.compute_distance(o3d.core.Tensor(pts)).numpy().min()))
        assert min(gaps) < 1.5e-3, f"object {obj.id} floats {min(gaps) * 1e3:.1f} mm above its support"
        assert low > -1e-4, f"object {obj.id} sinks {-low * 1e3:.2f} mm into the floor"


@pytest.mark.slow
def test_supports_are_consistent(heap):
    """An object supported by the floor only touches z = 0; ids below are earlier objects."""
    for obj in heap:
        v, _ = _world_mesh(obj)
        if obj.supports == [0]:
            assert float(v[:, 2].min()) == pytest.approx(0.0, abs=1e-4)
        assert all(s < obj.id for s in obj.supports)
        assert all(c > obj.id for c in obj.covered_by)


@pytest.mark.slow
def test_inside_the_bin(heap):
    hx, hy = BinConfig().floor_half_extents_m
    for obj in heap:
        v, _ = _world_mesh(obj)
        assert np.all(np.abs(v[:, 0]) <= hx + 1e-6) and np.all(np.abs(v[:, 1]) <= hy + 1e-6)


def test_spread_scenes_lie_on_the_floor():
    for seed in range(3):
        rng = np.random.default_rng(seed)
        specs = sample_objects(CATEGORIES["simple"], rng)
        placed = place_objects(specs, BinConfig(), rng, "spread", 0.0)
        assert len(placed) == len(specs)
        assert all(o.supports == [0] for o in placed)


class TestProfile:
    def test_box_profile(self):
        spec = box(40, 20, 10)
        m = spec.combined_mesh()
        prof = object_profile(np.asarray(m.vertices), np.asarray(m.faces), CELL)
        # Cells of 2 mm centred on even mm: the box edges at x = +-20, y = +-10 mm cut cells
        # +-10 and +-5 in half, so it touches 21 x 11 cells, plus a one-cell conservative ring.
        assert len(prof.offsets) == 23 * 13
        assert np.allclose(prof.bottom, -0.005, atol=1e-6)
        assert np.allclose(prof.top, 0.005, atol=1e-6)

    def test_profile_catches_crests_between_samples(self):
        """A dome narrower than a cell: its apex vertex sets the cell's top."""
        from studio.synth.objects import spherical_cap_mesh

        mesh, _ = spherical_cap_mesh(0.0008, 0.0005)
        prof = object_profile(np.asarray(mesh.vertices), np.asarray(mesh.faces), CELL)
        assert prof.top.max() == pytest.approx(0.0005, abs=1e-7)

    def test_rotated_rays_equal_rotated_mesh(self):
        spec = box(60, 30, 20)
        m = spec.combined_mesh()
        R = rotation_matrix(0.4, math.radians(15), 1.0)
        a = ProfileCaster(np.asarray(m.vertices), np.asarray(m.faces)).profile(R, CELL)
        b = object_profile(np.asarray(m.vertices) @ R.T, np.asarray(m.faces), CELL)
        np.testing.assert_array_equal(a.offsets, b.offsets)
        np.testing.assert_allclose(a.bottom, b.bottom, atol=1e-6)


def test_drop_at_rest_heights():
    """A 50 mm box on the floor, a 30 mm box on top of it: COM heights 25 and 65 mm."""
    placed = drop_at([box(200, 150, 50), box(100, 80, 30)], [(0.0, 0.0, 0.0), (0.0, 0.0, 0.3)],
                     BinConfig())
    assert placed[0].T_bin_object[2, 3] == pytest.approx(0.025, abs=1e-6)
    assert placed[1].T_bin_object[2, 3] == pytest.approx(0.065, abs=1e-6)
    assert placed[1].supports == [1] and placed[0].covered_by == [2]
    with pytest.raises(ValueError, match="does not fit"):
        drop_at([box(200, 150, 50)], [(0.28, 0.0, 0.0)], BinConfig())


def test_settle_slope_hand_worked():
    """Support heights 0 at x = -5 cm and 1 cm at x = +5 cm (on the plane at y = +-5 cm):
    the lowest rest tilts by slope 0.1 with the COM 5 mm up."""
    xy = np.array([[-0.05, 0.0], [0.05, 0.0], [0.0, 0.05], [0.0, -0.05]])
    gap = np.array([0.0, 0.01, 0.005, 0.005])
    a, b, z = settle_slope(gap, xy, max_slope=0.5)
    assert a == pytest.approx(0.1, abs=2e-3) and b == pytest.approx(0.0, abs=2e-3)
    assert z == pytest.approx(0.005, abs=2e-4)


@pytest.mark.slow
def test_stacks_sit_on_their_base():
    """Complex scenes stack look-alike boxes: each stacked box rests on the one below."""
    rng = np.random.default_rng(4)
    cat = CATEGORIES["complex"]
    specs = sample_objects(cat, rng)
    placed = place_objects(specs, BinConfig(), rng, cat.style, cat.tilt_probability)
    stacked = [o for o in placed if o.spec.stack_on_previous]
    assert stacked, "seed 4 should produce a stack"
    for o in stacked:
        if placed[o.id - 2].spec is specs[specs.index(o.spec) - 1]:
            assert o.id - 1 in o.supports


@pytest.mark.slow
def test_layout_config_is_used():
    """No tilt allowed -> every object keeps a vertical z axis (up to lying cylinders)."""
    rng = np.random.default_rng(0)
    cat = CATEGORIES["typical"]
    specs = sample_objects(cat, rng)
    placed = place_objects(specs, BinConfig(), rng, "heap", 0.0, LayoutConfig(orientations=2))
    assert all(abs(o.T_bin_object[2, 2] - 1.0) < 1e-9 for o in placed)
