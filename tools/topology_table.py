"""``gcf-mesh sim`` of scenario files under each topology ("without grouping" and Eq. 15's),
one line each: edges, edges added for the spanning tree, the second-smallest real part of
L's eigenvalues at the start, convergence time, final ``max |e_f|`` and, for ``range``,
the follower-ticks spent cut off. The table in docs/decisions.md::

    .venv/bin/python tools/topology_table.py configs/fig12_grouped.yaml configs/grouped20.yaml

The scenarios are run as they are (gains, durations, start poses): a mode that does not
converge within the file's duration says so (``never``).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import law_of, load_scenario, with_topology
from gcf_mesh.sweep import parse_topologies

WORDS = (
    "grouped",
    "flat",
    "star",
    "nearest:1",
    "nearest:2",
    "nearest:3",
    "range:6",
    "range:8",
    "range:12",
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", help="formation scenario files")
    parser.add_argument(
        "--topology", default=",".join(WORDS), help="comma-separated modes (nearest:K, range:R)"
    )
    args = parser.parse_args(argv)
    print(
        "| scenario | topology | edges | added | lambda_2(L) | converged "
        "| final max abs e_f | cut-off ticks |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for path in args.files:
        base = load_scenario(path)
        for word in args.topology.split(","):
            try:
                s = with_topology(base, **(parse_topologies(word)[0].section or {}))
            except (ScenarioError, ValueError) as exc:
                print(f"| {base.name} | {word} | refused: {exc} | | | | | |")
                continue
            run = law_of(s).simulate(s)
            ev = np.sort(s.topology.eigenvalues().real)
            t = run.convergence_time
            shown = f"{t:.2f} s" if t is not None else "never"
            cut = run.extras.get("cut_off_ticks", "-")
            print(
                f"| {s.name} ({len(s.robots)}) | {s.topology_label} | {int(s.adjacency.sum())} "
                f"| {len(s.added_edges)} | {ev[1]:.3f} | {shown} "
                f"| {abs(run.error[-1]).max():.3f} m | {cut} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
