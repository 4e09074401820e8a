"""Build hook: ship the top-level footprints/ and sample_scenes/ inside the wheel.

Everything else is in pyproject.toml. The two folders stay where they are edited (the top level
of the checkout); each is mapped onto a package (``studio.data.footprints``,
``studio.data.sample_scenes``; their subfolders are subpackages) so that setuptools copies every
file below them into the wheel as ``studio/data/...``. :mod:`studio.resources` finds either place.
"""

import os

from setuptools import find_packages, setup

BUNDLED = ("footprints", "sample_scenes")


def data_packages(folder: str) -> list[str]:
    """``studio.data.<folder>`` and one subpackage per subfolder (no hidden or cache folders)."""
    out = []
    for root, dirs, _ in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith((".", "__")))
        out.append("studio.data." + root.replace(os.sep, "."))
    return out


DATA = [p for folder in BUNDLED for p in data_packages(folder)]

setup(
    packages=find_packages(include=["studio", "studio.*"]) + ["studio.data"] + DATA,
    package_dir={f"studio.data.{folder}": folder for folder in BUNDLED},
    package_data={"studio": ["py.typed"], "studio.data": ["*.pt", "*.json"], **{p: ["*"] for p in DATA}},
    exclude_package_data={p: ["*.pyc"] for p in DATA},
)
