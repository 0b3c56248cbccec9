"""A command line that teaches: ``-h`` everywhere, every option's default shown, flags shown
as flags, the laws' and shapes' names from their registries, examples that run at the end
of every command's help, and shell completion that installs and completes."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main
from typer.core import TyperOption
from typer.testing import CliRunner

from gcf_mesh.cli import app
from gcf_mesh.cli_examples import EXAMPLES, TOUR
from gcf_mesh.core.gains import CONSENSUS_MODES
from gcf_mesh.core.shapes import SHAPES
from gcf_mesh.laws import formation_laws
from tests import docs_examples as dx

ROOT = Path(__file__).resolve().parents[2]
GROUP = typer.main.get_command(app)
COMMANDS: dict[str, typer.main.TyperCommand] = dict(GROUP.commands)  # type: ignore[attr-defined]
GCF_MESH = Path(sys.executable).parent / "gcf-mesh"


def help_of(*args: str) -> str:
    """``gcf-mesh ARGS`` (a help request) as a user sees it, whitespace collapsed (the
    wrapping follows the terminal's width)."""
    result = CliRunner().invoke(app, list(args), prog_name="gcf-mesh")
    assert result.exit_code == 0, result.output
    return " ".join(result.output.split())


def test_the_commands_are_the_ones_this_page_checks() -> None:
    assert {"init", "schema", "validate", "sim", "up", "analyze", "robot"} <= set(COMMANDS)


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_dash_h_is_help_everywhere(command: str | None) -> None:
    args = [] if command is None else [command]
    short = help_of(*args, "-h")
    assert short == help_of(*args, "--help")
    assert short.startswith("Usage: gcf-mesh" + ("" if command is None else f" {command}"))
    assert "-h, --help Show this message and exit." in short


def _help_records(command: str) -> list[tuple[TyperOption, str, str]]:
    cmd = COMMANDS[command]
    ctx = cmd.make_context(command, [], resilient_parsing=True)
    out = []
    for param in cmd.get_params(ctx):
        if isinstance(param, TyperOption) and "--help" not in param.opts:
            record = param.get_help_record(ctx)
            assert record is not None, param.opts
            out.append((param, *record))
    return out


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_option_shows_its_default_and_flags_are_flags(command: str) -> None:
    for param, names, text in _help_records(command):
        if param.is_flag:
            # A flag is off unless given: its name alone, no type such as <bool>.
            assert names == ", ".join(param.opts), (command, names)
            assert "<" not in names and "[default" not in text, (command, names, text)
        elif param.required:
            assert "[required]" in text, (command, names)
        else:
            assert "[default: " in text, (command, names, text)


def test_a_default_that_is_not_a_value_says_what_it_is() -> None:
    text = help_of("up", "-h")
    assert (
        "--max-robots <int> Most robots the run may hold, joined robots included. "
        "[default: (the scenario's robots + 20)]"
    ) in text
    assert "--runs-dir <path> Where run folders go. [default: runs]" in text
    # Plain text: typer's rich markup read [ros2] as a tag and dropped it.
    assert "pip install 'gcf-mesh[ros2]'" in text


def test_law_shape_and_consensus_names_come_from_the_registries() -> None:
    assert "lpsi" in formation_laws()  # the law sim --help used to leave out
    for command in ("sim", "up", "init", "sweep"):
        text = help_of(command, "-h")
        assert ", ".join(formation_laws()) in text, command
    assert " or ".join(CONSENSUS_MODES) in help_of("sim", "-h")
    for command in ("formation", "init"):
        assert ", ".join(SHAPES) in help_of(command, "-h"), command


def _argv(example: str) -> list[str]:
    """An example's arguments after ``gcf-mesh COMMAND`` (a redirection left out)."""
    words = shlex.split(example.split(" > ")[0])
    assert words[0] == "gcf-mesh", example
    return words[1:]


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_help_ends_with_one_or_two_examples_that_parse(command: str) -> None:
    examples = EXAMPLES[command]
    assert 1 <= len(examples) <= 2
    text = help_of(command, "-h")
    assert text.endswith("Examples: " + " ".join(" ".join(e.split()) for e in examples))
    for example in examples:
        argv = _argv(example)
        assert argv[0] == command, example
        COMMANDS[command].make_context(command, argv[1:])  # a bad option raises here
        for cited in re.findall(r"configs/[\w.-]+", example):
            assert (ROOT / cited).is_file(), example


def test_gcf_mesh_alone_shows_the_commands_and_a_tour() -> None:
    done = subprocess.run([str(GCF_MESH)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stderr == ""
    text = " ".join(done.stdout.split())
    assert "Commands:" in text and " init " in text and " schema " in text
    assert text.endswith("Examples: " + " ".join(" ".join(e.split()) for e in TOUR))


QUICK = [e for c in ("init", "schema", "validate", "topology", "sim") for e in EXAMPLES[c]] + [
    TOUR[-1]
]


@pytest.mark.parametrize("example", QUICK)
def test_the_quick_examples_run_from_a_clone(example: str, tmp_path: Path) -> None:
    env = dx.workspace(tmp_path)
    done = subprocess.run(
        ["bash", "-e", "-c", example], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=240,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr


def test_shell_completion_installs_and_completes(tmp_path: Path) -> None:
    env = {**os.environ, "HOME": str(tmp_path), "SHELL": "/bin/bash"}
    env["PATH"] = f"{GCF_MESH.parent}{os.pathsep}{env.get('PATH', '')}"
    done = subprocess.run(
        [str(GCF_MESH), "--install-completion", "bash"], env=env, capture_output=True,
        text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    script = tmp_path / ".bash_completions" / "gcf-mesh.sh"
    assert script.is_file() and str(script) in (tmp_path / ".bashrc").read_text()
    complete = (
        f"source {shlex.quote(str(script))}; COMP_WORDS=(gcf-mesh @W@); "
        "COMP_CWORD=$(( ${#COMP_WORDS[@]} - 1 )); _gcf_mesh_completion gcf-mesh; "
        "printf '%s\\n' \"${COMPREPLY[@]}\""
    )
    cases = [("va", "validate"), ("sim --pl", "--plot"), ("in", "init")]
    cases += [(f"sim x.yaml --law {law[:1]}", law) for law in formation_laws()]
    cases += [("init x.yaml --shape w", "wedge")]
    for words, expected in cases:
        shown = subprocess.run(
            ["bash", "-c", complete.replace("@W@", words)], env=env, capture_output=True,
            text=True, timeout=60,
        )  # fmt: skip
        assert expected in shown.stdout.split(), (words, shown.stdout, shown.stderr)
