"""Benchmark of the map store against plain copies, measured in the same run.

    /work/venv/bin/python -m bench.bench_store [--runs 7] [--dir /var/tmp]

1. A full save of the seed's 13.5 MB graph pair + live image (staged write as
   serialize_map/save_map would do it, load check, hashing, fsync, objects, manifest,
   pointer swap, history rotation with 10 versions) against ``cp`` of the same files
   plus ``sync``. Target: at most 1.5x.
2. Disk used by 10 saves of an unchanged graph against one copy of the files. The kept names
   resolve into a kept copy of their own (issue 10.9: a write through them must never reach
   history), which costs one more copy of the kept version on a filesystem without reflinks
   (ext4) and next to nothing with them (btrfs, XFS). Target: history and objects at most 1.2x
   one copy, plus that one kept copy; the plain ratio against one copy is printed too.

Prints the medians and ratios; exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench._verdict import Verdict
from mapkeeper.schema.models import GrowthGuard
from mapkeeper.store import MapStore

GRAPH = 12_900_000  # the seed's kept graph on 2026-10-07: 13.5 MB for the pair
DATA = 600_000
W, H = 169, 297


def _image(base: Path) -> None:
    rng = random.Random(3)
    pixels = bytes(rng.choice((0, 205, 254)) for _ in range(W * H))
    base.with_suffix(".pgm").write_bytes(b"P5\n%d %d\n255\n" % (W, H) + pixels)
    base.with_suffix(".yaml").write_text(
        f"image: {base.name}.pgm\nmode: trinary\nresolution: 0.05\norigin: [-4.2, -7.4, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
        encoding="utf-8",
    )


def _sources(folder: Path) -> list[Path]:
    folder.mkdir()
    (folder / "room.posegraph").write_bytes(os.urandom(GRAPH))
    (folder / "room.data").write_bytes(os.urandom(DATA))
    _image(folder / "room_live")
    return sorted(folder.iterdir())


def _disk_bytes(*roots: Path) -> int:
    """Allocated bytes under ``roots``, each inode counted once (hard links share their blocks)."""
    seen: set[tuple[int, int]] = set()
    total = 0
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            for n in [*filenames, *dirnames]:
                st = (Path(dirpath) / n).lstat()
                if (st.st_dev, st.st_ino) not in seen:
                    seen.add((st.st_dev, st.st_ino))
                    total += st.st_blocks * 512
    return total


def _store(root: Path) -> MapStore:
    root.mkdir()
    return MapStore(root, original="room_20260928", history=10, guard=GrowthGuard(slack_bytes=10**9))


def _save(store: MapStore, src: list[Path], *, change: bool) -> float:
    t0 = time.perf_counter()
    with store.begin_save("after a drive") as txn:
        for p in src:
            dest = (txn.graph_base if p.stem == "room" else txn.image_base).with_suffix(p.suffix)
            shutil.copyfile(p, dest)
            if change and p.suffix == ".posegraph":  # a drive changed the graph: new content every save
                with dest.open("r+b") as fh:
                    fh.seek(random.randrange(GRAPH - 8))
                    fh.write(os.urandom(8))
        txn.commit(driven_m=10.0, turned_rad=1.0)
    took = time.perf_counter() - t0  # commit has returned: the kept version is durable
    store.tidy_wait()  # freeing rotated-out versions runs in the background; keep it out of the next baseline
    return took


def _cp_sync(src: list[Path], dest: Path) -> float:
    shutil.rmtree(dest, ignore_errors=True)
    dest.mkdir()
    t0 = time.perf_counter()
    subprocess.run(["cp", *map(str, src), str(dest)], check=True)
    subprocess.run(["sync"], check=True)
    return time.perf_counter() - t0


def main() -> int:
    """Run both measurements, print them, return 1 when a target is missed."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--dir", type=Path, default=Path("/var/tmp"), help="a folder on the disk to measure")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(dir=args.dir, prefix="bench_store_") as tmp:
        base = Path(tmp)
        src = _sources(base / "src")
        one_copy = _disk_bytes(base / "src")

        timed = _store(base / "timed")
        for _ in range(11):  # fill history, so every timed save also rotates one version out
            _save(timed, src, change=True)
        saves, copies = [], []
        for _ in range(args.runs):  # interleaved, so both see the same disk load
            copies.append(_cp_sync(src, base / "cp"))
            saves.append(_save(timed, src, change=True))
        save_s, cp_s = statistics.median(saves), statistics.median(copies)

        same = _store(base / "same")
        for _ in range(10):
            _save(same, src, change=False)
        used = _disk_bytes(same.root)
        kept_copy = _disk_bytes(same.folder.checkout_dir)
        problems = same.verify()

    r_time, r_disk, r_history = save_s / cp_s, used / one_copy, (used - kept_copy) / one_copy
    mb = sum(p for p in (GRAPH, DATA)) / 1e6
    print(f"bench_store: {mb:.1f} MB graph pair + {W}x{H} image, {args.runs} runs, median")
    print(f"  full save (stage, verify, hash, fsync, commit, rotate): {save_s * 1000:8.1f} ms")
    print(f"  baseline cp + sync of the same files:                   {cp_s * 1000:8.1f} ms")
    verdict = Verdict("bench_store")
    print(f"  ratio save / (cp + sync): {r_time:.2f}x (target <= 1.5x) {verdict.at_most('save', r_time, 1.5)}")
    print(
        f"  10 unchanged saves use {used / 1e6:.2f} MB on disk ({kept_copy / 1e6:.2f} MB of it the kept copy), "
        f"one copy {one_copy / 1e6:.2f} MB"
    )
    print(f"  ratio disk(10 saves) / disk(one copy): {r_disk:.3f}x (the kept copy included)")
    print(
        f"  ratio disk(10 saves, without the kept copy) / disk(one copy): {r_history:.3f}x (target <= 1.2x) "
        f"{verdict.at_most('disk', r_history, 1.2)}"
    )
    verdict.at_most("kept copy", kept_copy / one_copy, 1.01)
    if problems:
        print("  store failed verification: " + "; ".join(p.format() for p in problems))
    verdict.holds("verify", not problems, f"{len(problems)} problem(s) in the store after the saves")
    return verdict.finish()


if __name__ == "__main__":
    sys.exit(main())
