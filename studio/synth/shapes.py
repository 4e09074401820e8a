"""More object shapes: revolved bottles, cups, bowls and cans, tools with handles, soft bags,
bevelled books and boxes (trimesh meshes in metres, object frame with the origin at the COM).

Revolved profiles (``trimesh.creation.revolve`` about z) get 1 mm chamfers at their corners so
that area-weighted vertex normals stay flat on lids and mantles and turn only at the rims.
Dimensions of the random generators are in mm.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from .objects import Material, ObjectSpec, Part, _recentre_on_com, _rotation_to_x

__all__ = ["EXTRA_KINDS", "revolved_mesh", "bevelled_box_mesh", "random_extra_object",
           "chamfer_profile"]

#: Object kinds made here (the catalogue's OBJECT_KINDS are the original ones).
EXTRA_KINDS = ("can", "plastic_bottle", "clear_bottle", "cup", "bowl", "tool", "book",
               "bevelled_box", "soft_bag")


def chamfer_profile(points: list[tuple[float, float]], chamfer_m: float = 0.001) -> np.ndarray:
    """A (radius, z) polyline with every interior corner cut by ``chamfer_m`` (metres)."""
    p = np.asarray(points, float)
    out = [p[0]]
    for i in range(1, len(p) - 1):
        a, b, c = p[i - 1], p[i], p[i + 1]
        la, lc = np.linalg.norm(b - a), np.linalg.norm(c - b)
        k = min(chamfer_m, 0.3 * la, 0.3 * lc)
        out += [b + (a - b) / la * k, b + (c - b) / lc * k]
    out.append(p[-1])
    return np.asarray(out)


def revolved_mesh(profile_rz_m: list[tuple[float, float]], sections: int = 48) -> trimesh.Trimesh:
    """Closed solid of revolution about z from a (radius, z) profile that starts and ends on the axis."""
    mesh = trimesh.creation.revolve(chamfer_profile(profile_rz_m), sections=sections)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def bevelled_box_mesh(length_m: float, width_m: float, height_m: float, bevel_m: float) -> trimesh.Trimesh:
    """Box centred at the origin with every edge chamfered by ``bevel_m`` (metres)."""
    hx, hy, hz = length_m / 2, width_m / 2, height_m / 2
    b = min(bevel_m, 0.45 * min(hx, hy, hz) * 2)
    pts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                pts += [(sx * (hx - b), sy * (hy - b), sz * hz), (sx * (hx - b), sy * hy, sz * (hz - b)),
                        (sx * hx, sy * (hy - b), sz * (hz - b))]
    return trimesh.convex.convex_hull(np.asarray(pts))


def _colour(rng: np.random.Generator) -> tuple[float, float, float]:
    """A saturated random colour (linear RGB)."""
    import colorsys

    r, g, b = colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(0.4, 0.9), rng.uniform(0.35, 0.9))
    return (r, g, b)


def _seed(rng: np.random.Generator) -> int:
    """A texture seed."""
    return int(rng.integers(0, 2**31 - 1))


def _spec(kind: str, parts: list[Part], dims: dict[str, float], lying: bool) -> ObjectSpec:
    """An ObjectSpec from parts (object frame), laid along x if ``lying``, re-centred on the COM."""
    if lying:
        for p in parts:
            p.transform(_rotation_to_x())
    _recentre_on_com(parts)
    return ObjectSpec(kind=kind, parts=parts, dims_mm=dict(dims, lying=int(lying)),
                      info={"kind_name": kind})


def _revolved(kind: str, profile_mm: list[tuple[float, float]], mat: Material,
              dims: dict[str, float], lying: bool) -> ObjectSpec:
    """A revolved object from a profile in mm."""
    mesh = revolved_mesh([(r / 1000.0, z / 1000.0) for r, z in profile_mm])
    return _spec(kind, [Part(mesh, mat, smooth=True, uv_mode="cylinder")], dims, lying)


def _can(rng: np.random.Generator, mat: Material) -> ObjectSpec:
    """A drink / food can: cylinder with a rolled rim (lying or standing)."""
    r, h = rng.uniform(25, 45), rng.uniform(60, 160)
    prof = [(0, 0), (r - 2, 0), (r, 3), (r, h - 3), (r - 1.5, h), (0, h)]
    return _revolved("can", prof, mat, {"radius": r, "length": h}, lying=bool(rng.uniform() < 0.5))


def _bottle(kind: str, rng: np.random.Generator, mat: Material) -> ObjectSpec:
    """A bottle: body, shoulder, neck and cap (mostly lying)."""
    r, h = rng.uniform(25, 45), rng.uniform(150, 280)
    rn, ln = rng.uniform(10, 15), rng.uniform(20, 40)
    body = h - ln - 1.2 * r
    prof = [(0, 0), (r, 0), (r, body), (0.6 * r, body + 0.8 * r), (rn, body + 1.2 * r), (rn, h), (0, h)]
    return _revolved(kind, prof, mat, {"radius": r, "length": h}, lying=bool(rng.uniform() < 0.7))


def _cup(rng: np.random.Generator, mat: Material) -> ObjectSpec:
    """An open cup (tapered, thin wall, thick base), mostly standing."""
    rt, h = rng.uniform(30, 45), rng.uniform(70, 120)
    rb, t, base = rt * rng.uniform(0.7, 0.9), rng.uniform(2, 4), rng.uniform(4, 8)
    prof = [(0, 0), (rb, 0), (rt, h), (rt - t, h), (rb - t, base), (0, base)]
    return _revolved("cup", prof, mat, {"radius": rt, "height": h}, lying=bool(rng.uniform() < 0.3))


def _bowl(rng: np.random.Generator, mat: Material) -> ObjectSpec:
    """An open bowl (curved wall, foot ring), standing."""
    R, h, t = rng.uniform(60, 110), rng.uniform(40, 80), rng.uniform(3, 5)
    foot = 0.45 * R
    ang = np.linspace(0.0, math.pi / 2, 7)
    outer = [(foot + (R - foot) * math.sin(a), h * (1 - math.cos(a))) for a in ang]
    inner = [(max(foot - t, 1) + (R - t - foot) * math.sin(a), t + (h - t) * (1 - math.cos(a)))
             for a in ang[::-1]]
    prof = [(0, 0)] + outer + inner + [(0, t)]
    return _revolved("bowl", prof, mat, {"radius": R, "height": h}, lying=False)


def _tool(rng: np.random.Generator, mat: Material) -> ObjectSpec:
    """A long thin tool lying along x: a thick handle and a thin metal shaft with a flat tip."""
    rh, lh = rng.uniform(10, 18), rng.uniform(80, 130)
    rs, ls = rng.uniform(3, 5), rng.uniform(80, 200)
    handle = revolved_mesh([(0, 0), (rh * 0.9 / 1000, 0), (rh / 1000, lh / 2000),
                            (rh * 0.85 / 1000, lh / 1000), (0, lh / 1000)])
    shaft = revolved_mesh([(0, 0), (rs / 1000, 0), (rs / 1000, ls / 1000), (0, ls / 1000)], sections=16)
    shaft.apply_translation([0, 0, lh / 1000 - 0.002])
    metal = Material((0.55, 0.56, 0.58), "plain", _seed(rng), gloss=0.9)
    parts = [Part(handle, mat, smooth=True, uv_mode="cylinder"),
             Part(shaft, metal, smooth=True, uv_mode="cylinder", mass_weight=3.0)]
    dims = {"handle_radius": rh, "handle_length": lh, "shaft_radius": rs, "shaft_length": ls}
    return _spec("tool", parts, dims, lying=True)


def _bevelled(kind: str, rng: np.random.Generator, mat: Material) -> ObjectSpec:
    """A book (flat, small bevel) or a bevelled box."""
    if kind == "book":
        L, W, H, b = rng.uniform(150, 280), rng.uniform(100, 200), rng.uniform(10, 50), rng.uniform(1, 3)
    else:
        L, W, H, b = rng.uniform(60, 220), rng.uniform(50, 160), rng.uniform(30, 120), rng.uniform(3, 10)
    L, W = max(L, W), min(L, W)
    mesh = bevelled_box_mesh(L / 1000, W / 1000, H / 1000, b / 1000)
    dims = {"length": L, "width": W, "height": H, "bevel": b}
    return _spec(kind, [Part(mesh, mat, uv_mode="box")], dims, lying=False)


def random_extra_object(kind: str, rng: np.random.Generator, dark: bool = False) -> ObjectSpec:
    """One random object of an EXTRA_KINDS ``kind``; ``dark`` makes it near-black."""
    u = rng.uniform
    rgb = (u(0.02, 0.06),) * 3 if dark else _colour(rng)
    if kind == "can":
        return _can(rng, Material(rgb, "label", _seed(rng), gloss=u(0.4, 0.9)))
    if kind in ("plastic_bottle", "clear_bottle"):
        clear = kind == "clear_bottle"
        mat = Material((0.88, 0.9, 0.92) if clear else rgb, "plain" if clear else "stripes",
                       _seed(rng), transparent=clear, gloss=0.9 if clear else u(0.2, 0.6))
        return _bottle(kind, rng, mat)
    if kind == "cup":
        return _cup(rng, Material(rgb, "plain", _seed(rng), gloss=u(0.1, 0.6)))
    if kind == "bowl":
        return _bowl(rng, Material(rgb, "plain", _seed(rng), gloss=u(0.1, 0.6)))
    if kind == "tool":
        return _tool(rng, Material(rgb, "plain", _seed(rng), gloss=u(0.0, 0.4)))
    if kind in ("book", "bevelled_box"):
        texture = "label" if kind == "book" else ("carton" if u() < 0.5 else "label")
        return _bevelled(kind, rng, Material(rgb, texture, _seed(rng), gloss=u(0.0, 0.3)))
    if kind == "soft_bag":
        from .objects import make_object

        dims = {"length": u(100, 240), "width": u(80, 180), "thickness": u(8, 25),
                "wrinkle": u(2.0, 6.0), "wavelength": u(10, 30)}
        mat = Material(rgb, "mottled", _seed(rng), gloss=u(0.3, 0.9))
        return make_object("bag", dims, [mat], rng=rng, kind_name="soft_bag")
    raise ValueError(f"unknown object kind {kind!r}, expected one of {EXTRA_KINDS}")

