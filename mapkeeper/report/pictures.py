"""The report's thumbnails: the picture `mapkeeper map show` makes, small, as PNG bytes for a data: URI.

Each thumbnail is :func:`mapkeeper.maps.preview.render_map` of the version's live image, loaded as Nav2
loads it, with the keepout mask (as Nav2's KeepoutFilter applies it), the home pose (green) and the
last pose (blue) drawn when they were made for that version's map identity (:meth:`Piece.fits`): a mask
made on another map sits in another frame, so drawing it there would show a keepout that is not.

Versions share their files (the store links identical bodies to one object), so a picture is made once
per distinct image and overlay set and reused. The PNG is reduced to a palette: a map picture has a few
dozen colours, and the page stays small (a 4000 x 4000 map's thumbnail is a few tens of kB).
"""

from __future__ import annotations

import base64
import io
from dataclasses import dataclass
from pathlib import Path

from mapkeeper.errors import MapkeeperError
from mapkeeper.report.data import Piece

__all__ = ["THUMB_PX", "Painter", "Picture"]

THUMB_PX = 360
"""Longest side of a thumbnail in pixels (readable on a laptop, two beside each other)."""
_PALETTE_COLOURS = 64


@dataclass(frozen=True)
class Picture:
    """A thumbnail (PNG bytes) and what is drawn on it, or why there is none."""

    png: bytes
    width: int
    height: int
    drawn: tuple[str, ...]
    """Which pieces are drawn: ``keepout``, ``home``, ``last``."""
    error: str | None = None

    def data_uri(self) -> str:
        """``data:image/png;base64,...``: the picture inlined into the page."""
        return "data:image/png;base64," + base64.b64encode(self.png).decode("ascii")


def _png(image: object) -> bytes:
    """PNG bytes of a PIL image, reduced to a small adaptive palette."""
    from PIL import Image

    assert isinstance(image, Image.Image)
    small = image.quantize(colors=_PALETTE_COLOURS, method=Image.FASTOCTREE)  # type: ignore[attr-defined]
    buf = io.BytesIO()
    small.save(buf, format="PNG", optimize=False)
    return buf.getvalue()


class Painter:
    """Makes the thumbnails of one report: the pieces (mask and poses) are read once, each picture made once."""

    def __init__(self, root: Path, pieces: list[Piece], *, max_size: int = THUMB_PX) -> None:
        self.root = root
        self.max_size = max_size
        self._pieces = pieces
        self._mask: object | None = None
        self.mask_error: str | None = None
        self._cache: dict[tuple[object, ...], Picture] = {}
        mask = next((p for p in pieces if p.kind == "keepout"), None)
        if mask is not None:
            from mapkeeper.maps import load_map

            try:
                self._mask = load_map(root / mask.name)
            except MapkeeperError as exc:
                self.mask_error = f"the keepout mask does not load: {exc}"

    def overlays(self, identity: str | None, kept: bool) -> tuple[str, ...]:
        """The pieces drawn on a picture of a map of ``identity`` (None: unknown, nothing drawn)."""
        if identity is None:
            return ()
        drawn = []
        for p in self._pieces:
            if not p.fits(identity, kept):
                continue
            if p.kind == "keepout" and self._mask is None:
                continue
            if p.kind in ("home", "last") and p.pose is None:
                continue
            drawn.append(p.kind)
        return tuple(drawn)

    def picture(self, yaml_path: Path, overlays: tuple[str, ...]) -> Picture:
        """The thumbnail of the map ``yaml_path`` with ``overlays`` drawn (cached by the files' inodes)."""
        key = (*_file_keys(yaml_path), overlays)
        cached = self._cache.get(key)
        if cached is None:
            cached = self._render(yaml_path, overlays)
            self._cache[key] = cached
        return cached

    def _render(self, yaml_path: Path, overlays: tuple[str, ...]) -> Picture:
        from mapkeeper.maps import OccupancyMap, load_map
        from mapkeeper.maps.preview import render_map

        try:
            m = load_map(yaml_path)
        except MapkeeperError as exc:
            return Picture(b"", 0, 0, (), f"the image does not load: {exc}")
        poses = {p.kind: p.pose for p in self._pieces if p.pose is not None}
        drawn = [k for k in ("home", "last") if k in overlays]
        mask = self._mask if "keepout" in overlays else None
        assert mask is None or isinstance(mask, OccupancyMap)
        r = render_map(
            m,
            mask=mask,
            poses=[pose for k in drawn if (pose := poses.get(k)) is not None],
            max_size=self.max_size,
            first_is_home="home" in drawn,
        )
        w, h = r.image.size  # type: ignore[attr-defined]
        return Picture(_png(r.image), int(w), int(h), tuple(k for k in overlays if k != "keepout" or mask))


def _file_keys(yaml_path: Path) -> tuple[object, ...]:
    """(device, inode, size, mtime) of the YAML and its sibling images: identical versions share inodes."""
    keys: list[object] = []
    for p in (yaml_path, yaml_path.with_suffix(".pgm"), yaml_path.with_suffix(".png")):
        try:
            st = p.stat()
            keys.append((st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns))
        except OSError:
            keys.append(None if keys and keys[0] is not None else str(p))  # no YAML: the path is the key
    return tuple(keys)
