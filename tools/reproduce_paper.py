"""Reproduce the paper's cases (Figs. 8-14, Table 1) and its two claims, in one command.

Usage: ``.venv/bin/python tools/reproduce_paper.py [--out runs/reproduce] [--no-distributed]
[--laws gcf,kanayama,lpsi | --laws ""]``

Every case, GCF and PFC alike, runs in process (``gcf-mesh sim``) and distributed
(``gcf-mesh up`` in lockstep, so the figures do not depend on how loaded the machine is),
once with an ideal network and once with a realistic one (50 +- 10 ms latency and 10 % loss
on every link). Writes ``table.md`` and one PNG per case to ``--out`` and prints the table;
the claims are given as ratios of in-process and of realistic-network convergence times.

Then every formation case (all but PFC's own) runs under each formation law of ``--laws``
(``--law``: each law with its own gains, the same for every case, and the same tolerance):
in process with an ideal network (which ``up`` in lockstep reproduces exactly, a test
checks it) and distributed with the realistic network; ``laws.md`` holds that table.

On a terminal, a bar on stderr counts the runs (``sim`` and ``up`` alike); nothing is drawn
when stderr is not one.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import yaml

from gcf_mesh.progress import Bar, bar

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
REALISTIC = {"default": {"latency": 0.05, "jitter": 0.01, "loss": 0.1}}

# (label, file, robots, paper's convergence time or claim)
CASES = [
    ("Fig. 8 triangle + column (Eq. 16 graph)", "fig08_triangle_column.yaml", 5, "7 s"),
    ("Fig. 9 triangle", "fig09_triangle.yaml", 6, "6 s"),
    ("Fig. 10 rectangle", "fig10_rectangle.yaml", 6, "4 s"),
    ("Fig. 11 nine robots, flat", "fig11_flat.yaml", 9, "slower than Fig. 12"),
    ("Fig. 12 nine robots, grouped", "fig12_grouped.yaml", 9, "faster than Fig. 11"),
    ("20 robots, flat", "flat20.yaml", 20, "-"),
    ("20 robots, grouped", "grouped20.yaml", 20, "-"),
    ("Fig. 13 / Table 1: spiral, PFC", "fig13_spiral_pfc.yaml", 9, "4 s"),
    ("Table 1: spiral, GCF", "fig14_spiral_gcf6.yaml", 6, "3 s"),
    ("Fig. 14: spiral, GCF", "fig14_spiral_gcf.yaml", 10, "3 s"),
]


_progress = Bar()  # the runs done (main draws it on a terminal)


def _cli(*args: str, timeout: float = 600.0) -> dict[str, Any]:
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", *args], capture_output=True, text=True, timeout=timeout
    )
    if proc.returncode not in (0, 1):
        raise SystemExit(f"gcf-mesh {' '.join(args)} failed ({proc.returncode}): {proc.stderr}")
    _progress.advance()
    return dict(json.loads(proc.stdout))


def _is_pfc(path: Path) -> bool:
    return "pfc" in yaml.safe_load(path.read_text())


def runs(laws: list[str], distributed: bool) -> int:
    """How many ``gcf-mesh`` runs :func:`main` starts: per case ``sim`` (and ``up`` twice),
    then per formation case and law ``sim`` (and ``up``)."""
    formation_cases = sum(not _is_pfc(CONFIGS / name) for _, name, _, _ in CASES)
    return len(CASES) * (1 + 2 * distributed) + formation_cases * len(laws) * (1 + distributed)


def _distributed(
    path: Path, tmp: Path, network: dict[str, Any] | None, law: str | None = None
) -> float | None:
    data = yaml.safe_load(path.read_text())
    data["clock"] = {"mode": "lockstep"}
    if network is not None:
        data["network"] = network
    copy = tmp / f"{path.stem}-{'net' if network else 'ideal'}-{law or 'own'}.yaml"
    copy.write_text(yaml.safe_dump(data, sort_keys=False))
    options = ["--law", law] if law is not None else []
    summary = _cli(
        "up", str(copy), *options, "--headless", "--json", "--runs-dir", str(tmp / "runs")
    )
    t = summary["convergence_time"]
    return None if t is None else float(t)


def _fmt(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f} s"


def _ratio(a: float | None, b: float | None) -> str:
    return "-" if a is None or b is None else f"{a / b:.2f}"


def main() -> int:
    global _progress
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "reproduce")
    parser.add_argument("--no-distributed", action="store_true")
    parser.add_argument(
        "--laws", default="gcf,kanayama,lpsi", help="formation laws to compare ('' for none)"
    )
    args = parser.parse_args()
    laws = [x for x in args.laws.split(",") if x]
    args.out.mkdir(parents=True, exist_ok=True)
    with bar("runs", runs(laws, not args.no_distributed)) as _progress:
        return _reproduce(args, laws)


def _reproduce(args: argparse.Namespace, laws: list[str]) -> int:
    rows: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        for label, name, robots, paper in CASES:
            path = CONFIGS / name
            sim = _cli("sim", str(path), "--json", "--plot", str(args.out / f"{path.stem}.png"))
            row = {
                "label": label,
                "file": name,
                "robots": robots,
                "paper": paper,
                "law": sim["law"],
                "sim": sim["convergence_time"],
                "up": None,
                "up_net": None,
            }
            if not args.no_distributed:
                row["up"] = _distributed(path, tmp, None)
                row["up_net"] = _distributed(path, tmp, REALISTIC)
            rows[name] = row
            print(
                f"{label}: sim {_fmt(row['sim'])}, up {_fmt(row['up'])}, "
                f"up with 50 ms / 10 % loss {_fmt(row['up_net'])}",
                flush=True,
            )
    lines = [
        "| case | law | robots | paper | `sim` | `up`, ideal network "
        "| `up`, 50 +- 10 ms, 10 % loss |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows.values():
        lines.append(
            f"| {r['label']} (`{r['file']}`) | {r['law']} | {r['robots']} | "
            f"{r['paper']} | {_fmt(r['sim'])} | {_fmt(r['up'])} | {_fmt(r['up_net'])} |"
        )
    claims = [
        (
            "GCF (6 robots) / PFC (9 robots), spiral, as in Table 1",
            "fig14_spiral_gcf6.yaml",
            "fig13_spiral_pfc.yaml",
            "<= 0.75",
        ),
        (
            "GCF (10 robots) / PFC (9 robots), spiral",
            "fig14_spiral_gcf.yaml",
            "fig13_spiral_pfc.yaml",
            "<= 0.75",
        ),
        (
            "grouped / flat, 9 robots (Figs. 12 / 11)",
            "fig12_grouped.yaml",
            "fig11_flat.yaml",
            "<= 0.8",
        ),
        ("grouped / flat, 20 robots", "grouped20.yaml", "flat20.yaml", "<= 0.8"),
    ]
    lines += [
        "",
        "| claim | ratio (`sim`) | ratio (`up`, 50 ms, 10 % loss) | target |",
        "|---|---|---|---|",
    ]
    for label, a, b, target in claims:
        lines.append(
            f"| {label} | {_ratio(rows[a]['sim'], rows[b]['sim'])} | "
            f"{_ratio(rows[a]['up_net'], rows[b]['up_net'])} | {target} |"
        )
    table = "\n".join(lines) + "\n"
    (args.out / "table.md").write_text(table)
    print(table)
    if laws:
        compared = compare_laws(laws, args.out / "laws-runs", distributed=not args.no_distributed)
        (args.out / "laws.md").write_text(compared)
        print(compared)
    return 0


def compare_laws(laws: list[str], runs: Path, distributed: bool) -> str:
    """The table of every formation case under every law of ``laws``; the distributed runs
    (scenario copies, logs, recordings) stay in ``runs``."""
    head = " | ".join(f"{law}: `sim` / `up` 50 ms, 10 %" for law in laws)
    lines = [f"| case | robots | paper | {head} |", "|---|---|---|" + "---|" * len(laws)]
    runs.mkdir(parents=True, exist_ok=True)
    for label, name, robots, paper in CASES:
        path = CONFIGS / name
        if _is_pfc(path):
            continue
        cells = []
        for law in laws:
            sim = _cli("sim", str(path), "--law", law, "--json")["convergence_time"]
            net = _distributed(path, runs, REALISTIC, law) if distributed else None
            cells.append(f"{_fmt(sim)} / {_fmt(net) if distributed else '-'}")
            print(f"{label}, {law}: sim {_fmt(sim)}, up 50 ms / 10 % {_fmt(net)}", flush=True)
        lines.append(f"| {label} (`{name}`) | {robots} | {paper} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
