"""Generate the example map data in maps/ (a synthetic room; DO NOT EDIT the outputs by hand).

    python maps/make_example.py            # rewrite maps/example_room.* , its keepout mask, home_pose.json
    python maps/make_example.py --check    # exit 1 if the committed files differ from what this makes

The room follows the seed robot's frame conventions (5 cm cells, 90 x 140 cells = 4.5 x 7.0 m,
origin (-1.358, -3.109, 0), home at (-0.17, 0.07)) but it is NOT the seed's room_20260928 map:
it is drawn here, in map_saver's trinary grey levels (254 free, 0 occupied, 205 unknown):

* the room's free floor with 2-cell walls, unknown space outside;
* a door in the east wall, drawn shut (a 1-cell door leaf beyond a free door frame);
* furniture: a table's four legs and a chair's legs (occupied islands the fill flows around),
  a sofa whose inside the lidar never saw (unknown inside an occupied outline), an unseen corner;
* the keepout mask is what `mapkeeper keepout make maps/example_room.yaml --from -0.17 0.07` makes.

``grown_room()`` gives the same room inside a larger 169 x 297 map of the same frame (the seed's
open question: a 90 x 140 mask on a map that grew), with the door open onto a hallway and a second
room; tests use it, it is not committed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

FREE, OCC, UNKNOWN = 254, 0, 205
RESOLUTION = 0.05
ORIGIN = (-1.358, -3.109, 0.0)
HOME = (-0.17, 0.07)
NAME = "example_room"
GROWN_ORIGIN = (ORIGIN[0] - 30 * RESOLUTION, ORIGIN[1] - 80 * RESOLUTION, 0.0)
GROWN_SHAPE = (297, 169)  # rows, columns
GROWN_OFFSET = (297 - 80 - 140, 30)  # image row and column of the old map's top-left pixel
HEADER = "Synthetic example room made by maps/make_example.py. DO NOT EDIT: run python maps/make_example.py"


def room_image(*, door_open: bool = False) -> np.ndarray:
    """The example room, image order (row 0 = top), 140 rows x 90 columns, uint8 grey levels."""
    img = np.full((140, 90), UNKNOWN, dtype=np.uint8)
    img[10:130, 6:80] = OCC  # walls 2 cells thick around the floor
    img[12:128, 8:78] = FREE  # the floor
    img[60:76, 78:80] = FREE  # door frame in the east wall (0.8 m)
    img[60:76, 80] = FREE if door_open else OCC  # the door leaf, shut
    if door_open:
        img[56:80, 81:90] = FREE  # the hallway seen through the open door, to the map's edge
    for r, c in ((30, 40), (30, 55), (45, 40), (45, 55)):  # table legs, 2 x 2 cells
        img[r : r + 2, c : c + 2] = OCC
    for r, c in ((52, 44), (52, 50), (58, 44), (58, 50)):  # chair legs, 1 cell
        img[r, c] = OCC
    img[100:116, 50:73] = OCC  # sofa outline ...
    img[101:115, 51:72] = UNKNOWN  # ... whose inside the lidar never saw
    img[12:16, 8:13] = UNKNOWN  # an unseen corner
    return img


def grown_room() -> np.ndarray:
    """The room inside a larger map of the same frame (169 x 297), door open onto a hallway."""
    img = np.full(GROWN_SHAPE, UNKNOWN, dtype=np.uint8)
    r0, c0 = GROWN_OFFSET
    img[r0 : r0 + 140, c0 : c0 + 90] = room_image(door_open=False)
    img[r0 + 60 : r0 + 76, c0 + 80] = FREE  # the door is open now
    img[r0 + 40 : r0 + 100, c0 + 81 : c0 + 86] = OCC  # hallway walls ...
    img[r0 + 42 : r0 + 98, c0 + 81 : c0 + 84] = FREE  # ... and floor
    img[r0 + 60 : r0 + 76, c0 + 84 : c0 + 86] = FREE  # hallway door into a second room
    img[r0 + 20 : r0 + 120, c0 + 86 : c0 + 136] = OCC
    img[r0 + 22 : r0 + 118, c0 + 86 : c0 + 134] = FREE
    return img


def pgm_bytes(img: np.ndarray) -> bytes:
    """map_saver's PGM: a three-line header, then the pixels."""
    h, w = img.shape
    return b"P5\n%d %d\n255\n" % (w, h) + img.tobytes()


def map_yaml(image: str, origin: tuple[float, float, float] = ORIGIN) -> str:
    """The map's YAML: map_saver's keys and order, full-precision origin, free_thresh 0.196."""
    from mapkeeper.maps.io import format_yaml

    text = format_yaml(
        image,
        mode="trinary",
        resolution=RESOLUTION,
        origin=origin,
        occupied_thresh=0.65,
        free_thresh=0.196,
        header=f"# {HEADER}\n",
    )
    return text + "\n"


def build() -> dict[str, bytes]:
    """Every generated file name -> content."""
    import tempfile

    from mapkeeper.maps import load_map
    from mapkeeper.maps.keepout import make_keepout, write_mask

    files = {
        f"{NAME}.pgm": pgm_bytes(room_image()),
        f"{NAME}.yaml": map_yaml(f"{NAME}.pgm").encode(),
        "home_pose.json": (
            json.dumps({"x": HOME[0], "y": HOME[1], "yaw": 0.0, "yaw_deg": 0.0, "frame": "map"}) + "\n"
        ).encode(),
    }
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        for name, data in files.items():
            (t / name).write_bytes(data)
        m = load_map(t / f"{NAME}.yaml")
        result = make_keepout(m, *HOME)
        command = f"mapkeeper keepout make {NAME}.yaml --from {HOME[0]} {HOME[1]}"
        comment = f"{HEADER}\n{command} (free = pixel >= 250, 4-connected)"
        y, p = write_mask(result.allowed, m, t / f"{NAME}_keepout.yaml", comment=comment)
        files[y.name] = y.read_bytes()
        files[p.name] = p.read_bytes()
    return files


def main(argv: list[str] | None = None) -> int:
    """Write (or --check) the example files in this folder."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when a committed file is stale")
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args(argv)
    stale = []
    for name, data in sorted(build().items()):
        target = args.out / name
        if args.check:
            if not target.exists() or target.read_bytes() != data:
                stale.append(name)
        else:
            target.write_bytes(data)
            print(f"wrote {target} ({len(data)} bytes)")
    if stale:
        print("stale: " + ", ".join(stale) + " (run python maps/make_example.py)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
