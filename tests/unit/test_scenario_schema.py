"""The JSON Schema of scenario files: generated from the validator's declarations, shipped
in the package as that generator makes it, named by every shipped config's first line,
accepting every file the validator accepts and refusing, where a schema can say it, what
the validator refuses (a type, a bound, a choice, an unknown or missing key)."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import parse_scenario
from gcf_mesh.scenario_fields import corpus
from gcf_mesh.scenario_schema import SCHEMA_FILE, SCHEMA_LINE, schema_text

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
FIG12 = ROOT / "configs" / "fig12_grouped.yaml"


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft7Validator:
    schema = json.loads(SCHEMA_FILE.read_text())
    jsonschema.Draft7Validator.check_schema(schema)
    return jsonschema.Draft7Validator(schema)


def as_json(data: Any) -> Any:
    """``data`` as an editor's YAML language server sees it: JSON's types (keys strings)."""
    return json.loads(json.dumps(data))


def test_the_shipped_schema_is_what_the_generator_makes() -> None:
    assert SCHEMA_FILE.read_text() == schema_text()


def test_gcf_mesh_schema_prints_the_shipped_file() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "schema"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout == SCHEMA_FILE.read_text()
    where = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "schema", "--path"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert Path(where.stdout.strip()) == SCHEMA_FILE and SCHEMA_FILE.is_file()


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_shipped_config_names_the_schema_and_passes_it(
    path: Path, validator: jsonschema.Draft7Validator
) -> None:
    first = path.read_text().splitlines()[0]
    assert first.startswith(SCHEMA_LINE), first
    target = first[len(SCHEMA_LINE) :]
    assert not Path(target).is_absolute()  # a clone anywhere: relative to the file
    assert (path.parent / target).resolve() == SCHEMA_FILE
    errors = list(validator.iter_errors(as_json(yaml.safe_load(path.read_text()))))
    assert errors == [], [e.message for e in errors]


def test_whatever_the_validator_accepts_the_schema_accepts(
    validator: jsonschema.Draft7Validator,
) -> None:
    """Every file of the corpus the schema is traced from (every optional section, every
    law): the schema is never stricter than ``gcf-mesh validate``."""
    for label, _, data in corpus():
        parse_scenario(yaml.safe_dump(data), label)
        errors = list(validator.iter_errors(as_json(data)))
        assert errors == [], (label, [e.message for e in errors])


def _set(data: dict[str, Any], path: tuple[Any, ...], value: Any) -> None:
    node: Any = data
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()

# (what is wrong, where it is changed, the new value, the path the schema's error names)
MALFORMED = [
    ("a misspelt key", ("convergence", "tolrance"), 0.1, ("convergence",)),
    ("an unknown section", ("controler",), {"law": "gcf"}, ()),
    ("an unknown gain", ("controller", "gains", "k_z"), 1.0, ("controller", "gains")),
    ("a string for a number", ("time", "dt"), "fast", ("time", "dt")),
    ("dt beyond its bound", ("time", "dt"), 20.0, ("time", "dt")),
    ("a zero speed limit", ("robots", 0, "v_max"), 0, ("robots", 0, "v_max")),
    ("a negative seed", ("seed",), -1, ("seed",)),
    ("a string for an id", ("robots", 1, "id"), "2", ("robots", 1, "id")),
    ("a pose of two numbers", ("robots", 2, "pose"), [0.0, 1.0], ("robots", 2, "pose")),
    ("a coordinate too far", ("robots", 2, "pose"), [2e6, 0.0, 0.0], ("robots", 2, "pose", 0)),
    ("no such topology", ("topology", "mode"), "ring", ("topology", "mode")),
    ("no such shape", ("groups", 0, "formation", "shape"), "blob",
     ("groups", 0, "formation", "shape")),
    ("a name starting with -", ("name",), "-x", ("name",)),
    ("a missing tolerance", ("convergence", "tolerance"), _DELETE, ("convergence",)),
    ("no robots", ("robots",), _DELETE, ()),
    ("a loss above 1", ("network",), {"default": {"loss": 1.5}}, ("network", "default", "loss")),
    ("yes for a boolean", ("leader", "path"), {"type": "waypoints", "points": [[1, 0]],
                                               "loop": "yes"}, ("leader", "path", "loop")),
]  # fmt: skip


@pytest.mark.parametrize(
    ("change", "value", "where"),
    [m[1:] for m in MALFORMED],
    ids=[m[0] for m in MALFORMED],
)
def test_what_the_validator_refuses_the_schema_refuses_too(
    change: tuple[Any, ...],
    value: Any,
    where: tuple[Any, ...],
    validator: jsonschema.Draft7Validator,
) -> None:
    data = yaml.safe_load(FIG12.read_text())
    bad = copy.deepcopy(data)
    _set(bad, change, value)
    with pytest.raises(ScenarioError):
        parse_scenario(yaml.safe_dump(bad), "bad.yaml")
    assert list(validator.iter_errors(as_json(data))) == []
    errors = list(validator.iter_errors(as_json(bad)))
    assert any(tuple(e.absolute_path) == where for e in errors), [
        (list(e.absolute_path), e.message) for e in errors
    ]


def test_a_bound_that_is_another_fields_value_is_left_to_the_validator(
    validator: jsonschema.Draft7Validator,
) -> None:
    """``max_age >= time.dt`` is no constant: the schema lets it pass, the validator not."""
    data = yaml.safe_load(FIG12.read_text())
    data["controller"]["max_age"] = 0.01  # < dt 0.05
    with pytest.raises(ScenarioError, match="max_age"):
        parse_scenario(yaml.safe_dump(data), "bad.yaml")
    assert list(validator.iter_errors(as_json(data))) == []
