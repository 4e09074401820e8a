"""Draw docs/frames.svg: the robot base, camera and tool frames of a picking cell.

The tool frame is computed with the pipeline's own ``studio.poses.tool_rotation`` (z = into the
surface, x = the footprint's x axis after yaw) for a tilted surface seen by a camera looking
down, and mapped to the base frame with ``studio.frames.to_base``, so the figure shows what the
grasp JSON means. Run: ``.venv/bin/python scripts/frames_figure.py [OUT.svg]``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from studio.frames import pre_grasp_position, to_base  # noqa: E402
from studio.poses import quaternion_to_rotation, rotation_to_quaternion, tool_rotation  # noqa: E402

W, H = 900, 540
COLORS = {"x": "#d62728", "y": "#2ca02c", "z": "#1f77b4"}

# The cell, in the robot base frame (metres, z up): camera 1.2 m above the bin, looking down.
R_BC = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # columns: camera x y z
T_BC = np.array([0.55, 0.0, 1.2])
GRASP = np.array([0.55, 0.08, 0.16])                     # on an object in the bin
NORMAL_BASE = np.array([math.sin(math.radians(25)), 0.0, math.cos(math.radians(25))])
YAW_DEG, APPROACH_MM = 30.0, 100.0


#: the panel being drawn: (SVG x, SVG y of the centre point, pixels per metre, centre point)
PANEL = [100.0, 420.0, 300.0, np.zeros(3)]


def view(p: np.ndarray) -> tuple[float, float]:
    """Orthographic view from azimuth -55 deg, elevation 22 deg -> SVG pixels of PANEL."""
    az, el = math.radians(-55), math.radians(22)
    right = np.array([-math.sin(az), math.cos(az), 0.0])
    up = np.array([-math.cos(az) * math.sin(el), -math.sin(az) * math.sin(el), math.cos(el)])
    ox, oy, scale, c = PANEL
    q = np.asarray(p, np.float64) - c
    return ox + scale * float(q @ right), oy - scale * float(q @ up)


def line(a, b, color="#444", width=1.5, arrow=False, dash=False) -> str:
    """An SVG line between two 3-D points."""
    (x1, y1), (x2, y2) = view(np.asarray(a)), view(np.asarray(b))
    extra = (' marker-end="url(#a-%s)"' % color.lstrip("#")) if arrow else ""
    extra += ' stroke-dasharray="5,4"' if dash else ""
    return (f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" stroke="{color}" '
            f'stroke-width="{width}"{extra}/>')


def text(p, s: str, dx=6, dy=-6, size=13, color="#222", anchor="start") -> str:
    """An SVG label next to a 3-D point."""
    x, y = view(np.asarray(p))
    return (f'<text x="{x + dx:.1f}" y="{y + dy:.1f}" font-size="{size}" fill="{color}" '
            f'text-anchor="{anchor}" font-family="sans-serif">{s}</text>')


def axes(origin, R, length, names=("x", "y", "z"), label="") -> list[str]:
    """Three arrows (red x, green y, blue z) of the frame with rotation columns R."""
    out = []
    for k, n in enumerate(names):
        tip = origin + length * R[:, k]
        out.append(line(origin, tip, COLORS["xyz"[k]], 2.5, arrow=True))
        out.append(text(tip + 0.12 * length * R[:, k], n, -4, 5, 14, COLORS["xyz"[k]]))
    if label:
        out.append(text(origin, label, -8, 18, 13, anchor="end"))
    return out


def box(lo, hi) -> list[str]:
    """Wireframe of an axis-aligned box (the bin)."""
    c = [np.array([x, y, z])
         for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8)
             if sum(a != b for a, b in zip(c[i], c[j])) == 1]
    return [line(c[i], c[j], "#999", 1.2) for i, j in edges]


def cup(centre, R, radius=0.025, height=0.05) -> list[str]:
    """A suction cup: two rings around the tool z axis and four side lines."""
    ring = [R @ np.array([radius * math.cos(t), radius * math.sin(t), 0.0])
            for t in np.linspace(0, 2 * math.pi, 25)]
    out = []
    for off in (0.0, -height):
        pts = [centre + p + off * R[:, 2] for p in ring]
        out += [line(pts[i], pts[i + 1], "#555", 1.3) for i in range(len(pts) - 1)]
    for i in range(0, 24, 6):
        out.append(line(centre + ring[i], centre + ring[i] - height * R[:, 2], "#555", 1.0))
    return out


def figure() -> str:
    """The whole SVG document."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_BC, T_BC
    # the grasp as studio reports it: camera frame, then mapped to the base frame
    position = R_BC.T @ (GRASP - T_BC)
    quaternion = rotation_to_quaternion(tool_rotation(R_BC.T @ NORMAL_BASE, YAW_DEG))
    _, q_base = to_base(T, position, quaternion)
    R_tool = quaternion_to_rotation(np.asarray(q_base))
    pre = R_BC @ np.asarray(pre_grasp_position(position, quaternion, APPROACH_MM)) + T_BC
    u, v = np.cross([0.0, 1.0, 0.0], NORMAL_BASE), np.array([0.0, 1.0, 0.0])  # the surface
    patch = [GRASP + 0.06 * (a * u + b * v) for a, b in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    parts = []
    for panel in ([90.0, 440.0, 270.0, np.zeros(3)], [640.0, 300.0, 1300.0, GRASP]):
        PANEL[:] = panel
        zoom = panel[2] > 1000
        if not zoom:
            parts += box(np.array([0.3, -0.25, 0.0]), np.array([0.8, 0.25, 0.2]))
            parts += axes(np.zeros(3), np.eye(3), 0.2, ("X", "Y", "Z"), "robot base")
            parts += axes(T_BC, R_BC, 0.15)
            parts.append(text(T_BC, "camera (OpenCV)", 16, -16))
            parts.append(line(np.zeros(3), T_BC, "#aaa", 1.0, dash=True))
            parts.append(text(T_BC * 0.5, "T_base_camera", 8, 0, 12, "#666"))
        parts += [line(patch[i], patch[(i + 1) % 4], "#b07030", 1.5) for i in range(4)]
        parts += cup(GRASP, R_tool, 0.012, 0.03)
        parts += axes(GRASP, R_tool, 0.07 if zoom else 0.1)
        parts.append(line(GRASP, pre, "#777", 1.3, dash=True))
        parts.append(f'<circle cx="{view(pre)[0]:.1f}" cy="{view(pre)[1]:.1f}" r="4" '
                     'fill="#777"/>')
        if zoom:
            parts.append(text(pre, f"pre_grasp: {APPROACH_MM:.0f} mm back along -z", -10, -12,
                              anchor="middle"))
            parts.append(text(GRASP, "grasp: position + quaternion = the tool frame", -150, 150))
            parts.append(text(patch[0], "object surface", 8, 4, 12, "#b07030"))
    parts.append('<line x1="470" y1="20" x2="470" y2="450" stroke="#ddd"/>')
    parts.append(text(np.zeros(3), "", 0, 0))
    notes = ["camera: x right, y down, z forward (into the scene); grasp position/quaternion",
             "tool: z = approach, into the surface (-normal); x = footprint x after yaw; "
             "y = z × x",
             "base: p_base = R p_camera + t with T_base_camera -> position_base, quaternion_base"]
    parts += [f'<text x="16" y="{H - 56 + 19 * i}" font-size="13" font-family="sans-serif" '
              f'fill="#333">{n}</text>' for i, n in enumerate(notes)]
    markers = "".join(
        f'<marker id="a-{c.lstrip("#")}" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" '
        f'markerHeight="7" orient="auto"><path d="M0,0 L10,5 L0,10 z" fill="{c}"/></marker>'
        for c in COLORS.values())
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" '
            f'viewBox="0 0 {W} {H}"><defs>{markers}</defs>'
            f'<rect width="{W}" height="{H}" fill="white"/>' + "\n".join(parts) + "</svg>\n")


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else \
        Path(__file__).resolve().parents[1] / "docs" / "frames.svg"
    out.write_text(figure())
    print(out)
