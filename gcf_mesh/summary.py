"""The one shape of a run's summary, in process or measured live (no numpy: a robot process
imports the laws, and with them this).

Per measured robot: ``convergence_time`` [s], final ``error`` and ``peak_error`` [m], and
``lyapunov_increases`` (the samples at which the law's own Lyapunov candidate ``V`` grew).
"""

from __future__ import annotations

from typing import Any

__all__ = ["robot_summary", "sample_time"]


def sample_time(t: float | None) -> float | None:
    """A sample time without the float noise of ``k * dt`` (1 us resolution)."""
    return None if t is None else round(t, 6)


def robot_summary(
    convergence: float | None, error: float | None, peak: float | None, increases: int
) -> dict[str, Any]:
    """One robot's entry of a summary: the same keys for every law, live or in process."""
    return {
        "convergence_time": sample_time(convergence),
        "error": error,
        "peak_error": peak,
        "lyapunov_increases": increases,
    }
