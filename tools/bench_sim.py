"""Real-time factor of the in-process simulator (``gcf-mesh sim``) for 10 and 100 robots.

Usage: ``.venv/bin/python tools/bench_sim.py [--repeat 5]``. The real-time factor is
simulated seconds per wall-clock second; the best of ``--repeat`` runs is reported, since
this machine is shared and noise only ever slows a run down. Targets: >= 1000x for 10
robots, >= 200x for 100.
"""

from __future__ import annotations

import argparse
import time

from gcf_mesh.generate import generated_scenario
from gcf_mesh.laws.gcf.simulate import simulate

TARGETS = {10: 1000.0, 100: 200.0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--duration", type=float, default=30.0)
    args = parser.parse_args()
    print(f"{'robots':>6} {'sim s':>6} {'best wall s':>11} {'RTF':>8} {'target':>7}  converged")
    for n, target in TARGETS.items():
        s = generated_scenario(n, duration=args.duration)
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            r = simulate(s)
            walls.append(time.perf_counter() - t0)
        best = min(walls)
        rtf = s.duration / best
        print(
            f"{n:>6} {s.duration:>6.0f} {best:>11.4f} {rtf:>7.0f}x {target:>6.0f}x  "
            f"{r.convergence_time is not None}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
