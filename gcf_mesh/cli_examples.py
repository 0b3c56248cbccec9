"""The examples each ``gcf-mesh`` command's help ends with.

Real commands on the shipped ``configs/`` files, as a newcomer types them at a clone's root:
the first of each is the common case, the second (if any) a useful option.
``tests/unit/test_cli_help.py`` checks that every command has one or two, that each parses
as its command's arguments, that every file they name is in the repository, and runs the
quick ones. Imported by :mod:`gcf_mesh.cli`, so plain Python (no numpy).
"""

from __future__ import annotations

__all__ = ["EXAMPLES", "TOUR", "epilog"]

TOUR: tuple[str, ...] = (
    "gcf-mesh sim configs/fig08_triangle_column.yaml --plot fig08.png",
    "gcf-mesh up configs/fig08_triangle_column.yaml",
    "gcf-mesh init team.yaml --robots 12 --groups 3 && gcf-mesh sim team.yaml",
)
"""What ``gcf-mesh --help`` ends with: a paper figure simulated, the same as processes, a
scenario of one's own."""

EXAMPLES: dict[str, tuple[str, ...]] = {
    "init": (
        "gcf-mesh init team.yaml --robots 12 --groups 3 --shape wedge",
        "gcf-mesh init fig8.yaml --figure 8",
    ),
    "schema": (
        "gcf-mesh schema > scenario.schema.json",
        "gcf-mesh schema --path",
    ),
    "validate": (
        "gcf-mesh validate configs/fig12_grouped.yaml",
        "gcf-mesh validate configs/switch_wedge_column.yaml",
    ),
    "topology": (
        "gcf-mesh topology configs/fig08_triangle_column.yaml",
        "gcf-mesh topology configs/fig12_grouped.yaml --json",
    ),
    "sim": (
        "gcf-mesh sim configs/fig08_triangle_column.yaml --plot fig08.png",
        "gcf-mesh sim configs/fig09_triangle.yaml --law lpsi --record fig09.mcap",
    ),
    "up": (
        "gcf-mesh up configs/fig08_triangle_column.yaml",
        "gcf-mesh up configs/fig12_grouped.yaml --clock lockstep --headless --run fig12",
    ),
    "router": (
        "gcf-mesh router --listen tcp/127.0.0.1:7448 --connect tcp/127.0.0.1:7447",
        "gcf-mesh router --listen tcp/0.0.0.0:7447 --connect tcp/A:7447 --users robots-b.txt "
        "--user site-b --password-file site-b.password",
    ),
    "analyze": (
        "gcf-mesh analyze runs/fig12.mcap --plot runs/fig12-plots",
        "gcf-mesh analyze --compare runs/fig11.mcap runs/fig12.mcap",
    ),
    "recover": ("gcf-mesh recover runs/fig12.mcap runs/fig12-recovered.mcap",),
    "layout": (
        "gcf-mesh layout runs/fig12.mcap -o fig12-layout.json",
        "gcf-mesh layout configs/fig08_triangle_column.yaml -o fig08-layout.json",
    ),
    "sweep": (
        "gcf-mesh sweep configs/fig12_grouped.yaml --seeds 0:10 --latency 0,0.1 --loss 0",
        "gcf-mesh sweep configs/fig12_grouped.yaml --law gcf,lpsi --topology grouped,flat",
    ),
    "certs": ("gcf-mesh certs pki --name router --name robot-10 --host 192.0.2.10",),
    "robot": (
        "gcf-mesh robot --connect tcp/127.0.0.1:7447 --run demo",
        "gcf-mesh robot --connect tcp/A:7447 --run demo --group b --slot 0,-3",
    ),
    "formation": (
        "gcf-mesh formation demo --group a --shape column --connect tcp/127.0.0.1:7447",
        "gcf-mesh formation demo --group leaders --shape line --spacing 5 "
        "--connect tcp/127.0.0.1:7447",
    ),
    "view": ("gcf-mesh view demo --connect tcp/127.0.0.1:7447 --foxglove 8765",),
    "ros2": ("gcf-mesh ros2 demo --connect tcp/127.0.0.1:7447 --namespace /gcf",),
}
"""Each command's examples, by the command's name."""


def epilog(command: str | None) -> str:
    """The help's closing section for ``command`` (None: ``gcf-mesh`` itself): its
    examples, one a line, kept as they are (click's ``\\b`` marks a paragraph it must not
    re-wrap)."""
    examples = TOUR if command is None else EXAMPLES[command]
    lines = "\n".join(f"  {example}" for example in examples)
    return f"Examples:\n\n\b\n{lines}"
