"""The shell and Python examples of ``README.md`` and ``docs/``, as tests run them
(``tests/unit/test_docs.py``, ``tests/integration/test_docs_examples.py``).

Every fenced block in ``sh``, ``bash`` or ``python`` is an example, run from a scratch
folder that looks like the repository root (``configs/``, ``tools/``, ``deploy/`` and
``.venv`` linked in, ``gcf-mesh`` on the ``PATH``). An HTML comment on the line just before
the fence says how, items separated by ``;``::

    <!-- docs-test: unit -->                       the default: the fast tier runs it
    <!-- docs-test: integration -->                it starts a mesh: the integration tier
    <!-- docs-test: skip: REASON -->               not runnable here (another machine, an app)
    <!-- docs-test: exit=2 -->                     the exit code the block ends with
    <!-- docs-test: replace OLD => NEW -->         a short form: OLD (which must be in the
                                                   block) becomes NEW before it runs

The same block on two pages (the README's tour is also *Getting started*'s) runs once.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGES = (ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")))
LANGUAGES = {"sh": "bash", "bash": "bash", "python": "python"}
MAX_SKIPPED = 12
"""Blocks that cannot run here (another machine, the Foxglove app, rviz2 or a ROS 2 base, a
long study): kept few."""

_FENCE = re.compile(r"^(\s*)```(\w*)\s*$")
_DIRECTIVE = re.compile(r"^\s*<!--\s*docs-test:\s*(.*?)\s*-->\s*$")


@dataclass
class Example:
    page: str
    line: int
    language: str
    code: str
    tier: str = "unit"
    reason: str = ""
    exit: int = 0
    replacements: list[tuple[str, str]] = field(default_factory=list)

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}"

    def runnable_code(self) -> str:
        code = self.code
        for old, new in self.replacements:
            if old not in code:
                raise AssertionError(f"{self.id}: replace {old!r}: not in the block")
            code = code.replace(old, new)
        return code


def _directive(text: str, ex: Example) -> None:
    for item in (i.strip() for i in text.split(";")):
        if item in ("unit", "integration"):
            ex.tier = item
        elif item.startswith("skip:"):
            ex.tier, ex.reason = "skip", item[len("skip:") :].strip()
            if not ex.reason:
                raise AssertionError(f"{ex.id}: a skip needs a reason")
        elif item.startswith("exit="):
            ex.exit = int(item[len("exit=") :])
        elif item.startswith("replace "):
            old, sep, new = item[len("replace ") :].partition(" => ")
            if not sep:
                raise AssertionError(f"{ex.id}: expected 'replace OLD => NEW', got {item!r}")
            ex.replacements.append((old, new))
        else:
            raise AssertionError(f"{ex.id}: unknown docs-test item {item!r}")


def examples() -> list[Example]:
    """Every example of every page, in page order (duplicates dropped: the first counts)."""
    out: list[Example] = []
    seen: set[tuple[str, str, str]] = set()
    for path in PAGES:
        lines = path.read_text().splitlines()
        page = path.relative_to(ROOT).as_posix()
        i = 0
        while i < len(lines):
            m = _FENCE.match(lines[i])
            if not m:
                i += 1
                continue
            indent, lang = m.group(1), m.group(2)
            j = i + 1
            while j < len(lines) and lines[j].strip() != "```":
                j += 1
            body = "\n".join(
                ln[len(indent) :] if ln.startswith(indent) else ln for ln in lines[i + 1 : j]
            )
            if lang in LANGUAGES:
                ex = Example(page, i + 1, LANGUAGES[lang], body + "\n")
                before = lines[i - 1] if i > 0 else ""
                d = _DIRECTIVE.match(before)
                if d:
                    _directive(d.group(1), ex)
                key = (ex.language, ex.runnable_code(), "")
                if key not in seen:
                    seen.add(key)
                    out.append(ex)
            elif i > 0 and _DIRECTIVE.match(lines[i - 1]):
                raise AssertionError(f"{page}:{i + 1}: a docs-test comment on a {lang!r} block")
            i = j + 1
    return out


def workspace(folder: Path) -> dict[str, str]:
    """Make ``folder`` look like the repository root; the environment to run examples in."""
    for name in ("configs", "tools", "deploy"):
        (folder / name).symlink_to(ROOT / name)
    venv = Path(sys.executable).parent.parent
    (folder / ".venv").symlink_to(venv)
    (folder / "runs").mkdir()
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["MPLBACKEND"] = "Agg"
    env.pop("PYTEST_CURRENT_TEST", None)
    return env


def run(ex: Example, folder: Path, env: dict[str, str], timeout: float = 240) -> None:
    """Run ``ex`` in ``folder``; fail with its output unless it exits as the page says."""
    code = ex.runnable_code()
    if ex.language == "bash":
        argv = ["bash", "-e", "-o", "pipefail", "-c", code]
    else:
        argv = [sys.executable, "-c", code]
    done = subprocess.run(
        argv, cwd=folder, env=env, capture_output=True, text=True, timeout=timeout
    )
    if done.returncode != ex.exit:
        raise AssertionError(
            f"{ex.id}: exit {done.returncode}, the page expects {ex.exit}\n--- code\n{code}"
            f"--- stdout\n{done.stdout[-3000:]}\n--- stderr\n{done.stderr[-3000:]}"
        )
