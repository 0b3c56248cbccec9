"""Figures like the paper's: trajectories with the formation drawn at a few instants, and
``e_f`` over time. The only module that imports matplotlib (with the Agg backend, so it
works without a screen)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

__all__ = ["plot_heatmap", "plot_run", "plot_series"]


def _save(fig: Any, out: str | Path) -> Path:
    fig.tight_layout()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
) -> Path:
    """Write a two-panel PNG: (a) trajectories ``poses`` ``(T, 3, N)`` with the formation
    outlined at ``snapshots`` instants, (b) ``e_f`` ``(T, M)`` over ``times`` ``(T,)``, with
    each formation switch ``(t, re-forming time or None)`` [s] marked."""
    fig, (ax_xy, ax_e) = plt.subplots(1, 2, figsize=(12, 5))
    colours = plt.get_cmap("tab10")
    for i, rid in enumerate(ids):
        ax_xy.plot(
            poses[:, 0, i], poses[:, 1, i], color=colours(i % 10), lw=1.2, label=f"robot {rid}"
        )
        ax_xy.plot(poses[0, 0, i], poses[0, 1, i], "o", color=colours(i % 10), ms=4)
    for k in np.linspace(0, times.size - 1, snapshots).astype(int):
        ax_xy.plot(poses[k, 0], poses[k, 1], "k.", ms=6)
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
        ax_e.plot(
            times, e_f[:, m], lw=1.2, label=f"robot {rid}", color=colours(list(ids).index(rid) % 10)
        )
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
    ax_e.set_title("(b) formation position error")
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
    labels: Sequence[str],
    ylabel: str,
    log: bool = False,
    switches: Sequence[tuple[float, float | None]] = (),
) -> Path:
    """One curve per column of ``values`` ``(T, M)`` over ``times`` ``(T,)``; formation
    switches marked as in :func:`plot_run`."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for m, label in enumerate(labels):
        ax.plot(times, values[:, m], lw=1.2, label=label)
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
