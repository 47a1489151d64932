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

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from mapkeeper.errors import MapFileError
from mapkeeper.fsutil import NotRegularFile, open_regular

__all__ = ["Raster", "read_raster", "scale_to_quantum"]

QUANTUM_MAX = 65535

# Header: magic, then width, height, maxval separated by whitespace and/or comment lines, then
# exactly one whitespace byte before the raster (Netpbm's rule). Scanned with three simple
# patterns in a loop: one regex for the whole header backtracks exponentially on a run of '#'.
_WS = re.compile(rb"[ \t\n\r\v\f]*")
_DIGITS = re.compile(rb"[0-9]*")
_EOL = re.compile(rb"[\n\r]")
_WHITESPACE = b" \t\n\r\v\f"
# A header number longer than this is no real image (and int() of thousands of digits is slow
# or refused): 10 digits hold every 32-bit size GraphicsMagick accepts.
_MAX_HEADER_DIGITS = 10
_BOMB_HINT = "over Pillow's decompression-bomb limit"


@dataclass(frozen=True)
class _PnmHeader:
    kind: bytes  # b"2", b"3", b"5" or b"6"
    width: int
    height: int
    maxval: int
    end: int  # offset of the first raster byte


def _match_end(pattern: re.Pattern[bytes], buf: bytes, pos: int) -> int:
    """End of ``pattern`` (which matches the empty string) at ``pos``."""
    m = pattern.match(buf, pos)
    return m.end() if m is not None else pos


def _pnm_header(buf: bytes, path: Path) -> _PnmHeader | None:
    """The PNM header at the start of ``buf``; None when ``buf`` ends before the header does.

    Raises MapFileError for a header that is malformed (bad magic, missing separator, a number
    that is not one, a number with more than 10 digits).
    """
    if len(buf) < 2 or buf[:1] != b"P" or buf[1:2] not in (b"2", b"3", b"5", b"6"):
        raise MapFileError("not a valid PGM/PPM header (magic, width, height, maxval)", path=path)
    pos = 2
    numbers: list[int] = []
    for what in ("width", "height", "maxval"):
        start = pos
        while True:
            pos = _match_end(_WS, buf, pos)
            if buf[pos : pos + 1] != b"#":
                break
            eol = _EOL.search(buf, pos)
            if eol is None:
                return None
            pos = eol.start()
        if pos >= len(buf):
            return None
        if pos == start:
            raise MapFileError(f"PNM header: no whitespace before the {what}", path=path)
        end = _match_end(_DIGITS, buf, pos)
        if end == len(buf):
            return None
        digits = buf[pos:end]
        if not digits:
            raise MapFileError(
                f"PNM header: the {what} is not a number ({buf[pos : pos + 12]!r})",
                path=path,
            )
        significant = digits.lstrip(b"0")
        if len(significant) > _MAX_HEADER_DIGITS:
            raise MapFileError(
                f"PNM header: the {what} has {len(significant)} digits (not a real image size)",
                path=path,
            )
        numbers.append(int(digits))
        pos = end
    if buf[pos] not in _WHITESPACE:
        raise MapFileError("PNM header: the maxval must be followed by one whitespace byte", path=path)
    return _PnmHeader(buf[1:2], numbers[0], numbers[1], numbers[2], pos + 1)


def _truncated(h: _PnmHeader, need: str, have: str, *, path: Path) -> MapFileError:
    return MapFileError(
        f"truncated P{h.kind.decode()} image: header says {h.width}x{h.height} ({need}) "
        f"but only {have} follow the header",
        path=path,
    )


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

    Raises MapFileError naming the file for a missing, truncated, oversized or undecodable image,
    and for a path that is not a regular file (a FIFO would block the reader forever).
    Nothing is allocated for pixels before the file is known to hold them.
    """
    try:
        with open_regular(path) as f:
            head = f.read(_HEADER_READ)
            if len(head) >= 2 and head[0:1] == b"P" and head[1:2] in b"2356":
                return _read_pnm(f, head, Path(path))
            f.seek(0)
            return _read_pillow(f, Path(path))
    except FileNotFoundError:
        raise MapFileError("image file does not exist", path=path) from None
    except NotRegularFile as exc:
        raise MapFileError(f"image {exc.strerror}", path=path) from None
    except OSError as exc:
        raise MapFileError(f"cannot read image file: {exc.strerror or exc}", path=path) from None


_HEADER_READ = 65536  # a PNM header longer than this (huge comment lines) is read with the whole file


def _read_pnm(f: BinaryIO, head: bytes, path: Path) -> Raster:
    """8-bit P5 read straight into a numpy array after its header; other PNM kinds via _parse_pnm."""
    h = _pnm_header(head, path)
    if h is None:  # the header goes on past the first read
        return _parse_pnm(head + f.read(), path)
    if h.kind != b"5" or h.maxval > 255 or h.width <= 0 or h.height <= 0 or h.maxval < 1:
        return _parse_pnm(head + f.read(), path, h)
    need = h.width * h.height
    have = os.fstat(f.fileno()).st_size - h.end
    if have < need:  # checked before numpy allocates the header's (maybe absurd) size
        raise _truncated(h, f"{need} bytes of pixels", f"{max(have, 0)} bytes", path=path)
    f.seek(h.end)
    # numpy's allocation (huge pages for big arrays) filled by one read
    samples = np.fromfile(f, dtype=np.uint8, count=need)
    if int(samples.size) < need:  # the file shrank under us
        raise _truncated(h, f"{need} bytes of pixels", f"{int(samples.size)} bytes", path=path)
    samples = samples.reshape(h.height, h.width)
    if h.maxval != 255 and int(samples.max()) > h.maxval:
        raise MapFileError(f"P5 image has a sample above its maxval {h.maxval}", path=path)
    note = "" if h.maxval == 255 else f" maxval {h.maxval}"
    return Raster(samples, None, h.maxval, f"PGM P5 8-bit gray{note}")


def _parse_pnm(buf: bytes, path: Path, header: _PnmHeader | None = None) -> Raster:
    h = header or _pnm_header(buf, path)
    if h is None:
        raise MapFileError("not a valid PGM/PPM header: the file ends inside it", path=path)
    kind_digit, width, height, maxval = h.kind, h.width, h.height, h.maxval
    if width <= 0 or height <= 0:
        raise MapFileError(f"PNM header gives an empty image ({width}x{height})", path=path)
    if not 1 <= maxval <= QUANTUM_MAX:
        raise MapFileError(f"PNM maxval {maxval} is outside 1..65535", path=path)
    channels = 3 if kind_digit in b"36" else 1
    count = width * height * channels
    start = h.end
    magic = "P" + kind_digit.decode()
    if kind_digit in b"56":
        bytes_per_sample = 1 if maxval < 256 else 2
        need = count * bytes_per_sample
        have = len(buf) - start
        if have < need:
            raise _truncated(h, f"{need} bytes of pixels", f"{have} bytes", path=path)
        dtype = np.dtype(np.uint8) if bytes_per_sample == 1 else np.dtype(">u2")
        samples = np.frombuffer(buf, dtype=dtype, count=count, offset=start)
        if bytes_per_sample == 2:
            samples = samples.astype(np.uint16)
    else:
        # memory in proportion to the file, never to the header's claim
        tokens = buf[start:].split()
        if len(tokens) < count:
            raise _truncated(h, f"{count} samples", f"{len(tokens)} samples", path=path)
        tokens = tokens[:count]
        # a sample longer than 5 digits (after leading zeros) is above any maxval, and numpy
        # cannot convert one beyond int64 at all
        if any(len(t.lstrip(b"+-").lstrip(b"0")) > 5 for t in tokens):
            raise MapFileError(f"{magic} image has a sample above its maxval {maxval}", path=path)
        try:
            values = np.array(tokens).astype(np.int64)
        except (ValueError, OverflowError):
            raise MapFileError(f"{magic} image has a sample that is not a number", path=path) from None
        if values.size and (values.min() < 0):
            raise MapFileError(f"{magic} image has a negative sample", path=path)
        if values.size and int(values.max()) > maxval:
            raise MapFileError(f"{magic} image has a sample above its maxval {maxval}", path=path)
        samples = values.astype(np.uint8 if maxval < 256 else np.uint16)
    if kind_digit in b"56" and maxval not in (255, QUANTUM_MAX) and samples.size and int(samples.max()) > maxval:
        raise MapFileError(f"{magic} image has a sample above its maxval {maxval}", path=path)
    shape = (height, width) if channels == 1 else (height, width, 3)
    bits = "8-bit" if maxval < 256 else "16-bit"
    what = "gray" if channels == 1 else "RGB"
    note = "" if maxval in (255, QUANTUM_MAX) else f" maxval {maxval}"
    return Raster(
        samples.reshape(shape), None, maxval, f"{'PGM' if channels == 1 else 'PPM'} {magic} {bits} {what}{note}"
    )


def _read_pillow(f: BinaryIO, path: Path) -> Raster:
    """Decode through Pillow; images over its decompression-bomb limit are refused before decoding.

    Pillow only warns between 1x and 2x ``Image.MAX_IMAGE_PIXELS`` (89.5 M pixels by default)
    and raises above; both are refused here, so a tiny compressed file that claims a huge size
    never reaches the decoder's allocation. (PGM is read by mapkeeper's own parser: its pixels
    must really be in the file, so no such limit applies there.)
    """
    import warnings

    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(f) as im:
                im.load()
                return _from_pillow(im, path)
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        limit = Image.MAX_IMAGE_PIXELS
        raise MapFileError(
            f"image {_bomb_size(exc)}is {_BOMB_HINT} of {limit} pixels: refused before decoding", path=path
        ) from None
    except UnidentifiedImageError:
        raise MapFileError("not an image format that can be read (PGM, PNG, BMP, ...)", path=path) from None
    except (OSError, SyntaxError, ValueError, EOFError, MemoryError) as exc:
        raise MapFileError(f"cannot decode image (truncated or corrupt?): {exc}", path=path) from None


def _bomb_size(exc: Exception) -> str:
    """'(W x H pixels) ' from Pillow's bomb message when it names the size, else ''."""
    m = re.search(r"Image size \((\d+) pixels\)", str(exc))
    return f"({int(m.group(1))} pixels) " if m else ""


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
