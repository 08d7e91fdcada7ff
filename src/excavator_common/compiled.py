"""Compiled cores: functions compiled by numba when it is installed, run as ordinary Python otherwise.

A core is a plain function of floats, ints, tuples and numpy arrays (no classes), so one source
serves both: the plants' and the arm laws' scalar cores, the MANET model's packet core. Numba
types them, so they carry no annotations. Compiled code is cached on disk
(``__pycache__``): the first run on a fresh installation compiles for a few seconds (the MANET
core for about 50 s), so nodes warm their cores up during start-up.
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


def inline_core(fn: F) -> F:
    """``fn`` as :func:`scalar_core`, inlined where it is called (a small core on a hot path, whose
    call would cost more than its body)."""
    return cast(F, njit(cache=True, inline="always")(fn)) if COMPILED else fn
