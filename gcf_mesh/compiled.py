"""numba's ``njit`` as gcf-mesh's compiled kernels use it: cached, so that each machine
compiles a kernel once (a few seconds) and every later process, ``sim`` or Dask worker,
loads it.

numba keeps its cache next to the source (``__pycache__``), or, where that is not writable
(a read-only install), in the user's cache directory (``~/.cache/numba``), or where
``NUMBA_CACHE_DIR`` says. Where none of them can be written numba refuses to cache at all;
then the kernels are compiled in every process instead, with one warning saying how to give
them a cache. Imported by the kernels alone, so that nothing else pays numba's import
(about 0.4 s).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, TypeVar

import numba

__all__ = ["njit"]

F = TypeVar("F", bound=Callable[..., Any])

_warned: list[bool] = []


def njit(fn: F) -> F:
    """``numba.njit(cache=True, nogil=True)(fn)``; without the cache (and a warning, once
    per process) when numba finds nowhere to write it. IEEE arithmetic: no ``fastmath``,
    so a kernel rounds as the numpy reference it is tested against."""
    try:
        return numba.njit(cache=True, nogil=True)(fn)  # type: ignore[return-value]
    except RuntimeError as err:  # "cannot cache function ...: no locator available"
        if not _warned:
            _warned.append(True)
            warnings.warn(
                f"gcf-mesh: numba cannot cache its compiled kernels ({err}); every process "
                "compiles them (a few seconds). Set NUMBA_CACHE_DIR to a writable directory.",
                RuntimeWarning,
                stacklevel=2,
            )
        return numba.njit(nogil=True)(fn)  # type: ignore[return-value]
