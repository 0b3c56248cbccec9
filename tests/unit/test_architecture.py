"""The core is pure: no zenoh, no clock, no file or network I/O; imports point one way."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "gcf_mesh"
CORE = sorted((PACKAGE / "core").glob("*.py"))
FORBIDDEN_MODULES = {
    "zenoh",
    "time",
    "datetime",
    "socket",
    "os",
    "io",
    "pathlib",
    "subprocess",
    "threading",
    "asyncio",
    "signal",
    "mcap",
    "msgpack",
    "yaml",
    "matplotlib",
    "random",
    "logging",
}
FORBIDDEN_CALLS = {"open", "print", "input"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(
                node.module if node.module.startswith("gcf_mesh") else node.module.split(".")[0]
            )
    return out


@pytest.mark.parametrize("path", CORE, ids=lambda p: p.name)
def test_core_module_is_pure(path: Path) -> None:
    imports = _imports(path)
    assert not imports & FORBIDDEN_MODULES, imports & FORBIDDEN_MODULES
    assert all(m.startswith("gcf_mesh.core") for m in imports if m.startswith("gcf_mesh"))
    calls = {
        n.func.id
        for n in ast.walk(ast.parse(path.read_text()))
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
    }
    assert not calls & FORBIDDEN_CALLS


def test_core_modules_exist() -> None:
    names = {p.stem for p in CORE}
    assert {"kinematics", "topology", "formations", "control", "metrics"} <= names


def test_only_the_plot_module_imports_matplotlib() -> None:
    users = {
        p.relative_to(PACKAGE).as_posix()
        for p in PACKAGE.rglob("*.py")
        if "matplotlib" in _imports(p)
    }
    assert users == {"analysis/plots.py"}
