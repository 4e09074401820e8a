"""README.md and the docs site stay true: the front page is short and links into the docs, the
CLI reference is generated and lists every flag, the plots match their tables, and every shell
example of README.md and docs/*.md runs on the sample scenes, or is listed with the reason
it cannot."""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.conftest import REPO

DOCS = REPO / "docs"
SHARED = REPO.parent / "shared"

#: The two set-up commands of the README, verbatim (.ci/run runs the second).
SETUP = ("scripts/bootstrap.sh && .venv/bin/studio serve",
         "scripts/bootstrap.sh --test && .venv/bin/python -m pytest -q")

#: Examples that are not run, by a pattern of the command line, and why.
NOT_RUN: tuple[tuple[str, str], ...] = (
    (r"^scripts/bootstrap\.sh", "installs packages (and chromium); .ci/run runs it"),
    (r"-m pytest", "the test suite itself"),
    (r"\bstudio serve\b", "serves until Ctrl-C; tests/app/ drive a served dashboard"),
    (r"--watch\b", "watches a folder until Ctrl-C; tests/test_detect_many.py runs a watcher"),
    (r"mkdocs serve", "serves until Ctrl-C; test_the_docs_build_strictly builds the site"),
    (r"mkdocs build", "run by test_the_docs_build_strictly and by .ci/run"),
    (r"scripts/docs_plots\.py", "rewrites docs/img/ in the checkout; "
                                "test_the_plots_are_drawn_from_their_tables checks them"),
    (r"^pip (wheel|install)|^cd /anywhere",
     "builds and installs a wheel; tests/test_packaging.py does it in a fresh venv"),
    (r"^studio convert", "needs a recording or dataset that is not bundled; "
                         "tests/test_convert*.py convert generated ones"),
    (r"^studio synth ", "writes 60-2,000 scenes (minutes to an hour); "
                         "tests/synth/ generate small ones"),
    (r"^studio eval data/", "evaluates generated scenes (data/, made by the studio synth lines "
                            "beside it); tests/test_evaluation.py evaluates small ones"),
    (r"^studio train\b|^torchrun\b", "trains for minutes to hours on data that is not bundled; "
                                     "tests/quality/ train for a few steps"),
)


@dataclass(frozen=True)
class Example:
    """One command line of a ```bash block."""

    file: str
    line: int
    text: str

    @property
    def id(self) -> str:
        return f"{self.file}:{self.line}"

    def reason_not_run(self) -> str | None:
        """Why this example is not run, or None when it runs."""
        for pattern, reason in NOT_RUN:
            if re.search(pattern, self.text):
                return reason
        if "../shared/real_scenes" in self.text and not (SHARED / "real_scenes").is_dir():
            return "the shared real scenes are not beside this checkout"
        return None


def _doc_files() -> list[Path]:
    """README.md and every docs page."""
    return [REPO / "README.md"] + sorted(DOCS.glob("*.md"))


def shell_examples() -> list[Example]:
    """Every command of every ```bash block (continuation lines joined, comments dropped)."""
    out = []
    for f in _doc_files():
        text = f.read_text()
        for m in re.finditer(r"^```bash\n(.*?)^```", text, re.S | re.M):
            first = text[:m.start(1)].count("\n") + 1
            lines = m.group(1).splitlines()
            i = 0
            while i < len(lines):
                start, cmd = i, lines[i]
                while cmd.endswith("\\") and i + 1 < len(lines):
                    i += 1
                    cmd = cmd[:-1] + " " + lines[i].strip()
                i += 1
                words = shlex.split(cmd, comments=True)
                if words:
                    out.append(Example(str(f.relative_to(REPO)), first + start,
                                       shlex.join(words)))
    return out


EXAMPLES = shell_examples()


def _hook():
    """docs/hooks/cli_reference.py as a module."""
    spec = importlib.util.spec_from_file_location("cli_reference", DOCS / "hooks" /
                                                  "cli_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# -- README as a front page ----------------------------------------------------------------


def test_the_readme_is_a_front_page_that_links_into_the_docs() -> None:
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    for cmd in SETUP:
        assert f"\n{cmd}\n" in text
    assert SETUP[1] in (REPO / ".ci" / "run").read_text()  # CI runs the README's command
    links = re.findall(r"\]\((docs/[^)#]+)", text)
    assert len(set(links)) >= 15
    for link in links:
        assert (REPO / link).is_file(), link
    nav = re.findall(r"^\s+- .*?(\S+\.md)$", (REPO / "mkdocs.yml").read_text(), re.M)
    assert len(nav) >= 20
    for page in set(nav) - {"index.md"}:
        assert f"docs/{page}" in links, f"README does not link docs/{page}"


def test_every_headline_figure_has_a_machine_and_a_date() -> None:
    text = (REPO / "README.md").read_text()
    table = text[text.index("## Headline figures"):]
    rows = [r for r in table.splitlines() if r.startswith("| ")][1:]
    assert len(rows) >= 8
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert len(cells) == 4 and cells[2], row
        assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", cells[3]), row


# -- generated pages -----------------------------------------------------------------------


def test_the_cli_reference_is_generated_and_lists_every_flag_of_every_command() -> None:
    from studio.cli import build_parser

    hook = _hook()
    page = (DOCS / "cli.md").read_text()
    assert [ln for ln in page.splitlines() if ln.strip()] == ["# CLI reference", hook.MARKER]
    md = hook.cli_reference()
    sections = {m.group(1): m.start() for m in re.finditer(r"^## (studio.*)$", md, re.M)}
    found = list(hook.commands(build_parser()))
    assert {" ".join(p) for p, _, _ in found} == set(sections)
    assert {"studio bench matching", "studio detect", "studio train"} <= set(sections)
    ends = sorted(sections.values()) + [len(md)]
    for path, parser, _ in found:
        start = sections[" ".join(path)]
        body = md[start:ends[ends.index(start) + 1]]
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            for flag in action.option_strings or [action.metavar or action.dest]:
                assert f"`{flag}" in body, f"{' '.join(path)}: {flag} missing"
    params = md[md.index("## Parameters"):]
    for field in ("preprocess.min_depth_m", "match.edge_sigma", "collision.approach_mm",
                  "exclude_occluded"):
        assert field in params
    assert "`detect --edge-sigma`" in params  # each field names the flags that set it


def test_the_plots_are_drawn_from_their_tables() -> None:
    import cv2

    spec = importlib.util.spec_from_file_location("docs_plots", REPO / "scripts" /
                                                  "docs_plots.py")
    plots = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plots)
    t1 = plots.table1((DOCS / "evaluation.md").read_text())
    assert list(t1) == ["simple", "typical", "complex"] and len(t1["simple"]) == 9
    assert t1["typical"]["ours"] == {"quality": 0.719, "success": 81.2, "objects": 70.0}
    real = plots.real_scenes((DOCS / "real-scenes.md").read_text())
    assert len(real) == 7 and real["kpick_test"]["analytic"]["grasps"] == 2
    for name, fig in plots.figures().items():
        img = cv2.imread(str(DOCS / "img" / name))
        assert img is not None, f"docs/img/{name} missing: run scripts/docs_plots.py"
        w, h = (round(v * 100) for v in fig.get_size_inches())
        assert img.shape[:2] == (h, w), f"docs/img/{name} is stale: run scripts/docs_plots.py"
        assert len(fig.legends[0].get_texts()) >= 2


# -- shell examples ------------------------------------------------------------------------


def test_every_shell_example_runs_or_says_why_not() -> None:
    assert len(EXAMPLES) >= 40
    run = [e for e in EXAMPLES if e.reason_not_run() is None]
    assert all(re.match(r"(\.venv/bin/)?studio ", e.text) for e in run), run
    assert len(run) >= 8  # most user-facing examples run


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A checkout-like folder: copies of sample_scenes/ and footprints/, a camera pose file,
    ../shared beside it (a link to the real one)."""
    root = tmp_path_factory.mktemp("examples")
    work = root / "work"
    work.mkdir()
    shutil.copytree(REPO / "sample_scenes", work / "sample_scenes")
    shutil.copytree(REPO / "footprints", work / "footprints")
    (work / "T_base_camera.json").write_text(json.dumps(
        {"xyz": [0.4, 0.0, 1.3], "quaternion_xyzw": [1.0, 0.0, 0.0, 0.0]}))
    if SHARED.is_dir():
        (root / "shared").symlink_to(SHARED, target_is_directory=True)
    return work


@pytest.mark.slow
@pytest.mark.parametrize("example", [e for e in EXAMPLES if e.reason_not_run() is None],
                         ids=lambda e: e.id)
def test_shell_example_runs(example: Example, workdir: Path, monkeypatch, capsys) -> None:
    from studio.cli import main

    monkeypatch.chdir(workdir)
    words = shlex.split(example.text)
    assert words[0] in ("studio", ".venv/bin/studio"), example
    try:
        rc = main(words[1:])
    except SystemExit as exc:  # --help
        rc = exc.code
    out = capsys.readouterr()
    assert rc == 0, f"{example.id}: {example.text}: exit {rc}\n{out.err[-2000:]}"
    for flag in ("--out", "--overlay"):
        if flag in words:
            target = words[words.index(flag) + 1]
            assert (workdir / target).exists(), f"{example.id}: {target} not written"


@pytest.mark.slow
def test_the_docs_build_strictly(tmp_path) -> None:
    mkdocs = Path(sys.executable).with_name("mkdocs")  # the docs extra (bootstrap.sh --test)
    r = subprocess.run([str(mkdocs), "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "site" / "cli" / "index.html").is_file()
