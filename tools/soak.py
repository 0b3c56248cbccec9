"""Soak of the distributed runtime: RSS of every process kind over a long realtime run.

Usage: ``.venv/bin/python tools/soak.py [--robots 50] [--minutes 10] [--sample-every 5]
[--out DIR] [--tracemalloc]``

Generates a realtime scenario of N robots (:mod:`gcf_mesh.generate`) that lasts longer than
the soak, runs ``gcf-mesh up --headless --json`` on it (recording on, as usual) in its own
process group with its runs dir in ``DIR/runs``, and reads ``VmRSS`` from ``/proc/PID/status``
of every process of the mesh (the launcher, and the router, supervisor, plant and robots of
``mesh.json``) every few seconds. After ``--minutes`` (time 0: the mesh's processes are
spawned) it stops the mesh as Ctrl-C would (SIGINT to the launcher's process group), kills
whatever is left after a grace period, and prints per kind (robots: median and max over the
robot processes): RSS at the end of the first minute and at the end, the growth from the mean
of the second minute to the mean of the last minute, and the least-squares slope from minute
1 on. Samples go to ``DIR/samples.csv``, everything to ``DIR/soak.json``.

``--tracemalloc`` puts a ``sitecustomize`` on the mesh's ``PYTHONPATH`` that, in the
launcher, router, supervisor, plant, robot-1 and robot-2, starts :mod:`tracemalloc` at the end
of the first minute and rewrites ``DIR/trace/<kind>-<pid>.txt`` every minute with what was
allocated since and is still alive, by traceback (KiB/min per site), and the process's RSS
(RSS that grows more than that is native: Zenoh or the allocator). Tracing slows the traced
processes and its snapshots step their RSS up: a traced run's RSS figures are not the soak's
(robot-3 on, untraced, still are). Set ``GCF_SOAK_TRACE_PERIOD`` (s) to change the minute.

The children import ``gcf_mesh`` as the launcher does (``python -m``, cwd ``DIR``, the same
environment): ``soak.json`` records which copy that is.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from gcf_mesh.generate import generated_yaml

RUN = "soak"
GRACE = 30.0  # s for the launcher to stop the mesh after SIGINT
TRACED = ("launcher", "router", "supervisor", "plant", "robot-1", "robot-2")

TRACE_SITE = """\
\"\"\"Written by tools/soak.py --tracemalloc: trace this process if GCF_SOAK_TRACE says so.\"\"\"
import os


def _soak_trace():
    import linecache
    import sys
    import threading
    import time
    import tracemalloc

    words = open("/proc/self/cmdline", "rb").read().decode(errors="replace").split("\\0")
    module = next((w for w in words if w.startswith("gcf_mesh")), "")
    kind = "launcher" if module == "gcf_mesh" else module.rsplit(".", 1)[-1]
    if kind == "robot" and "--id" in words:
        kind = "robot-" + words[words.index("--id") + 1]
    if kind not in os.environ["GCF_SOAK_TRACE_KINDS"].split(","):
        return
    out = os.path.join(os.environ["GCF_SOAK_TRACE"], f"{kind}-{os.getpid()}.txt")
    period = float(os.environ.get("GCF_SOAK_TRACE_PERIOD", "60"))
    ignore = [  # tracemalloc's own, and what this thread's reports allocate
        tracemalloc.Filter(False, tracemalloc.__file__),
        tracemalloc.Filter(False, linecache.__file__),
        tracemalloc.Filter(False, __file__, all_frames=True),
    ]

    def rss():
        for line in open("/proc/self/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
        return float("nan")

    def loop():
        # Traced from the end of the first minute on: what a snapshot holds was allocated
        # since then and is still alive, i.e. the growth (and a few transients).
        began = time.time()
        time.sleep(period)
        tracemalloc.start(int(os.environ.get("GCF_SOAK_TRACE_FRAMES", "8")))
        since, rss0 = time.time(), rss()
        while True:
            time.sleep(period)
            snap = tracemalloc.take_snapshot().filter_traces(ignore)
            traced, minutes = tracemalloc.get_traced_memory()[0], (time.time() - since) / 60
            pkg = getattr(sys.modules.get("gcf_mesh"), "__file__", None)
            lines = [
                f"{kind} pid {os.getpid()} gcf_mesh {pkg}",
                f"t {time.time() - began:.0f} s, traced from {since - began:.0f} s on",
                f"rss {rss0:.1f} -> {rss():.1f} MB",
                f"alive of what was allocated since: {traced / 2**20:.2f} MB "
                f"({traced / 2**20 / minutes:.3f} MB/min)",
                "",
            ]
            for st in snap.statistics("traceback")[:25]:
                lines.append(
                    f"{st.size / 1024:.1f} KiB ({st.size / 1024 / minutes:.1f} KiB/min) "
                    f"in {st.count} blocks"
                )
                lines += ["    " + s for s in st.traceback.format(most_recent_first=True)]
            with open(out + ".tmp", "w") as f:
                f.write("\\n".join(lines) + "\\n")
            os.replace(out + ".tmp", out)

    threading.Thread(target=loop, name="soak-trace", daemon=True).start()


if os.environ.get("GCF_SOAK_TRACE"):
    _soak_trace()
"""


def proc_stat(pid: int) -> tuple[int, int, str] | None:
    """(process group, start time in clock ticks, state) of a process, None if gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(fields[2]), int(fields[19]), fields[0]


def rss_mb(pid: int) -> float | None:
    """Resident set size of a process [MB], None if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None  # gone, or a zombie (no VmRSS line)


def group_members(pgid: int) -> list[int]:
    """Live (not zombie) processes in process group ``pgid``."""
    pids = [int(e.name) for e in Path("/proc").iterdir() if e.name.isdigit()]
    return [p for p in pids if (st := proc_stat(p)) is not None and st[0] == pgid and st[2] != "Z"]


def kind_of(name: str) -> str:
    return "robot" if name.startswith("robot-") else name


def read_mesh(path: Path, proc: subprocess.Popen[bytes], timeout: float) -> dict[str, Any]:
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        with contextlib.suppress(OSError, ValueError):
            return dict(json.loads(path.read_text()))
        time.sleep(0.2)
    raise SystemExit(f"the mesh did not start (see {path.parent.parent.parent}/up.err)")


def stop_mesh(proc: subprocess.Popen[bytes], pids: dict[str, tuple[int, int]]) -> list[str]:
    """SIGINT to the launcher's process group, as Ctrl-C in a terminal; then SIGKILL to what
    is left of the group or of the mesh's processes. Returns the names of those killed."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(GRACE)
    deadline = time.time() + 5.0  # children the launcher did not wait for may still be going

    def left() -> dict[int, str]:
        named = {pid: name for name, (pid, start) in pids.items() if _same(pid, start)}
        return {**{pid: f"pgid member {pid}" for pid in group_members(proc.pid)}, **named}

    while (rest := left()) and time.time() < deadline:
        time.sleep(0.2)
    for pid in rest:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(5.0)
    return sorted(rest.values())


def _same(pid: int, start: int) -> bool:
    st = proc_stat(pid)
    return st is not None and st[1] == start and st[2] != "Z"


def series(samples: list[dict[str, Any]], kind: str, how: str) -> list[tuple[float, float]]:
    """(t [s], RSS [MB]) of one kind; several processes reduced per sample by ``how``."""
    by_t: dict[float, list[float]] = {}
    for s in samples:
        if s["kind"] == kind:
            by_t.setdefault(s["t"], []).append(s["rss_mb"])
    reduce = max if how == "max" else statistics.median
    return [(t, float(reduce(v))) for t, v in sorted(by_t.items())]


def figures(points: list[tuple[float, float]]) -> dict[str, float | None]:
    """RSS at 1 min and at the end, growth % (mean of minute 2 -> mean of the last minute),
    least-squares slope from 1 min on [MB/min]."""
    if not points:
        return {"rss_1min_mb": None, "rss_end_mb": None, "growth_pct": None, "mb_per_min": None}
    end = points[-1][0]
    at_1 = next((v for t, v in points if t >= 60.0), None)
    second = [v for t, v in points if 60.0 <= t < 120.0]
    last = [v for t, v in points if t >= max(end - 60.0, 120.0)]
    growth = None
    if second and last:
        growth = 100.0 * (statistics.fmean(last) / statistics.fmean(second) - 1.0)
    tail = [(t, v) for t, v in points if t >= 60.0]
    slope = None
    if len(tail) >= 3:
        tm, vm = statistics.fmean(t for t, _ in tail), statistics.fmean(v for _, v in tail)
        num = sum((t - tm) * (v - vm) for t, v in tail)
        den = sum((t - tm) ** 2 for t, _ in tail)
        slope = 60.0 * num / den if den > 0 else None
    return {
        "rss_1min_mb": at_1,
        "rss_end_mb": points[-1][1],
        "growth_pct": growth,
        "mb_per_min": slope,
    }


def table(samples: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for kind, how in [
        ("launcher", "one"),
        ("router", "one"),
        ("supervisor", "one"),
        ("plant", "one"),
        ("robot", "median"),
        ("robot", "max"),
    ]:
        label = kind if how == "one" else f"robot ({how})"
        rows.append({"kind": label, **figures(series(samples, kind, how))})
    return rows


def print_table(rows: list[dict[str, Any]]) -> None:
    def f(v: float | None, spec: str) -> str:
        return "-" if v is None else format(v, spec)

    print(f"{'kind':<15} {'RSS@1min MB':>12} {'RSS@end MB':>11} {'growth %':>9} {'MB/min':>8}")
    for r in rows:
        print(
            f"{r['kind']:<15} {f(r['rss_1min_mb'], '.1f'):>12} {f(r['rss_end_mb'], '.1f'):>11} "
            f"{f(r['growth_pct'], '+.1f'):>9} {f(r['mb_per_min'], '+.2f'):>8}"
        )


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=50)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--sample-every", type=float, default=5.0, help="seconds")
    parser.add_argument("--out", type=Path, default=None, help="default runs/soak-<time>")
    parser.add_argument("--tracemalloc", action="store_true", help="trace allocations too")
    args = parser.parse_args()
    out = (args.out or Path("runs") / time.strftime("soak-%Y%m%dT%H%M%S")).resolve()
    runs = out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    scenario = out / f"soak{args.robots}.yaml"
    scenario.write_text(generated_yaml(args.robots, duration=args.minutes * 60.0 + 120.0))
    env = dict(os.environ)
    if args.tracemalloc:
        site = out / "site"
        (out / "trace").mkdir(exist_ok=True)
        site.mkdir(exist_ok=True)
        (site / "sitecustomize.py").write_text(TRACE_SITE)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), env.get("PYTHONPATH")]))
        env.update(GCF_SOAK_TRACE=str(out / "trace"), GCF_SOAK_TRACE_KINDS=",".join(TRACED))
    # The copy of gcf_mesh the mesh imports: the launcher's cwd and environment decide.
    package = subprocess.run(
        [sys.executable, "-c", "import gcf_mesh; print(gcf_mesh.__file__)"],
        cwd=out,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    print(f"soak: {args.robots} robots, {args.minutes:g} min, gcf_mesh from {package}", flush=True)
    cmd = [sys.executable, "-m", "gcf_mesh", "up", str(scenario), "--headless", "--json"]
    cmd += ["--runs-dir", str(runs), "--run", RUN]
    previous = signal.signal(signal.SIGTERM, _interrupt)
    samples: list[dict[str, Any]] = []
    pids: dict[str, tuple[int, int]] = {}
    interrupted = False
    with open(out / "up.out", "wb") as stdout, open(out / "up.err", "wb") as stderr:
        proc = subprocess.Popen(
            cmd, cwd=out, env=env, stdout=stdout, stderr=stderr, start_new_session=True
        )
        try:
            mesh = read_mesh(runs / RUN / "mesh.json", proc, 120.0)
            t0 = time.time()
            names = {"launcher": proc.pid, **{k: int(v) for k, v in mesh["pids"].items()}}
            pids = {n: (p, st[1]) for n, p in names.items() if (st := proc_stat(p)) is not None}
            while proc.poll() is None and (t := time.time() - t0) < args.minutes * 60.0:
                for name, (pid, _) in pids.items():
                    if (rss := rss_mb(pid)) is not None:
                        samples.append(
                            {
                                "t": round(t, 1),
                                "name": name,
                                "kind": kind_of(name),
                                "pid": pid,
                                "rss_mb": rss,
                            }
                        )
                time.sleep(max(0.0, t0 + t + args.sample_every - time.time()))
        except KeyboardInterrupt:
            interrupted = True
            print("soak: interrupted, stopping the mesh", file=sys.stderr)
        finally:
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut this
            ended_early = proc.poll() is not None and not interrupted
            killed = stop_mesh(proc, pids)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            signal.signal(signal.SIGTERM, previous)
    summary: dict[str, Any] = {}
    with contextlib.suppress(OSError, ValueError):
        summary = json.loads((out / "up.out").read_text())
    rows = table(samples)
    result = {
        "robots": args.robots,
        "minutes": args.minutes,
        "sample_every_s": args.sample_every,
        "package": package,
        "command": cmd,
        "launcher_exit": proc.returncode,
        "ended_before_the_soak": ended_early,
        "interrupted": interrupted,
        "killed_after_grace": killed,
        "stopped_by": summary.get("stopped_by"),
        "t_end_measured_s": summary.get("t_end"),
        "table": rows,
        "samples": samples,
    }
    (out / "soak.json").write_text(json.dumps(result, indent=1))
    with open(out / "samples.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["t", "name", "kind", "pid", "rss_mb"])
        writer.writeheader()
        writer.writerows(samples)
    print_table(rows)
    print(
        f"launcher exit {proc.returncode}, stopped by {summary.get('stopped_by')}, supervisor "
        f"measured to t = {summary.get('t_end')} s; killed after the grace period: "
        f"{', '.join(killed) or 'nothing'}; samples in {out}"
    )
    if ended_early:
        print(f"soak: the mesh ended before the soak did; see {out / 'up.err'}", file=sys.stderr)
    return 130 if interrupted else 1 if ended_early or killed else 0


if __name__ == "__main__":
    raise SystemExit(main())
