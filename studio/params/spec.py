"""Parameter fields declared once: default, type, range, choices, unit and help in one place.

A parameter dataclass declares each field with :func:`param` (or :func:`nested` for a stage's
own dataclass) and inherits :class:`Params`, whose :meth:`Params.validate` checks every field
against its declaration (type, finite, range, choices) and raises a :class:`StudioError` naming
the field and the value. The CLI builds its flags from the same declarations
(:mod:`studio.commands._flags`). Pure Python: importing this pulls in no numpy, cv2 or torch.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import types
import typing
from dataclasses import dataclass
from typing import Any

from ..errors import StudioError

__all__ = ["Spec", "param", "nested", "Params", "spec_of", "field_types", "check_field",
           "leaf_fields", "find_field", "replace_path", "is_finite"]


@dataclass(frozen=True)
class Spec:
    """How one parameter field is checked and shown (CLI help, error messages)."""

    help: str
    """One line on what the field does, with its unit (also the CLI help)."""
    lo: float | None = None
    """Smallest accepted value (inclusive), if bounded below."""
    hi: float | None = None
    """Largest accepted value (inclusive), if bounded above."""
    above: float | None = None
    """The value must be strictly greater than this (a positive quantity: 0)."""
    choices: tuple[Any, ...] | None = None
    """The accepted values, if only a few are."""
    unit: str = ""
    """Unit shown after a range (mm, m, px, deg); empty for a ratio."""
    flag: str | None = None
    """Name of the CLI flag (default ``--field-name``)."""

    def expected(self) -> str:
        """The accepted values in words, e.g. ``0.1..50 mm`` or ``> 0 m``."""
        unit = f" {self.unit}" if self.unit else ""
        if self.choices is not None:
            return " | ".join(map(str, self.choices))
        if self.above is not None:
            bound = f"> {self.above:g}" + (f" and <= {self.hi:g}" if self.hi is not None else "")
            return bound + unit
        if self.lo is not None and self.hi is not None:
            return f"{self.lo:g}..{self.hi:g}{unit}"
        if self.lo is not None:
            return f">= {self.lo:g}{unit}"
        if self.hi is not None:
            return f"<= {self.hi:g}{unit}"
        return "a value" + unit


def param(default: Any, help: str, *, lo: float | None = None, hi: float | None = None,
          above: float | None = None, choices: tuple[Any, ...] | None = None, unit: str = "",
          flag: str | None = None) -> Any:
    """A dataclass field with its :class:`Spec` (the default must satisfy it)."""
    spec = Spec(help, lo, hi, above, choices, unit, flag)
    return dataclasses.field(default=default, metadata={"param": spec})


def nested(default: Any, help: str) -> Any:
    """A field holding another (frozen) parameter dataclass; validated by its own rules."""
    return dataclasses.field(default=default, metadata={"param": Spec(help)})


def spec_of(f: dataclasses.Field) -> Spec | None:
    """The :class:`Spec` of a field declared with :func:`param` or :func:`nested`, else None."""
    return f.metadata.get("param")


@functools.lru_cache(maxsize=None)
def field_types(cls: type) -> dict[str, tuple[type, bool]]:
    """Field name -> (base type, None allowed) of a parameter dataclass (annotations resolved)."""
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        args = typing.get_args(tp)
        optional = typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in args
        if optional:
            rest = [a for a in args if a is not type(None)]
            tp = rest[0] if len(rest) == 1 else object
        out[f.name] = (typing.get_origin(tp) or tp, optional)
    return out


def _is_number(value: Any, kind: type) -> bool:
    """True if ``value`` is an int (for int fields) or a real number (float fields), not a bool."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return False
    return isinstance(value, numbers.Integral if kind is int else numbers.Real)


def is_finite(value: Any, kind: type = float) -> bool:
    """True for a number that is finite as a float (an int beyond the float range is not, unless
    ``kind`` is int); ``math.isfinite`` raises OverflowError on such an int instead."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return kind is int


def check_field(name: str, value: Any, kind: type, optional: bool, spec: Spec | None) -> None:
    """Raise StudioError unless ``value`` has the field's type and lies in its range/choices."""
    if value is None:
        if optional:
            return
        raise StudioError("must be given", field=name, expected=spec.expected() if spec else None)
    if kind is bool:
        if not isinstance(value, bool):
            raise StudioError("must be true or false", field=name, actual=value)
    elif kind in (int, float):
        if not _is_number(value, kind):
            raise StudioError("must be a whole number" if kind is int else "must be a number",
                              field=name, actual=value)
        if not is_finite(value, kind):
            raise StudioError("must be finite", field=name, actual=value)
    elif kind is str and not isinstance(value, str):
        raise StudioError("must be text", field=name, actual=value)
    if spec is None:
        return
    if spec.choices is not None and value not in spec.choices:
        raise StudioError("unknown value", field=name, expected=spec.expected(), actual=value)
    if kind in (int, float) and (
            (spec.lo is not None and value < spec.lo) or (spec.hi is not None and value > spec.hi)
            or (spec.above is not None and value <= spec.above)):
        raise StudioError("out of range", field=name, expected=spec.expected(), actual=value)


class Params:
    """Mixin of the parameter dataclasses: :meth:`validate` checks every field's declaration."""

    def validate(self) -> None:
        """Raise StudioError naming the first field whose value is invalid (nested ones too)."""
        types_ = field_types(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            kind, optional = types_[f.name]
            if _is_params(kind):
                if not isinstance(value, kind):
                    if value is None and optional:
                        continue
                    raise StudioError("wrong parameter type", field=f.name,
                                      expected=kind.__name__, actual=type(value).__name__)
                value.validate()
                continue
            check_field(f.name, value, kind, optional, spec_of(f))
        self.check()

    def check(self) -> None:
        """Checks across fields (e.g. min < max); none by default."""


def _is_params(kind: Any) -> bool:
    """True for a parameter dataclass type (a nested stage)."""
    return isinstance(kind, type) and issubclass(kind, Params)


def leaf_fields(cls: type, prefix: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], type,
                                                                      dataclasses.Field]]:
    """(path of field names, owning class, field) of every non-nested field, nested ones too."""
    out = []
    types_ = field_types(cls)
    for f in dataclasses.fields(cls):
        kind = types_[f.name][0]
        if _is_params(kind):
            out.extend(leaf_fields(kind, prefix + (f.name,)))
        else:
            out.append((prefix + (f.name,), cls, f))
    return out


def find_field(cls: type, name: str) -> tuple[str, ...] | None:
    """Path to the field called ``name`` (its own, else the first nested one), or None."""
    for path, _, _ in leaf_fields(cls):
        if path[-1] == name:
            return path
    return None


def replace_path(obj: Any, path: tuple[str, ...], value: Any) -> Any:
    """A copy of the dataclass ``obj`` with the (nested) field at ``path`` set to ``value``."""
    if len(path) == 1:
        return dataclasses.replace(obj, **{path[0]: value})
    inner = replace_path(getattr(obj, path[0]), path[1:], value)
    return dataclasses.replace(obj, **{path[0]: inner})
