"""docs/reliability.md stays true: every table row names a test, and every named test exists."""

from __future__ import annotations

import re

from tests.conftest import REPO

REF = re.compile(r"`(tests/[\w/]+\.py)::(\w+)`")


def test_every_row_names_existing_tests() -> None:
    doc = (REPO / "docs" / "reliability.md").read_text()
    rows = [line for line in doc.splitlines()
            if line.startswith("| ") and not line.startswith(("| input", "| fault", "| default",
                                                             "| load |"))]
    assert len(rows) >= 50
    without = [r for r in rows if not REF.search(r)]
    assert not without, without
    missing = []
    for path, name in sorted(set(REF.findall(doc))):
        f = REPO / path
        if not f.is_file() or not re.search(rf"^def {name}\(", f.read_text(), re.M):
            missing.append(f"{path}::{name}")
    assert not missing, missing
