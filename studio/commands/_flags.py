"""CLI flags derived from the parameter dataclasses: one declaration gives the flag's name,
type, default, choices and help (:mod:`studio.params.spec`); the commands list field names.

A field ``name`` becomes ``--name`` (or its declared ``flag``) with ``dest=name``; a bool field
that defaults to False is a switch, one that defaults to True is a ``--no-...`` switch. The
parsed values go back with :func:`param_values` (``DetectParams().replace(**values)``).
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any, Iterable

from ..params.spec import field_types, leaf_fields, spec_of

__all__ = ["add_param_flags", "param_values"]


def _field(cls: type, name: str) -> tuple[dataclasses.Field, type]:
    """The (nested) field called ``name`` of ``cls`` and its value type."""
    for path, owner, f in leaf_fields(cls):
        if path[-1] == name:
            return f, field_types(owner)[name][0]
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def _default_text(value: Any) -> str:
    """A default for the help text (argparse help is %-formatted: escape percent signs)."""
    return str(value).replace("%", "%%")


def add_param_flags(parser: argparse.ArgumentParser, cls: type, names: Iterable[str], *,
                    defaults: dict[str, Any] | None = None,
                    metavars: dict[str, str] | None = None) -> None:
    """Add one flag per field in ``names`` (nested fields found by name) to ``parser``.

    ``defaults`` overrides a field's default for this command (e.g. the dashboard's working
    size); ``metavars`` names a flag's value in the usage line.
    """
    defaults, metavars = defaults or {}, metavars or {}
    for name in names:
        f, kind = _field(cls, name)
        spec = spec_of(f)
        if spec is None:
            raise KeyError(f"field {name!r} has no declaration (use studio.params.param)")
        default = defaults.get(name, f.default)
        flag = spec.flag or "--" + name.replace("_", "-")
        text = spec.help.replace("%", "%%")
        if kind is bool:
            action = "store_false" if default else "store_true"
            text = f"turn off (on by default): {text}" if default else text
            parser.add_argument(flag, dest=name, action=action, default=default, help=text)
            continue
        kw: dict[str, Any] = {"dest": name, "default": default,
                              "type": kind if kind in (int, float) else str}
        if spec.choices is not None:
            kw["choices"] = spec.choices
        else:  # the usage line names the value after the flag, as argparse would (--top TOP)
            kw["metavar"] = metavars.get(name, flag.lstrip("-").replace("-", "_").upper())
        if default is not None:
            text += f" (default {_default_text(default)})"
        parser.add_argument(flag, help=text, **kw)


def param_values(args: argparse.Namespace, names: Iterable[str]) -> dict[str, Any]:
    """The parsed values of the flags added for ``names``: field name -> value."""
    return {name: getattr(args, name) for name in names}
