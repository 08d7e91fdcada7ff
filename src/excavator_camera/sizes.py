"""How large the camera's JPEG frames are, without rendering them: the size model campaigns use.

:data:`MEAN_FRAME_BYTES` is the mean size of the raster renderer's frames over a dig cycle with
the base turning (100 frames, ``bench/camera.py``'s scene), by resolution and JPEG quality, as
measured; ``tests/test_camera.py`` renders the same frames again and checks the table against
them. :func:`frame_bytes` interpolates in quality (linearly) and, between resolutions, in the
number of pixels (log-log). A batch run that sends sized frames carries packets of these sizes
across the network instead of images (:func:`placeholder`).
"""

from __future__ import annotations

import bisect
import math

MEAN_FRAME_BYTES: dict[tuple[int, int], dict[int, int]] = {
    (160, 120): {10: 1176, 20: 1553, 30: 1869, 40: 2125, 50: 2369, 60: 2637, 70: 3064, 80: 3742, 90: 5302, 95: 7194},
    (320, 240): {10: 2387, 20: 3379, 30: 4209, 40: 4861, 50: 5500, 60: 6196, 70: 7309, 80: 8993, 90: 13026,
                 95: 18139},
    (640, 480): {10: 6730, 20: 9171, 30: 11200, 40: 12766, 50: 14390, 60: 16096, 70: 18818, 80: 22794, 90: 32438,
                 95: 45271},
}


def _at_quality(table: dict[int, int], quality: int) -> float:
    qualities = sorted(table)
    q = min(max(quality, qualities[0]), qualities[-1])
    i = max(1, bisect.bisect_left(qualities, q))
    lo, hi = qualities[i - 1], qualities[min(i, len(qualities) - 1)]
    if hi == lo:
        return float(table[lo])
    return table[lo] + (table[hi] - table[lo]) * (q - lo) / (hi - lo)


def frame_bytes(width_px: int, height_px: int, quality: int) -> int:
    """The mean JPEG size [bytes] of a frame of this size and quality."""
    pixels = width_px * height_px
    sizes = sorted(MEAN_FRAME_BYTES, key=lambda wh: wh[0] * wh[1])
    counts = [w * h for w, h in sizes]
    i = min(max(1, bisect.bisect_left(counts, pixels)), len(sizes) - 1)
    (a, b) = sizes[i - 1], sizes[i]
    ya, yb = _at_quality(MEAN_FRAME_BYTES[a], quality), _at_quality(MEAN_FRAME_BYTES[b], quality)
    f = (math.log(pixels) - math.log(counts[i - 1])) / (math.log(counts[i]) - math.log(counts[i - 1]))
    return max(64, round(math.exp(math.log(ya) + f * (math.log(yb) - math.log(ya)))))


def placeholder(size_bytes: int) -> bytes:
    """Bytes of a frame's size that stand for it (JPEG's start and end markers around zeros): no
    image, but the packet the network carries."""
    return b"\xff\xd8" + bytes(max(0, size_bytes - 4)) + b"\xff\xd9"
