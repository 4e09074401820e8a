"""Footprint files on disk: the YAML loader, the library scan and the writer.

Files are read with a safe YAML loader that refuses aliases; :func:`save_gripper` re-validates
and writes atomically, keeping the old file as ``.bak``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from ..errors import StudioError
from ..fileio import atomic_write_text
from .model import MAX_FILE_BYTES, Gripper, sanitize_name
from .parse import PAYLOAD_FIELDS, parse_gripper

__all__ = ["load_gripper", "load_library", "scan_library", "default_library_dir",
           "gripper_to_dict", "dump_gripper_yaml", "save_gripper"]


class _SafeNoAliasLoader(yaml.SafeLoader):
    """yaml.safe_load's loader without aliases: footprint files need none, and a few hundred
    bytes of nested aliases (a 'billion laughs' file) expand to billions of values."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.composer.ComposerError(None, None, "aliases (*name) are not allowed in a "
                                              "footprint file", mark)
        return super().compose_node(parent, index)


def _safe_load_no_aliases(text: str) -> Any:
    """Parse one YAML document with :class:`_SafeNoAliasLoader`."""
    loader = _SafeNoAliasLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def _read_yaml(path: Path) -> Any:
    """Load a YAML file safely, with errors naming the file and the line."""
    if not path.is_file():
        raise StudioError("footprint file not found", file=path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise StudioError("file too large for a footprint", file=path,
                          expected=f"<= {MAX_FILE_BYTES} bytes", actual=f"{size} bytes")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise StudioError("not UTF-8 text", file=path) from exc
    try:
        return _safe_load_no_aliases(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise StudioError(f"invalid YAML{where}: {problem}", file=path) from exc
    except RecursionError as exc:
        raise StudioError("invalid YAML: nested too deeply", file=path) from exc


def load_gripper(path: str | os.PathLike[str]) -> Gripper:
    """Load and validate one footprint file (YAML, or a PNG with a sidecar scale; see README)."""
    p = Path(path)
    if p.suffix.lower() == ".png":
        raise StudioError("a footprint PNG needs its scale: use gripper_from_image(path, mm_per_px)"
                          " or a YAML file with image: {file, mm_per_px}", file=p)
    return parse_gripper(_read_yaml(p), p)


def scan_library(path: str | os.PathLike[str]) -> tuple[list[Gripper], list[StudioError]]:
    """Load every *.yaml/*.yml in a folder (or one file); bad files are returned as errors."""
    root = Path(path)
    files = [root] if root.is_file() else sorted(
        [*root.glob("*.yaml"), *root.glob("*.yml")]) if root.is_dir() else []
    if not root.exists():
        return [], [StudioError("footprint folder not found", file=root)]
    grippers: list[Gripper] = []
    errors: list[StudioError] = []
    names: dict[str, Path] = {}
    for f in files:
        try:
            g = load_gripper(f)
        except StudioError as exc:
            errors.append(exc)
            continue
        if g.name in names:
            errors.append(StudioError("duplicate gripper name", file=f, field="name",
                                      actual=f"{g.name} (also in {names[g.name]})"))
            continue
        names[g.name] = f
        grippers.append(g)
    return grippers, errors


def load_library(path: str | os.PathLike[str] | None = None) -> list[Gripper]:
    """Load a footprint folder (default: the shipped library); the first bad file raises."""
    grippers, errors = scan_library(path if path is not None else default_library_dir())
    if errors:
        raise errors[0]
    if not grippers:
        raise StudioError("no footprint files (*.yaml) found", file=path or default_library_dir())
    return grippers


def default_library_dir() -> Path:
    """The shipped gripper library (or $STUDIO_FOOTPRINTS): see :mod:`studio.resources`."""
    env = os.environ.get("STUDIO_FOOTPRINTS")
    if env:
        return Path(env)
    from ..resources import footprints_dir

    return footprints_dir()


# ----------------------------------------------------------------------------------------------
# writing


def gripper_to_dict(g: Gripper) -> dict[str, Any]:
    """The YAML mapping of a gripper (mm units), the inverse of :func:`parse_gripper`."""
    d: dict[str, Any] = {"name": g.name, "units": "mm", "symmetry_deg": _clean(g.symmetry_deg)}
    if g.description:
        d["description"] = g.description
    if g.body is not None:
        d["body"] = {"length": _clean(g.body.length_mm), "width": _clean(g.body.width_mm),
                     "height": _clean(g.body.height_mm)}
        if g.body.mesh_file is not None:
            d["body"]["mesh"] = g.body.mesh_file
            d["body"]["mesh_units"] = g.body.mesh_units
    if g.image_file is not None:
        d["image"] = {"file": g.image_file, "mm_per_px": _clean(g.cups[0].mm_per_px)}
    else:
        cups = []
        for c in g.cups:
            e: dict[str, Any] = {"id": c.id, "x": _clean(c.x_mm), "y": _clean(c.y_mm)}
            if c.shape == "circle":
                e["radius"] = _clean(c.radius_mm)
            else:
                e.update(shape="rect", width=_clean(c.width_mm), height=_clean(c.height_mm))
            if c.lip_mm is not None:
                e["lip"] = _clean(c.lip_mm)
            if c.effective_area_mm2 is not None:
                e["area"] = _clean(c.effective_area_mm2)
            cups.append(e)
        d["cups"] = cups
    d["activation_groups"] = {k: list(v) for k, v in g.activation_groups}
    for key, (default, *_rest) in PAYLOAD_FIELDS.items():  # written only where not the default
        if getattr(g, key) != default:
            d[key] = _clean(getattr(g, key))
    return d


def _clean(v: float) -> float | int:
    """Exactly round-tripping number for YAML: whole numbers as ints, other floats unrounded.

    (Rounding to 1 um here lost what the parser had accepted: a 0.3125 mm radius came back
    as 0.312, a 0.0625 degree symmetry as 0.062 or 0.)
    """
    r = float(v)
    return int(r) if r.is_integer() else r


class _FlowDumper(yaml.SafeDumper):
    """Safe dumper writing short lists/mappings (cups, groups) in flow style, never aliases
    (the loader refuses them)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _repr_dict(dumper: yaml.SafeDumper, data: dict) -> yaml.Node:
    flow = all(not isinstance(v, (dict, list)) for v in data.values()) and len(data) <= 8
    return dumper.represent_mapping("tag:yaml.org,2002:map", data.items(), flow_style=flow)


def _repr_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(not isinstance(v, (dict, list)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_FlowDumper.add_representer(dict, _repr_dict)
_FlowDumper.add_representer(list, _repr_list)


def dump_gripper_yaml(g: Gripper) -> str:
    """The gripper as YAML text (what :func:`save_gripper` writes)."""
    return yaml.dump(gripper_to_dict(g), Dumper=_FlowDumper, sort_keys=False, width=100)


def save_gripper(g: Gripper, folder: str | os.PathLike[str]) -> Path:
    """Validate and write ``<folder>/<name>.yaml`` atomically, keeping the old file as ``.bak``."""
    text = dump_gripper_yaml(g)
    parse_gripper(yaml.safe_load(text), Path(folder) / f"{g.name}.yaml")  # re-validate
    target = Path(folder) / f"{sanitize_name(g.name)}.yaml"
    atomic_write_text(target, text, keep_backup=True)
    return target
