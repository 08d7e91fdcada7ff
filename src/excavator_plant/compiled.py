"""The plants' scalar cores compiled by numba when it is installed, run as ordinary Python otherwise.

A scalar core is a plain function of floats and tuples of floats (no classes, no numpy), so one
source serves both; numba types it, so it carries no annotations. Compiled code is cached on disk
(``__pycache__``): the first run on a fresh installation compiles for a few seconds, so nodes
warm their cores up during start-up.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a declared dependency; this keeps the plants usable without it
    COMPILED = False

    def scalar_core(fn: F) -> F:
        return fn
else:
    COMPILED = True

    def scalar_core(fn: F) -> F:
        """``fn`` compiled (nopython, cached)."""
        return cast(F, njit(cache=True)(fn))
