"""The documentation cannot rot: the site builds with ``mkdocs build --strict`` (a broken
link, anchor or missing page fails), the scenario field reference is what the validator
declares, the README stays a short guide, and every shell and Python example of the README
and ``docs/`` runs (``tests/docs_examples.py`` says how; the ones that start a mesh are in
``tests/integration/test_docs_examples.py``)."""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from gcf_mesh.laws import load_scenario
from gcf_mesh.laws.gcf.simulate import simulate
from gcf_mesh.recording.simulated import record_simulation
from tests import docs_examples as dx

ROOT = dx.ROOT
EXAMPLES = dx.examples()
UNIT = [e for e in EXAMPLES if e.tier == "unit"]


def test_the_site_builds_strict(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=240,
        env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert done.returncode == 0, done.stderr[-4000:]
    assert (tmp_path / "site" / "scenario-reference" / "index.html").exists()
    api = (tmp_path / "site" / "notebooks" / "index.html").read_text()
    assert 'id="gcf_mesh.api.read_recording"' in api  # mkdocstrings rendered the API
    assert ":class:" not in api and ":meth:" not in api  # the hook turned the roles to code


def test_the_scenario_reference_is_what_the_validator_declares() -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "scenario_reference.py"), "--check"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_readme_is_a_short_guide_with_the_two_commands() -> None:
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 300
    # .ci/run runs the second; both stay exactly as a newcomer copies them.
    assert lines[13] == (
        "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && "
        ".venv/bin/gcf-mesh up configs/fig08_triangle_column.yaml"
    )
    assert lines[16] == (
        "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && "
        ".venv/bin/python -m pytest"
    )
    text = "\n".join(lines)
    for page in ("simulating", "distributed", "recordings", "notebooks", "joining"):
        assert f"(docs/{page}.md)" in text  # the tour's five tasks lead into the site


def test_the_examples_that_cannot_run_here_are_few_and_say_why() -> None:
    skipped = [e for e in EXAMPLES if e.tier == "skip"]
    assert all(e.reason for e in skipped)
    assert len(skipped) <= dx.MAX_SKIPPED, [e.id for e in skipped]
    assert len(UNIT) >= 10


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, dict[str, str]]]:
    """A scratch repository root with ``runs/fig08.mcap``: Fig. 8's simulated run recorded as
    the supervisor records a run (the examples that read a recording read this one)."""
    folder = tmp_path_factory.mktemp("docs")
    env = dx.workspace(folder)
    _record_fig08(folder / "runs" / "fig08.mcap")
    yield folder, env


def _record_fig08(path: Path) -> None:
    """What ``gcf-mesh sim configs/fig08_triangle_column.yaml --record PATH`` writes."""
    s = load_scenario(ROOT / "configs" / "fig08_triangle_column.yaml")
    record_simulation(simulate(s), path)


@pytest.mark.parametrize("example", UNIT, ids=[e.id for e in UNIT])
def test_the_example_runs(example: dx.Example, workspace: tuple[Path, dict[str, str]]) -> None:
    folder, env = workspace
    dx.run(example, folder, env)


def test_getting_started_holds_the_readmes_tour() -> None:
    """The tour is on both pages (the README's links lead into the site): the same text."""
    readme = (ROOT / "README.md").read_text()
    tour = readme[readme.index("## A five-minute tour") : readme.index("## What else is in it")]
    page = (ROOT / "docs" / "getting-started.md").read_text()
    assert tour.replace("](docs/", "](") in page


# Paths the pages name that are not in a clone: made by a script (make-secrets.sh writes
# deploy/secrets/), or an example of a name.
NOT_IN_A_CLONE = {"deploy/secrets", "tests/unit/test_x.py"}
_REPO_PATH = re.compile(r"(?<![\w/.])((?:configs|tools|tests|deploy|gcf_mesh|docs)/[\w./@-]*\w)")


def test_the_pages_cite_only_what_the_repository_holds() -> None:
    """Every file or folder of the repository the README and the pages name exists, and
    nothing points outside the clone (the workspace's ``shared/`` folder)."""
    missing = []
    for page in dx.PAGES:
        text = page.read_text()
        assert "shared/" not in text, page
        for cited in {m.group(1).rstrip(".") for m in _REPO_PATH.finditer(text)}:
            if cited not in NOT_IN_A_CLONE and not (ROOT / cited).exists():
                missing.append(f"{page.relative_to(ROOT)}: {cited}")
    assert missing == []
