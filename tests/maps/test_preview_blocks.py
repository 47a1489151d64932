"""The picture's reduction by block maxima and the applied-mask cache give exactly the straightforward result.

The reference below is the plain reading of the rule (per block: occupied wins, then free, then unknown;
keepout wins over unconstrained), one boolean ``any`` per class, as preview.py computed it before the
report needed fifty 4000 x 4000 thumbnails at once.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mapkeeper.maps import preview
from mapkeeper.maps.io import OccupancyMap
from mapkeeper.maps.maskfilter import apply_mask


def _any_blocks(flags: np.ndarray, f: int) -> np.ndarray:
    h, w = flags.shape
    hp, wp = -(-h // f) * f, -(-w // f) * f
    padded = np.zeros((hp, wp), dtype=bool)
    padded[:h, :w] = flags
    return np.asarray(padded.reshape(hp // f, f, wp // f, f).any(axis=(1, 3)))


def reference(m: OccupancyMap, mask: OccupancyMap | None, f: int) -> np.ndarray:
    d = m.image_order()
    occ = _any_blocks(d == 100, f)
    free = _any_blocks(d == 0, f) & ~occ
    grey = np.full(occ.shape, preview.COLORS["unknown"][0], dtype=np.uint8)
    grey[free] = preview.COLORS["free"][0]
    grey[occ] = preview.COLORS["occupied"][0]
    rgb = np.repeat(grey[:, :, None], 3, axis=2).astype(np.float32)
    if mask is not None:
        applied = apply_mask(mask, m)
        keep = _any_blocks(applied.keepout()[::-1], f)
        loose = _any_blocks((applied.unconstrained() & (m.data == 0))[::-1], f) & ~keep
        for cells, name, alpha in (
            (keep, "keepout", preview.KEEPOUT_ALPHA),
            (loose, "unconstrained", preview.LOOSE_ALPHA),
        ):
            tint = np.array(preview.COLORS[name], dtype=np.float32)
            rgb[cells] = rgb[cells] * (1.0 - alpha) + tint * alpha
    return rgb


def _grid(rng: np.random.Generator, h: int, w: int, values: tuple[int, ...]) -> np.ndarray:
    return rng.choice(np.array(values, dtype=np.int8), size=(h, w))


@pytest.mark.parametrize(("h", "w", "f"), [(400, 400, 12), (199, 301, 5), (77, 160, 2), (64, 64, 3)])
def test_block_maxima_equal_the_plain_rule(h: int, w: int, f: int) -> None:
    rng = np.random.default_rng(h * w + f)
    m = OccupancyMap(_grid(rng, h, w, (-1, 0, 0, 100, 37)), 0.05, (-1.0, -2.0, 0.0))
    mask = OccupancyMap(_grid(rng, h // 2 + 3, w // 2 + 1, (-1, 0, 100)), 0.1, (-0.7, -2.3, 0.0))
    assert np.array_equal(preview._cells_rgb(m, None, f), reference(m, None, f))
    assert np.array_equal(preview._cells_rgb(m, mask, f), reference(m, mask, f))


def test_the_applied_mask_is_reused_only_for_the_same_mask_and_lattice() -> None:
    rng = np.random.default_rng(3)
    m = OccupancyMap(_grid(rng, 120, 90, (-1, 0, 100)), 0.05, (0.0, 0.0, 0.0))
    mask = OccupancyMap(_grid(rng, 120, 90, (-1, 0, 100)), 0.05, (0.0, 0.0, 0.0))
    other = OccupancyMap(_grid(rng, 120, 90, (-1, 0, 100)), 0.05, (0.0, 0.0, 0.0))
    moved = dataclasses.replace(m, origin=(0.3, 0.0, 0.0))
    for a_map, a_mask in [(m, mask), (m, mask), (m, other), (moved, other), (m, mask)]:
        for f in (1, 4):
            assert np.array_equal(preview._cells_rgb(a_map, a_mask, f), reference(a_map, a_mask, f))
    lethal, _ = preview._mask_on_map(mask, m)
    lethal[:] = True  # the caller's copy: the cached cells stay as Nav2 applies the mask
    assert np.array_equal(preview._cells_rgb(m, mask, 1), reference(m, mask, 1))
