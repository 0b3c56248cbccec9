"""A priority queue of items held back until their due time.

The receiving side of an emulated link pushes each delivered message with
``due = arrival + decision.delay`` and, on every loop iteration, takes what has fallen due.
Time is whatever clock the caller uses, in seconds; nothing here reads a clock.
"""

from __future__ import annotations

import heapq
import itertools
import math
from typing import Generic, TypeVar

__all__ = ["DelayLine"]

T = TypeVar("T")


class DelayLine(Generic[T]):
    """Items ordered by due time; equal due times keep their push order.

    The push counter breaks ties, so items themselves are never compared and need not be
    orderable.
    """

    __slots__ = ("_counter", "_heap")

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, T]] = []
        self._counter = itertools.count()

    def push(self, item: T, due: float) -> None:
        """Hold ``item`` until ``due``.

        Parameters
        ----------
        item : T
            Anything.
        due : float
            Time at which the item becomes available [s], finite.

        Raises
        ------
        ValueError
            If ``due`` is not finite (a NaN would corrupt the heap order).
        """
        if not math.isfinite(due):
            raise ValueError(f"due must be a finite time in s, got {due!r}")
        heapq.heappush(self._heap, (due, next(self._counter), item))

    def pop_due(self, now: float) -> list[T]:
        """Remove and return every item with ``due <= now``.

        Parameters
        ----------
        now : float
            Current time [s], on the same clock as the ``due`` times.

        Returns
        -------
        list of T
            The items in due order, ties in push order; empty if nothing is due.
        """
        heap = self._heap
        out: list[T] = []
        while heap and heap[0][0] <= now:
            out.append(heapq.heappop(heap)[2])
        return out

    def next_due(self) -> float | None:
        """Due time of the earliest held item [s], or None when empty."""
        return self._heap[0][0] if self._heap else None

    def clear(self) -> None:
        """Drop every held item."""
        self._heap.clear()

    def __len__(self) -> int:
        return len(self._heap)
