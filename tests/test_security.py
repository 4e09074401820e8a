"""Security defaults: no code execution from user data anywhere in the package, and the
dashboard listens on this machine only unless told otherwise (and then says so).

The source scan parses every ``studio/**/*.py`` (the AST, so ``model.eval()`` is not the
builtin ``eval`` and a comment is not a call) and fails on: pickle-family deserialisation,
builtin ``eval``/``exec``/``compile``, unsafe YAML loading, ``torch.load`` without
``weights_only=True``, ``numpy.load(allow_pickle=True)``, and shell command lines.
"""

from __future__ import annotations

import ast
import socket
import time
from pathlib import Path
from urllib.parse import urlsplit

import pytest

from tests.conftest import REPO
from tests.serving import ServeProcess

PICKLE_MODULES = {"pickle", "cPickle", "_pickle", "dill", "cloudpickle", "shelve", "marshal",
                  "joblib"}
#: Names of those modules that only describe errors (catching them is fine).
HARMLESS = {"UnpicklingError", "PicklingError", "PickleError"}
UNSAFE_YAML = {"yaml.load", "yaml.load_all", "yaml.unsafe_load", "yaml.unsafe_load_all",
               "yaml.full_load", "yaml.full_load_all"}
UNSAFE_YAML_NAMES = {"yaml.Loader", "yaml.UnsafeLoader", "yaml.FullLoader", "yaml.CLoader",
                     "yaml.UnsafeConstructor", "yaml.FullConstructor"}
SHELL_CALLS = {"os.system", "os.popen", "subprocess.getoutput", "subprocess.getstatusoutput"}


class _Scanner(ast.NodeVisitor):
    """Collect (line, problem) findings of one module."""

    def __init__(self) -> None:
        self.alias: dict[str, str] = {}
        self.findings: list[tuple[int, str]] = []

    def _dotted(self, node: ast.AST) -> str | None:
        """``np.load`` -> ``numpy.load`` (imports resolved), or None."""
        if isinstance(node, ast.Name):
            return self.alias.get(node.id, node.id)
        if isinstance(node, ast.Attribute):
            base = self._dotted(node.value)
            return f"{base}.{node.attr}" if base else None
        return None

    def _flag(self, node: ast.AST, problem: str) -> None:
        self.findings.append((getattr(node, "lineno", 0), problem))

    def visit_Import(self, node: ast.Import) -> None:
        for a in node.names:
            self.alias[(a.asname or a.name).split(".")[0]] = a.name.split(".")[0] \
                if a.asname is None else a.name
        self.generic_visit(node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        mod = node.module or ""
        for a in node.names:
            self.alias[a.asname or a.name] = f"{mod}.{a.name}"
            if mod.split(".")[0] in PICKLE_MODULES and a.name not in HARMLESS:
                self._flag(node, f"from {mod} import {a.name}")
        self.generic_visit(node)

    def visit_Attribute(self, node: ast.Attribute) -> None:
        name = self._dotted(node) or ""
        head = name.split(".")[0]
        if head in PICKLE_MODULES and node.attr not in HARMLESS and name.count(".") == 1:
            self._flag(node, f"{name} (deserialises arbitrary objects)")
        if name in UNSAFE_YAML_NAMES:
            self._flag(node, f"{name} (constructs arbitrary Python objects)")
        self.generic_visit(node)

    def visit_Call(self, node: ast.Call) -> None:
        name = self._dotted(node.func) or ""
        kw = {k.arg: k.value for k in node.keywords if k.arg}
        const = {k: v.value for k, v in kw.items() if isinstance(v, ast.Constant)}
        if isinstance(node.func, ast.Name) and node.func.id in ("eval", "exec", "compile") \
                and node.func.id not in self.alias:
            self._flag(node, f"builtin {node.func.id}()")
        if name in UNSAFE_YAML:
            loader = self._dotted(kw["Loader"]) if "Loader" in kw else None
            if name != "yaml.load" or not loader or not loader.endswith("SafeLoader"):
                self._flag(node, f"{name} without Loader=yaml.SafeLoader")
        if name == "torch.load" and const.get("weights_only") is not True:
            self._flag(node, "torch.load without weights_only=True")
        if name in ("numpy.load", "torch.serialization.load") and const.get("allow_pickle"):
            self._flag(node, f"{name}(allow_pickle=True)")
        if name.startswith("subprocess.") and const.get("shell"):
            self._flag(node, f"{name}(shell=True)")
        if name in SHELL_CALLS:
            self._flag(node, f"{name} (runs a shell command line)")
        self.generic_visit(node)


def scan_source(text: str) -> list[tuple[int, str]]:
    """Findings of one module's source text."""
    s = _Scanner()
    s.visit(ast.parse(text))
    return s.findings


BAD = {
    "import pickle\npickle.loads(data)": "pickle.loads",
    "import pickle as p\np.load(f)": "pickle.load",
    "from pickle import loads\nloads(b)": "from pickle import loads",
    "import dill\ndill.load(f)": "dill.load",
    "eval(text)": "builtin eval",
    "exec(code)": "builtin exec",
    "import yaml\nyaml.load(text)": "without Loader",
    "import yaml\nyaml.load(text, Loader=yaml.Loader)": "yaml.Loader",
    "import yaml\nyaml.unsafe_load(text)": "yaml.unsafe_load",
    "import yaml\nyaml.full_load(text)": "yaml.full_load",
    "import torch\ntorch.load(p)": "weights_only",
    "import torch\ntorch.load(p, weights_only=False)": "weights_only",
    "from torch import load\nload(p)": "weights_only",
    "import numpy as np\nnp.load(p, allow_pickle=True)": "allow_pickle",
    "import subprocess\nsubprocess.run(cmd, shell=True)": "shell=True",
    "import os\nos.system(cmd)": "os.system",
}
GOOD = [
    "import yaml\nyaml.safe_load(text)",
    "import yaml\nyaml.load(text, Loader=yaml.SafeLoader)",
    "class L(yaml.SafeLoader):\n    pass",
    "import torch\ntorch.load(p, map_location='cpu', weights_only=True)",
    "model.eval()",
    "import pickle\ntry:\n    f()\nexcept pickle.UnpicklingError:\n    pass",
    "import numpy as np\nnp.load(p)",
    "import subprocess\nsubprocess.run([sys.executable, '-m', 'studio'])",
    "# eval(x) in a comment\ns = 'pickle.loads(x) in a string'",
]


@pytest.mark.parametrize("code,needle", BAD.items())
def test_scanner_finds_each_unsafe_pattern(code: str, needle: str) -> None:
    findings = scan_source(code)
    assert any(needle in p for _, p in findings), findings


@pytest.mark.parametrize("code", GOOD)
def test_scanner_accepts_safe_code(code: str) -> None:
    assert scan_source(code) == []


def test_package_source_has_no_unsafe_deserialisation_or_eval() -> None:
    files = sorted((REPO / "studio").rglob("*.py"))
    assert len(files) > 30
    found = [f"{f.relative_to(REPO)}:{line}: {problem}" for f in files
             for line, problem in scan_source(f.read_text(encoding="utf-8"))]
    assert not found, "\n".join(found)


# ----------------------------------------------------------------------------------------------
# studio serve: where it listens

def _listening(port: int) -> set[str]:
    """IPv4/IPv6 addresses with a listening TCP socket on ``port`` (from /proc/net/tcp*)."""
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for row in Path(table).read_text().splitlines()[1:]:
            local, state = row.split()[1], row.split()[3]
            addr, _, p = local.partition(":")
            if state != "0A" or int(p, 16) != port:
                continue
            if len(addr) == 8:
                out.add(socket.inet_ntop(socket.AF_INET, bytes.fromhex(addr)[::-1]))
            else:
                raw = b"".join(bytes.fromhex(addr[i:i + 8])[::-1] for i in range(0, 32, 8))
                out.add(socket.inet_ntop(socket.AF_INET6, raw))
    return out


def _start_serve(scene: Path, lib: Path, extra: list[str]) -> ServeProcess:
    """``studio serve`` of one small scene with the analytic Q."""
    return ServeProcess([str(scene), "--footprints", str(lib), "--max-side", "160",
                         "--quality", "analytic", *extra])


@pytest.mark.slow
def test_serve_listens_on_loopback_by_default_and_warns_when_exposed(tmp_path: Path) -> None:
    from studio.app.demo_scene import write_demo_scene
    from studio.footprints import default_library_dir

    scene = write_demo_scene(tmp_path / "scene", 160, 120)
    procs = {"default": _start_serve(scene, default_library_dir(), []),
             "exposed": _start_serve(scene, default_library_dir(), ["--host", "0.0.0.0"])}
    try:
        ports = {k: urlsplit(p.wait_url(90)).port for k, p in procs.items()}
        addrs = {k: _listening(port) for k, port in ports.items()}
        time.sleep(0.5)
        out = {k: p.drain() for k, p in procs.items()}  # with the rest of the start-up output
        assert addrs["default"] == {"127.0.0.1"}, addrs
        assert addrs["exposed"] == {"0.0.0.0"}, addrs
        assert not any("warning" in line for line in out["default"]), out["default"]
        warning = [line for line in out["exposed"] if "warning: listening on 0.0.0.0" in line]
        assert warning and "upload files and overwrite footprint files" in warning[0]
    finally:
        for p in procs.values():
            p.stop()
