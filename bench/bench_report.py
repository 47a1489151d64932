"""Benchmark of `mapkeeper maps report` against what it must at least do, measured side by side.

    python -m bench.bench_report [--runs 3] [--versions 50] [--dir /var/tmp]

A store with 50 versions of a 4000 x 4000 building map (each version's image a little more explored,
each graph pair a distinct 10-13 MB, every file different so nothing is shared), a keepout mask, home
and last pose stamped for the map. Three processes, interleaved per run:

* baseline 1: ``mapkeeper maps list --json`` (reads every manifest and verifies every file: what the
  report's table costs at least);
* baseline 2: the 50 thumbnails written with Pillow alone (open the PGM, ``thumbnail``, save a PNG);
* ``mapkeeper maps report -o page.html`` (verify, the Nav2-exact load of every image, the picture
  `map show` draws with the mask applied as Nav2 applies it, the plot, the page).

Targets: the report in at most 3x (list + Pillow thumbnails), the page under 5 MB. Prints the medians
and the ratio; exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mapkeeper.schema.models import GrowthGuard
from mapkeeper.store import MapStore

REPO = Path(__file__).resolve().parent.parent
N = 4000
RESOLUTION = 0.05
ORIGIN = (-100.0, -100.0)
GRAPH0, GRAPH_STEP, DATA = 10_000_000, 60_000, 600_000
PILLOW = """
import sys
from pathlib import Path
from PIL import Image
out = Path(sys.argv[1])
for i, pgm in enumerate(sys.argv[2:]):
    with Image.open(pgm) as im:
        im.thumbnail((360, 360))
        im.save(out / f"{i}.png")
"""


def _building() -> np.ndarray:
    """A 4000 x 4000 building in image order: 20 m rooms, one-cell walls with doors, unknown outside."""
    img = np.full((N, N), 205, dtype=np.uint8)
    img[200:3800, 200:3800] = 254
    for k in range(200, 3801, 400):
        img[k : k + 2, 200:3800] = 0
        img[200:3800, k : k + 2] = 0
    for k in range(400, 3800, 400):  # a 1 m door in the middle of every wall segment
        for j in range(200, 3800, 400):
            img[k : k + 2, j + 190 : j + 210] = 254
            img[j + 190 : j + 210, k : k + 2] = 254
    return img


def _write_map(base: Path, img: np.ndarray) -> None:
    base.with_suffix(".pgm").write_bytes(b"P5\n%d %d\n255\n" % (img.shape[1], img.shape[0]) + img.tobytes())
    base.with_suffix(".yaml").write_text(
        f"image: {base.name}.pgm\nmode: trinary\nresolution: {RESOLUTION}\norigin: [{ORIGIN[0]}, {ORIGIN[1]}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        encoding="utf-8",
    )


def _explored(building: np.ndarray, i: int, n: int) -> np.ndarray:
    """Version ``i`` of ``n``: the rows up to its share explored, the rest still unknown."""
    img = np.array(building, copy=True)
    img[200 + (3600 * (i + 1)) // n :, :] = 205
    return img


def build_store(root: Path, versions: int) -> MapStore:
    """The store of the benchmark (see the module docstring)."""
    root.mkdir()
    rng = np.random.default_rng(7)
    graph = rng.integers(0, 256, GRAPH0 + GRAPH_STEP * versions, dtype=np.uint8).tobytes()
    data = rng.integers(0, 256, DATA, dtype=np.uint8).tobytes()
    building = _building()

    def stage(graph_base: Path, image_base: Path, i: int) -> None:
        body = bytearray(graph[: GRAPH0 + GRAPH_STEP * i])
        body[:8] = i.to_bytes(8, "little")  # a distinct graph per version
        graph_base.with_suffix(".posegraph").write_bytes(bytes(body))
        graph_base.with_suffix(".data").write_bytes(i.to_bytes(8, "little") + data[8:])
        _write_map(image_base, _explored(building, i, versions))

    stage(root / "room_20260928", root / "room_20260928", 0)
    store = MapStore(root, original="room_20260928", history=versions + 10, guard=GrowthGuard(slack_bytes=10**9))
    store.install_first("room_20260928")
    for i in range(1, versions):
        with store.begin_save("after a drive") as txn:
            stage(txn.graph_base, txn.image_base, i)
            txn.commit(driven_m=12.5, turned_rad=3.0)
    mask = np.where(building == 254, 254, 0).astype(np.uint8)  # allowed: the building's free space
    _write_map(root / "room_live_keepout", mask)
    (root / "home_pose.json").write_text(json.dumps({"x": 0.0, "y": 0.0, "yaw": 0.0}), encoding="utf-8")
    for name in ("room_live_keepout.yaml", "home_pose.json"):
        store.stamp_identity(root / name)
    ident = store.identity()
    (root / "last_pose.json").write_text(json.dumps({"x": 5.0, "y": -3.0, "yaw": 1.2, "map_identity": ident}))
    store.close()
    return store


def _timed(cmd: list[str]) -> tuple[float, float]:
    """Wall seconds and CPU seconds (user + system) of one process."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env, cwd=REPO)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> int:
    """Build the store, time the three processes interleaved, print the figures; 1 when a target is missed."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--versions", type=int, default=50)
    ap.add_argument("--dir", type=Path, default=Path("/var/tmp"), help="a folder on the disk to measure")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(dir=args.dir, prefix="bench_report_") as tmp:
        base = Path(tmp)
        t0 = time.perf_counter()
        store = build_store(base / "maps", args.versions)
        built_s = time.perf_counter() - t0
        spec = REPO / "specs" / "rosorin.yaml"
        common = ["--spec", str(spec), "--maps-dir", str(store.root)]
        pgms = [str(v.path / "room_live.pgm") for v in store.versions()]
        thumbs = base / "thumbs"
        thumbs.mkdir()
        page = base / "report.html"
        lists, pillows, reports = [], [], []
        for _ in range(args.runs):
            lists.append(_timed([sys.executable, "-m", "mapkeeper", "maps", "list", *common, "--json"]))
            pillows.append(_timed([sys.executable, "-c", PILLOW, str(thumbs), *pgms]))
            reports.append(_timed([sys.executable, "-m", "mapkeeper", "maps", "report", *common, "-o", str(page)]))
        size = page.stat().st_size
        thumbnails = page.read_text(encoding="utf-8").count('class="thumb"')
    (list_s, list_cpu), (pillow_s, pillow_cpu), (report_s, report_cpu) = (
        (statistics.median(w for w, _ in x), statistics.median(c for _, c in x)) for x in (lists, pillows, reports)
    )
    ratio = report_s / (list_s + pillow_s)
    print(
        f"bench_report: {args.versions} versions of a {N} x {N} map (store built in {built_s:.0f} s), "
        f"{args.runs} runs, median wall (CPU)"
    )
    print(f"  maps list --json:                         {list_s:7.2f} s ({list_cpu:.2f} s)")
    print(f"  {args.versions} thumbnails with Pillow alone:          {pillow_s:7.2f} s ({pillow_cpu:.2f} s)")
    print(f"  maps report -o page.html:                 {report_s:7.2f} s ({report_cpu:.2f} s)")
    cpu_ratio = report_cpu / (list_cpu + pillow_cpu)
    print(f"  ratio report / (list + Pillow thumbnails): {ratio:.2f}x (target <= 3.0x; CPU {cpu_ratio:.2f}x)")
    print(f"  page: {size / 1e6:.2f} MB, {thumbnails} thumbnails (target < 5 MB)")
    ok = ratio <= 3.0 and size < 5_000_000 and thumbnails == args.versions
    print("  OK" if ok else "  TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
