"""Benchmarks of mapkeeper.maps on a generated building map (one command, ratios vs baselines).

    python bench/bench_maps.py [--size 4000] [--keep DIR]

Every figure is measured in this run, against a baseline measured in the same run on the same map:

1. flood fill: mapkeeper's keepout fill (free mask + scipy.ndimage.label) vs the seed's own
   deque flood fill, both in this process on the same free mask and seed cell (target >= 50x);
2. the whole `mapkeeper keepout make` command (start-up, load, fill, write) vs the seed's whole
   snippet run as a script with the same python (target >= 10x);
3. map load: load_map vs a bare Pillow + numpy decode of the same image (target <= 1.5x);
4. peak memory of keepout make (fill + mask write) above the loaded map, in bytes per cell
   (tracemalloc; numpy and scipy's label output are traced) (target <= 6);
5. a mask applied as Nav2's KeepoutFilter does (maskfilter.apply_mask, what `keepout check` and
   `map show --keepout` run): the map's own lattice vs a plain copy of the mask array
   (target <= 3x), and a mask at twice the resolution vs a numpy 2x upsample of it (target <= 3x).

The building: SIZE x SIZE cells at 0.05 m, map_saver grey levels, a grid of 10 m rooms with 2-cell
walls and doors, furniture legs, unknown space round the building. Not a test: no assertion, it
prints the figures and whether each target is met.
"""

from __future__ import annotations

import argparse
import gc
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench._verdict import Verdict  # noqa: E402

RES = 0.05
ORIGIN = (-1.358, -3.109)

# The seed's snippet (slam-and-map-keeping.txt, keepout mask, 2026-10-01), with only its file
# names, origin and seed point filled in (and its first line split in two for the line length).
SEED_SCRIPT = """\
import numpy as np
from collections import deque
b=open('{pgm}','rb').read(); hdr=b.split(b'\\n',3); w,h=map(int,hdr[1].split())
M=np.frombuffer(b[-w*h:],np.uint8).reshape(h,w)
r=0.05; ox,oy={ox!r},{oy!r}
free=M>=250; s=(h-1-int(({y!r}-oy)/r), int(({x!r}-ox)/r))
seen=np.zeros_like(free); q=deque([s]); seen[s]=1
while q:
    j,i=q.popleft()
    for dj,di in ((1,0),(-1,0),(0,1),(0,-1)):
        a,c=j+dj,i+di
        if 0<=a<h and 0<=c<w and not seen[a,c] and free[a,c]: seen[a,c]=1; q.append((a,c))
mask=np.where(seen,254,0).astype(np.uint8) # 0 = keepout (occupied), 254 = allowed
open('{out_pgm}','wb').write(b'P5\\n%d %d\\n255\\n'%(w,h)+mask.tobytes())
open('{out_yaml}','w').write(\"\"\"image: seed_keepout.pgm
mode: scale
resolution: 0.050
origin: [{ox!r}, {oy!r}, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
\"\"\")
print('allowed cells', seen.sum(), 'm2', seen.sum()*r*r)
"""


def building(size: int, seed: int = 7) -> np.ndarray:
    """A building map, image order, map_saver grey levels (254 free, 0 occupied, 205 unknown)."""
    rng = np.random.default_rng(seed)
    img = np.full((size, size), 205, dtype=np.uint8)
    margin, room = max(10, size // 40), 200
    lo, hi = margin, size - margin
    img[lo:hi, lo:hi] = 254
    for k in range(lo, hi + 1, room):  # walls every 10 m, 2 cells thick
        img[max(lo, k - 1) : min(hi, k + 1), lo:hi] = 0
        img[lo:hi, max(lo, k - 1) : min(hi, k + 1)] = 0
    img[lo : lo + 2, lo:hi] = img[hi - 2 : hi, lo:hi] = 0
    img[lo:hi, lo : lo + 2] = img[lo:hi, hi - 2 : hi] = 0
    for k in range(lo + room, hi - 1, room):  # doors (0.8 m) in every inner wall segment
        for m0 in range(lo, hi - room + 1, room):
            d = m0 + int(rng.integers(20, room - 36))
            img[k - 1 : k + 1, d : d + 16] = 254
            d = m0 + int(rng.integers(20, room - 36))
            img[d : d + 16, k - 1 : k + 1] = 254
    n_legs = (size // 20) ** 2 // 4  # furniture legs: 2 x 2 occupied cells
    rr = rng.integers(lo + 4, hi - 4, n_legs)
    cc = rng.integers(lo + 4, hi - 4, n_legs)
    for dr in (0, 1):
        for dc in (0, 1):
            img[rr + dr, cc + dc] = 0
    return img


def write_map(folder: Path, img: np.ndarray) -> Path:
    h, w = img.shape
    (folder / "building.pgm").write_bytes(b"P5\n%d %d\n255\n" % (w, h) + img.tobytes())
    y = folder / "building.yaml"
    y.write_text(
        f"image: building.pgm\nmode: trinary\nresolution: {RES}\norigin: [{ORIGIN[0]}, {ORIGIN[1]}, 0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return y


def best_of(n: int, fn: Callable[[], object]) -> float:
    times = []
    for _ in range(n):
        gc.collect()
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def seed_deque_fill(free: np.ndarray, s: tuple[int, int]) -> np.ndarray:
    """The seed's loop, verbatim apart from being a function."""
    h, w = free.shape
    seen = np.zeros_like(free)
    q = deque([s])
    seen[s] = 1
    while q:
        j, i = q.popleft()
        for dj, di in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, c = j + dj, i + di
            if 0 <= a < h and 0 <= c < w and not seen[a, c] and free[a, c]:
                seen[a, c] = 1
                q.append((a, c))
    return seen


ONE_SHOT = """\
import sys, time
sys.path.insert(0, {repo!r})
import numpy as np
from PIL import Image
from mapkeeper.maps import load_map
t = time.perf_counter()
if {which!r} == "load":
    load_map({yaml!r})
else:
    np.asarray(Image.open({pgm!r}))
print(time.perf_counter() - t)
"""


def one_shot(which: str, yaml_path: Path, pgm: Path) -> float:
    """One load (or one bare decode) in a fresh interpreter, imports excluded: what one CLI call pays."""
    code = ONE_SHOT.format(repo=str(REPO), which=which, yaml=str(yaml_path), pgm=str(pgm))
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return float(out.stdout.strip())


def rss_peak_above(fn: Callable[[], object]) -> float | None:
    """Peak resident memory of ``fn`` above the resident memory before it (Linux: VmHWM reset)."""

    def status() -> dict[str, int]:
        out = {}
        with Path("/proc/self/status").open() as f:
            for line in f:
                key, _, value = line.partition(":")
                if key in ("VmHWM", "VmRSS"):
                    out[key] = int(value.split()[0]) * 1024
        return out

    try:
        gc.collect()
        Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current RSS
    except OSError:
        return None
    before = status()["VmRSS"]
    fn()
    return float(status()["VmHWM"] - before)


def fill_vs_seed(free: np.ndarray, s: tuple[int, int], verdict: Verdict) -> None:
    """Benchmark 1: the same free mask and seed cell through both fills."""
    from mapkeeper.maps.keepout import flood_fill

    t_ours = best_of(3, lambda: flood_fill(free, s, 4))
    t0 = time.perf_counter()
    seen = seed_deque_fill(free, s)
    t_seed = time.perf_counter() - t0
    same = bool(np.array_equal(seen.astype(bool), flood_fill(free, s, 4)))
    print(
        f"fill: mapkeeper {t_ours * 1e3:.0f} ms, seed deque {t_seed:.1f} s "
        f"({int(seen.sum())} cells, identical: {same}): {t_seed / t_ours:.0f}x "
        f"(target >= 50x: {verdict.at_least('fill', t_seed / t_ours, 50)})"
    )


def mask_vs_baselines(m: Any, verdict: Verdict) -> None:
    """apply_mask on the map's lattice and at half the map's resolution, each against plain numpy."""
    from mapkeeper.maps import OccupancyMap
    from mapkeeper.maps.maskfilter import apply_mask

    same = OccupancyMap(data=np.where(m.data == 0, 0, 100).astype(np.int8), resolution=m.resolution, origin=m.origin)
    t_same = best_of(5, lambda: apply_mask(same, m))
    t_copy = best_of(5, lambda: np.array(same.data))
    coarse_data = np.ascontiguousarray(same.data[::2, ::2])
    coarse = OccupancyMap(data=coarse_data, resolution=2 * m.resolution, origin=m.origin)
    t_coarse = best_of(5, lambda: apply_mask(coarse, m))
    t_up = best_of(5, lambda: np.repeat(np.repeat(coarse_data, 2, axis=0), 2, axis=1))
    same_ok = verdict.at_most("mask same lattice", t_same / t_copy, 3)
    print(
        f"mask: apply_mask same lattice {t_same * 1e3:.1f} ms vs copy {t_copy * 1e3:.1f} ms "
        f"({t_same / t_copy:.1f}x, target <= 3: {same_ok}); 2x coarser "
        f"{t_coarse * 1e3:.1f} ms vs np.repeat upsample {t_up * 1e3:.1f} ms "
        f"({t_coarse / t_up:.1f}x, target <= 3: {verdict.at_most('mask 2x coarser', t_coarse / t_up, 3)})"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="mapkeeper.maps benchmarks")
    ap.add_argument("--size", type=int, default=4000, help="building map side in cells (default 4000)")
    ap.add_argument("--keep", type=Path, help="keep the generated files in this folder")
    ap.add_argument(
        "--only",
        action="append",
        choices=("load", "fill", "memory", "mask", "command"),
        help="run only these parts (repeatable; default all)",
    )
    args = ap.parse_args(argv)
    parts = set(args.only or ("load", "fill", "memory", "mask", "command"))
    verdict = Verdict("bench_maps")

    from PIL import Image

    from mapkeeper.maps import load_map
    from mapkeeper.maps.keepout import free_cells, make_keepout, seed_cell, write_mask

    tmp_ctx = tempfile.TemporaryDirectory()
    folder = args.keep or Path(tmp_ctx.name)
    folder.mkdir(parents=True, exist_ok=True)
    img = building(args.size)
    yaml_path = write_map(folder, img)
    cells = args.size * args.size
    # seed point: the centre of the first room's floor
    x = ORIGIN[0] + (args.size // 40 + 100) * RES
    y = ORIGIN[1] + (args.size - args.size // 40 - 100) * RES
    print(f"building map {args.size}x{args.size} cells at {RES} m ({cells / 1e6:.1f} M cells), seed ({x:.3f}, {y:.3f})")

    # 3. load vs bare decode
    pgm = folder / "building.pgm"
    if "load" in parts:
        # interleaved, 15 runs each: on a shared machine both sides then see the same load
        bare, load = [], []
        for _ in range(15):
            bare.append(best_of(1, lambda: np.asarray(Image.open(pgm))))
            load.append(best_of(1, lambda: load_map(yaml_path)))
        t_bare, t_load = min(bare), min(load)
        median = float(np.median(np.array(load) / np.array(bare)))
        print(
            f"load: load_map {t_load * 1e3:.1f} ms, bare Pillow+numpy {t_bare * 1e3:.1f} ms (best of 15): "
            f"ratio {t_load / t_bare:.2f}, median of paired runs {median:.2f} "
            f"(target <= 1.5: {verdict.at_most('load', t_load / t_bare, 1.5)})"
        )
        # Pillow's block cache reuses its image memory from one decode to the next in a loop,
        # while each load_map allocates fresh arrays; a CLI call loads once, so also time that.
        shots_load = [one_shot("load", yaml_path, pgm) for _ in range(5)]
        shots_bare = [one_shot("bare", yaml_path, pgm) for _ in range(5)]
        print(
            f"load, once per fresh process (as a CLI call): load_map {min(shots_load) * 1e3:.1f} ms, "
            f"bare Pillow+numpy {min(shots_bare) * 1e3:.1f} ms: ratio {min(shots_load) / min(shots_bare):.2f}"
        )

    # 1. fill vs the seed's deque fill, same process, same free mask and seed cell
    m = load_map(yaml_path)
    s = seed_cell(m, x, y)
    assert s is not None
    if "fill" in parts:
        fill_vs_seed(free_cells(m), s, verdict)

    # 4. peak memory of keepout make above the loaded map
    if "memory" in parts:
        import scipy.ndimage  # noqa: F401 - its module objects are not memory per cell: import before tracing

        # first, before anything has been freed into the heap: resident memory, the OS's view
        rss = rss_peak_above(lambda: write_mask(make_keepout(m, x, y).allowed, m, folder / "rss_keepout.yaml"))

        gc.collect()
        tracemalloc.start()
        base = tracemalloc.get_traced_memory()[0]
        result = make_keepout(m, x, y)
        write_mask(result.allowed, m, folder / "mem_keepout.yaml")
        del result
        peak = tracemalloc.get_traced_memory()[1] - base
        tracemalloc.stop()
        print(
            f"memory: keepout make peak {peak / 1e6:.1f} MB above the loaded map = {peak / cells:.2f} bytes/cell "
            f"(target <= 6: {verdict.at_most('memory', peak / cells, 6, ' B/cell')})"
        )
        if rss is not None:
            print(f"memory cross-check: resident set high-water mark {rss / cells:.2f} bytes/cell above the loaded map")

    # 5. a mask applied as KeepoutFilter does
    if "mask" in parts:
        mask_vs_baselines(m, verdict)

    # 2. whole command vs the seed's whole snippet as a script
    if "command" in parts:
        script = folder / "seed_keepout.py"
        script.write_text(
            SEED_SCRIPT.format(
                pgm=pgm,
                ox=ORIGIN[0],
                oy=ORIGIN[1],
                x=x,
                y=y,
                out_pgm=folder / "seed_keepout.pgm",
                out_yaml=folder / "seed_keepout.yaml",
            )
        )
        env_py = sys.executable
        cmd = [
            env_py,
            "-m",
            "mapkeeper",
            "keepout",
            "make",
            str(yaml_path),
            "--from",
            repr(x),
            repr(y),
            "-o",
            str(folder / "building_keepout.yaml"),
        ]
        t_cmd = best_of(3, lambda: subprocess.run(cmd, check=True, cwd=REPO, capture_output=True))
        t0 = time.perf_counter()
        out = subprocess.run([env_py, str(script)], check=True, capture_output=True, text=True)
        t_script = time.perf_counter() - t0
        same_file = (folder / "seed_keepout.pgm").read_bytes() == (folder / "building_keepout.pgm").read_bytes()
        print(
            f"command: mapkeeper keepout make {t_cmd:.2f} s, seed snippet as a script {t_script:.1f} s "
            f"({out.stdout.strip()}; same mask bytes: {same_file}): {t_script / t_cmd:.0f}x "
            f"(target >= 10x: {verdict.at_least('command', t_script / t_cmd, 10)})"
        )
    tmp_ctx.cleanup()
    return verdict.finish()


if __name__ == "__main__":
    raise SystemExit(main())
