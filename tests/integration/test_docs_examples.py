"""The examples of ``README.md`` and ``docs/`` that start a mesh or a Dask cluster (marked
``<!-- docs-test: integration -->``), run as the pages say, in short forms where marked
(``tests/docs_examples.py``). The README's tour runs in its order: its notebook example then
reads the recording its ``up`` made, not the fast tier's simulated one."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests import docs_examples as dx

pytestmark = pytest.mark.integration

EXAMPLES = dx.examples()
MESH = [e for e in EXAMPLES if e.tier == "integration"]


@pytest.mark.parametrize("example", MESH, ids=[e.id for e in MESH])
def test_the_example_runs(example: dx.Example, tmp_path: Path) -> None:
    env = dx.workspace(tmp_path)
    dx.run(example, tmp_path, env, timeout=280)
    if example.page == "README.md":  # the tour goes on with the recording up made
        notebook = next(e for e in EXAMPLES if e.page == "README.md" and e.language == "python")
        assert (tmp_path / "runs" / "fig08.mcap").exists()
        dx.run(notebook, tmp_path, env)
