"""Write the Foxglove layout gcf-mesh ships: ``deploy/foxglove/gcf-mesh-layout.json``.

Usage: ``python tools/make_foxglove_layout.py [--robots 20] [-o FILE]``.

The generic layout, for any run of at most ``--robots`` robots: its e_f plot has one series
per id ``1..N`` (a robot that is not there draws nothing; the leader has no ``e_f``). The
panels are :mod:`gcf_mesh.recording.layout`'s; ``gcf-mesh layout RUN.mcap|FILE.yaml`` writes
one for a run's own robots instead.

``tests/unit/test_layout.py`` checks that the shipped file is what this script writes and
that every topic and field it names is one the recorder writes.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from gcf_mesh.recording.layout import layout as _layout
from gcf_mesh.recording.layout import layout_text, numbered

OUT = Path(__file__).resolve().parents[1] / "deploy" / "foxglove" / "gcf-mesh-layout.json"
ROBOTS = 20  # series in the e_f plot: ids 1..ROBOTS


def layout(robots: int = ROBOTS) -> dict[str, Any]:
    """The layout, for e_f series of robots 1..``robots``."""
    return _layout(numbered(robots))


def text(robots: int = ROBOTS) -> str:
    """The layout file's text (what is shipped, for the default ``robots``)."""
    return layout_text(numbered(robots))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", type=int, default=ROBOTS, help="e_f series: ids 1..N")
    parser.add_argument("-o", "--out", type=Path, default=OUT, help="where to write it")
    args = parser.parse_args()
    if args.robots < 1:
        parser.error(f"--robots: expected an integer >= 1, got {args.robots}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text(args.robots))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
