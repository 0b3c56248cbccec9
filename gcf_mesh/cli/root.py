"""The ``gcf-mesh`` app: usage errors as one line, the options and the helpers its
commands share (load a scenario or exit 2 naming the field, the one-line error)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn

import typer

from gcf_mesh import __version__
from gcf_mesh.cli_examples import epilog
from gcf_mesh.core.gains import CONSENSUS_MODES
from gcf_mesh.core.shapes import SHAPES
from gcf_mesh.errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    ScenarioError,
)
from gcf_mesh.fields import printable
from gcf_mesh.laws import formation_laws, load_scenario, with_options
from gcf_mesh.scenario import RunSpec

if TYPE_CHECKING:
    # Imported where used: `gcf-mesh robot --connect` runs a GCF robot, which needs no numpy.
    pass


# typer's usage errors, whichever click it was built on (a vendored copy in typer >= 0.17).
_CLICK_EXCEPTION: type[Exception] = next(
    c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException"
)


class _App(typer.Typer):
    """typer's app, with usage errors as one line on stderr, exit code 2 (typer draws them in
    a box of several lines, which scripts and the one-line contract cannot use)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if kwargs.get("standalone_mode", True) is False:
            return super().__call__(*args, **kwargs)
        try:
            code = super().__call__(*args, **{**kwargs, "standalone_mode": False})
        except _CLICK_EXCEPTION as exc:
            message = exc.format_message()  # type: ignore[attr-defined]
            if type(exc).__name__ == "NoArgsIsHelpError":  # bare `gcf-mesh`: its help
                print(message)
            else:
                print(f"gcf-mesh: error: {one_line(message)}", file=sys.stderr)
            sys.exit(int(exc.exit_code))  # type: ignore[attr-defined]
        except typer.Abort:
            print("gcf-mesh: aborted", file=sys.stderr)
            sys.exit(EXIT_INTERRUPTED)
        sys.exit(code if isinstance(code, int) else 0)


def one_line(message: str) -> str:
    """``message`` with line breaks and control characters escaped (a file name or a key
    may hold them), so every error is exactly one line."""
    return printable(message, limit=2000)


app = _App(
    name="gcf-mesh",
    help="Grouping consistent formation control: simulate it, or run every robot as a process.",
    epilog=epilog(None),
    no_args_is_help=True,
    # gcf-mesh --install-completion: bash, zsh, fish or PowerShell complete commands,
    # options and files.
    add_completion=True,
    pretty_exceptions_enable=False,
    # Plain help, as click writes it: typer's rich panels show every flag as `<bool>` and
    # read `[ros2]` in `pip install 'gcf-mesh[ros2]'` as markup (it vanished).
    rich_markup_mode=None,
    # Every command: -h as well as --help; every option's default shown (an option whose
    # default is not a value says what it is with show_default="...").
    context_settings={"help_option_names": ["-h", "--help"], "show_default": True},
)


# readable=False: the reader itself reports an unreadable file, in the one-line format.
ScenarioArg = Annotated[
    Path, typer.Argument(help="Scenario YAML file.", show_default=False, readable=False)
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON.")]
TlsOpt = Annotated[
    Path | None,
    typer.Option(
        "--tls",
        help="Folder from gcf-mesh certs (ca.pem, router.pem, router-key.pem): tls/ "
        "endpoints accept only clients with a certificate of that CA.",
        show_default="no TLS",
    ),
]
FoxgloveOption = Annotated[
    str | None,
    typer.Option(
        "--foxglove",
        metavar="[HOST:]PORT",
        help="Serve the run live to the Foxglove app (Open connection > Foxglove WebSocket > "
        "ws://HOST:PORT); HOST defaults to 127.0.0.1, the app's default port is 8765.",
        show_default="not served",
    ),
]


def complete_laws(incomplete: str) -> list[str]:
    """Shell completion of ``--law``: the registered formation laws."""
    return [name for name in formation_laws() if name.startswith(incomplete)]


def complete_shapes(incomplete: str) -> list[str]:
    """Shell completion of ``--shape``: the formation shapes."""
    return [name for name in SHAPES if name.startswith(incomplete)]


def fail(message: str) -> NoReturn:
    typer.echo(f"gcf-mesh: error: {one_line(message)}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def load_any(path: Path) -> RunSpec:
    """The scenario of any law (:func:`gcf_mesh.laws.load_scenario`); exit 2 if malformed."""
    try:
        spec = load_scenario(path)
    except ScenarioError as err:
        fail(str(err))
    warn_of(spec)  # what `feasibility: warn` let run (a slot beyond its limits)
    return spec


def warn_of(spec: RunSpec) -> None:
    """Each of ``spec``'s warnings, one line on stderr naming its file."""
    for line in spec.warnings:
        typer.echo(f"gcf-mesh: warning: {spec.source}: {line}", err=True)


def check_law_options(law: str | None, consensus: str | None) -> None:
    """Exit 2 naming ``--law`` or ``--consensus`` if it names no such thing."""
    if law is not None and law not in formation_laws():
        fail(f"--law: expected one of {', '.join(formation_laws())}, got {law!r}")
    if consensus is not None and consensus not in CONSENSUS_MODES:
        fail(f"--consensus: expected one of {', '.join(CONSENSUS_MODES)}, got {consensus!r}")


def with_cli_options(spec: RunSpec, **options: Any) -> RunSpec:
    """``spec`` with command-line options applied (:func:`gcf_mesh.laws.with_options`);
    exit 2 naming the option's field if they make it invalid."""
    try:
        return with_options(spec, **options)
    except ScenarioError as err:
        fail(str(err))


def _version(value: bool) -> None:
    if value:
        typer.echo(f"gcf-mesh {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
) -> None:
    """gcf-mesh: formation control for nonholonomic robots, simulated or distributed on Zenoh."""


def option_given(ctx: typer.Context, parameter: str) -> bool:
    """Whether ``parameter`` was given (on the command line, or by an environment
    variable), not left at its default (click's ``ParameterSource``, by name: typer
    vendors click)."""
    source = ctx.get_parameter_source(parameter)
    return source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP")
