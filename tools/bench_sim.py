"""Real-time factor of the in-process simulator (``gcf-mesh sim``) for 10 and 100 robots,
on an ideal network and with link emulation on, side by side.

Usage: ``.venv/bin/python tools/bench_sim.py [--repeat 5] [--duration 30] [--robots 10,100]
[--mode grouped|flat] [--paths] [--against REV] [--compile]``.
The real-time factor is simulated seconds per wall-clock second; the best of ``--repeat``
runs is reported, since this machine is shared and noise only ever slows a run down. The
network is ``50 +- 10 ms`` (normal jitter) with 10 % loss on every link (robot to robot,
plant to robot, robot to plant), as ``tools/reproduce_paper.py``'s realistic one. Targets,
with the network on: >= 1000x for 10 robots, >= 500x for 100. ``setup s`` is the part of a
networked run spent deciding every link's messages before the first tick
(:mod:`gcf_mesh.netem.schedule`). ``--against REV`` also times the simulator module
(``gcf_mesh/laws/gcf/simulate.py``) of git revision ``REV`` (``main``, a commit) with that
revision's compiled kernels (``kernel.py``, ``netem/streams.py``), its runs interleaved with
today's in the same process, so that the two see the same load.
``--paths`` also times the network model's compiled kernel and its numpy reference apart
(``GCF_MESH_JIT=0`` runs the reference). ``--compile`` times, in fresh processes, the first
``sim`` of a small networked scenario with numba's cache empty (compiling the kernel), with
it filled (loading the kernel), and with ``GCF_MESH_JIT=0``, and a second ``sim`` after it.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import numpy as np

from gcf_mesh.generate import generated_scenario
from gcf_mesh.laws.gcf import simulate as gcf_sim
from gcf_mesh.netem import LinkConfig
from gcf_mesh.scenario import NetworkSpec, Scenario

TARGETS = {10: 1000.0, 100: 500.0}
"""Robots -> real-time factor wanted with the network on."""

NETWORKS = {
    "ideal": NetworkSpec(LinkConfig(), {}),
    "50+-10ms 10%": NetworkSpec(LinkConfig(latency=0.05, jitter=0.01, loss=0.1), {}),
}


@dataclasses.dataclass(frozen=True)
class _Revision:
    """Another revision's simulator: its ``simulate`` module and the compiled modules it
    imports when it runs, by the name it imports them by."""

    simulate: ModuleType
    kernels: dict[str, ModuleType]


def _best(
    s: Scenario, repeat: int, against: _Revision | None = None
) -> tuple[float, bool, float | None]:
    """Best wall time [s] of ``repeat`` simulations of ``s``, whether it converged, and the
    best wall time [s] of the revision ``against`` (its runs interleaved), if given."""
    walls, other = [], []
    converged = False
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = gcf_sim.simulate(s)
        walls.append(time.perf_counter() - t0)
        converged = r.convergence_time is not None
        if against is not None:
            with _swapped(against.kernels):
                t0 = time.perf_counter()
                against.simulate.simulate(s)
                other.append(time.perf_counter() - t0)
    return min(walls), converged, min(other) if other else None


_KERNELS = {
    "gcf_mesh.laws.gcf.kernel": "gcf_mesh/laws/gcf/kernel.py",
    "gcf_mesh.netem.streams": "gcf_mesh/netem/streams.py",
}
"""The compiled modules the simulator imports inside its functions (so that a run of another
revision's simulator can be given that revision's own), and their files."""


def _module_at(rev: str) -> _Revision:
    """``gcf_mesh/laws/gcf/simulate.py`` and those of the :data:`_KERNELS` it has as they are
    at git revision ``rev``, imported apart (they import today's rest of the package). Their
    files go to a directory of the commit's, kept, so that numba's cache beside them holds."""
    root = Path(__file__).resolve().parent.parent

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=root, check=True, capture_output=True, text=True
        ).stdout

    folder = Path(tempfile.gettempdir()) / f"gcf_mesh_bench_{git('rev-parse', rev).strip()}"
    folder.mkdir(exist_ok=True)

    def load(name: str, file: str) -> ModuleType:
        path = folder / f"{name}.py"
        text = git("show", f"{rev}:{file}")
        if not path.exists() or path.read_text() != text:  # else its cache stays valid
            path.write_text(text)
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses and numba look their module up
        spec.loader.exec_module(module)
        return module

    files = set(git("ls-tree", "-r", "--name-only", rev, "gcf_mesh").split())
    kernels = {
        full: load(f"{full.rsplit('.', 1)[1]}_at_rev", file)
        for full, file in _KERNELS.items()
        if file in files  # an older revision may have no kernel
    }
    return _Revision(load("simulate_at_rev", "gcf_mesh/laws/gcf/simulate.py"), kernels)


@contextlib.contextmanager
def _swapped(modules: dict[str, ModuleType]) -> Iterator[None]:
    """``modules`` in ``sys.modules`` under their names, today's put back after."""
    saved = {name: sys.modules.get(name) for name in modules}
    sys.modules.update(modules)
    try:
        yield
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def _setup(s: Scenario, repeat: int) -> float:
    """Best wall time [s] of deciding every link of ``s`` (:func:`gcf_sim._link_schedules`)."""
    lead = s.index(s.path_leader)
    fol = np.array([i for i in range(len(s.ids)) if i != lead], dtype=np.intp)
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        gcf_sim._link_schedules(s, fol, s.steps + 1)
        walls.append(time.perf_counter() - t0)
    return min(walls)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--robots", default="10,100", help="comma-separated team sizes")
    parser.add_argument("--mode", default="grouped", help="topology: grouped or flat")
    parser.add_argument(
        "--paths",
        action="store_true",
        help="also time the network model's compiled kernel and numpy reference apart",
    )
    parser.add_argument(
        "--compile",
        action="store_true",
        help="also time the kernel's compilation and loading in fresh processes",
    )
    parser.add_argument(
        "--against",
        metavar="REV",
        help="also time the simulator of this git revision, interleaved (column 'REV RTF')",
    )
    args = parser.parse_args()
    if args.compile:
        _compile_times(args.repeat)
    against = _module_at(args.against) if args.against else None
    print(
        f"{'robots':>6} {'network':>13} {'sim s':>6} {'best wall s':>11} {'RTF':>8} "
        f"{'setup s':>8} {'target':>7}  converged" + ("  REV RTF" if against else "")
    )
    for n in (int(x) for x in args.robots.split(",")):
        base = generated_scenario(n, duration=args.duration, mode=args.mode)
        for name, net in NETWORKS.items():
            s = dataclasses.replace(base, network=net)
            best, converged, other = _best(s, args.repeat, against)
            setup = f"{_setup(s, args.repeat):8.4f}" if not net.ideal else f"{'-':>8}"
            target = f"{TARGETS[n]:>6.0f}x" if not net.ideal and n in TARGETS else f"{'':>7}"
            print(
                f"{n:>6} {name:>13} {s.duration:>6.0f} {best:>11.4f} "
                f"{s.duration / best:>7.0f}x {setup} {target}  {converged!s:>9}"
                + (f"  {s.duration / other:>6.0f}x" if other is not None else ""),
                flush=True,
            )
            if args.paths and not net.ideal:
                for path in (gcf_sim._run_network_kernel, gcf_sim._run_network_numpy):
                    # The reference whole: its links decided by link_decisions too.
                    jit = "1" if path is gcf_sim._run_network_kernel else "0"
                    os.environ[gcf_sim.JIT_ENV] = jit
                    wall = min(_wall(path, s) for _ in range(args.repeat))
                    os.environ.pop(gcf_sim.JIT_ENV)
                    print(f"{'':>6} {path.__name__:>24} {s.duration / wall:>7.0f}x", flush=True)
    return 0


_FIRST_RUN = """
import time
t0 = time.perf_counter()
import dataclasses, json
from gcf_mesh.generate import generated_scenario
from gcf_mesh.laws.gcf.simulate import simulate
from gcf_mesh.netem import LinkConfig
from gcf_mesh.scenario import NetworkSpec
s = dataclasses.replace(
    generated_scenario(5, duration=1.0),
    network=NetworkSpec(LinkConfig(latency=0.05, jitter=0.01, loss=0.1), {}),
)
t1 = time.perf_counter()
simulate(s)
t2 = time.perf_counter()
simulate(s)
t3 = time.perf_counter()
print(json.dumps([t1 - t0, t2 - t1, t3 - t2]))
"""


def _compile_times(repeat: int) -> None:
    """Print the wall times [s] of a fresh process's imports, first ``sim`` and second
    ``sim`` (5 robots, 1 s, networked): numba's cache empty, filled, and the kernel off."""
    print(f"{'first sim in a fresh process':<34} {'imports s':>9} {'first s':>8} {'second s':>8}")
    with tempfile.TemporaryDirectory() as cache:
        cases = [("cold (cache empty: compiles)", {"NUMBA_CACHE_DIR": cache}, 1)]
        cases += [("warm (cache filled: loads)", {"NUMBA_CACHE_DIR": cache}, repeat)]
        cases += [("GCF_MESH_JIT=0 (reference)", {"GCF_MESH_JIT": "0"}, repeat)]
        for name, env, times in cases:
            best: list[float] | None = None
            for _ in range(times):
                out = subprocess.run(
                    [sys.executable, "-c", _FIRST_RUN],
                    env={**os.environ, **env},
                    check=True,
                    capture_output=True,
                    text=True,
                ).stdout
                walls = json.loads(out)
                best = walls if best is None or walls[1] < best[1] else best
            assert best is not None
            print(f"{name:<34} {best[0]:>9.2f} {best[1]:>8.3f} {best[2]:>8.4f}", flush=True)


def _wall(run: Callable[[Scenario], object], s: Scenario) -> float:
    t0 = time.perf_counter()
    run(s)
    return time.perf_counter() - t0


if __name__ == "__main__":
    raise SystemExit(main())
