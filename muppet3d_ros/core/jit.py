"""Compilation of the core's per-point loops with numba, where it is installed.

A kernel here is plain Python over scalars. numba compiles it for the
signature given when its module is imported (cached on disk beside the
module, so later processes load it in milliseconds): a loop over a few
hundred points then costs microseconds, where the same work as whole-array
numpy costs tens of calls of a few microseconds each. Without numba the
kernel runs as the Python it is written in, on numpy scalars: the same
results, more slowly.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

try:
    import numba
except ImportError:  # the ROS-free core runs without it, interpreted
    numba = None

F = TypeVar("F", bound=Callable[..., Any])


def kernel(signature: str | None = None) -> Callable[[F], F]:
    """Compile the decorated function with ``numba.njit`` (``signature``: eagerly).

    Floating-point errors follow numpy in both modes: a division by zero gives
    inf or NaN (numba's ``error_model="numpy"``; numpy's warnings silenced
    when interpreted), which the kernels test for. No fast-math, which would
    assume NaN and inf away.
    """

    def wrap(fn: F) -> F:
        if numba is None:

            @functools.wraps(fn)
            def interpreted(*args: Any) -> Any:
                with np.errstate(all="ignore"):
                    return fn(*args)

            return interpreted  # type: ignore[return-value]
        options = {"nogil": True, "error_model": "numpy"}
        args = () if signature is None else (signature,)
        try:
            return numba.njit(*args, cache=True, **options)(fn)
        except RuntimeError:
            # No writable cache directory (a read-only install without a home):
            # compiled in each process instead, about a second at import.
            return numba.njit(*args, **options)(fn)

    return wrap
