"""The live image of a save: load it as Nav2 does, keep its YAML pointing beside itself, other formats.

map_saver names the image by the path it was given (the staging folder); the store keeps only the bare
name, so a version can be linked anywhere. The heavy imports (PyYAML, Pillow, mapkeeper.maps with numpy)
happen on first use: the store's other work, and ``mapkeeper validate``, do not pay for them.

Both traps of the image a save brings (issue 10.8), and why :func:`finish_live_image` removes them:

* slam_toolbox 2.6.10's ``save_map`` runs ``ros2 run nav2_map_server map_saver_cli -f <name>`` with no
  threshold or format option (source/src/map_saver.cpp:70). map_saver then takes ``free_thresh`` 0.25
  (nav2 humble nav2_map_server/src/map_io.cpp:376-378), writes every unknown cell as grey 205
  (map_io.cpp:500-503) and writes ``free_thresh: 0.25`` into the YAML (map_io.cpp:567). Loading, Nav2
  computes occ = 1 - 205/255 = 0.196 for that grey and calls a cell free when ``occ < free_thresh``
  (map_io.cpp:252-258): every unknown cell reloads as FREE. The live YAML gets ``free_thresh: 0.196``
  (below 0.19608, so 205 stays unknown, while 254 = 0.004 stays free).
* map_saver writes PGM for trinary maps unless told otherwise (map_io.cpp:398-399) and names that file
  in the YAML (map_io.cpp:560). The seed's localizer could not read PGM (2026-10-05): the live image is
  kept in every ``maps.live_formats`` format, and the YAML names the PNG when that is one of them
  (Nav2 reads both), else the format listed first.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from mapkeeper.errors import MapFileError
from mapkeeper.fsutil import atomic_write_text
from mapkeeper.mapfolder import IMAGE_FORMATS

__all__ = ["LIVE_FREE_THRESH", "convert_image", "finish_live_image", "load_map", "normalize_image_key", "stage_image"]

_IMAGE_LINE = re.compile(r"^(\s*image\s*:\s*)(.+?)\s*$", re.MULTILINE)
_FREE_THRESH_LINE = re.compile(r"^(\s*free_thresh\s*:\s*)(\S+?)\s*$", re.MULTILINE)
UNKNOWN_GREY = 205
"""map_saver's grey for an unknown cell in trinary mode (map_io.cpp:500-503, and :509 for 26..64)."""
LIVE_FREE_THRESH = 0.196
"""The live YAML's free_thresh: below 1 - 205/255 = 0.19608, so map_saver's unknown grey loads unknown."""


def load_map(yaml_path: Path) -> None:
    """Load the staged image exactly like Nav2 (mapkeeper.maps); MapFileError when it does not."""
    from mapkeeper.maps import load_map as nav2_load

    nav2_load(yaml_path)


def _set_image(text: str, name: str) -> str:
    """The YAML text with its ``image:`` line naming ``name``."""
    return _IMAGE_LINE.sub(lambda m: m.group(1) + name, text, count=1)


def normalize_image_key(yaml_path: Path, folder: Path) -> Path:
    """The staged image the YAML names; a path into the staging folder is rewritten to the bare name."""
    import yaml

    text = yaml_path.read_text(encoding="utf-8")
    try:
        doc = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        raise MapFileError(f"not valid YAML: {exc}", path=yaml_path) from None
    image = doc.get("image") if isinstance(doc, dict) else None
    if not isinstance(image, str) or not image:
        raise MapFileError("image: missing", path=yaml_path)
    name = Path(image).name
    if Path(image).is_absolute() and Path(image).parent == folder:
        atomic_write_text(yaml_path, _set_image(text, name))
    elif image != name:
        raise MapFileError(f"image: {image!r} is not beside the YAML in the save folder", path=yaml_path)
    p = folder / name
    if p.suffix.lstrip(".") not in IMAGE_FORMATS or p.stem != yaml_path.stem:
        raise MapFileError(f"image: {image!r} must be {yaml_path.stem}.pgm or .png", path=yaml_path)
    return p


def stage_image(yaml_src: Path, image_base: Path, *, image: Path | None = None) -> None:
    """Copy a map YAML + its image to ``image_base`` (.yaml + the image's extension), pointing the YAML at the copy.

    ``image`` overrides the image the YAML names (a save exports the image map_saver wrote as the
    original, while its live YAML names the live format).
    """
    import yaml

    text = yaml_src.read_text(encoding="utf-8")
    if image is not None:
        src = image
    else:
        doc = yaml.safe_load(text)
        named = doc.get("image") if isinstance(doc, dict) else None
        if not isinstance(named, str):
            raise MapFileError("image: missing", path=yaml_src)
        src = Path(named) if Path(named).is_absolute() else yaml_src.parent / named
    ext = src.suffix.lstrip(".").lower()
    if ext not in IMAGE_FORMATS:
        raise MapFileError(f"image: {src.name!r} is not a .pgm or .png", path=yaml_src)
    dest = image_base.with_suffix(f".{ext}")
    shutil.copyfile(src, dest)
    atomic_write_text(image_base.with_suffix(".yaml"), _set_image(text, dest.name))


def convert_image(src: Path, dest: Path) -> None:
    """Write the live image in another format (the GPU localizer of the seed could not read PGM)."""
    from PIL import Image

    with Image.open(src) as im:
        im.save(dest, format=dest.suffix.lstrip(".").upper().replace("PGM", "PPM"))


def live_image_name(live: str, formats: tuple[str, ...]) -> str:
    """The image the live YAML names: ``<live>.png`` when png is a live format, else the first format."""
    return f"{live}.png" if "png" in formats else f"{live}.{formats[0]}"


def finish_live_image(yaml_path: Path, image: Path, formats: tuple[str, ...]) -> tuple[dict[str, Path], list[str]]:
    """Make the staged live image what navigation must load (see the module docstring); check it as Nav2 loads it.

    ``yaml_path`` is ``<folder>/<live>.yaml`` naming ``image`` (a bare name beside it). Writes each missing
    format beside it and fixes the YAML in place; returns the live files of the version by name, and one
    note per change. MapFileError when the result does not load, or when a cell map_saver wrote as
    unknown (grey 205) loads as free or occupied.
    """
    import yaml

    live = yaml_path.stem
    folder = yaml_path.parent
    text = yaml_path.read_text(encoding="utf-8")
    doc = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    if not isinstance(doc, dict):
        raise MapFileError("not a map YAML (no mapping at the top)", path=yaml_path)
    notes: list[str] = []
    mode = doc.get("mode", "trinary")
    free = doc.get("free_thresh")
    if mode == "trinary" and isinstance(free, (int, float)) and free > LIVE_FREE_THRESH:
        fixed = _FREE_THRESH_LINE.sub(lambda m: m.group(1) + f"{LIVE_FREE_THRESH:g}", text, count=1)
        if fixed != text:
            text = fixed
            notes.append(
                f"free_thresh {free:g} -> {LIVE_FREE_THRESH:g} (map_saver's default; its grey 205 for unknown "
                "would load as free)"
            )
    files: dict[str, Path] = {yaml_path.name: yaml_path}
    for fmt in formats:
        other = folder / f"{live}.{fmt}"
        if not other.exists():
            convert_image(image, other)
        files[other.name] = other
    name = live_image_name(live, formats)
    if name != image.name:
        text = _set_image(text, name)
        notes.append(f"image: {image.name} -> {name} (the live formats are {', '.join(formats)})")
    if notes:
        atomic_write_text(yaml_path, text)
    _check_unknown_kept(yaml_path)
    return files, notes


def _check_unknown_kept(yaml_path: Path) -> None:
    """Load ``yaml_path`` as Nav2 does; MapFileError when a grey-205 (unknown) pixel loads as known."""
    from mapkeeper.maps import load_map as nav2_load

    m = nav2_load(yaml_path)
    if m.mode != "trinary" or m.pixels is None:
        return
    grey = m.pixels == UNKNOWN_GREY
    lost = int((grey & (m.image_order() != -1)).sum())
    if lost:
        raise MapFileError(
            f"{lost} of the {int(grey.sum())} cells map_saver wrote as unknown (grey {UNKNOWN_GREY}) load as free "
            f"or occupied with free_thresh {m.free_thresh:g} / occupied_thresh {m.occupied_thresh:g}",
            path=yaml_path,
        )
