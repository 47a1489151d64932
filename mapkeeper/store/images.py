"""The live image of a save: load it as Nav2 does, keep its YAML pointing beside itself, other formats.

map_saver names the image by the path it was given (the staging folder); the store keeps only the bare
name, so a version can be linked anywhere. The heavy imports (PyYAML, Pillow, mapkeeper.maps with numpy)
happen on first use: the store's other work, and ``mapkeeper validate``, do not pay for them.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from mapkeeper.errors import MapFileError
from mapkeeper.fsutil import atomic_write_text
from mapkeeper.mapfolder import IMAGE_FORMATS

__all__ = ["convert_image", "load_map", "normalize_image_key", "stage_image"]

_IMAGE_LINE = re.compile(r"^(\s*image\s*:\s*)(.+?)\s*$", re.MULTILINE)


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


def stage_image(yaml_src: Path, image_base: Path) -> None:
    """Copy a map YAML + its image to ``image_base`` (.yaml + the image's extension), pointing the YAML at the copy."""
    import yaml

    text = yaml_src.read_text(encoding="utf-8")
    doc = yaml.safe_load(text)
    image = doc.get("image") if isinstance(doc, dict) else None
    if not isinstance(image, str):
        raise MapFileError("image: missing", path=yaml_src)
    src = Path(image) if Path(image).is_absolute() else yaml_src.parent / image
    ext = src.suffix.lstrip(".").lower()
    if ext not in IMAGE_FORMATS:
        raise MapFileError(f"image: {image!r} is not a .pgm or .png", path=yaml_src)
    dest = image_base.with_suffix(f".{ext}")
    shutil.copyfile(src, dest)
    atomic_write_text(image_base.with_suffix(".yaml"), _set_image(text, dest.name))


def convert_image(src: Path, dest: Path) -> None:
    """Write the live image in another format (the GPU localizer of the seed could not read PGM)."""
    from PIL import Image

    with Image.open(src) as im:
        im.save(dest, format=dest.suffix.lstrip(".").upper().replace("PGM", "PPM"))
