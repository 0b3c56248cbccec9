"""The ``gcf-mesh`` command line.

Exit codes: 0 success (for runs: the formation converged), 1 a run that did not converge,
2 bad input (a one-line message naming the file and the field; no traceback, no process
started). Usage errors (a missing argument, an option that is not a number) are one line
too: ``gcf-mesh: error: ...``.
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn

import typer

from gcf_mesh import __version__
from gcf_mesh import limits as lim
from gcf_mesh.analysis.report import (
    converged_line,
    failover_lines,
    fmt_time,
    robot_table,
    switch_table,
)
from gcf_mesh.cli_examples import EXAMPLES, epilog
from gcf_mesh.core.gains import CONSENSUS_MODES
from gcf_mesh.core.shapes import SHAPES
from gcf_mesh.errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NOT_CONVERGED,
    EXIT_RUNTIME,
    RecordingError,
    ScenarioError,
)
from gcf_mesh.fields import name_problem, printable
from gcf_mesh.laws import formation, formation_laws, law_of, load_scenario, with_options
from gcf_mesh.scenario import RunSpec
from gcf_mesh.scenario_init import PATHS, figures

if TYPE_CHECKING:
    # Imported where used: `gcf-mesh robot --connect` runs a GCF robot, which needs no numpy.
    import numpy as np

__all__ = ["app", "main"]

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
                print(f"gcf-mesh: error: {_one_line(message)}", file=sys.stderr)
            sys.exit(int(exc.exit_code))  # type: ignore[attr-defined]
        except typer.Abort:
            print("gcf-mesh: aborted", file=sys.stderr)
            sys.exit(EXIT_INTERRUPTED)
        sys.exit(code if isinstance(code, int) else 0)


def _one_line(message: str) -> str:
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


def _complete_laws(incomplete: str) -> list[str]:
    """Shell completion of ``--law``: the registered formation laws."""
    return [name for name in formation_laws() if name.startswith(incomplete)]


def _complete_shapes(incomplete: str) -> list[str]:
    """Shell completion of ``--shape``: the formation shapes."""
    return [name for name in SHAPES if name.startswith(incomplete)]


def _fail(message: str) -> NoReturn:
    typer.echo(f"gcf-mesh: error: {_one_line(message)}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def _load_any(path: Path) -> RunSpec:
    """The scenario of any law (:func:`gcf_mesh.laws.load_scenario`); exit 2 if malformed."""
    try:
        spec = load_scenario(path)
    except ScenarioError as err:
        _fail(str(err))
    _warn(spec)  # what `feasibility: warn` let run (a slot beyond its limits)
    return spec


def _warn(spec: RunSpec) -> None:
    """Each of ``spec``'s warnings, one line on stderr naming its file."""
    for line in spec.warnings:
        typer.echo(f"gcf-mesh: warning: {spec.source}: {line}", err=True)


def _check_law_options(law: str | None, consensus: str | None) -> None:
    """Exit 2 naming ``--law`` or ``--consensus`` if it names no such thing."""
    if law is not None and law not in formation_laws():
        _fail(f"--law: expected one of {', '.join(formation_laws())}, got {law!r}")
    if consensus is not None and consensus not in CONSENSUS_MODES:
        _fail(f"--consensus: expected one of {', '.join(CONSENSUS_MODES)}, got {consensus!r}")


def _options(spec: RunSpec, **options: Any) -> RunSpec:
    """``spec`` with command-line options applied (:func:`gcf_mesh.laws.with_options`);
    exit 2 naming the option's field if they make it invalid."""
    try:
        return with_options(spec, **options)
    except ScenarioError as err:
        _fail(str(err))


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


@app.command()
def init(
    ctx: typer.Context,
    out: Annotated[
        Path, typer.Argument(help="Scenario file to write.", show_default=False, readable=False)
    ],
    figure: Annotated[
        int | None,
        typer.Option(
            "--figure",
            help=f"Write the paper's figure N: {', '.join(str(n) for n in figures())} "
            "(configs/figNN_*.yaml).",
            show_default="a team of --robots",
        ),
    ] = None,
    robots: Annotated[int, typer.Option("--robots", help="Robots in the team.")] = 6,
    groups: Annotated[
        int, typer.Option("--groups", help="Groups, their leaders abreast of robot 1.")
    ] = 1,
    shape: Annotated[
        str,
        typer.Option(
            "--shape",
            help=f"Each group's shape: {', '.join(SHAPES)}.",
            autocompletion=_complete_shapes,
        ),
    ] = "wedge",
    spacing: Annotated[
        float, typer.Option("--spacing", help="Spacing in the formations [m].")
    ] = 1.5,
    path: Annotated[
        str, typer.Option("--path", help=f"What the path leader drives: {' or '.join(PATHS)}.")
    ] = "circle",
    law: Annotated[
        str,
        typer.Option(
            "--law",
            help=f"Formation law: {', '.join(formation_laws())}.",
            autocompletion=_complete_laws,
        ),
    ] = "gcf",
    name: Annotated[
        str | None,
        typer.Option(
            "--name", help="Scenario name.", show_default="OUT's file name; a figure's own"
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seeds the start poses.")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite OUT if it exists.")] = False,
) -> None:
    """Write a new scenario: a paper figure (--figure N), or a team of --robots in
    --groups of one --shape. The file is commented, names the JSON Schema for editors in
    its first line, and passes gcf-mesh validate (bounds and feasibility) before it is
    written; an existing OUT is kept unless --force. Exit 0 written, 2 on bad input.
    """
    from gcf_mesh import scenario_init as si

    try:
        if figure is not None:
            team = ("robots", "groups", "shape", "spacing", "path", "law", "seed")
            given = [p for p in team if _given(ctx, p)]
            if given:
                _fail(f"--{given[0]}: a team's option; --figure writes the figure as it is")
            text = si.figure_text(figure, si.schema_target(out), name)
        else:
            text = si.team_text(
                robots, groups, shape, spacing, law=law, path=path, seed=seed,
                name=name if name is not None else si.scenario_name(out),
                schema=si.schema_target(out), source=printable(str(out)),
            )  # fmt: skip
        spec = si.checked(text, printable(str(out)))
    except (si.InitOptionError, ScenarioError) as exc:
        _fail(str(exc))
    try:
        si.write_new(out, text, force)
    except FileExistsError:
        _fail(f"{out}: exists; --force overwrites it")
    except OSError as exc:
        _fail(f"{out}: cannot write: {exc.strerror or exc}")
    typer.echo(f"{out}: scenario {spec.name!r}, {len(spec.robots)} robots, {spec.law} law")
    file, png = shlex.quote(str(out)), shlex.quote(out.with_suffix(".png").name)
    typer.echo(f"run it: gcf-mesh sim {file} --plot {png}, or gcf-mesh up {file}")


def _given(ctx: typer.Context, parameter: str) -> bool:
    """Whether ``parameter`` was given (on the command line, or by an environment
    variable), not left at its default (click's ``ParameterSource``, by name: typer
    vendors click)."""
    source = ctx.get_parameter_source(parameter)
    return source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP")


@app.command()
def schema(
    path: Annotated[
        bool, typer.Option("--path", help="Print the schema file's path instead.")
    ] = False,
) -> None:
    """Print the JSON Schema of scenario files (draft 7), generated from the validator's
    own declarations: an editor with a YAML language server completes and checks fields
    with it (a file's first line: # yaml-language-server: $schema=PATH)."""
    from gcf_mesh.scenario_schema import SCHEMA_FILE, packaged_schema_text

    typer.echo(str(SCHEMA_FILE) if path else packaged_schema_text(), nl=path)


@app.command()
def validate(file: ScenarioArg) -> None:
    """Check a scenario file; exit 2 with the bad field named if it is malformed."""
    s = _load_any(file)
    f = formation(s)
    law = f"{s.law} law ({law_of(s).title})"
    if f is None:
        typer.echo(f"{file}: ok: scenario {s.name!r}, {len(s.robots)} robots, {law}")
        return
    typer.echo(
        f"{file}: ok: scenario {s.name!r}, {len(s.robots)} robots in {len(f.groups)} group(s), "
        f"{f.topology_label} topology, path leader {f.path_leader}, {law}"
    )
    if f.schedule:
        at = sorted({sw.tick * f.dt for sw in f.schedule})
        typer.echo(
            f"schedule: {len(f.schedule)} formation switch(es) at t = "
            + ", ".join(f"{t:.2f}" for t in at)
            + " s"
        )


def _matrix(m: np.ndarray) -> str:
    return "\n".join("  [" + " ".join(f"{v:g}" for v in row) + "]" for row in m)


@app.command()
def topology(file: ScenarioArg, as_json: JsonOpt = False) -> None:
    """Print the communication graph: A, D, L, degrees, leader, spanning tree, eigenvalues."""
    s = _load_any(file)
    topo = s.topology
    ids = s.ids
    eig = topo.eigenvalues()
    gcf = formation(s)
    info: dict[str, Any] = {
        "robots": list(ids),
        "mode": gcf.topology_mode if gcf else "ring",
        "k": gcf.topology_k if gcf else None,
        "radius": gcf.topology_radius if gcf else None,
        # nearest: the edges (hearer, heard) added for the spanning tree to the path leader.
        "added_edges": [list(e) for e in gcf.added_edges] if gcf else [],
        # range: A is the graph at the start poses; it changes as the robots move.
        "changes": bool(gcf and gcf.topology_changes),
        "A": topo.adjacency.tolist(),
        "D": topo.degree_matrix.tolist(),
        "L": topo.laplacian.tolist(),
        "in_degrees": dict(zip(map(str, ids), topo.in_degrees.tolist(), strict=True)),
        "out_degrees": dict(zip(map(str, ids), topo.out_degrees.tolist(), strict=True)),
        "largest_out_degree": ids[topo.leader()],
        "path_leader": gcf.path_leader if gcf else None,
        "group_leaders": [g.leader for g in gcf.groups] if gcf else [],
        "has_spanning_tree": topo.has_spanning_tree(),
        "spanning_tree": [[ids[u], ids[v]] for u, v in topo.spanning_tree()],
        "eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
    }
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    label = gcf.topology_label if gcf else "ring"
    typer.echo(f"robots (row/column order): {list(ids)}   topology: {label}")
    if info["changes"]:
        typer.echo(
            f"the graph changes as robots move (each hears whoever is within "
            f"{info['radius']:g} m); below: the graph at the start poses"
        )
    typer.echo(f"A (row i lists whom robot i hears):\n{_matrix(topo.adjacency)}")
    if info["added_edges"]:
        added = ", ".join(f"{i} hears {j}" for i, j in info["added_edges"])
        typer.echo(f"added to the {info['k']}-nearest graph for the spanning tree: {added}")
    elif gcf is not None and gcf.topology_mode == "nearest":
        typer.echo(f"the {info['k']}-nearest graph has the spanning tree: no edge added")
    typer.echo(f"D = diag(in-degree):\n{_matrix(topo.degree_matrix)}")
    typer.echo(f"L = D - A:\n{_matrix(topo.laplacian)}")
    typer.echo(
        "in-degree:  " + "  ".join(f"{r}:{v:g}" for r, v in zip(ids, topo.in_degrees, strict=True))
    )
    typer.echo(
        "out-degree: " + "  ".join(f"{r}:{v:g}" for r, v in zip(ids, topo.out_degrees, strict=True))
    )
    typer.echo(
        f"largest out-degree: robot {info['largest_out_degree']}; path leader: robot "
        f"{info['path_leader']}; group leaders: {info['group_leaders']}"
    )
    tree = ", ".join(f"{u}->{v}" for u, v in info["spanning_tree"])
    typer.echo(f"directed spanning tree: yes ({tree})")
    typer.echo(
        "eigenvalues of L: "
        + ", ".join(
            f"{e.real:.4g}" + (f"{e.imag:+.4g}j" if abs(e.imag) > 1e-12 else "") for e in eig
        )
    )


@app.command()
def sim(
    file: ScenarioArg,
    as_json: JsonOpt = False,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot", help="Write trajectories and e_f to this PNG.", show_default="no plot"
        ),
    ] = None,
    law: Annotated[
        str | None,
        typer.Option(
            "--law",
            help=f"Run under another formation law: {', '.join(formation_laws())}.",
            show_default="the file's",
            autocompletion=_complete_laws,
        ),
    ] = None,
    consensus: Annotated[
        str | None,
        typer.Option(
            "--consensus",
            help=f"Override what the consensus averages: {' or '.join(CONSENSUS_MODES)}.",
            show_default="the file's",
        ),
    ] = None,
    record: Annotated[
        Path | None,
        typer.Option(
            "--record",
            help="Also write the run to this MCAP file, as up records one (simulated time): "
            "Foxglove opens it, analyze reports on it.",
            show_default="not recorded",
        ),
    ] = None,
) -> None:
    """Run the in-process reference simulator; exit 0 if the formation converged, else 1.

    ``--law`` runs a formation scenario under another formation law (its own default
    gains where the file's are another law's); ``--consensus`` is GCF's and Kanayama's.
    """
    _check_law_options(law, consensus)
    if record is not None and record.is_dir():  # before the run, not after it
        _fail(f"--record: {record}: is a directory (expected the recording's path)")
    spec = _options(_load_any(file), law=law, consensus=consensus)
    try:
        result = law_of(spec).simulate(spec)
    except ScenarioError as err:  # a section this law's simulator cannot run (its network)
        _fail(str(err))
    summary = result.summary()
    if spec.warnings:  # only then: a summary without any keeps its shape
        summary["warnings"] = list(spec.warnings)
    if record is not None:
        from gcf_mesh.recording.simulated import record_simulation

        try:
            record_simulation(result, record)
        except OSError as exc:
            _fail(f"--record: {record}: cannot write: {exc.strerror or exc}")
        summary["recording"] = str(record)
    if plot is not None:
        from gcf_mesh.analysis.plots import plot_run

        plot_run(
            plot,
            spec.name,
            result.times,
            result.poses,
            spec.ids,
            result.measured,
            result.error,
            spec.tolerance,
            result.convergence_time,
            switches=_switch_marks(summary.get("switches", [])),
            leaders=[f.path_leader] if (f := formation(spec)) is not None else [],
        )
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
    else:
        _print_sim(summary)
        if plot is not None:
            typer.echo(f"plot: {plot}")
        if record is not None:
            typer.echo(f"recording: {record}")
    if result.convergence_time is None:
        raise typer.Exit(EXIT_NOT_CONVERGED)


@app.command()
def up(
    file: ScenarioArg,
    headless: Annotated[bool, typer.Option("--headless", help="No live table.")] = False,
    as_json: JsonOpt = False,
    run: Annotated[
        str | None,
        typer.Option("--run", help="Run name.", show_default="scenario name, UTC time, pid"),
    ] = None,
    runs_dir: Annotated[Path, typer.Option("--runs-dir", help="Where run folders go.")] = Path(
        "runs"
    ),
    clock: Annotated[
        str | None,
        typer.Option(
            "--clock", help="Override the clock: realtime or lockstep.", show_default="the file's"
        ),
    ] = None,
    time_scale: Annotated[
        float | None,
        typer.Option("--time-scale", help="Realtime speed-up factor.", show_default="the file's"),
    ] = None,
    seed: Annotated[
        int | None,
        typer.Option("--seed", help="Override the scenario's seed.", show_default="the file's"),
    ] = None,
    law: Annotated[
        str | None,
        typer.Option(
            "--law",
            help=f"Run under another formation law: {', '.join(formation_laws())}.",
            show_default="the file's",
            autocompletion=_complete_laws,
        ),
    ] = None,
    record: Annotated[
        Path | None,
        typer.Option("--record", help="MCAP file.", show_default="RUNS_DIR/RUN.mcap"),
    ] = None,
    listen: Annotated[
        list[str] | None,
        typer.Option(
            "--listen",
            metavar="ENDPOINT",
            help="Endpoint where remote robots join, e.g. tcp/0.0.0.0:7447 (repeatable).",
            show_default="only the loopback endpoint the mesh itself uses",
        ),
    ] = None,
    users: Annotated[
        Path | None,
        typer.Option(
            "--users",
            help="user:password file of the robots that may join (users robot-N): turns on "
            "authentication and access control (robot-N publishes only robot N's keys).",
            show_default="no authentication",
        ),
    ] = None,
    sites: Annotated[
        Path | None,
        typer.Option(
            "--sites",
            help="user:password file of other sites' routers (users site-NAME), trusted "
            "with everything (with --users).",
            show_default="no other sites",
        ),
    ] = None,
    tls: TlsOpt = None,
    insecure: Annotated[
        bool,
        typer.Option(
            "--insecure",
            help="Let --listen take a non-loopback endpoint without --users or --tls: "
            "anyone who reaches it can then join, stop the run or forge the roster.",
        ),
    ] = False,
    max_robots: Annotated[
        int | None,
        typer.Option(
            "--max-robots",
            help="Most robots the run may hold, joined robots included.",
            show_default="the scenario's robots + 20",
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option(
            "--force", help="Start more robot processes than this machine is judged to run."
        ),
    ] = False,
    foxglove: FoxgloveOption = None,
    ros2: Annotated[
        bool,
        typer.Option(
            "--ros2",
            help="Publish the run to ROS 2 as gcf-mesh ros2 does (one more process of the "
            "run; needs rclpy: pip install 'gcf-mesh[ros2]').",
        ),
    ] = False,
    ros2_namespace: Annotated[
        str | None,
        typer.Option(
            "--ros2-namespace",
            help="With --ros2: the ROS 2 namespace of the run's topics "
            "(deploy/ros2/gcf-mesh.rviz shows /gcf).",
            show_default="the run's name as a ROS name",
        ),
    ] = None,
) -> None:
    """Run the scenario with every robot as its own process over Zenoh on loopback.

    Exit 0 if the formation converged, 1 if not, 2 on bad input, 3 if the run failed,
    130 if interrupted. The run is recorded to RUNS_DIR/RUN.mcap (--record to choose);
    logs, mesh.json, summary.json and the scenario as validated (scenario.yaml, which
    every process of the run reads) go to RUNS_DIR/RUN/. Nothing is created or started
    until every check has passed.
    """
    from gcf_mesh.launch import default_run_name, load_warning, machine_capacity, run_up

    s = _load_any(file)
    if clock is not None and clock not in ("realtime", "lockstep"):
        _fail(f"--clock: expected realtime or lockstep, got {clock!r}")
    if time_scale is not None and not lim.MIN_TIME_SCALE <= time_scale <= lim.MAX_TIME_SCALE:
        _fail(
            f"--time-scale: expected a number from {lim.MIN_TIME_SCALE:g} to "
            f"{lim.MAX_TIME_SCALE:g}, got {time_scale:g}"
        )
    if seed is not None and not 0 <= seed <= lim.MAX_SEED:
        _fail(f"--seed: expected an integer from 0 to {lim.MAX_SEED}, got {seed}")
    _check_law_options(law, None)
    # Checked as a whole again: e.g. a faster clock may ask for too short a wall tick.
    s = _options(s, law=law, clock=clock, time_scale=time_scale, seed=seed)
    name = run or default_run_name(s)
    _check_run_name(name)
    _check_endpoints("--listen", listen)
    _check_security(users, sites, tls)
    if listen and not insecure:
        _check_listen(listen, users is not None, tls is not None)
    if max_robots is not None and not len(s.robots) <= max_robots <= lim.MAX_ROBOTS:
        _fail(
            f"--max-robots: expected from the scenario's {len(s.robots)} robots to "
            f"{lim.MAX_ROBOTS}, got {max_robots}"
        )
    live = _live_address(foxglove)
    if ros2_namespace is not None:
        if not ros2:
            _fail("--ros2-namespace needs --ros2")
        _check_namespace("--ros2-namespace", ros2_namespace)
    if ros2:
        _require_ros2()
    capacity, why = machine_capacity(s)
    if len(s.robots) > capacity and not force:
        _fail(
            f"{s.source}: robots: {len(s.robots)} robot processes are more than this machine "
            f"runs ({why}); --force starts them anyway"
        )
    warning = load_warning(s)
    if warning is not None:
        typer.echo(f"gcf-mesh: warning: {warning}", err=True)
    code = run_up(
        s,
        name,
        runs_dir,
        max_robots=max_robots,
        headless=headless,
        as_json=as_json,
        join_listen=listen or (),
        users_file=users,
        sites_file=sites,
        tls_dir=tls,
        record=record,
        foxglove=live,
        ros2=ros2,
        ros2_namespace=ros2_namespace,
        echo=typer.echo,
    )
    raise typer.Exit(code)


def _require_ros2() -> None:
    """Exit 2 with the one line :data:`~gcf_mesh.ros2.ROS2_MISSING` unless rclpy (and the
    message packages the bridge publishes) import."""
    from gcf_mesh.ros2 import Ros2Unavailable, require_rclpy

    try:
        require_rclpy()
        from gcf_mesh.ros2.bridge import message_class
        from gcf_mesh.ros2.convert import CLOCK_TYPE, FLOAT64, LOG_TYPE, MARKER_ARRAY, ODOMETRY

        for msgtype in (ODOMETRY, FLOAT64, MARKER_ARRAY, LOG_TYPE, CLOCK_TYPE):
            message_class(msgtype)
    except Ros2Unavailable as exc:
        _fail(str(exc))


_ROS_NAMESPACE = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")
_ROS_FRAME = re.compile(r"[A-Za-z_][A-Za-z0-9_/]*")


def _check_namespace(option: str, namespace: str) -> None:
    """Exit 2 naming ``option`` unless ``namespace`` is an absolute ROS 2 namespace."""
    if not _ROS_NAMESPACE.fullmatch(namespace):
        _fail(
            f"{option}: expected a ROS 2 namespace such as /lab/run1 (letters, digits and _, "
            f"each part not starting with a digit), got {printable(repr(namespace), 80)}"
        )


def _live_address(text: str | None) -> Any:
    """``--foxglove [HOST:]PORT`` as an address that can be listened on now, else exit 2."""
    if text is None:
        return None
    from gcf_mesh.recording.live import parse_address, port_problem

    try:
        address = parse_address(text)
    except ValueError as exc:
        _fail(f"--foxglove: {exc}")
    problem = port_problem(address)
    if problem is not None:
        _fail(f"--foxglove: {problem}")
    if not _is_loopback(f"tcp/{address}"):
        typer.echo(
            f"gcf-mesh: warning: --foxglove {address}: the live view has no authentication; "
            "anyone who reaches it sees the run",
            err=True,
        )
    return address


def _check_run_name(name: str) -> None:
    """Exit 2 unless ``name`` is a run name (:func:`~gcf_mesh.fields.name_problem`)."""
    problem = name_problem(name, lim.MAX_RUN_NAME_LENGTH)
    if problem is not None:
        _fail(f"--run: {problem}, got {printable(repr(name), 80)}")


def _is_loopback(endpoint: str) -> bool:
    """True for an endpoint ``PROTO/HOST:PORT`` on 127.0.0.0/8, ::1 or localhost."""
    import ipaddress

    host = endpoint.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False


def listen_problem(endpoints: list[str], users: bool, tls: bool) -> str | None:
    """Why listening on ``endpoints`` would let anyone in, or None: a non-loopback
    endpoint needs authentication (``--users``) or mutual TLS (``--tls``, on a ``tls/`` or
    ``quic/`` endpoint)."""
    for ep in endpoints:
        if _is_loopback(ep) or users:
            continue
        if tls and ep.split("/", 1)[0] in ("tls", "quic"):
            continue
        need = "--users FILE or a tls/ endpoint" if tls else "--users FILE or --tls DIR"
        return (
            f"--listen {ep}: without credentials anyone who reaches it can stop the run or "
            f"forge the roster; add {need}, or --insecure to listen openly anyway"
        )
    return None


def _check_listen(endpoints: list[str], users: bool, tls: bool) -> None:
    problem = listen_problem(endpoints, users, tls)
    if problem is not None:
        _fail(problem)


def _check_regular(option: str, path: Path) -> None:
    """Exit 2 unless ``path`` is a regular file (a named pipe would block the read)."""
    import stat

    try:
        mode = path.stat().st_mode
    except OSError as exc:
        _fail(f"{option}: {path}: cannot read: {exc.strerror or exc}")
    if not stat.S_ISREG(mode):
        _fail(f"{option}: {path}: expected a regular file")


def _check_security(users: Path | None, sites: Path | None, tls: Path | None) -> None:
    """Exit 2 with a clear message for unreadable credential files."""
    from gcf_mesh.security import SITE_USER, pki_folder, read_users

    for option, path, names in (("--users", users, None), ("--sites", sites, SITE_USER)):
        if path is not None:
            _check_regular(option, path)
            try:
                read_users(path) if names is None else read_users(path, names)
            except ValueError as exc:
                _fail(f"{option}: {exc}")
    if sites is not None and users is None:
        _fail("--sites needs --users (site routers authenticate like robots)")
    if tls is not None:
        try:
            pki_folder(tls)
        except ValueError as exc:
            _fail(f"--tls: {exc}")


_ENDPOINT = re.compile(r"(tcp|tls|udp|quic)/[^\s/]+:([0-9]{1,5})")
"""A Zenoh endpoint as gcf-mesh takes it: ``PROTOCOL/HOST:PORT`` (HOST a name, an IPv4
address or a bracketed IPv6 one)."""


def endpoint_problem(endpoint: str) -> str | None:
    """Why ``endpoint`` is not a Zenoh endpoint gcf-mesh can use, or None.

    Every ``--connect`` and ``--listen`` of every command is checked here, before anything
    starts: Zenoh itself takes ``127.0.0.1:7447`` (no protocol) as a locator it cannot
    parse and reports it only once it tries, as "no router answered", with the path of its
    Rust source in the message.
    """
    m = _ENDPOINT.fullmatch(endpoint)
    if m is None or int(m.group(2)) > 65535:
        return (
            "expected tcp/HOST:PORT (or tls/, udp/, quic/; a port up to 65535) such as "
            f"tcp/127.0.0.1:7447, got {printable(repr(endpoint), 80)}"
        )
    return None


def _check_endpoints(option: str, endpoints: Sequence[str] | None) -> None:
    """Exit 2 naming ``option`` if one of ``endpoints`` is not an endpoint
    (:func:`endpoint_problem`)."""
    for ep in endpoints or ():
        problem = endpoint_problem(ep)
        if problem is not None:
            _fail(f"{option}: {problem}")


@app.command()
def router(
    listen: Annotated[
        list[str],
        typer.Option("--listen", metavar="ENDPOINT", help="Endpoint to listen on (repeatable)."),
    ],
    connect: Annotated[
        list[str] | None,
        typer.Option(
            "--connect",
            metavar="ENDPOINT",
            help="Another site's router to link to (repeatable).",
            show_default="none: a router of its own",
        ),
    ] = None,
    users: Annotated[
        Path | None,
        typer.Option(
            "--users",
            help="user:password file of this site's robots (robot-N).",
            show_default="no authentication",
        ),
    ] = None,
    run: Annotated[
        str | None,
        typer.Option(
            "--run",
            help="With --users: apply the run's access control here too.",
            show_default="authentication only",
        ),
    ] = None,
    trust_cn: Annotated[
        list[str] | None,
        typer.Option(
            "--trust-cn",
            metavar="CN",
            help="Certificate common name of the router(s) at --connect, trusted with "
            "everything (needed for --run over a tls/ uplink).",
            show_default="none",
        ),
    ] = None,
    count_denials: Annotated[
        Path | None,
        typer.Option(
            "--count-denials",
            help="Keep a JSON count of denied messages here.",
            show_default="not counted",
        ),
    ] = None,
    user: Annotated[
        str | None,
        typer.Option(
            "--user",
            help="User this router presents upstream (site-NAME).",
            show_default="none",
        ),
    ] = None,
    password_file: Annotated[
        Path | None,
        typer.Option(
            "--password-file",
            help="Its password, first line.",
            show_default="$GCF_MESH_PASSWORD",
        ),
    ] = None,
    tls: TlsOpt = None,
    insecure: Annotated[
        bool,
        typer.Option(
            "--insecure",
            help="Let --listen take a non-loopback endpoint without --users or --tls.",
        ),
    ] = False,
) -> None:
    """A site's router: robots at this site connect here, and it links to the routers at
    --connect (one router per site, routers connected). With --users, robots must
    authenticate; with --run too, each robot-N may publish only its own keys, as on the
    mesh's router (this needs a tls/ uplink, --tls and --trust-cn: see deploy/README.md).
    --user and --password-file (or $GCF_MESH_PASSWORD) are what it presents upstream.
    """
    from gcf_mesh.nodes.router import serve
    from gcf_mesh.security import PASSWORD_ENV, pki_folder, read_users, router_overrides

    _check_endpoints("--listen", listen)
    _check_endpoints("--connect", connect)
    _check_security(users, None, tls)
    if not insecure:
        _check_listen(listen, users is not None, tls is not None)
    if run is not None:
        if users is None:
            _fail("--run needs --users (access control is for authenticated robots)")
        _check_run_name(run)
    login = None
    if user is not None:
        if password_file is not None:
            _check_regular("--password-file", password_file)
            try:
                lines = password_file.read_text(encoding="utf-8").splitlines()
            except (OSError, UnicodeDecodeError) as exc:
                _fail(f"--password-file: {password_file}: cannot read: {exc}")
            password = lines[0] if lines else ""
        else:
            password = os.environ.get(PASSWORD_ENV, "")
        if not password:
            _fail(f"--user {user!r} needs --password-file or ${PASSWORD_ENV}")
        login = (user, password)
    try:
        overrides = router_overrides(
            run,
            dictionary=users,
            robot_users=sorted(read_users(users)) if users is not None else [],
            trusted_cns=trust_cn or [],
            tls=pki_folder(tls) if tls is not None else None,
            login=login,
        )
    except ValueError as exc:
        _fail(str(exc))
    raise typer.Exit(serve(listen, connect or [], overrides, count_denials))


@app.command()
def analyze(
    files: Annotated[
        list[Path],
        typer.Argument(help="Recorded run(s): .mcap, or a run's folder.", show_default=False),
    ],
    as_json: JsonOpt = False,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot", help="Write PNGs (trajectories, e_f, V) here.", show_default="no plots"
        ),
    ] = None,
    compare: Annotated[bool, typer.Option("--compare", help="Several files side by side.")] = False,
    csv_dir: Annotated[
        Path | None,
        typer.Option(
            "--csv",
            help="Write each topic's tidy table as DIR/<table>.csv.",
            show_default="no tables",
        ),
    ] = None,
    rosbag2: Annotated[
        Path | None,
        typer.Option(
            "--rosbag2",
            help="Write the run as a rosbag2 folder DIR (MCAP, CDR) of gcf-mesh ros2's "
            "topics, for ros2 bag play; DIR must not exist (needs rosbags, not rclpy).",
            show_default="no rosbag2",
        ),
    ] = None,
) -> None:
    """Report on a recorded run, recomputed from its poses; reads torn files too. A run's
    folder (RUNS_DIR/RUN/, as up made it) stands for its recording."""
    from gcf_mesh.analysis.analyze import analyze_file
    from gcf_mesh.progress import reading
    from gcf_mesh.recording.reader import check_recording

    if len(files) > 1 and not compare:
        _fail("several files need --compare")
    if csv_dir is not None and csv_dir.exists() and not csv_dir.is_dir():
        _fail(f"--csv: {csv_dir}: not a directory")
    if rosbag2 is not None:
        if compare:
            _fail("--rosbag2 writes one run: give one file, without --compare")
        if rosbag2.exists() or rosbag2.is_symlink():
            _fail(f"--rosbag2: {rosbag2}: exists (a rosbag2 is written to a new folder)")
        _require_rosbags()
    reports, wrote = [], []
    for given in files:
        try:
            f = check_recording(given)  # a run's folder (runs/RUN/): the run's recording
        except RecordingError as exc:
            _fail(str(exc))
        try:
            with reading(f, quiet=as_json) as progress:  # a bar on a terminal, for a large file
                a = analyze_file(f, progress)
        except (ScenarioError, ValueError) as exc:
            _fail(str(exc))
        _warn(a.s)  # what the recorded run breaks of this version's checks: analysed as it is
        reports.append(a.report())
        if plot is not None:
            pngs = _plot_analysis(a, plot / f.stem if compare else plot)
            wrote.append("plot: " + ", ".join(str(p) for p in pngs))
        if csv_dir is not None:
            wrote.append(_write_tables(f, csv_dir / f.stem if compare else csv_dir))
        if rosbag2 is not None:
            wrote.append(_write_rosbag2(f, rosbag2))
    if as_json:
        typer.echo(json.dumps(reports if compare else reports[0], indent=2))
    elif compare:
        _print_compare(reports)
    else:
        _print_analysis(reports[0])
    for line in [] if as_json else wrote:
        typer.echo(line)


def _write_tables(file: Path, out: Path) -> str:
    """``analyze --csv``: every table of ``file`` (:func:`gcf_mesh.api.write_csv`); the
    line that says what was written."""
    from gcf_mesh.api import read_recording, write_csv

    try:
        written = write_csv(read_recording(file), out)
    except ValueError as exc:
        _fail(f"--csv: {exc}")
    return f"csv: {out}: " + ", ".join(f"{p.name} ({rows} rows)" for p, rows in written)


def _require_rosbags() -> None:
    """Exit 2 with the one line saying how to get rosbags unless it imports."""
    from gcf_mesh.ros2.rosbag import ROSBAGS_MISSING

    try:
        import rosbags.rosbag2  # noqa: F401
    except ImportError:
        _fail(ROSBAGS_MISSING)


def _write_rosbag2(file: Path, out: Path) -> str:
    """``analyze --rosbag2``: ``file`` as the rosbag2 ``out``; the line that says what was
    written."""
    from gcf_mesh.ros2.rosbag import write_rosbag2

    try:
        counts = write_rosbag2(file, out)
    except FileExistsError:
        _fail(f"--rosbag2: {out}: exists (a rosbag2 is written to a new folder)")
    except (OSError, ValueError) as exc:
        _fail(f"--rosbag2: {exc}")
    return f"rosbag2: {out}: {sum(counts.values())} messages on {len(counts)} topics"


def _switch_marks(switches: list[dict[str, Any]]) -> list[tuple[float, float | None]]:
    """``(t, re-forming time)`` of each switch of a summary or report, for the plots."""
    return [(float(sw["t"]), sw["reform_time"]) for sw in switches]


def _plot_analysis(a: Any, out: Path) -> list[Path]:
    """``analyze --plot``: the trajectories, ``e_f`` and ``V`` of analysis ``a`` as PNGs in
    ``out``, each robot in one colour across the three (the path leaders named); the files
    written."""
    from gcf_mesh.analysis.analyze import pose_history, robot_ids
    from gcf_mesh.analysis.plots import plot_run, plot_series, robot_colours

    times, poses, e_f, values = pose_history(a)
    ids = robot_ids(a)
    colours = robot_colours(ids)
    leaders = list(a.meter.leaders)
    _, overall = a.meter.convergence()
    marks = _switch_marks(a.switch_report())
    return [
        plot_run(
            out / "trajectories.png",
            a.s.name,
            times,
            poses,
            ids,
            a.meter.robots,
            e_f,
            a.s.tolerance,
            overall,
            switches=marks,
            leaders=leaders,
        ),
        plot_series(
            out / "e_f.png",
            f"{a.s.name}: e_f (Eq. 32)",
            times,
            e_f,
            a.meter.robots,
            colours,
            "e_f [m]",
            switches=marks,
            leaders=leaders,
        ),
        plot_series(
            out / "lyapunov.png",
            f"{a.s.name}: V (Eq. 29)",
            times,
            values,
            a.meter.robots,
            colours,
            "V",
            log=True,
            leaders=leaders,
        ),
    ]


def _print_analysis(r: dict[str, Any]) -> None:
    from gcf_mesh.analysis.pace import pace_line

    torn = " (torn file: read up to the tear)" if r["torn"] else ""
    typer.echo(
        f"{r['file']}{torn}: scenario {r['scenario']}, {r['ticks']} ticks, "
        f"t_end {r['t_end']:.2f} s, tolerance {r['tolerance']} m"
    )
    for line in robot_table(r["robots"]):
        typer.echo(line)
    for line in switch_table(r.get("switches", [])):
        typer.echo(line)
    queue_dropped = sum(x.get("queue_dropped", 0) for x in r["links"].values())
    queued = sum(x.get("queued", 0) for x in r["links"].values())
    if queued or queue_dropped:
        typer.echo(f"receivers' queues: {queued} states waited, {queue_dropped} dropped")
    if r["links"]:
        typer.echo(f"{'link':>22} {'latency cfg/meas [ms]':>22} {'loss cfg/meas':>15} {'sent':>7}")
        for name, x in r["links"].items():
            typer.echo(
                f"{name:>22} {1e3 * x['configured_latency']:>10.1f} / "
                f"{1e3 * x['measured_latency']:<9.1f} {x['configured_loss']:>6.3f} / "
                f"{x['measured_loss']:<6.3f} {x['sent']:>7}"
            )
    for name, x in r["nodes"].items():
        typer.echo(
            f"node {name}: {x['ticks']} ticks, {x['missed']} deadlines missed, "
            f"{x['malformed']} malformed dropped"
        )
    counts = ", ".join(f"{t} {n}" for t, n in r["message_counts"].items())
    typer.echo(f"messages: {counts}")
    typer.echo(
        "dV/dt <= 0 held along the run"
        if r["lyapunov_nonincreasing"]
        else "dV/dt <= 0 did NOT hold (see V increases)"
    )
    live = r["live_convergence_time"]
    typer.echo(
        f"formation converged at {fmt_time(r['convergence_time'])}"
        + ("" if live is None else f" (live: {fmt_time(live)})")
    )
    for line in failover_lines(r["failovers"]):
        typer.echo(line)
    pace = pace_line(r)
    typer.echo(pace if pace is not None else "real time: not recorded (no node reports)")


def _print_compare(reports: list[dict[str, Any]]) -> None:
    typer.echo(
        f"{'file':>32} {'scenario':>24} {'ticks':>6} {'converged at':>13} "
        f"{'loss meas':>10} {'missed':>7} {'V incr.':>8}"
    )
    for r in reports:
        sent = sum(x["sent"] for x in r["links"].values())
        dropped = sum(x["dropped"] for x in r["links"].values())
        missed = sum(x["missed"] for x in r["nodes"].values())
        v_up = sum(x["lyapunov_increases"] for x in r["robots"].values())
        loss = f"{dropped / sent:.3f}" if sent else "-"
        typer.echo(
            f"{Path(r['file']).name[-32:]:>32} {r['scenario'][-24:]:>24} {r['ticks']:>6} "
            f"{fmt_time(r['convergence_time']):>13} {loss:>10} {missed:>7} {v_up:>8}"
        )


@app.command()
def recover(
    src: Annotated[Path, typer.Argument(help="A torn recording.", show_default=False)],
    dst: Annotated[
        Path, typer.Argument(help="Where to write the repaired copy.", show_default=False)
    ],
) -> None:
    """Write a finished, indexed copy of a recording cut short (e.g. by SIGKILL)."""
    from gcf_mesh.progress import reading
    from gcf_mesh.recording.reader import recover as do_recover

    if not src.exists():
        _fail(f"{src}: file not found")
    if dst.exists() and src.resolve() == dst.resolve():
        _fail(f"{dst}: the copy must go to another file than the source")
    try:
        with reading(src) as progress:  # a bar on a terminal, for a large file
            copied, torn = do_recover(src, dst, progress)
    except ValueError as exc:
        _fail(str(exc))
    typer.echo(
        f"{dst}: {copied} messages"
        + (" recovered from a torn file" if torn else " copied (the source was complete)")
    )


@app.command()
def layout(
    source: Annotated[
        Path,
        typer.Argument(
            help="A recorded run (.mcap, or a run's folder) or a scenario YAML file.",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path, typer.Option("-o", "--out", help="Where to write the layout (JSON).")
    ] = Path("layout.json"),
) -> None:
    """Write a Foxglove layout for one run's robots: an e_f series per robot measured (a
    recording: those recorded, joined robots included), the path leader named. Import it
    in the app: Layouts > Import from file."""
    from gcf_mesh.recording.layout import layout_text, robots_of

    try:
        robots = robots_of(source)
    except (RecordingError, ScenarioError) as exc:
        _fail(str(exc))
    if out.is_dir():
        _fail(f"-o: {out}: is a directory (expected the layout file's path)")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(layout_text(robots))
    except OSError as exc:
        _fail(f"-o: {out}: cannot write: {exc.strerror or exc}")
    ids = ", ".join(str(i) for i in robots.measured)
    typer.echo(f"{out}: Foxglove layout, e_f of robots {ids}")


def _floats(option: str, text: str, high: float) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        _fail(f"{option}: expected comma-separated numbers, got {text!r}")
    if not values or any(not (0 <= v <= high) for v in values):
        _fail(f"{option}: expected numbers from 0 to {high:g}, got {text!r}")
    return values


def _seeds(text: str | None, base: RunSpec) -> list[int]:
    """``--seeds A:B``: seeds A..B-1 (default: the file's seed alone)."""
    if text is None:
        return [base.seed]
    m = re.fullmatch(r"\s*(\d+)\s*:\s*(\d+)\s*", text)
    if m is None:
        _fail(f"--seeds: expected A:B (seeds A to B-1, integers), got {text!r}")
    a, b = int(m[1]), int(m[2])
    if not a < b or b - 1 > lim.MAX_SEED or b - a > MAX_STUDY_SEEDS:
        _fail(
            f"--seeds: expected A < B, B - 1 <= {lim.MAX_SEED} and at most "
            f"{MAX_STUDY_SEEDS} seeds, got {text!r}"
        )
    return list(range(a, b))


MAX_STUDY_SEEDS = 100_000
"""Seeds one ``--seeds`` range may hold (every run is a task and a row)."""


def _start_region(starts: str, region: str | None, min_spacing: float | None, base: RunSpec) -> Any:
    """The :class:`~gcf_mesh.scenario.StartRegion` of ``--starts random`` (the command
    line's ``--region`` / ``--min-spacing`` over the file's ``starts`` section), or None."""
    from gcf_mesh.scenario import StartRegion

    if starts not in ("file", "random"):
        _fail(f"--starts: expected file or random, got {starts!r}")
    if starts == "file":
        for option, value in (("--region", region), ("--min-spacing", min_spacing)):
            if value is not None:
                _fail(f"{option}: only with --starts random")
        return None
    if min_spacing is not None and not (0 <= min_spacing <= lim.MAX_COORDINATE):
        _fail(f"--min-spacing: expected metres from 0 to {lim.MAX_COORDINATE:g}, got {min_spacing}")
    if region is not None:
        try:
            box = [float(x) for x in region.split(",")]
        except ValueError:
            box = []
        if (
            len(box) != 4
            or not all(abs(v) <= lim.MAX_COORDINATE for v in box)
            or not (box[0] < box[1] and box[2] < box[3])
        ):
            _fail(
                f"--region: expected XMIN,XMAX,YMIN,YMAX [m] with XMIN < XMAX and "
                f"YMIN < YMAX, got {region!r}"
            )
        spacing = min_spacing if min_spacing is not None else (
            base.starts.min_spacing if base.starts is not None else 1.0
        )  # fmt: skip
        return StartRegion((box[0], box[1], box[2], box[3]), spacing)
    if base.starts is None:
        _fail(
            "--starts: random starts need a region: the scenario's starts section "
            "({region: [xmin, xmax, ymin, ymax], min_spacing: M}) or --region"
        )
    if min_spacing is not None:
        return StartRegion(base.starts.region, min_spacing)
    return base.starts


@app.command()
def sweep(
    file: ScenarioArg,
    latency: Annotated[
        str, typer.Option(help="Link latencies [s], comma-separated.")
    ] = "0,0.05,0.1",
    loss: Annotated[str, typer.Option(help="Bernoulli loss rates, comma-separated.")] = "0,0.1,0.2",
    robots: Annotated[
        str | None,
        typer.Option(
            help="Robot counts (generated scenarios, groups of 5).",
            show_default="the file's robots",
        ),
    ] = None,
    law: Annotated[
        str | None,
        typer.Option(
            help=f"Laws, comma-separated: {', '.join(formation_laws())} (a PFC file runs "
            "pfc only).",
            show_default="the file's law",
        ),
    ] = None,
    seeds: Annotated[
        str | None,
        typer.Option(
            help="Seeds A:B, one run per seed A..B-1.", show_default="the file's seed alone"
        ),
    ] = None,
    starts: Annotated[
        str,
        typer.Option(
            help="Start poses: file (the file's), or random (drawn per seed in a region; "
            "the path leader keeps its pose)."
        ),
    ] = "file",
    region: Annotated[
        str | None,
        typer.Option(
            metavar="XMIN,XMAX,YMIN,YMAX",
            help="Where random starts are drawn [m].",
            show_default="the file's starts.region",
        ),
    ] = None,
    min_spacing: Annotated[
        float | None,
        typer.Option(
            help="Least distance between random starts [m].",
            show_default="the file's starts.min_spacing, or 1",
        ),
    ] = None,
    topology: Annotated[
        str | None,
        typer.Option(
            help="Topology modes, comma-separated: grouped, flat, MODE:VALUE (nearest:3, "
            "range:6), MODE:KEY=VALUE.",
            show_default="the file's",
        ),
    ] = None,
    runtime: Annotated[
        str,
        typer.Option(help="sim (the in-process simulator) or up (lockstep processes)."),
    ] = "sim",
    workers: Annotated[
        int | None,
        typer.Option(
            help="Worker processes of the embedded Dask cluster.", show_default="the cores"
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            metavar="tcp://HOST:PORT",
            help="Run on this existing Dask cluster instead (same gcf-mesh on every worker).",
            show_default="an embedded cluster",
        ),
    ] = None,
    as_json: JsonOpt = False,
    out: Annotated[
        Path, typer.Option(help="Folder for runs.csv, summary.csv and heatmaps.")
    ] = Path("runs/sweep"),
) -> None:
    """A study: one run per seed at every point of law x topology x robots x latency x loss,
    in parallel on Dask; runs.csv (resumable), summary.csv and heatmaps with 95 % intervals.
    A PFC file sweeps latency and loss as law pfc. Exit 3 if a run failed (its row says why)."""
    from gcf_mesh import sweep as study

    base = _load_any(file)
    replans = formation(base) is not None
    if not replans and robots is not None:
        _fail(
            f"--robots: generated scenarios are of the formation task; a {base.law} file "
            "sweeps latency and loss only"
        )
    if not replans and topology is not None:
        _fail(f"--topology: a {base.law} file has its own ring topology")
    law = law or base.law
    latencies = _floats("--latency", latency, lim.MAX_LATENCY)
    losses = _floats("--loss", loss, 1.0)
    counts: list[int | None] = [None]
    if robots is not None:
        try:
            ints = [int(x) for x in robots.split(",") if x.strip()]
        except ValueError:
            _fail(f"--robots: expected comma-separated integers, got {robots!r}")
        if not ints or any(not 2 <= c <= lim.MAX_ROBOTS for c in ints):
            _fail(f"--robots: expected integers from 2 to {lim.MAX_ROBOTS}, got {robots!r}")
        counts = list(dict.fromkeys(ints))
    laws = list(dict.fromkeys(x.strip() for x in law.split(",") if x.strip()))
    allowed = formation_laws() if replans else (base.law,)
    if not laws or any(x not in allowed for x in laws):
        _fail(f"--law: expected one or more of {', '.join(allowed)}, got {law!r}")
    if runtime not in ("sim", "up"):
        _fail(f"--runtime: expected sim or up, got {runtime!r}")
    if scheduler is not None:
        if workers is not None:
            _fail("--workers: an existing cluster (--scheduler) has its own workers")
        if not re.fullmatch(r"[a-z]+://\S+:\d+", scheduler):
            _fail(f"--scheduler: expected an address such as tcp://HOST:8786, got {scheduler!r}")
    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    if not 1 <= n_workers <= MAX_STUDY_WORKERS:
        _fail(f"--workers: expected 1 to {MAX_STUDY_WORKERS}, got {n_workers}")
    run_seeds = _seeds(seeds, base)
    start_region = _start_region(starts, region, min_spacing, base)
    if topology is None:
        topologies = [study.default_topology(base, generated=robots is not None)]
    else:
        try:
            topologies = study.parse_topologies(topology)
        except ValueError as exc:
            _fail(f"--topology: {exc}")
        problem = study.topology_problem(base, laws[0], counts[0], topologies, runtime)
        if problem is not None:
            _fail(f"--topology: {problem}")

    def check(spec: RunSpec) -> None:
        if runtime != "up":
            return
        from gcf_mesh.launch import machine_capacity

        # The embedded cluster runs its workers' meshes at once on this machine; a
        # --scheduler's workers are elsewhere, one mesh each as far as this one knows.
        meshes = n_workers if scheduler is None else 1
        capacity, why = machine_capacity(spec, meshes=meshes)
        if len(spec.robots) > capacity:
            fewer = " (fewer --workers run more robots each)" if meshes > 1 else ""
            _fail(
                f"--robots: {len(spec.robots)} robot processes are more than this "
                f"machine runs ({why}){fewer}"
            )

    try:
        # Every point's scenario is built and checked before the first run starts.
        tasks = study.study_tasks(
            base, laws=laws, topologies=topologies, robots=counts, latencies=latencies,
            losses=losses, seeds=run_seeds, starts=start_region, runtime=runtime, check=check,
        )  # fmt: skip
    except ScenarioError as err:
        _fail(str(err))
    except ValueError as exc:  # random starts that cannot keep their spacing
        option = "--min-spacing" if (min_spacing is not None or region is not None) else (
            f"{file}: starts.min_spacing"
        )  # fmt: skip
        _fail(f"{option}: {exc}")

    from gcf_mesh.progress import bar

    try:
        rows, todo = study.pending(tasks, out, base, start_region)
        with bar("study", len(todo), quiet=as_json) as progress:
            rows += study.run_study(
                todo,
                out,
                lambda: study.dask_client(
                    scheduler, n_workers, prepare=lambda: study.prepare_laws(todo)
                ),
                progress.advance,
            )
    except study.StudyError as exc:
        typer.echo(f"gcf-mesh: error: {_one_line(str(exc))}", err=True)
        bad_input = not isinstance(exc, study.ClusterError)
        raise typer.Exit(EXIT_BAD_INPUT if bad_input else EXIT_RUNTIME) from None
    except KeyboardInterrupt:
        typer.echo(
            f"gcf-mesh: interrupted; the runs done are in {out / study.RUNS_CSV}: "
            "run the same command again to resume",
            err=True,
        )
        raise typer.Exit(EXIT_INTERRUPTED) from None
    ran = len(todo)
    wanted = {t.key for t in tasks}
    mine = [r for r in rows if study.RunKey.of_row(r) in wanted]
    points = study.summarise(rows)
    study.write_summary(points, out / study.SUMMARY_CSV)
    heatmaps = study.write_heatmaps(points, file.stem, out)
    failed = [r for r in mine if r["error"]]
    if as_json:
        typer.echo(
            json.dumps(
                {
                    "runs": len(mine),
                    "ran": ran,
                    "skipped": len(mine) - ran,
                    "failed": len(failed),
                    "runs_csv": str(out / study.RUNS_CSV),
                    "summary_csv": str(out / study.SUMMARY_CSV),
                    "heatmaps": [str(h) for h in heatmaps],
                    "points": points,
                },
                indent=2,
            )
        )
    else:
        typer.echo(
            f"{len(mine)} runs ({ran} run now, {len(mine) - ran} already in "
            f"{out / study.RUNS_CSV}); {out / study.SUMMARY_CSV} and heatmaps in {out}"
        )
        _print_study(points)
        for r in failed[:5]:
            typer.echo(f"failed: seed {r['seed']} ({r['law']}, {r['topology']}): {r['error']}")
    if failed:
        raise typer.Exit(EXIT_RUNTIME)


MAX_STUDY_WORKERS = 1024
"""Most worker processes ``--workers`` starts on this machine."""


def _print_study(points: list[dict[str, Any]]) -> None:
    def s(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    typer.echo(
        f"{'law':>8} {'topology':>12} {'robots':>6} {'lat [s]':>7} {'loss':>5} {'starts':>6} "
        f"{'runtime':>7} {'runs':>5} {'conv.':>6} {'mean [s]':>8} {'median':>7} "
        f"{'95 % CI [s]':>15}"
    )
    for p in points:
        share = "-" if p["share_converged"] is None else f"{100 * p['share_converged']:.0f} %"
        ci = "-" if p["ci95_low_s"] is None else f"{s(p['ci95_low_s'])}-{s(p['ci95_high_s'])}"
        typer.echo(
            f"{p['law']:>8} {p['topology']:>12} {p['robots'] or '-':>6} "
            f"{float(p['latency_s']):>7g} {float(p['loss']):>5g} {p['starts']:>6} "
            f"{p['runtime']:>7} {p['runs']:>5} {share:>6} {s(p['mean_s']):>8} "
            f"{s(p['median_s']):>7} {ci:>15}" + (f"  ({p['failed']} failed)" if p["failed"] else "")
        )


@app.command()
def certs(
    folder: Annotated[
        Path, typer.Argument(help="Where to write the PEM files.", show_default=False)
    ],
    name: Annotated[
        list[str] | None,
        typer.Option(
            "--name",
            metavar="NAME",
            help="A certificate to make (repeatable).",
            show_default="router, robot",
        ),
    ] = None,
    host: Annotated[
        list[str] | None,
        typer.Option(
            "--host",
            metavar="HOST",
            help="Address or name the certificates are valid for (repeatable), besides "
            "127.0.0.1 and localhost.",
            show_default="none",
        ),
    ] = None,
) -> None:
    """Make a test CA and certificates for Zenoh's mutual TLS (for tests and trials only):
    ca.pem, NAME.pem and NAME-key.pem; `up --tls FOLDER` uses router.pem."""
    from gcf_mesh.security import make_test_pki

    names = name or ["router", "robot"]
    hosts = [*(host or []), "127.0.0.1", "localhost"]
    pki = make_test_pki(folder, names, hosts=list(dict.fromkeys(hosts)))
    typer.echo(f"CA {pki.ca}; certificates for {', '.join(names)} in {folder}")


def _numbers(option: str, text: str | None, n: int) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        _fail(f"{option}: expected {n} comma-separated numbers, got {text!r}")
    if len(values) != n:
        _fail(f"{option}: expected {n} comma-separated numbers, got {text!r}")
    return values


# A client's credentials, as ``gcf-mesh robot`` and ``gcf-mesh formation`` take them.
UserOption = Annotated[
    str | None, typer.Option("--user", help="User name.", show_default="$GCF_MESH_USER")
]
PasswordFileOption = Annotated[
    Path | None,
    typer.Option(
        "--password-file",
        help="File whose first line is the password.",
        show_default="$GCF_MESH_PASSWORD",
    ),
]
CaOption = Annotated[
    Path | None, typer.Option("--ca", help="CA certificate (TLS).", show_default="no TLS")
]
CertOption = Annotated[
    Path | None, typer.Option("--cert", help="Own certificate (mTLS).", show_default="none")
]
KeyOption = Annotated[
    Path | None, typer.Option("--key", help="Own private key (mTLS).", show_default="none")
]


def _client_overrides(
    user: str | None,
    password_file: Path | None,
    ca: Path | None,
    cert: Path | None,
    key: Path | None,
) -> dict[str, Any]:
    """The Zenoh client settings of those credential options (a robot's, a viewer's, an
    operator's), or exit 2 naming the option."""
    from gcf_mesh.security import client_overrides

    try:
        return client_overrides(user, password_file, ca, cert, key)
    except ValueError as exc:
        _fail(str(exc))


@app.command()
def robot(
    connect: Annotated[
        list[str],
        typer.Option("--connect", metavar="ENDPOINT", help="Router endpoint, e.g. tcp/HOST:PORT."),
    ],
    run: Annotated[
        str | None,
        typer.Option("--run", help="Run to join.", show_default="the only one live"),
    ] = None,
    robot_id: Annotated[
        int | None,
        typer.Option("--id", help="Id to ask for.", show_default="N of user robot-N, else any"),
    ] = None,
    group: Annotated[
        str | None,
        typer.Option("--group", help="Group to ask for.", show_default="the supervisor's choice"),
    ] = None,
    slot: Annotated[
        str | None,
        typer.Option(
            "--slot",
            help="Slot X,Y [m] in the formation frame.",
            show_default="the supervisor's choice",
        ),
    ] = None,
    pose: Annotated[
        str | None,
        typer.Option(
            "--pose",
            help="Start pose X,Y,THETA (m, m, rad).",
            show_default="the supervisor's choice",
        ),
    ] = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    ca: CaOption = None,
    cert: CertOption = None,
    key: KeyOption = None,
    timeout: Annotated[
        float, typer.Option("--timeout", help="Seconds to wait for the mesh to answer.")
    ] = 30.0,
    v_max: Annotated[
        float | None,
        typer.Option(
            "--v-max", help="The robot's speed limit [m/s].", show_default="the run's defaults"
        ),
    ] = None,
    omega_max: Annotated[
        float | None,
        typer.Option(
            "--omega-max",
            help="The robot's turn-rate limit [rad/s].",
            show_default="the run's defaults",
        ),
    ] = None,
    ros2: Annotated[
        str | None,
        typer.Option(
            "--ros2",
            help="Drive a ROS 2 base in this namespace (e.g. /tb3_0): its pose from "
            "NAMESPACE/odom, its commands to NAMESPACE/cmd_vel. Realtime runs only.",
            show_default="a simulated body",
        ),
    ] = None,
    odom_topic: Annotated[
        str | None,
        typer.Option("--odom-topic", help="Odometry topic.", show_default="NAMESPACE/odom"),
    ] = None,
    cmd_topic: Annotated[
        str | None,
        typer.Option("--cmd-topic", help="Command topic.", show_default="NAMESPACE/cmd_vel"),
    ] = None,
    cmd_stamped: Annotated[
        bool,
        typer.Option(
            "--cmd-stamped", help="Send geometry_msgs/TwistStamped (Jazzy's diff_drive_controller)."
        ),
    ] = False,
    cmd_frame: Annotated[
        str, typer.Option("--cmd-frame", help="frame_id of TwistStamped commands.")
    ] = "base_link",
    odom_origin: Annotated[
        str | None,
        typer.Option(
            "--odom-origin",
            help="World pose X,Y,THETA (m, m, rad) of the odometry frame's origin.",
            show_default="placed so the base is where the mesh admits it",
        ),
    ] = None,
    odom_time: Annotated[
        str,
        typer.Option(
            "--odom-time",
            help="header: the odometry's stamp is its time (wall clock, synchronised); "
            "arrival: its arrival (a base on simulated time).",
        ),
    ] = "header",
) -> None:
    """Join a running mesh as one more robot: the supervisor gives it an id, a group and a
    slot (or the ones asked for, when free), and it runs until the run ends.

    With --ros2 NAMESPACE the robot is a ROS 2 base (docs/ros2.md): the plant does not
    integrate it, its odometry is its pose and its commands go to its cmd_vel; it gets a
    zero Twist whenever it must stop. Without rclpy, --ros2 says how to get it (exit 2).

    Passwords come from --password-file or $GCF_MESH_PASSWORD, never the command line.
    With a user named robot-N and no --id, it asks for id N (what access control allows).
    Exit 0 when the run ended, 2 on bad arguments, 3 if no mesh answered, the join was
    refused, the router refused the session or the supervisor removed it (--ros2: or no
    odometry came), 130 if interrupted.
    """
    import time

    from gcf_mesh.nodes.join import join_session
    from gcf_mesh.security import ROBOT_USER, USER_ENV

    started = time.time()
    _check_endpoints("--connect", connect)
    want: dict[str, Any] = {}
    name = user or os.environ.get(USER_ENV)
    if robot_id is None and name and (m := ROBOT_USER.fullmatch(name)):
        robot_id = int(m.group(1))
    if robot_id is not None:
        if robot_id < 1:
            _fail(f"--id: expected an integer >= 1, got {robot_id}")
        want["id"] = robot_id
    if group is not None:
        want["group"] = group
    if (xy := _numbers("--slot", slot, 2)) is not None:
        want["slot"] = list(xy)
    if (p := _numbers("--pose", pose, 3)) is not None:
        want["pose"] = list(p)
    for option, value, most in (
        ("--v-max", v_max, lim.MAX_SPEED),
        ("--omega-max", omega_max, lim.MAX_TURN_RATE),
    ):
        if value is not None:
            if not 0 < value <= most:
                _fail(f"{option}: expected a number in (0, {most:g}], got {value:g}")
            want[option[2:].replace("-", "_")] = value
    overrides = _client_overrides(user, password_file, ca, cert, key)
    if run is not None:
        _check_run_name(run)
    echo = lambda line: typer.echo(line, err=True)  # noqa: E731
    if ros2 is None:
        for option, given in (
            ("--odom-topic", odom_topic),
            ("--cmd-topic", cmd_topic),
            ("--odom-origin", odom_origin),
            ("--cmd-stamped", cmd_stamped or None),
        ):
            if given is not None:
                _fail(f"{option} needs --ros2 NAMESPACE")
        raise typer.Exit(join_session(connect, want, overrides, run, timeout, started, echo))
    # Imports no rclpy: that happens when the session starts (and fails in one line).
    from gcf_mesh.ros2.robot import Ros2Options, ros2_session

    if odom_time not in ("header", "arrival"):
        _fail(f"--odom-time: expected header or arrival, got {odom_time!r}")
    origin = _numbers("--odom-origin", odom_origin, 3)
    if origin is not None and not all(abs(v) <= lim.MAX_COORDINATE for v in origin):
        _fail(f"--odom-origin: expected numbers within +-{lim.MAX_COORDINATE:g}, got {odom_origin}")
    if origin is not None and "pose" in want:
        _fail("--pose and --odom-origin: give one (with an origin, the pose is the odometry's)")
    options = Ros2Options(
        namespace=ros2,
        odom_topic=odom_topic,
        cmd_topic=cmd_topic,
        stamped=cmd_stamped,
        cmd_frame=cmd_frame,
        odom_origin=(origin[0], origin[1], origin[2]) if origin is not None else None,
        odom_time="arrival" if odom_time == "arrival" else "header",
    )
    raise typer.Exit(ros2_session(connect, options, want, overrides, run, timeout, started, echo))


@app.command("formation")
def formation_cmd(
    run: Annotated[str, typer.Argument(help="Run whose formation to switch.")],
    group: Annotated[
        str, typer.Option("--group", help="Group to switch, or 'leaders' (leaders' formation).")
    ],
    shape: Annotated[
        str,
        typer.Option(
            "--shape", help=f"New shape: {', '.join(SHAPES)}.", autocompletion=_complete_shapes
        ),
    ],
    connect: Annotated[
        list[str],
        typer.Option("--connect", metavar="ENDPOINT", help="Router endpoint, e.g. tcp/HOST:PORT."),
    ],
    spacing: Annotated[
        float | None,
        typer.Option("--spacing", help="Spacing [m].", show_default="the group's own"),
    ] = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    ca: CaOption = None,
    cert: CertOption = None,
    key: KeyOption = None,
    timeout: Annotated[
        float, typer.Option("--timeout", help="Seconds to wait for the supervisor's answer.")
    ] = 10.0,
) -> None:
    """Switch a group's formation in a running realtime mesh: the supervisor checks the
    request, re-assigns the slots by travel and every node switches at one tick.

    On a mesh with --users only an operator-NAME user may change formations. Exit 0 when
    switched, 2 on bad arguments, 3 if refused (the reason is printed), unanswered or the
    router refused the session, 130 if interrupted.
    """
    from gcf_mesh.nodes.formation_client import request_formation

    _check_run_name(run)
    _check_endpoints("--connect", connect)
    if spacing is not None and not (0 < spacing < math.inf):
        _fail(f"--spacing: expected a number > 0, got {spacing:g}")
    formation: dict[str, object] = {"shape": shape}
    if spacing is not None:
        formation["spacing"] = spacing
    overrides = _client_overrides(user, password_file, ca, cert, key)
    code = request_formation(
        connect,
        overrides,
        run,
        group,
        formation,
        timeout,
        lambda line: typer.echo(line, err=True),
        typer.echo,
    )
    raise typer.Exit(code)


@app.command()
def view(
    run: Annotated[str, typer.Argument(help="Run to view (its name, as up printed it).")],
    connect: Annotated[
        list[str],
        typer.Option("--connect", metavar="ENDPOINT", help="Router endpoint, e.g. tcp/HOST:PORT."),
    ],
    foxglove: FoxgloveOption = "127.0.0.1:8765",
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    ca: CaOption = None,
    cert: CertOption = None,
    key: KeyOption = None,
    timeout: Annotated[
        float,
        typer.Option("--timeout", help="Seconds to wait for the run's roster and supervisor."),
    ] = 30.0,
    max_robots: Annotated[
        int,
        typer.Option(
            "--max-robots",
            min=1,
            help="Most robots a run may have to be viewed (what a roster names, the viewer "
            "holds; anyone may publish one on a mesh without --users).",
        ),
    ] = lim.VIEW_MAX_ROBOTS,
) -> None:
    """Serve a running mesh live to the Foxglove app, from any machine that reaches its
    router: the recording's topics, measured here from what the mesh publishes.

    On a mesh with --users, log in as a robot-N or operator-NAME user (they may read
    everything; the viewer publishes nothing). Exit 0 when the run ended (its stop was
    heard), 2 on bad arguments, 3 if no such run answered, the router refused the session,
    the port is taken, or the run went away without its stop (no roster for 5 s: its
    supervisor or router died), 130 if interrupted.
    """
    from gcf_mesh.nodes.viewer import view_session

    _check_run_name(run)
    _check_endpoints("--connect", connect)
    address = _live_address(foxglove)
    overrides = _client_overrides(user, password_file, ca, cert, key)
    code = view_session(
        connect,
        overrides,
        run,
        address,
        timeout,
        lambda line: typer.echo(line, err=True),
        max_robots,
    )
    raise typer.Exit(code)


@app.command("ros2")
def ros2_cmd(
    run: Annotated[str, typer.Argument(help="Run to publish (its name, as up printed it).")],
    connect: Annotated[
        list[str],
        typer.Option("--connect", metavar="ENDPOINT", help="Router endpoint, e.g. tcp/HOST:PORT."),
    ],
    namespace: Annotated[
        str | None,
        typer.Option(
            "--namespace",
            help="ROS 2 namespace of the run's topics.",
            show_default="the run's name as a ROS name, e.g. /fig09_triangle_20261225T060000_42",
        ),
    ] = None,
    frame: Annotated[
        str, typer.Option("--frame", help="Fixed world frame of the poses and markers.")
    ] = "map",
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    ca: CaOption = None,
    cert: CertOption = None,
    key: KeyOption = None,
    timeout: Annotated[
        float,
        typer.Option("--timeout", help="Seconds to wait for the run's roster and supervisor."),
    ] = 30.0,
    max_robots: Annotated[
        int,
        typer.Option(
            "--max-robots",
            min=1,
            help="Most robots a run may have to be published (as view's).",
        ),
    ] = lim.VIEW_MAX_ROBOTS,
) -> None:
    """Publish a running mesh to ROS 2, from any machine that reaches its router: each
    member's nav_msgs/Odometry and e_f, the formation as a MarkerArray, the events on
    /rosout and the run's time on /clock (docs/ros2.md).

    Authenticated as view is (a robot-N or operator-NAME user on a mesh with --users).
    Needs rclpy (pip install 'gcf-mesh[ros2]', or a sourced ROS 2). Exit codes as view's:
    0 the run ended, 2 bad arguments or no ROS 2, 3 no such run, refused or gone, 130
    interrupted.
    """
    _require_ros2()
    from gcf_mesh.ros2 import Ros2Unavailable
    from gcf_mesh.ros2.bridge import ros2_session

    _check_run_name(run)
    _check_endpoints("--connect", connect)
    if namespace is not None:
        _check_namespace("--namespace", namespace)
    if not _ROS_FRAME.fullmatch(frame):
        _fail(f"--frame: expected a frame name such as map, got {printable(repr(frame), 80)}")
    overrides = _client_overrides(user, password_file, ca, cert, key)
    try:
        code = ros2_session(
            connect,
            overrides,
            run,
            timeout,
            lambda line: typer.echo(line, err=True),
            namespace,
            frame,
            max_robots,
        )
    except Ros2Unavailable as exc:
        _fail(str(exc))
    raise typer.Exit(code)


def _print_sim(summary: dict[str, Any]) -> None:
    topology = f", topology {summary['topology']}" if "topology" in summary else ""
    typer.echo(
        f"scenario {summary['scenario']}: law {summary['law']}{topology}, tolerance "
        f"{summary['tolerance']} m, {summary['duration']:.1f} s simulated"
    )
    for line in robot_table(summary["robots"]):
        typer.echo(line)
    for line in switch_table(summary.get("switches", [])):
        typer.echo(line)
    load = summary.get("receiver_load")
    if load is not None:
        typer.echo(
            f"receivers: {load['arrived']} states reached them, {load['queued']} waited in a "
            f"queue ({load['late']} past their tick), {load['dropped']} dropped by a full one"
        )
    typer.echo(converged_line(summary["convergence_time"]))


def _end_each_help_with_its_examples() -> None:
    """Each command's help ends with its examples (:data:`~gcf_mesh.cli_examples.EXAMPLES`)."""
    for info in app.registered_commands:
        callback_name = info.callback.__name__ if info.callback is not None else ""
        name = info.name or callback_name.replace("_", "-")
        if name in EXAMPLES:
            info.epilog = epilog(name)


_end_each_help_with_its_examples()


def main() -> None:
    """Entry point for ``python -m gcf_mesh``."""
    sys.exit(app())
