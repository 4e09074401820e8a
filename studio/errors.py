"""The project's one error type: every user-facing failure names the file, the field and the values."""

from __future__ import annotations

import reprlib
from os import PathLike
from pathlib import Path
from typing import Any

__all__ = ["StudioError"]


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 12, 12, 8
_REPR.maxstring, _REPR.maxother = 120, 120


def _short(value: Any, limit: int = 120) -> str:
    """Render a value for an error message, truncated to ``limit`` characters.

    Containers are rendered with bounded depth and length (reprlib): a small file whose parsed
    value is huge (a YAML alias bomb) must not make the error message itself explode.
    """
    text = _REPR.repr(value) if not isinstance(value, str) else value
    return text if len(text) <= limit else text[: limit - 3] + "..."


class StudioError(ValueError):
    """A clear, user-facing error: ``<file>: <field>: <problem> (expected <e>, got <a>)``.

    Raised for bad input anywhere (scene folders, footprint files, checkpoints, uploads, CLI
    arguments). It subclasses ``ValueError`` so that generic callers can still catch it; the CLI and
    the dashboard show ``str(err)`` without a traceback.
    """

    def __init__(
        self,
        problem: str,
        *,
        file: str | PathLike[str] | None = None,
        field: str | None = None,
        expected: Any = None,
        actual: Any = None,
    ) -> None:
        self.problem = problem
        self.file = Path(file) if file is not None else None
        self.field = None if field is None else str(field)  # YAML keys may be ints, None, ...
        self.expected = expected
        self.actual = actual
        super().__init__(self._format())

    def _format(self) -> str:
        """Compose the one-line message."""
        parts = []
        if self.file is not None:
            parts.append(str(self.file))
        if self.field:
            parts.append(self.field)
        head = ": ".join(parts)
        text = f"{head}: {self.problem}" if head else self.problem
        details = []
        if self.expected is not None:
            details.append(f"expected {_short(self.expected)}")
        if self.actual is not None:
            details.append(f"got {_short(self.actual)}")
        if details:
            text += f" ({', '.join(details)})"
        return text

    def with_file(self, file: str | PathLike[str]) -> "StudioError":
        """Return a copy that names ``file`` (used when a parser learns the file name late)."""
        return StudioError(
            self.problem, file=file, field=self.field, expected=self.expected, actual=self.actual
        )
