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


SCENARIO_TYPES = {"Scenario", "PfcScenario", "RunSpec"}


def _isinstance_of_scenario_types(path: Path) -> list[int]:
    """Lines of ``path`` that call ``isinstance(x, T)`` with a scenario type ``T``."""
    lines = []
    for n in ast.walk(ast.parse(path.read_text())):
        if not (isinstance(n, ast.Call) and isinstance(n.func, ast.Name)):
            continue
        if n.func.id != "isinstance" or len(n.args) != 2:
            continue
        types = n.args[1].elts if isinstance(n.args[1], ast.Tuple) else [n.args[1]]
        if any(isinstance(t, ast.Name) and t.id in SCENARIO_TYPES for t in types):
            lines.append(n.lineno)
    return lines


def test_only_the_laws_ask_what_type_a_scenario_is() -> None:
    """Everything outside ``gcf_mesh/laws/`` goes through the registry (``law_of``,
    ``formation``): a new law needs no change there."""
    found = {
        p.relative_to(PACKAGE).as_posix(): lines
        for p in PACKAGE.rglob("*.py")
        if not p.relative_to(PACKAGE).as_posix().startswith("laws/")
        and (lines := _isinstance_of_scenario_types(p))
    }
    assert found == {}


def test_laws_do_not_import_each_other() -> None:
    """A law's folder uses the shared layers (``laws/base.py``, ``laws/formation.py``, the
    core, the scenario), never another law's folder: it can be added or removed alone."""
    laws = PACKAGE / "laws"
    folders = {p.name for p in laws.iterdir() if (p / "__init__.py").exists()}
    for folder in folders:
        for path in (laws / folder).glob("*.py"):
            for module in _imports(path):
                parts = module.split(".")
                if parts[:2] == ["gcf_mesh", "laws"] and len(parts) > 2 and parts[2] in folders:
                    assert parts[2] == folder, f"{path.name} imports {module}"
