"""A deliberately plain, per-cell re-statement of Nav2 humble's KeepoutFilter::process, for tests.

It shares nothing with mapkeeper.maps.maskfilter: a loop over costmap cells in Python floats, in
the C++ operation order, transcribing (navigation2 humble, nav2_costmap_2d):

* keepout_filter.cpp:236-270 (same frame): the window [mg_min, mg_max) from worldToMapNoBounds of
  the mask's first cell centre and of the point half a mask cell beyond its last cell, clipped to
  the update window (the whole map here), with the two early returns;
* keepout_filter.cpp:293-321: per cell mapToWorld, the mask's worldToMap, NO_INFORMATION skipped;
* src/costmap_2d.cpp:281-306: mapToWorld, worldToMap (refused below the origin, unsigned cast,
  below the size), worldToMapNoBounds (static_cast<int>, truncation toward zero);
* resolutions are nav_msgs/MapMetaData float32.

Slow on purpose: small maps only. Returns, per map cell (grid order, row 0 = bottom), the mask
value the filter applies there, or None where it applies nothing.
"""

from __future__ import annotations

import math
import struct


def float32(x: float) -> float:
    """The double a float32 message field holds (nav_msgs/MapMetaData resolution)."""
    return float(struct.unpack("f", struct.pack("f", x))[0])


def applied_values(  # noqa: PLR0917 - the message fields, in order
    mask_rows: list[list[int]],
    mask_origin: tuple[float, float],
    mask_res: float,
    map_size: tuple[int, int],
    map_origin: tuple[float, float],
    map_res: float,
) -> list[list[int | None]]:
    """``mask_rows[my][mx]`` in grid order; ``map_size`` = (width, height)."""
    width, height = map_size
    mres, res = float32(mask_res), float32(map_res)
    mox, moy = mask_origin
    ox, oy = map_origin
    msize_y = len(mask_rows)
    msize_x = len(mask_rows[0]) if mask_rows else 0
    out: list[list[int | None]] = [[None] * width for _ in range(height)]
    min_i, min_j, max_i, max_j = 0, 0, width, height

    half = 0.5 * mres
    mg_min_x = math.trunc(((mox + half) - ox) / res)
    mg_min_y = math.trunc(((moy + half) - oy) / res)
    if mg_min_x >= max_i or mg_min_y >= max_j:
        return out
    mg_min_x = max(min_i, mg_min_x)
    mg_min_y = max(min_j, mg_min_y)
    mg_max_x = math.trunc((((mox + msize_x * mres) + half) - ox) / res)
    mg_max_y = math.trunc((((moy + msize_y * mres) + half) - oy) / res)
    if mg_max_x <= min_i or mg_max_y <= min_j:
        return out
    mg_max_x = min(max_i, mg_max_x)
    mg_max_y = min(max_j, mg_max_y)

    for i in range(mg_min_x, mg_max_x):
        for j in range(mg_min_y, mg_max_y):
            wx = ox + (i + 0.5) * res
            wy = oy + (j + 0.5) * res
            if wx < mox or wy < moy:
                continue
            mx = int((wx - mox) / mres)
            my = int((wy - moy) / mres)
            if mx < msize_x and my < msize_y:
                value = mask_rows[my][mx]
                if value != -1:  # NO_INFORMATION is skipped
                    out[j][i] = value
                else:
                    out[j][i] = -1
    return out
