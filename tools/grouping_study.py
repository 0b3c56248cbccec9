"""The grouping study of docs/paper.md: grouped against every graph without grouping, over
random start sets, on three networks; and GCF against PFC (the paper's Table 1) over seeds.

Usage: ``.venv/bin/python tools/grouping_study.py [--out runs/grouping-study] [--seeds 0:20]
[--workers N]``. Every part is a ``gcf-mesh sweep`` (Dask, resumable: run it again and only
what is missing runs), so the figures are the command's own; this script only chooses the
points and tabulates ``runs.csv``:

* teams of 9 (``configs/fig12_grouped.yaml``), 20 (``configs/grouped20.yaml``) and 50 robots
  (``configs/grouped50.yaml``), each from ``--seeds`` random start sets drawn behind the
  path leader (regions below, at least 1 m apart);
* topologies ``grouped``, ``flat`` (complete), ``star``, ``nearest:3`` and ``range:10``
  (``docs/decisions.md``, *Graphs without grouping*);
* networks: ideal; 50 +- 10 ms with 10 % loss (every link, ``sim`` emulates it as lockstep
  does); and ideal links into receivers of :data:`CAPACITY`, which the complete graph
  exceeds (the receivers' load and drops of each topology are tabulated from one run of the
  file's own starts). ``range`` is simulated on the ideal network only (``sim`` refuses an
  emulated network under a changing graph);
* per point: share converged, mean and median convergence time with the sweep's 95 %
  t-interval (over converged runs), and the paired difference grouped - variant per seed
  (both converged), with its own 95 % t-interval: the paper's claim is that grouping
  converges faster, i.e. the difference is negative.

Output: ``OUT/<part>/`` (each sweep's files) and ``OUT/table.md`` (what docs/paper.md quotes).
"""

from __future__ import annotations

import argparse
import csv
import math
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from statistics import mean, median, stdev

import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
TOPOLOGIES = ("grouped", "flat", "star", "nearest:3", "range:10")
CAPACITY = {"capacity": 100, "queue": 5}
"""The receiver of the third network: 100 messages/s, 5 waiting. A complete graph at 20 Hz
sends each robot (N - 1) * 20 a second (160 at 9 robots, 980 at 50); in groups of five a
follower gets 80, a group leader (4 + the other leaders) * 20."""


@dataclass(frozen=True)
class Team:
    label: str
    file: Path
    region: str  # XMIN,XMAX,YMIN,YMAX [m]


TEAMS = (
    Team("9", CONFIGS / "fig12_grouped.yaml", "-12,0,-8,8"),
    Team("20", CONFIGS / "grouped20.yaml", "-20,0,-12,12"),
    Team("50", CONFIGS / "grouped50.yaml", "-30,0,-25,25"),
)
NETWORKS = {"ideal": ("0", "0"), "lossy": ("0.05", "0.1"), "capacity": ("0", "0")}
"""latency [s], loss of each network (``capacity``: the links are ideal, the receivers not)."""


def _t95(n: int) -> float:
    """Student's t quantile 0.975 for n - 1 degrees of freedom (scipy's, as the sweep)."""
    from scipy.stats import t

    return float(t.ppf(0.975, n - 1))


def _interval(values: Sequence[float]) -> tuple[float, float, float] | None:
    """Mean and 95 % t-interval of ``values`` (None for fewer than two)."""
    if len(values) < 2:
        return None
    m, half = mean(values), _t95(len(values)) * stdev(values) / math.sqrt(len(values))
    return m, m - half, m + half


def sweep(out: Path, file: Path, seeds: str, workers: int, *args: str) -> None:
    """One ``gcf-mesh sweep`` (resumable) into ``out``."""
    cmd = [
        sys.executable, "-m", "gcf_mesh", "sweep", str(file), "--seeds", seeds,
        "--workers", str(workers), "--out", str(out), "--json", *args,
    ]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode not in (0, 3):  # 3: some run failed; its row says why
        raise SystemExit(f"{' '.join(cmd)}: exit {done.returncode}\n{done.stderr}")


def rows(out: Path) -> list[dict[str, str]]:
    with open(out / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))


def _fmt(t: tuple[float, float, float] | None) -> str:
    return "-" if t is None else f"{t[0]:.2f} [{t[1]:.2f}, {t[2]:.2f}]"


def point_lines(team: str, network: str, runs: list[dict[str, str]]) -> list[str]:
    """Table lines of one team on one network: per topology, and grouped - it paired."""
    by: dict[str, dict[int, dict[str, str]]] = {}
    for r in runs:
        by.setdefault(r["topology"], {})[int(r["seed"])] = r
    grouped = by.get("grouped", {})
    lines = []
    for topo in TOPOLOGIES:
        if topo not in by:
            continue
        point = by[topo]
        ok = [r for r in point.values() if not r["error"]]
        conv = [float(r["convergence_time_s"]) for r in ok if r["converged"] == "true"]
        share = f"{len(conv)}/{len(ok)}" + (
            f" ({len(point) - len(ok)} refused)" if len(ok) < len(point) else ""
        )
        times = _interval(conv)
        med = f"{median(conv):.2f}" if conv else "-"
        diff = "-"
        if topo != "grouped":
            pairs = [
                float(grouped[s]["convergence_time_s"]) - float(r["convergence_time_s"])
                for s, r in point.items()
                if s in grouped and r["converged"] == "true" and grouped[s]["converged"] == "true"
            ]
            diff = _fmt(_interval(pairs))
        lines.append(f"| {team} | {network} | {topo} | {share} | {_fmt(times)} | {med} | {diff} |")
    return lines


def _with_capacity(file: Path, out: Path) -> Path:
    """A copy of ``file`` whose robots receive at :data:`CAPACITY`, in ``out/files``."""
    data = yaml.safe_load(file.read_text())
    data["network"] = {**(data.get("network") or {}), "receiver": dict(CAPACITY)}
    path = out / "files" / f"{file.stem}-capacity.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _load_lines(team: str, file: Path, topologies: Sequence[str]) -> list[str]:
    """The receivers' load under each topology: one ``sim`` of the file's own starts."""
    from gcf_mesh.laws import law_of, load_scenario, with_topology
    from gcf_mesh.sweep import parse_topologies

    lines = []
    base = load_scenario(file)
    for word in topologies:
        spec = with_topology(base, **(parse_topologies(word)[0].section or {}))
        got = law_of(spec).simulate(spec).extras["receiver_load"]
        share = got["dropped"] / got["arrived"] if got["arrived"] else 0.0
        lines.append(
            f"| {team} | {word} | {got['arrived']:,} | {got['queued']:,} | "
            f"{got['dropped']:,} ({share:.0%}) |"
        )
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "grouping-study")
    parser.add_argument("--seeds", default="0:20")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    began = time.time()
    table = [
        "| robots | network | topology | converged | mean [95 % CI] s | median s "
        "| grouped - it, paired [95 % CI] s |",
        "|---|---|---|---|---|---|---|",
    ]
    load = [
        "",
        f"| robots | topology | states reaching a receiver | waited | dropped by the queue "
        f"({CAPACITY['capacity']}/s, {CAPACITY['queue']} waiting) |",
        "|---|---|---|---|---|",
    ]
    for team in TEAMS:
        for network, (latency, loss) in NETWORKS.items():
            topologies = TOPOLOGIES if network == "ideal" else TOPOLOGIES[:-1]
            out = args.out / f"{team.label}-{network}"
            file = team.file if network != "capacity" else _with_capacity(team.file, args.out)
            if network == "capacity":
                load += _load_lines(team.label, file, topologies)
            sweep(
                out, file, args.seeds, args.workers, "--starts", "random",
                f"--region={team.region}", "--min-spacing", "1", "--topology",
                ",".join(topologies), "--latency", latency, "--loss", loss,
            )  # fmt: skip
            table += point_lines(team.label, network, rows(out))
    table += load
    table += [
        "",
        "| law | file | converged | mean [95 % CI] s | median s |",
        "|---|---|---|---|---|",
    ]
    for law, file, region in (
        ("gcf", CONFIGS / "fig14_spiral_gcf6.yaml", "-8,0,-6,6"),  # the paper's 6 robots
        ("gcf", CONFIGS / "fig14_spiral_gcf.yaml", "-8,0,-6,6"),
        ("pfc", CONFIGS / "fig13_spiral_pfc.yaml", "-8,8,-8,8"),
    ):
        out = args.out / f"table1-{file.stem}"
        sweep(out, file, args.seeds, args.workers, "--starts", "random", f"--region={region}",
              "--min-spacing", "1", "--latency", "0", "--loss", "0")  # fmt: skip
        ok = [r for r in rows(out) if not r["error"]]
        conv = [float(r["convergence_time_s"]) for r in ok if r["converged"] == "true"]
        med = f"{median(conv):.2f}" if conv else "-"
        table.append(
            f"| {law} | {file.name} | {len(conv)}/{len(ok)} | {_fmt(_interval(conv))} | {med} |"
        )
    took = time.time() - began
    text = "\n".join(table) + f"\n\n(took {took:.0f} s with {args.workers} workers)\n"
    (args.out / "table.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
