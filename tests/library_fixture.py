"""A footprint library owned by the tests: dashboard tests assert its values (cup radii, cup
counts, names), so the shipped library in footprints/ may change without breaking them."""

from __future__ import annotations

from pathlib import Path

from studio.footprints import Gripper, load_library

#: Radius of cup a of linear-3cup, the first gripper of the library (mm).
FIRST_CUP_RADIUS_MM = 12
#: Cups per footprint of the library (every activation group), sorted.
CUP_COUNTS = (1, 2, 3, 4)
#: Gripper names, in library (file name) order.
NAMES = ("linear-3cup", "quad-4cup", "single-cup")

FILES = {
    "linear-3cup.yaml": f"""\
name: linear-3cup
units: mm
description: Three cups at 50 mm pitch on a rail (test library).
symmetry_deg: 180
body: {{length: 160, width: 40, height: 60}}
cups:
  - {{id: a, x: -50, y: 0, radius: {FIRST_CUP_RADIUS_MM}}}
  - {{id: b, x: 0, y: 0, radius: 12}}
  - {{id: c, x: 50, y: 0, radius: 12}}
activation_groups:
  all: [a, b, c]
  centre: [b]
  left-pair: [a, b]
  right-pair: [b, c]
""",
    "quad-4cup.yaml": """\
name: quad-4cup
units: mm
description: Four cups on a 70 x 40 mm rectangle (test library).
symmetry_deg: 180
body: {length: 110, width: 70, height: 50}
cups:
  - {id: a, x: -35, y: -20, radius: 10}
  - {id: b, x: 35, y: -20, radius: 10}
  - {id: c, x: -35, y: 20, radius: 10}
  - {id: d, x: 35, y: 20, radius: 10}
activation_groups:
  all: [a, b, c, d]
  top-pair: [a, b]
  bottom-pair: [c, d]
""",
    "single-cup.yaml": """\
name: single-cup
units: mm
description: One cup (test library).
symmetry_deg: 360
body: {length: 30, width: 30, height: 80}
cups:
  - {id: a, x: 0, y: 0, radius: 10}
activation_groups:
  all: [a]
""",
}


def write_library(dst: Path) -> Path:
    """Write the test library's YAML files into folder ``dst`` (created); returns ``dst``."""
    dst.mkdir(parents=True, exist_ok=True)
    for name, text in FILES.items():
        (dst / name).write_text(text)
    return dst


def load_fixture_library(tmp_dir: Path) -> list[Gripper]:
    """The test library loaded from a copy written into ``tmp_dir``."""
    return load_library(write_library(tmp_dir / "footprints"))
