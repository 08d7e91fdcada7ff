"""The one way the stack computes percentiles (numpy's default, linear interpolation)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def percentiles(values: Sequence[float] | np.ndarray, points: Sequence[float] = (50, 95, 99)) -> dict[str, float]:
    """``{"min": .., "p50": .., "p95": .., "p99": .., "max": ..}`` of ``values`` ({} when empty)."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {}
    out = {"min": float(a.min())}
    out.update({f"p{p:g}": float(v) for p, v in zip(points, np.percentile(a, list(points)))})
    out["max"] = float(a.max())
    return out
