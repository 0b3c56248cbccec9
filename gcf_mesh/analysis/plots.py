"""Figures like the paper's: trajectories with the formation drawn at a few instants, and
``e_f`` over time. The only module that imports matplotlib (with the Agg backend, so it
works without a screen)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "plot_analysis",
    "plot_heatmap",
    "plot_run",
    "plot_series",
    "robot_colours",
    "robot_label",
    "switch_marks",
]


def _save(fig: Any, out: str | Path) -> Path:
    fig.tight_layout()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


Colour = tuple[float, float, float, float]
"""An RGBA colour, as matplotlib's colour maps give them."""


def robot_colours(ids: Sequence[int]) -> dict[int, Colour]:
    """One colour per robot id, the same in every figure of a run: robot ``i`` is drawn in
    the same colour in the trajectories, ``e_f`` and ``V`` whatever order or subset of robots
    each figure takes (the path leader has no ``e_f``), and in ``sim --plot`` and ``analyze
    --plot`` of the same file. Ids in increasing order take ``tab10``'s colours (``tab20``'s
    beyond 10 robots, ``turbo`` sampled evenly beyond 20), so no two robots of a run share
    one."""
    unique = sorted(set(ids))
    n = len(unique)
    if n <= 10:
        cmap, at = plt.get_cmap("tab10"), [i / 10 + 0.05 for i in range(n)]
    elif n <= 20:
        cmap, at = plt.get_cmap("tab20"), [i / 20 + 0.025 for i in range(n)]
    else:
        cmap, at = plt.get_cmap("turbo"), [i / (n - 1) for i in range(n)]
    colours: dict[int, Colour] = {}
    for rid, x in zip(unique, at, strict=True):
        r, g, b, a = (float(c) for c in cmap(x))
        colours[rid] = (r, g, b, a)
    return colours


def robot_label(rid: int, leaders: Sequence[int] = ()) -> str:
    """A robot's name in a legend; the path leader (each robot that led, after failovers)
    says so."""
    return f"robot {rid} (path leader)" if rid in leaders else f"robot {rid}"


def plot_run(
    out: str | Path,
    title: str,
    times: NDArray[np.float64],
    poses: NDArray[np.float64],
    ids: Sequence[int],
    follower_ids: Sequence[int],
    e_f: NDArray[np.float64],
    tolerance: float,
    convergence_time: float | None,
    snapshots: int = 4,
    switches: Sequence[tuple[float, float | None]] = (),
    leaders: Sequence[int] = (),
) -> Path:
    """Write a two-panel PNG: (a) trajectories ``poses`` ``(T, 3, N)`` of robots ``ids``,
    each robot's start marked, and the robots' poses and headings at ``snapshots`` instants;
    the path leader(s) ``leaders`` drawn thicker and named so; (b) ``e_f`` ``(T, M)`` of
    ``follower_ids`` over ``times`` ``(T,)``, with each formation switch ``(t, re-forming
    time or None)`` [s] marked. Colours by :func:`robot_colours`; every mark is in a legend."""
    fig, (ax_xy, ax_e) = plt.subplots(1, 2, figsize=(12, 5))
    colours = robot_colours(ids)
    for i, rid in enumerate(ids):
        lead = rid in leaders
        ax_xy.plot(
            poses[:, 0, i],
            poses[:, 1, i],
            color=colours[rid],
            lw=2.4 if lead else 1.2,
            label=robot_label(rid, leaders),
            zorder=3 if lead else 2,
        )
        ax_xy.plot(poses[0, 0, i], poses[0, 1, i], "o", color=colours[rid], ms=4)
    ax_xy.plot([], [], "o", color="0.5", ms=4, label="start (each robot's colour)")
    instants: list[int] = (
        np.linspace(0, times.size - 1, snapshots).astype(int).tolist() if times.size else []
    )
    for n, k in enumerate(instants):
        label = None
        if n == 0:
            at = ", ".join(f"{times[j]:.1f}" for j in instants)
            label = f"pose (dot) and heading (arrow) at t = {at} s"
        ax_xy.plot(poses[k, 0], poses[k, 1], "k.", ms=6, label=label)
        for i in range(len(ids)):
            th = poses[k, 2, i]
            ax_xy.arrow(
                poses[k, 0, i],
                poses[k, 1, i],
                0.4 * np.cos(th),
                0.4 * np.sin(th),
                head_width=0.15,
                color="k",
                lw=0.5,
            )
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.set_title(f"(a) {title}: trajectories")
    ax_xy.legend(fontsize=7, loc="best")
    for m, rid in enumerate(follower_ids):
        ax_e.plot(times, e_f[:, m], lw=1.2, label=robot_label(rid, leaders), color=colours[rid])
    ax_e.axhspan(-tolerance, tolerance, color="0.9", label=f"|e_f| < {tolerance:g} m")
    if convergence_time is not None:
        ax_e.axvline(
            convergence_time,
            color="k",
            ls="--",
            lw=0.8,
            label=f"converged at {convergence_time:.2f} s",
        )
    _mark_switches(ax_e, switches)
    ax_e.set_xlabel("t [s]")
    ax_e.set_ylabel("e_f [m] (Eq. 32)")
    unmeasured = [rid for rid in leaders if rid not in follower_ids]
    ax_e.set_title(
        "(b) formation position error"
        + (f" (path leader {', '.join(map(str, unmeasured))}: none)" if unmeasured else "")
    )
    ax_e.legend(fontsize=7, loc="best")
    return _save(fig, out)


def _mark_switches(ax: Any, switches: Sequence[tuple[float, float | None]]) -> None:
    """A dotted line at each switch (one per time) and a shaded span until re-formed."""
    seen: dict[float, float | None] = {}
    for t, took in switches:  # switches of one tick: the slowest re-forming
        if t in seen and (seen[t] is None or took is None):
            seen[t] = None
        else:
            seen[t] = max(took, seen.get(t) or 0.0) if took is not None else None
    for n, (t, took) in enumerate(sorted(seen.items())):
        words = f"re-formed in {took:.2f} s" if took is not None else "not re-formed"
        ax.axvline(t, color="tab:red", ls=":", lw=1.0, label=f"switch at {t:.2f} s: {words}")
        if took is not None:
            ax.axvspan(t, t + took, color="tab:red", alpha=0.08, label=None if n else "re-forming")


def plot_series(
    out: str | Path,
    title: str,
    times: NDArray[np.float64],
    values: NDArray[np.float64],
    robots: Sequence[int],
    colours: Mapping[int, Colour],
    ylabel: str,
    log: bool = False,
    switches: Sequence[tuple[float, float | None]] = (),
    leaders: Sequence[int] = (),
) -> Path:
    """One curve per column of ``values`` ``(T, M)`` over ``times`` ``(T,)``, column ``m``
    robot ``robots[m]``'s, in its colour of the run (``colours``, :func:`robot_colours` of
    every robot of the run, so that it matches the trajectories); formation switches
    marked as in :func:`plot_run`."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for m, rid in enumerate(robots):
        ax.plot(times, values[:, m], lw=1.2, label=robot_label(rid, leaders), color=colours[rid])
    _mark_switches(ax, switches)
    if log:
        ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7, loc="best")
    return _save(fig, out)


def plot_heatmap(
    out: str | Path,
    title: str,
    rows: Sequence[float],
    cols: Sequence[float],
    values: NDArray[np.float64],
    row_label: str,
    col_label: str,
    value_label: str,
    labels: Sequence[Sequence[str]] | None = None,
) -> Path:
    """A heatmap of ``values`` ``(len(rows), len(cols))``; NaN cells (did not converge) grey
    and marked. ``labels``: each cell's text (default: its value, or "never")."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    masked = np.ma.masked_invalid(values)
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("0.8")
    im = ax.imshow(masked, origin="lower", cmap=cmap, aspect="auto")
    ax.set_xticks(range(len(cols)), [f"{c:g}" for c in cols])
    ax.set_yticks(range(len(rows)), [f"{r:g}" for r in rows])
    for i in range(len(rows)):
        for j in range(len(cols)):
            if labels is not None:
                text = labels[i][j]
            else:
                text = "never" if np.isnan(values[i, j]) else f"{values[i, j]:.1f}"
            size = 8 if labels is None else 7  # three lines in a cell
            ax.text(j, i, text, ha="center", va="center", fontsize=size, color="w")
    ax.set_xlabel(col_label)
    ax.set_ylabel(row_label)
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label=value_label)
    return _save(fig, out)


def switch_marks(switches: list[dict[str, Any]]) -> list[tuple[float, float | None]]:
    """``(t, re-forming time)`` of each switch of a summary or report, for the plots."""
    return [(float(sw["t"]), sw["reform_time"]) for sw in switches]


def plot_analysis(a: Any, out: Path) -> list[Path]:
    """``analyze --plot``: the trajectories, ``e_f`` and ``V`` of analysis ``a`` as PNGs in
    ``out``, each robot in one colour across the three (the path leaders named); the files
    written."""
    from gcf_mesh.analysis.analyze import pose_history, robot_ids

    times, poses, e_f, values = pose_history(a)
    ids = robot_ids(a)
    colours = robot_colours(ids)
    leaders = list(a.meter.leaders)
    _, overall = a.meter.convergence()
    marks = switch_marks(a.switch_report())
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
