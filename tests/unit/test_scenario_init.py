"""``gcf-mesh init``: what it writes is commented, loads with the project's own loader (every
bound and the feasibility check), passes the JSON Schema, and runs; it never overwrites a
file unless told to, and a bad value is exit 2 naming the option, with nothing written."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import jsonschema
import pytest
import yaml

from gcf_mesh.laws import formation, load_scenario
from gcf_mesh.scenario_init import figures
from gcf_mesh.scenario_schema import SCHEMA_FILE, SCHEMA_LINE
from tests.cli_in_process import gcf_mesh

ROOT = Path(__file__).resolve().parents[2]


def init(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return gcf_mesh("init", *args, cwd=cwd)


def schema_errors(path: Path) -> list[str]:
    schema = json.loads(SCHEMA_FILE.read_text())
    data = json.loads(json.dumps(yaml.safe_load(path.read_text())))
    return [e.message for e in jsonschema.Draft7Validator(schema).iter_errors(data)]


def named_schema(path: Path) -> Path:
    """The schema file ``path``'s first line names, as an editor resolves it."""
    first = path.read_text().splitlines()[0]
    assert first.startswith(SCHEMA_LINE), first
    return (path.parent / first[len(SCHEMA_LINE) :]).resolve()


def test_the_figures_are_the_papers() -> None:
    assert figures() == {
        8: "fig08_triangle_column.yaml",
        9: "fig09_triangle.yaml",
        10: "fig10_rectangle.yaml",
        11: "fig11_flat.yaml",
        12: "fig12_grouped.yaml",
        13: "fig13_spiral_pfc.yaml",
        14: "fig14_spiral_gcf.yaml",
    }


@pytest.mark.parametrize("figure", sorted(figures()))
def test_a_figure_is_the_shipped_file_naming_the_schema(figure: int, tmp_path: Path) -> None:
    out = tmp_path / "fig.yaml"
    done = init(str(out), "--figure", str(figure))
    assert done.returncode == 0, done.stderr
    shipped = (ROOT / "configs" / figures()[figure]).read_text().splitlines()
    written = out.read_text().splitlines()
    assert written[2:] == shipped[1:]  # the figure's own comments kept, under two new lines
    assert written[1] == f"# gcf-mesh init --figure {figure}: configs/{figures()[figure]}"
    assert named_schema(out) == SCHEMA_FILE
    assert load_scenario(out).name == yaml.safe_load(out.read_text())["name"]
    assert schema_errors(out) == []


def test_a_file_in_the_clone_names_the_schema_by_a_relative_path(tmp_path: Path) -> None:
    out = ROOT / "runs" / f"init-test-{tmp_path.name}.yaml"
    out.parent.mkdir(exist_ok=True)
    try:
        assert init(str(out), "--figure", "8").returncode == 0
        first = out.read_text().splitlines()[0]
        assert first == f"{SCHEMA_LINE}../gcf_mesh/schemas/scenario.schema.json"
    finally:
        out.unlink(missing_ok=True)


TEAMS = [
    ("12", "3", "wedge", "gcf", "circle"),
    ("9", "1", "triangle", "kanayama", "line"),
    ("7", "1", "column", "lpsi", "circle"),
    ("6", "6", "line", "gcf", "circle"),  # groups of one robot: leaders only
    # Wide: the turn is gentler, so that the slot nearest its centre is not crawling (at
    # 0.05 rad/s, robot 19 of the wedges took 64 s; the spirals never converged in 40 s).
    ("20", "4", "wedge", "gcf", "circle"),
    ("20", "4", "spiral", "kanayama", "circle"),
]


@pytest.mark.parametrize(("robots", "groups", "shape", "law", "path"), TEAMS)
def test_a_team_is_commented_valid_feasible_and_converges(
    robots: str, groups: str, shape: str, law: str, path: str, tmp_path: Path
) -> None:
    out = tmp_path / "my team.yaml"
    done = init(str(out), "--robots", robots, "--groups", groups, "--shape", shape,
                "--law", law, "--path", path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [
        f"{out}: scenario 'my-team', {robots} robots, {law} law",
        f"run it: gcf-mesh sim '{out}' --plot 'my team.png', or gcf-mesh up '{out}'",
    ]
    spec = load_scenario(out)  # every bound and the feasibility check (feasibility: error)
    f = formation(spec)
    assert f is not None and spec.law == law
    assert len(spec.robots) == int(robots) and len(f.groups) == int(groups)
    assert all(g.shape == shape for g in f.groups) and f.path_leader == 1
    assert yaml.safe_load(out.read_text())["leader"]["path"]["type"] == path
    comments = [line for line in out.read_text().splitlines() if "#" in line]
    assert len(comments) >= 15  # every section says what it is and its units
    assert named_schema(out) == SCHEMA_FILE and schema_errors(out) == []
    sim = gcf_mesh("sim", str(out), "--json")
    assert sim.returncode == 0, sim.stdout[-2000:] + sim.stderr  # converged


def test_a_wide_team_turns_slowly_enough_to_be_feasible(tmp_path: Path) -> None:
    """1,000 robots in 50 groups: at the paper's 0.05 rad/s the outermost slots would need
    30 m/s; init gives the circle the turn every slot can keep up with."""
    out = tmp_path / "wide.yaml"
    done = init(str(out), "--robots", "1000", "--groups", "50")
    assert done.returncode == 0, done.stderr
    omega = yaml.safe_load(out.read_text())["leader"]["path"]["omega"]
    assert 0 < omega < 0.05
    assert len(load_scenario(out).robots) == 1000


def test_an_existing_file_is_kept_unless_force(tmp_path: Path) -> None:
    out = tmp_path / "mine.yaml"
    out.write_text("my own work\n")
    done = init(str(out), "--robots", "5")
    assert done.returncode == 2
    assert done.stderr == f"gcf-mesh: error: {out}: exists; --force overwrites it\n"
    assert out.read_text() == "my own work\n"
    assert init(str(out), "--robots", "5", "--force").returncode == 0
    assert len(load_scenario(out).robots) == 5


BAD = [
    (["--robots", "1"], "--robots: expected from 2 to 1000, got 1"),
    (["--robots", "1001"], "--robots: expected from 2 to 1000, got 1001"),
    (["--robots", "4", "--groups", "5"], "--groups: expected from 1 to --robots (4), got 5"),
    (["--shape", "blob"], "--shape: expected one of line, wedge, column, triangle"),
    (["--spacing", "0"], "--spacing: expected metres in (0, 100], got 0"),
    (["--law", "pfc"], "--law: expected one of gcf, kanayama, lpsi, got 'pfc'"),
    (["--path", "goal"], "--path: expected one of circle, line, got 'goal'"),
    (["--name", "-x"], "--name: expected a name that does not start with '-' or '.'"),
    (["--figure", "7"], "--figure: expected one of 8, 9, 10, 11, 12, 13, 14, got 7"),
    (["--figure", "8", "--robots", "5"], "--robots: a team's option; --figure writes"),
    (["--robots", "many"], "Invalid value for '--robots'"),
]


@pytest.mark.parametrize(("args", "message"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_a_bad_value_is_exit_2_naming_the_option(
    args: list[str], message: str, tmp_path: Path
) -> None:
    out = tmp_path / "new.yaml"
    done = init(str(out), *args)
    assert done.returncode == 2
    assert done.stderr.startswith(f"gcf-mesh: error: {message}"), done.stderr
    assert done.stderr.count("\n") == 1  # one line
    assert not out.exists()


def test_a_folder_that_does_not_exist_is_exit_2(tmp_path: Path) -> None:
    out = tmp_path / "no" / "such" / "x.yaml"
    done = init(str(out))
    assert done.returncode == 2
    assert done.stderr.startswith(f"gcf-mesh: error: {out}: cannot write:")


def test_a_folder_is_never_written_over(tmp_path: Path) -> None:
    done = init(str(tmp_path), "--force")
    assert done.returncode == 2
    assert done.stderr == f"gcf-mesh: error: {tmp_path}: cannot write: Is a directory\n"


def test_a_figure_may_be_renamed(tmp_path: Path) -> None:
    out = tmp_path / "lab.yaml"
    assert init(str(out), "--figure", "9", "--name", "lab-run").returncode == 0
    assert load_scenario(out).name == "lab-run"
    assert out.read_text().count("name: lab-run") == 1
