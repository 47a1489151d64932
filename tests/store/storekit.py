"""Test kit for the store: fake graph pairs of realistic shape, map images, specs pointing at a tmp store.

The graph files are random bytes of the sizes a real graph has (the store never
parses them); images are real PGM files with a Nav2 YAML, loaded by
mapkeeper.maps during commit exactly as on a robot.
"""

from __future__ import annotations

import hashlib
import random
from pathlib import Path

from mapkeeper.schema.models import GrowthGuard
from mapkeeper.store import MapStore, SaveTransaction, Version
from tests.helpers import REPO

__all__ = [
    "ORIGINAL",
    "graph_bytes",
    "make_store",
    "sha256",
    "stage_save",
    "write_first_map",
    "write_image",
    "write_spec",
]

ORIGINAL = "room_20260928"


def sha256(path: Path) -> str:
    """Hex sha256 of a file."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def graph_bytes(size: int, seed: int) -> bytes:
    """``size`` reproducible pseudo-random bytes (a stand-in for a Boost archive of that size)."""
    return random.Random(seed).randbytes(size)


def write_image(
    base: Path, *, fmt: str = "pgm", width: int = 24, height: int = 16, image_key: str | None = None
) -> None:
    """A map image (free inside, walls around, some unknown) and its map_server YAML at ``base``."""
    rows = []
    for y in range(height):
        row = bytearray()
        for x in range(width):
            wall = x in (0, width - 1) or y in (0, height - 1)
            row.append(0 if wall else (205 if x > width - 4 else 254))
        rows.append(bytes(row))
    pixels = b"".join(rows)
    img = base.with_suffix(f".{fmt}")
    if fmt == "pgm":
        img.write_bytes(b"P5\n%d %d\n255\n" % (width, height) + pixels)
    else:
        from PIL import Image

        Image.frombytes("L", (width, height), pixels).save(img)
    name = image_key or img.name
    base.with_suffix(".yaml").write_text(
        f"image: {name}\nmode: trinary\nresolution: 0.05\norigin: [-1.0, -0.5, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
        encoding="utf-8",
    )


def write_first_map(root: Path, name: str = ORIGINAL, *, graph: int = 40_000, data: int = 6_000) -> None:
    """A first map as serialize_map + map_saver leave it: NAME.posegraph, .data, .pgm, .yaml."""
    (root / f"{name}.posegraph").write_bytes(graph_bytes(graph, 1))
    (root / f"{name}.data").write_bytes(graph_bytes(data, 2))
    write_image(root / name)


def stage_save(txn: SaveTransaction, *, graph: int, data: int = 6_000, seed: int = 0, image: bool = True) -> None:
    """Do what the supervisor's backend does: serialize the graph to graph_base, save the image to image_base."""
    txn.graph_base.with_suffix(".posegraph").write_bytes(graph_bytes(graph, seed))
    txn.graph_base.with_suffix(".data").write_bytes(graph_bytes(data, seed + 1000))
    if image:
        # map_saver names the image by the path it was given; the store keeps only the bare name.
        write_image(txn.image_base, image_key=f"{txn.image_base}.pgm")


def make_store(root: Path, **kw: object) -> MapStore:
    """A store with the seed's names; guard and history may be overridden."""
    args: dict[str, object] = {"original": ORIGINAL, "history": 10, "guard": GrowthGuard()}
    args.update(kw)
    return MapStore(root, **args)  # type: ignore[arg-type]


def save(store: MapStore, *, graph: int, seed: int, driven_m: float = 1.0, turned_rad: float = 0.0) -> Version:
    """One complete save through the transaction API."""
    with store.begin_save("after a drive") as txn:
        stage_save(txn, graph=graph, seed=seed)
        return txn.commit(driven_m=driven_m, turned_rad=turned_rad)


def write_spec(path: Path, maps_dir: Path, *, navigation: str = "rosorin-nav") -> Path:
    """specs/rosorin.yaml with maps.directory (and optionally the navigation unit) pointed elsewhere."""
    text = (REPO / "specs" / "rosorin.yaml").read_text(encoding="utf-8")
    text = text.replace("directory: /home/burgerbarn/maps", f"directory: {maps_dir}")
    text = text.replace("navigation: rosorin-nav", f"navigation: {navigation}")
    path.write_text(text, encoding="utf-8")
    return path


def fake_systemctl(folder: Path, active: bool) -> Path:
    """A `systemctl` stand-in for $MAPKEEPER_SYSTEMCTL: `is-active` answers 0 (active) or 3 (inactive)."""
    exe = folder / "systemctl"
    exe.write_text(f"#!/bin/sh\nexit {0 if active else 3}\n", encoding="utf-8")
    exe.chmod(0o755)
    return exe
