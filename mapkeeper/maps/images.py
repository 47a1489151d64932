"""Image decoding as GraphicsMagick (Q16) presents pixels to nav2_map_server.

nav2_map_server reads images with Magick++ built with 16-bit quanta (Debian/Ubuntu ship
``libgraphicsmagick++-q16``). What Nav2 sees per pixel is therefore a 16-bit quantum per
channel: an 8-bit sample ``v`` becomes ``257 * v`` (``ScaleCharToQuantum``), a 16-bit sample is
kept as it is, and a PNM sample of any other ``maxval`` becomes
``(Quantum)(65535.0 * v / maxval + 0.5)`` (GraphicsMagick's ``ScaleAnyToQuantum``). Alpha is an
opacity internally; "opaque" means an alpha sample equal to the format's maximum.

PGM/PPM (P2, P3, P5, P6) are parsed here: the header tokens with comment lines anywhere in the
header (GIMP's ``# Created by GIMP``, ROS 1 map_saver's ``# CREATOR: map_saver.cpp``), 8 and
16-bit samples, plain (ASCII) and binary. Pillow 9.0 (Ubuntu 22.04) cannot read plain PGM and
older Pillow versions differ in how they present 16-bit data, so one small vectorised parser
keeps every robot reading the same numbers. Everything else (PNG gray / gray+alpha / RGB / RGBA /
palette, BMP, ...) goes through Pillow.

Known difference: Pillow reduces 16-bit RGB(A) PNGs to 8 bits per channel; GraphicsMagick keeps
16. Gray 16-bit PNGs are exact. Maps are 8-bit gray in practice.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mapkeeper.errors import MapFileError

__all__ = ["Raster", "read_raster", "scale_to_quantum"]

QUANTUM_MAX = 65535

# Header: magic, then width, height, maxval separated by whitespace and/or comment lines, then
# exactly one whitespace byte before the raster (Netpbm's rule).
_SEP = rb"(?:\s|#[^\n\r]*)+"
_PNM_HEADER = re.compile(rb"\AP([2356])" + _SEP + rb"(\d+)" + _SEP + rb"(\d+)" + _SEP + rb"(\d+)\s", re.DOTALL)


@dataclass(frozen=True, eq=False)
class Raster:
    """Decoded pixels in image order (row 0 = top), with what GraphicsMagick would know of them.

    ``color`` has shape (h, w) for gray images or (h, w, 3) for colour; ``alpha`` is (h, w) or
    None (GraphicsMagick's ``matte()`` is ``alpha is not None``). Samples run 0..``maxval``.
    """

    color: np.ndarray
    alpha: np.ndarray | None
    maxval: int
    kind: str  # human description, e.g. "PGM P5 8-bit gray"
    # The samples of an 8-bit gray image as bytes when the decoder produced them that way
    # (saves a copy when a 256-entry table is applied with bytes.translate).
    buffer: bytes | None = None

    @property
    def height(self) -> int:
        """Image rows."""
        return int(self.color.shape[0])

    @property
    def width(self) -> int:
        """Image columns."""
        return int(self.color.shape[1])

    @property
    def is_gray(self) -> bool:
        """One colour channel (R = G = B)."""
        return self.color.ndim == 2


def scale_to_quantum(maxval: int) -> np.ndarray:
    """Lookup table sample -> GraphicsMagick Q16 quantum for samples 0..maxval (int64)."""
    v = np.arange(maxval + 1, dtype=np.int64)
    if maxval == 255:
        return v * 257
    if maxval == QUANTUM_MAX:
        return v
    return np.floor(65535.0 * v.astype(np.float64) / maxval + 0.5).astype(np.int64)


def read_raster(path: Path) -> Raster:
    """Decode ``path`` (PNM by its magic bytes, anything else through Pillow).

    Raises MapFileError naming the file for a missing, truncated or undecodable image.
    """
    try:
        with Path(path).open("rb") as f:
            head = f.read(2)
    except FileNotFoundError:
        raise MapFileError("image file does not exist", path=path) from None
    except OSError as exc:
        raise MapFileError(f"cannot read image file: {exc.strerror or exc}", path=path) from None
    if len(head) == 2 and head[0:1] == b"P" and head[1:2] in b"2356":
        try:
            return _read_pnm(Path(path))
        except OSError as exc:
            raise MapFileError(f"cannot read image file: {exc.strerror or exc}", path=path) from None
    return _read_pillow(path)


_HEADER_READ = 65536  # comment lines longer than this in a PNM header are not supported


def _read_pnm(path: Path) -> Raster:
    """8-bit P5 read straight into a numpy array after its header; other PNM kinds via _parse_pnm."""
    with path.open("rb") as f:
        head = f.read(_HEADER_READ)
        m = _PNM_HEADER.match(head)
        if m is None or m.group(1) != b"5" or int(m.group(4)) > 255:
            return _parse_pnm(head + f.read(), path)
        width, height = int(m.group(2)), int(m.group(3))
        if width <= 0 or height <= 0 or int(m.group(4)) < 1:
            return _parse_pnm(head, path)
        need = width * height
        f.seek(m.end())
        # numpy's allocation (huge pages for big arrays) filled by one read
        samples = np.fromfile(f, dtype=np.uint8, count=need)
        have = int(samples.size)
    if have < need:
        raise MapFileError(
            f"truncated P5 image: header says {width}x{height} ({need} bytes of pixels) "
            f"but only {have} bytes follow the header",
            path=path,
        )
    maxval = int(m.group(4))
    samples = samples.reshape(height, width)
    if maxval != 255 and int(samples.max()) > maxval:
        raise MapFileError(f"P5 image has a sample above its maxval {maxval}", path=path)
    note = "" if maxval == 255 else f" maxval {maxval}"
    return Raster(samples, None, maxval, f"PGM P5 8-bit gray{note}")


def _parse_pnm(buf: bytes, path: Path) -> Raster:
    m = _PNM_HEADER.match(buf)
    if m is None:
        raise MapFileError("not a valid PGM/PPM header (magic, width, height, maxval)", path=path)
    kind_digit = m.group(1)
    width, height, maxval = int(m.group(2)), int(m.group(3)), int(m.group(4))
    if width <= 0 or height <= 0:
        raise MapFileError(f"PNM header gives an empty image ({width}x{height})", path=path)
    if not 1 <= maxval <= QUANTUM_MAX:
        raise MapFileError(f"PNM maxval {maxval} is outside 1..65535", path=path)
    channels = 3 if kind_digit in b"36" else 1
    count = width * height * channels
    start = m.end()
    magic = "P" + kind_digit.decode()
    if kind_digit in b"56":
        bytes_per_sample = 1 if maxval < 256 else 2
        need = count * bytes_per_sample
        have = len(buf) - start
        if have < need:
            raise MapFileError(
                f"truncated {magic} image: header says {width}x{height} ({need} bytes of pixels) "
                f"but only {have} bytes follow the header",
                path=path,
            )
        dtype = np.dtype(np.uint8) if bytes_per_sample == 1 else np.dtype(">u2")
        samples = np.frombuffer(buf, dtype=dtype, count=count, offset=start)
        if bytes_per_sample == 2:
            samples = samples.astype(np.uint16)
    else:
        tokens = buf[start:].split()
        if len(tokens) < count:
            raise MapFileError(
                f"truncated {magic} image: header says {width}x{height} ({count} samples) "
                f"but only {len(tokens)} follow",
                path=path,
            )
        try:
            values = np.array(tokens[:count]).astype(np.int64)
        except ValueError:
            raise MapFileError(f"{magic} image has a sample that is not a number", path=path) from None
        if values.size and (values.min() < 0):
            raise MapFileError(f"{magic} image has a negative sample", path=path)
        samples = values.astype(np.uint8 if maxval < 256 else np.uint16)
        if values.size and int(values.max()) > maxval:
            raise MapFileError(f"{magic} image has a sample above its maxval {maxval}", path=path)
    if kind_digit in b"56" and maxval not in (255, QUANTUM_MAX) and samples.size and int(samples.max()) > maxval:
        raise MapFileError(f"{magic} image has a sample above its maxval {maxval}", path=path)
    shape = (height, width) if channels == 1 else (height, width, 3)
    bits = "8-bit" if maxval < 256 else "16-bit"
    what = "gray" if channels == 1 else "RGB"
    note = "" if maxval in (255, QUANTUM_MAX) else f" maxval {maxval}"
    return Raster(
        samples.reshape(shape), None, maxval, f"{'PGM' if channels == 1 else 'PPM'} {magic} {bits} {what}{note}"
    )


def _read_pillow(path: Path) -> Raster:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            return _from_pillow(im, path)
    except UnidentifiedImageError:
        raise MapFileError("not an image format that can be read (PGM, PNG, BMP, ...)", path=path) from None
    except (OSError, SyntaxError, ValueError, EOFError) as exc:
        raise MapFileError(f"cannot decode image (truncated or corrupt?): {exc}", path=path) from None


def _from_pillow(im: object, path: Path) -> Raster:
    from PIL import Image

    assert isinstance(im, Image.Image)
    fmt = im.format or "image"
    mode = im.mode
    has_trns = "transparency" in im.info
    if mode in ("I;16", "I;16B", "I;16L", "I;16N"):
        return Raster(np.asarray(im).astype(np.uint16), None, QUANTUM_MAX, f"{fmt} 16-bit gray")
    if mode == "I":
        arr = np.asarray(im)
        return Raster(np.clip(arr, 0, QUANTUM_MAX).astype(np.uint16), None, QUANTUM_MAX, f"{fmt} 16-bit gray")
    if mode == "1":
        return Raster(np.asarray(im.convert("L")), None, 255, f"{fmt} bilevel")
    if mode == "L" and not has_trns:
        data = im.tobytes()
        gray = np.frombuffer(data, dtype=np.uint8).reshape(im.size[1], im.size[0])
        return Raster(gray, None, 255, f"{fmt} 8-bit gray", data)
    if mode == "L":
        gray = np.asarray(im)
        alpha = np.where(gray == int(im.info["transparency"]), 0, 255).astype(np.uint8)
        return Raster(gray, alpha, 255, f"{fmt} 8-bit gray with tRNS")
    if mode == "LA":
        arr = np.asarray(im)
        return Raster(np.ascontiguousarray(arr[..., 0]), np.ascontiguousarray(arr[..., 1]), 255, f"{fmt} gray+alpha")
    if mode == "RGB" and not has_trns:
        return Raster(np.asarray(im), None, 255, f"{fmt} RGB")
    if mode in ("P", "PA", "RGB", "RGBA", "La", "RGBa"):
        if mode == "P" and not has_trns:
            return Raster(np.asarray(im.convert("RGB")), None, 255, f"{fmt} palette")
        arr = np.asarray(im.convert("RGBA"))
        label = {"P": "palette with transparency", "PA": "palette+alpha", "RGB": "RGB with tRNS"}.get(mode, "RGBA")
        return Raster(np.ascontiguousarray(arr[..., :3]), np.ascontiguousarray(arr[..., 3]), 255, f"{fmt} {label}")
    if mode in ("CMYK", "YCbCr", "LAB", "HSV"):
        return Raster(np.asarray(im.convert("RGB")), None, 255, f"{fmt} {mode} as RGB")
    raise MapFileError(f"unsupported image mode {mode!r} ({fmt})", path=path)
