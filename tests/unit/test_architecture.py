"""The core is pure: no zenoh, no clock, no file or network I/O; imports point one way."""

from __future__ import annotations

import ast
import re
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


def test_every_error_raised_on_purpose_is_a_gcf_mesh_error() -> None:
    """Every public exception class the package defines derives from ``GcfMeshError``
    (checked on the source: a class whose bases name an exception), so ``except
    GcfMeshError`` catches what gcf-mesh raises on purpose. Private ones (``_TooDeep``) are
    control flow inside one module and never escape it."""
    import builtins

    from gcf_mesh.errors import GcfMeshError

    builtin_errors = {
        name for name, value in vars(builtins).items()
        if isinstance(value, type) and issubclass(value, BaseException)
    }  # fmt: skip
    errors: dict[str, tuple[Path, list[str]]] = {}
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                bases = [ast.unparse(b).rsplit(".", 1)[-1] for b in node.bases]
                errors[node.name] = (path, bases)

    def is_ours(name: str, seen: frozenset[str] = frozenset()) -> bool:
        if name == "GcfMeshError":
            return True
        _, bases = errors.get(name, (None, []))
        return any(b not in seen and is_ours(b, seen | {name}) for b in bases)

    def is_exception(name: str) -> bool:
        _, bases = errors.get(name, (None, []))
        return name in builtin_errors or any(is_exception(b) for b in bases)

    exceptions = {n: p for n, (p, _) in errors.items() if n != "GcfMeshError" and is_exception(n)}
    assert {"ScenarioError", "StudyError", "ClusterError", "WireError"} <= exceptions.keys()
    strays = {n: str(p.relative_to(PACKAGE)) for n, p in exceptions.items() if not is_ours(n)}
    assert strays == {}
    from gcf_mesh.sweep import ClusterError, StudyError

    assert issubclass(ClusterError, StudyError) and issubclass(StudyError, GcfMeshError)


def test_exit_codes_are_defined_in_one_place() -> None:
    """No module but ``errors.py`` spells an exit code as a number (``return 3``,
    ``SystemExit(2)``, ``typer.Exit(130)``)."""
    found = []
    for p in PACKAGE.rglob("*.py"):
        if p.name == "errors.py":
            continue
        for n in ast.walk(ast.parse(p.read_text())):
            call = isinstance(n, ast.Call) and getattr(n.func, "attr", getattr(n.func, "id", ""))
            if call in ("Exit", "SystemExit", "exit") and any(
                isinstance(a, ast.Constant) and isinstance(a.value, int) and a.value for a in n.args
            ):
                found.append(f"{p.name}:{n.lineno}")
    assert found == []


def test_the_repository_cites_only_documents_it_holds() -> None:
    """A clone is self-contained: nothing points into the workspace's ``shared/`` folder,
    and every ``docs/...`` path cited exists."""
    root = PACKAGE.parent
    texts = [root / "README.md", *PACKAGE.rglob("*.py"), *(root / "tools").glob("*.py")]
    for path in texts:
        text = path.read_text()
        assert "shared/" not in text, path
        for cited in re.findall(r"docs/[\w./-]+\.md", text):
            assert (root / cited).exists(), f"{path.name} cites {cited}"


def test_recording_and_analysis_do_not_import_each_other() -> None:
    """Measurement is its own room (``measurement.py``) that both use: recording never
    imports analysis, and neither does the measurement itself."""
    for path in [*(PACKAGE / "recording").glob("*.py"), PACKAGE / "measurement.py"]:
        assert not any(m.startswith("gcf_mesh.analysis") for m in _imports(path)), path.name


def test_tools_reach_the_package_as_users_do() -> None:
    """Issue 25, item 5: a tool imports the installed package, never the tests (a benchmark
    that needed a test's helper broke whenever the test changed) and never edits
    ``sys.path`` to find either."""
    tools = sorted((PACKAGE.parent / "tools").glob("*.py"))
    assert tools
    for path in tools:
        assert not any(m == "tests" or m.startswith("tests.") for m in _imports(path)), path.name
        assert "sys.path.insert" not in path.read_text(), path.name
        assert "sys.path.append" not in path.read_text(), path.name


PRIVATE_STILL_USED = {
    ("netem/streams.py", "numba.np.random._constants"),
    ("netem/link.py", "_blake2"),
    ("recording/recorder.py", "_Writer__chunk_indices"),
    ("sweep/cluster.py", "resource_tracker._resource_tracker"),
    ("sweep/cluster.py", "_stop"),
}
"""Other projects' private names the package still reads, each to be replaced (issue 25,
item 4: a counter-based generator of our own for numba's ziggurat tables, a chunk index
of our own for mcap's, the resource tracker ended without its ``_stop``). This list may
only shrink."""


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_uses(path: Path) -> set[str]:
    """What ``path`` reaches of other packages' private names: a private module imported
    (``from _blake2 import``, ``from numba.np.random import _constants``), an attribute
    ``x._name`` of a name imported from another package, ``getattr(x, "_name")``."""
    tree = ast.parse(path.read_text())
    foreign: set[str] = set()
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if not alias.name.startswith("gcf_mesh"):
                    foreign.add((alias.asname or alias.name).split(".")[0])
                    if any(_private(p) for p in alias.name.split(".")):
                        found.add(alias.name)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("gcf_mesh"):
                continue
            if any(_private(p) for p in node.module.split(".")):
                found.add(node.module)
            for alias in node.names:
                foreign.add(alias.asname or alias.name)
                if _private(alias.name):
                    found.add(f"{node.module}.{alias.name}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id in foreign:
                found.add(ast.unparse(node))
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in ("getattr", "setattr", "hasattr")
            and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant)
            and isinstance(node.args[1].value, str)
            and _private(node.args[1].value)
        ):
            found.add(node.args[1].value)
    return found


def test_no_private_name_of_another_project_is_read_beyond_the_known_few() -> None:
    """Issue 25, item 4: a private name of another project can change in any of its minor
    releases. None is read but those :data:`PRIVATE_STILL_USED` lists (and each of those
    is still read: a replaced one leaves the list)."""
    used = {
        (path.relative_to(PACKAGE).as_posix(), name)
        for path in sorted(PACKAGE.rglob("*.py"))
        for name in _private_uses(path)
    }
    assert used == PRIVATE_STILL_USED
