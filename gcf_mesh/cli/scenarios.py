"""Commands on scenario files: ``init``, ``schema``, ``validate``, ``topology``."""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from gcf_mesh.core.shapes import SHAPES
from gcf_mesh.errors import (
    ScenarioError,
)
from gcf_mesh.fields import printable
from gcf_mesh.laws import formation, formation_laws, law_of
from gcf_mesh.scenario_init import PATHS, figures

if TYPE_CHECKING:
    # Imported where used: `gcf-mesh robot --connect` runs a GCF robot, which needs no numpy.
    import numpy as np
from gcf_mesh.cli.root import (
    JsonOpt,
    ScenarioArg,
    app,
    complete_laws,
    complete_shapes,
    fail,
    load_any,
    option_given,
)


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
            autocompletion=complete_shapes,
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
            autocompletion=complete_laws,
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
            given = [p for p in team if option_given(ctx, p)]
            if given:
                fail(f"--{given[0]}: a team's option; --figure writes the figure as it is")
            text = si.figure_text(figure, si.schema_target(out), name)
        else:
            text = si.team_text(
                robots, groups, shape, spacing, law=law, path=path, seed=seed,
                name=name if name is not None else si.scenario_name(out),
                schema=si.schema_target(out), source=printable(str(out)),
            )  # fmt: skip
        spec = si.checked(text, printable(str(out)))
    except (si.InitOptionError, ScenarioError) as exc:
        fail(str(exc))
    try:
        si.write_new(out, text, force)
    except FileExistsError:
        fail(f"{out}: exists; --force overwrites it")
    except OSError as exc:
        fail(f"{out}: cannot write: {exc.strerror or exc}")
    typer.echo(f"{out}: scenario {spec.name!r}, {len(spec.robots)} robots, {spec.law} law")
    file, png = shlex.quote(str(out)), shlex.quote(out.with_suffix(".png").name)
    typer.echo(f"run it: gcf-mesh sim {file} --plot {png}, or gcf-mesh up {file}")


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
    s = load_any(file)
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
    s = load_any(file)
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
