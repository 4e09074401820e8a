"""Payload: the largest mass a multi-cup grasp holds, by a static model in closed form.

The model (docs/payload.md; issue 31). A rigid object hangs on the sealed cups of a grasp; the
tool frame is the grasp's (z the approach, into the object; the cups in the plane z = 0, the
object at z >= 0). Each sealed cup i pulls with its vacuum force, 0 <= p_i <= F_i = vacuum x
effective area (pulling less than F_i is the same as pulling F_i and pressing back at its
centre), and the object rests against the cups' lips, which push back with compression
c >= 0 anywhere on the sealed cups' contact outlines. Friction at the lips resists the shear:
at most mu x the lips' total compression. Weight W acts along the unit gravity g (tool frame)
at the centre of mass c (mm). Static equilibrium, with F = sum F_i and S = sum F_i (x_i, y_i):

- normal force: the compression is C = F - W g_z and must be >= 0 (the pull that is left);
- moment about the tool's x and y axes: the compression's centre q must balance the pull and
  the weight, C q = S - W M with M = (c_x, c_y) g_z - c_z (g_x, g_y), and q must lie in the
  convex hull H of the sealed cups' outlines (else the object tips about the hull's edge);
- shear by friction: W |(g_x, g_y)| <= mu C.

With H written as edges n_k . x <= h_k, C q in C H is linear in W: each edge gives
W (h_k g_z - n_k . M) <= h_k F - n_k . S, friction gives W (|g_xy| + mu g_z) <= mu F, the normal
force W g_z <= F. W = 0 is feasible (S / F lies in H), so the feasible weights are [0, W*]
with W* the smallest of these bounds: a linear programme in (p, c, W) whose optimum is this
closed form, exact for the polygon H. Circles enter H as inscribed 72-gons (conservative by
under 0.1 % of a radius), pads by their corners, image cups by their pixel outlines.

Limits: static and rigid (no dynamics, no acceleration of the robot, no peeling or bending of
the object), no leaks beyond the seal test (cups that do not seal are taken as closed by their
valves), the torsion about the tool axis (a shear at an offset) is not checked, and point
contacts at the cup centres are not assumed: a cup's lip resists a moment across its width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

from .footprints import Cup, Footprint

__all__ = ["G", "CIRCLE_SIDES", "SEAL_QUALITY", "Payload", "cup_force_n", "cup_outline",
           "convex_hull", "max_load_n", "payload_of", "sealed_cups", "payload_text",
           "payload_details"]

#: Standard gravity (m/s^2).
G = 9.80665
#: Sides of the polygon inscribed in a circular cup's outline.
CIRCLE_SIDES = 72
#: A cup seals where the mean Q under it is at least this (and it lies wholly in the image).
SEAL_QUALITY = 0.5


@dataclass(frozen=True)
class Payload:
    """What a grasp holds: the largest static mass (safety factor applied) and its terms."""

    max_kg: float
    """Largest mass held at the pose with the centre of mass where estimated, divided by the
    gripper's safety factor (kg)."""
    holding_force_n: float
    """Vacuum pull of the sealed cups together, sum of vacuum x effective area (N)."""
    com_offset_mm: float
    """Distance in the cup plane from the sealed cups' pull centre to the centre of mass (mm)."""
    sealed_cups: tuple[str, ...]
    """Ids of the active cups that seal (:data:`SEAL_QUALITY`)."""
    limit: str = "none"
    """The bound that sets ``max_kg``: pull, tipping, friction, none (no sealed cup: 0)."""
    com_reliability: float | None = None
    """How far the centre-of-mass estimate is trusted (0..1); None where it was given."""
    com_camera_m: tuple[float, float, float] | None = None
    """The centre of mass used (camera frame, metres), where it was estimated from the depth."""

    def holds(self, mass_kg: float) -> bool:
        """True if the grasp holds ``mass_kg`` (safety factor included)."""
        return self.max_kg >= mass_kg

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (the grasp's ``payload`` key)."""
        out: dict[str, Any] = {"max_kg": round(self.max_kg, 4),
                               "holding_force_n": round(self.holding_force_n, 3),
                               "com_offset_mm": round(self.com_offset_mm, 2),
                               "sealed_cups": list(self.sealed_cups), "limit": self.limit}
        if self.com_reliability is not None:
            out["com_reliability"] = round(self.com_reliability, 3)
        if self.com_camera_m is not None:
            out["com_camera_m"] = [round(float(v), 5) for v in self.com_camera_m]
        return out


def cup_force_n(cup: Cup, vacuum_kpa: float) -> float:
    """Largest pull of one sealed cup: vacuum (kPa) x effective area (mm^2) -> N."""
    return vacuum_kpa * cup.effective_area * 1e-3


def cup_outline(cup: Cup, sides: int = CIRCLE_SIDES) -> np.ndarray:
    """The cup's contact outline in the tool frame (k, 2) mm: an inscribed polygon for a
    circle, the corners of a pad, the pixel corners of an image cup's mask."""
    c = np.array([cup.x_mm, cup.y_mm])
    if cup.shape == "circle":
        a = np.arange(sides) * (2 * math.pi / sides)
        return c + cup.radius_mm * np.stack([np.cos(a), np.sin(a)], 1)
    if cup.shape == "rect":
        hw, hh = cup.width_mm / 2, cup.height_mm / 2
        return c + np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
    m = cup.image_mask
    ys, xs = np.nonzero(m)
    h, w = m.shape
    corners = [(xs + dx - 0.5 - (w - 1) / 2, ys + dy - 0.5 - (h - 1) / 2)
               for dx in (0, 1) for dy in (0, 1)]
    pts = np.concatenate([np.stack(p, 1) for p in corners]).astype(np.float64)
    return c + convex_hull(pts) * cup.mm_per_px


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise, without repeated or collinear points
    (Andrew's monotone chain); one point or two for degenerate sets."""
    pts = sorted(set(map(tuple, np.round(np.asarray(points, np.float64), 9))))
    if len(pts) <= 2:
        return np.array(pts, np.float64).reshape(-1, 2)

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    upper: list[tuple] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], np.float64)


def _edges(hull: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (k, 2) and offsets (k,) of a counter-clockwise polygon:
    n_k . x <= h_k inside."""
    d = np.roll(hull, -1, axis=0) - hull
    n = np.stack([d[:, 1], -d[:, 0]], 1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.einsum("ij,ij->i", n, hull)


def max_load_n(forces_n: Sequence[float], centres_mm: np.ndarray, hull_mm: np.ndarray,
               com_mm: Sequence[float], gravity: Sequence[float],
               friction: float) -> tuple[float, str]:
    """The largest weight W* (N) the cups hold, and the bound that sets it (module docstring).

    ``forces_n`` (n,) are the cups' largest pulls at ``centres_mm`` (n, 2); ``hull_mm`` the
    counter-clockwise convex hull of their outlines (at least 3 points); ``com_mm`` the centre
    of mass (tool frame, mm); ``gravity`` its direction (tool frame, normalised here).
    """
    f = np.asarray(forces_n, np.float64)
    F = float(f.sum())
    if F <= 0:
        return 0.0, "none"
    g = np.asarray(gravity, np.float64)
    g = g / np.linalg.norm(g)
    c = np.asarray(com_mm, np.float64)
    S = f @ np.asarray(centres_mm, np.float64).reshape(-1, 2)
    M = c[:2] * g[2] - c[2] * g[:2]
    bounds: list[tuple[float, str]] = []
    if g[2] > 0:
        bounds.append((F / g[2], "pull"))
    n, h = _edges(hull_mm)
    coef = h * g[2] - n @ M
    rhs = np.maximum(h * F - n @ S, 0.0)
    pos = coef > 1e-12
    if pos.any():
        bounds.append((float(np.min(rhs[pos] / coef[pos])), "tipping"))
    fcoef = float(np.hypot(g[0], g[1])) + friction * g[2]
    if fcoef > 1e-12:
        bounds.append((friction * F / fcoef, "friction"))
    if not bounds:  # gravity presses the object into the cups, along their axis
        return math.inf, "none"
    w, name = min(bounds)
    # within rounding of the pull bound, the pull is what runs out (a centred load)
    return max(w, 0.0), ("pull" if any(b == "pull" and abs(v - w) <= 1e-9 * max(v, 1.0)
                                       for v, b in bounds) else name)


def sealed_cups(footprint: Footprint, cup_quality: Iterable[tuple[str, float, float]] | None,
                ) -> list[Cup]:
    """The active cups that seal: (id, mean Q under it, share inside the image) per cup with
    Q >= :data:`SEAL_QUALITY` and wholly inside; None: every active cup."""
    if cup_quality is None:
        return list(footprint.cups)
    ok = {cid for cid, q, inside in cup_quality if q >= SEAL_QUALITY and inside >= 0.999}
    return [c for c in footprint.cups if c.id in ok]


def payload_of(footprint: Footprint, com_mm: Sequence[float], gravity: Sequence[float],
               cup_quality: Iterable[tuple[str, float, float]] | None = None,
               com_reliability: float | None = None) -> Payload:
    """The payload of a grasp with ``footprint`` whose centre of mass ``com_mm`` and gravity
    direction ``gravity`` are given in its tool frame; ``cup_quality`` as in
    :func:`sealed_cups`."""
    gr = footprint.gripper
    cups = sealed_cups(footprint, cup_quality)
    ids = tuple(c.id for c in cups)
    c = np.asarray(com_mm, np.float64)
    if not cups:
        return Payload(0.0, 0.0, float(np.hypot(c[0], c[1])), ids, "none", com_reliability)
    forces = [cup_force_n(cup, gr.vacuum_kpa) for cup in cups]
    centres = np.array([[cup.x_mm, cup.y_mm] for cup in cups])
    F = float(sum(forces))
    pull_centre = np.asarray(forces) @ centres / F if F > 0 else centres.mean(0)
    hull = convex_hull(np.concatenate([cup_outline(cup) for cup in cups]))
    w, limit = max_load_n(forces, centres, hull, c, gravity, gr.friction)
    kg = w / (G * gr.safety_factor)
    return Payload(float(kg), F, float(np.hypot(*(c[:2] - pull_centre))), ids, limit,
                   com_reliability)


def payload_text(p: Payload | None, need_kg: float | None = None) -> str:
    """``holds 1.2 kg (needs 3.0)`` (the dashboard's words); ``payload not computed``."""
    if p is None:
        return "payload not computed"
    text = f"holds {p.max_kg:.1f} kg"
    if need_kg is not None:
        text += f" (needs {need_kg:.1f})" + ("" if p.holds(need_kg) else ": too heavy")
    return text


def payload_details(p: Payload) -> str:
    """What set the payload: sealed cups, their pull, the bound, the centre of mass."""
    rel = "" if p.com_reliability is None else f", reliability {p.com_reliability:.2f}"
    cups = ", ".join(p.sealed_cups) or "none"
    return (f"sealed cups {cups} pull {p.holding_force_n:.0f} N · limit: {p.limit} · "
            f"centre of mass {p.com_offset_mm:.0f} mm off their pull centre{rel}")
