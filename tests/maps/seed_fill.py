"""The seed's own keepout code (2026-10-01, run on the owner's Mac), as a function for tests and benches.

Kept as close to the seed text as a function allows: read the PGM's last w*h bytes, free = M >= 250,
seed cell (h-1-int((y-oy)/r), int((x-ox)/r)), a deque breadth-first fill over 4 neighbours
(8 when asked, for the option), mask 254 allowed / 0 keepout.
"""

from __future__ import annotations

from collections import deque

import numpy as np


def seed_fill(  # noqa: PLR0917 - the seed snippet's own variables
    pgm: bytes,
    r: float,
    ox: float,
    oy: float,
    x: float,
    y: float,
    *,
    free: np.ndarray | None = None,
    eight: bool = False,
) -> tuple[np.ndarray, tuple[int, int]]:
    hdr = pgm.split(b"\n", 3)
    w, h = map(int, hdr[1].split())
    m = np.frombuffer(pgm[-w * h :], np.uint8).reshape(h, w)
    if free is None:
        free = m >= 250
    s = (h - 1 - int((y - oy) / r), int((x - ox) / r))
    seen = np.zeros_like(free)
    q = deque([s])
    seen[s] = 1
    steps: tuple[tuple[int, int], ...] = ((1, 0), (-1, 0), (0, 1), (0, -1))
    if eight:
        steps = (*steps, (1, 1), (1, -1), (-1, 1), (-1, -1))
    while q:
        j, i = q.popleft()
        for dj, di in steps:
            a, c = j + dj, i + di
            if 0 <= a < h and 0 <= c < w and not seen[a, c] and free[a, c]:
                seen[a, c] = 1
                q.append((a, c))
    return seen, s
