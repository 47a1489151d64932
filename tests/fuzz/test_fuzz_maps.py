"""Fuzz of the map YAML and image readers (issue 14, "A fuzz suite that keeps it so").

Every case writes a map YAML and its image into a fresh folder and runs `map info`, `map convert`
(into a folder that does not exist yet) and `keepout check` of the map against itself through the
CLI's own entry point. Each must end with exit 0, 1 or 2 and no other exception (no traceback),
write nothing when it fails (not even the output folder), and finish within a per-case deadline.

Each case runs in a forked child: a hang is killed at the deadline, a crash or a MemoryError
(under an address-space limit) is reported instead of taking the test run down. Cases are
derandomized, so CI tries the same ones every run: FUZZ_EXAMPLES * 3 of them (see README);
MAPKEEPER_FUZZ_EXAMPLES raises the count for a deeper local run.
"""

from __future__ import annotations

import contextlib
import os
import struct
import tempfile
import zlib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tests.fuzz.forked import in_child, run_cli_here

pytestmark = pytest.mark.fuzz

FUZZ_EXAMPLES = int(os.environ.get("MAPKEEPER_FUZZ_EXAMPLES", "100"))
CASE_DEADLINE_S = 20.0
FUZZ = settings(
    max_examples=FUZZ_EXAMPLES,
    deadline=None,  # the fork below enforces its own, and kills a hang
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# --- running one case --------------------------------------------------------------------------


def _warm_up() -> None:
    """Import in the parent what every case needs, so that each forked child starts warm."""
    import PIL.Image
    import PIL.PngImagePlugin
    import scipy.ndimage
    import yaml

    import mapkeeper.cli
    import mapkeeper.commands.keepout
    import mapkeeper.commands.map
    import mapkeeper.maps.keepout
    import mapkeeper.maps.maskfilter
    import mapkeeper.maps.preview
    import mapkeeper.maps.stats
    from mapkeeper.maps.mapyaml import _yaml_loader

    _yaml_loader()
    del PIL, scipy, yaml, mapkeeper


def run_case(yaml_text: str | bytes, image_name: str, image: bytes) -> None:
    """One case in a child; the exit codes become hypothesis events (--hypothesis-show-statistics)."""
    results = in_child(lambda: _case(yaml_text, image_name, image), deadline_s=CASE_DEADLINE_S, warm_up=_warm_up)
    assert isinstance(results, list)
    for name, code in results:
        event(f"{name}: exit {code}")


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def _case(yaml_text: str | bytes, image_name: str, image: bytes) -> list[tuple[str, int]]:
    """Write the files, run the three commands, check each; returns (command, exit code) pairs."""
    results: list[tuple[str, int]] = []
    with tempfile.TemporaryDirectory(prefix="mk-fuzz-") as tmp:
        folder = Path(tmp)
        y = folder / "m.yaml"
        y.write_bytes(yaml_text if isinstance(yaml_text, bytes) else yaml_text.encode("utf-8", "surrogatepass"))
        if image_name and "/" not in image_name and "\0" not in image_name and image_name not in (".", ".."):
            with contextlib.suppress(OSError):
                (folder / image_name).write_bytes(image)
        inputs = _listing(folder)
        for name, args in (
            ("map info", ["map", "info", str(y)]),
            ("map convert", ["map", "convert", str(y), "-o", str(folder / "out" / "c")]),
            ("keepout check", ["keepout", "check", str(y), str(y)]),
        ):
            code, _, err = run_cli_here(args)
            assert code in (0, 1, 2), (name, code, err)
            assert "Traceback" not in err, (name, err)
            if code == 2:
                lines = err.strip().splitlines()
                assert len(lines) == 1 and lines[0].startswith("error: "), (name, err)
            if name == "map convert" and code != 0:
                assert _listing(folder) == inputs, (name, "wrote on failure", _listing(folder))
            if name == "map convert" and code == 0:
                assert (folder / "out" / "c.yaml").is_file()
                for p in sorted((folder / "out").iterdir()):
                    p.unlink()
                (folder / "out").rmdir()
            results.append((name, code))
    return results


# --- strategies --------------------------------------------------------------------------------

CONTROL = st.characters(codec="utf-8", categories=["Cc"])
HOSTILE_SCALARS = st.one_of(
    st.sampled_from(
        [
            "0.05", "5e-2", ".inf", "-.inf", ".nan", "nan", "1e999", "-0", "0x10", "010", "08", "~", "null", "",
            "yes", "Off", "!!float abc", "!!timestamp x", "!unknown 1", "*undefined", "&a 1", "[1, 2]", "{a: 1}",
            "'quoted'", '"dq\\0x"', '"\\x01\\r\\n"', "2147483648", "-2147483649", "1.0", "0.65", "0.196", "1", "0",
            "trinary", "scale", "raw", "rgb",
        ]
    ),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.integers(min_value=1, max_value=6000).map(lambda n: "9" * n),  # huge numbers, past int()'s digit limit
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(min_size=0, max_size=40).map(lambda t: '"' + t.replace("\\", "\\\\").replace('"', '\\"') + '"'),
    st.text(alphabet=CONTROL, min_size=1, max_size=5).map(lambda t: '"' + t.encode("unicode_escape").decode() + '"'),
)  # fmt: skip
KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")


def _good_fields(image: str) -> dict[str, str]:
    return {
        "image": image,
        "resolution": "0.05",
        "origin": "[-1.0, -2.0, 0.0]",
        "negate": "0",
        "occupied_thresh": "0.65",
        "free_thresh": "0.196",
        "mode": "trinary",
    }


@st.composite
def map_yaml(draw: st.DrawFn, image: str = "m.pgm") -> str:
    """A map YAML with some fields hostile, dropped, repeated, aliased or nested."""
    fields = _good_fields(image)
    valid_fields = draw(st.integers(0, 2)) == 0  # a third of the cases: only the extras below are odd
    for key in [] if valid_fields else draw(st.lists(st.sampled_from(KEYS), max_size=4, unique=True)):
        fields[key] = draw(HOSTILE_SCALARS)
    for key in [] if valid_fields else draw(st.lists(st.sampled_from(KEYS), max_size=2, unique=True)):
        del fields[key]
    if not valid_fields and draw(st.booleans()):
        fields["origin"] = "[" + ", ".join(draw(st.lists(HOSTILE_SCALARS, max_size=5))) + "]"
    lines = [f"{k}: {v}" for k, v in fields.items()]
    extras = draw(
        st.lists(
            st.one_of(
                st.tuples(st.sampled_from(KEYS), HOSTILE_SCALARS).map(": ".join),  # a key twice
                st.just("<<: {resolution: 0.1}"),
                st.just("base: &b [1, 2, 3]\nbomb: [*b, *b, *b, *b, *b, *b, *b, *b]"),
                st.just("? [complex, key]\n: value"),
                st.just("deep: " + "[" * 200 + "]" * 200),
                st.text(max_size=60),  # anything at all
            ),
            max_size=3,
        )
    )
    lines += extras
    if draw(st.booleans()):
        lines = draw(st.permutations(lines))
    text = "\n".join(lines) + "\n"
    if draw(st.integers(0, 9)) == 0:  # truncated mid-file
        text = text[: draw(st.integers(0, len(text)))]
    return text


def _damage(draw: st.DrawFn, data: bytes, action: str, *, keep: int) -> bytes:
    """``truncate``: cut anywhere; ``flip``: overwrite up to 8 bytes after the first ``keep``; else as is."""
    if action == "truncate":
        return data[: draw(st.integers(0, len(data)))]
    if action == "flip" and len(data) > keep:
        buf = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            buf[draw(st.integers(keep, len(buf) - 1))] = draw(st.integers(0, 255))
        return bytes(buf)
    return data


def _pgm(kind: str, width: int, height: int, maxval: int, body: bytes) -> bytes:
    return f"{kind}\n{width} {height}\n{maxval}\n".encode() + body


@st.composite
def pnm_image(draw: st.DrawFn) -> bytes:
    """A small valid P2/P3/P5/P6, then truncated, inflated or corrupted."""
    kind = draw(st.sampled_from(["P5", "P2", "P6", "P3"]))
    w, h = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    maxval = draw(st.sampled_from([255, 255, 1, 100, 256, 65535]))
    channels = 3 if kind in ("P3", "P6") else 1
    samples = draw(st.lists(st.integers(0, maxval), min_size=w * h * channels, max_size=w * h * channels))
    if kind in ("P5", "P6"):
        body = bytes(samples) if maxval < 256 else b"".join(struct.pack(">H", s) for s in samples)
    else:
        body = " ".join(map(str, samples)).encode() + b"\n"
    data = _pgm(kind, w, h, maxval, body)
    action = draw(st.sampled_from(["keep", "truncate", "inflate", "flip", "header", "comment", "tokens"]))
    data = _damage(draw, data, action, keep=0)
    if action == "inflate":
        big = draw(st.sampled_from([10_000_000, 2**31, 2**32 + 1, 10**18, 10**40, 0]))
        dims = (big, h) if draw(st.booleans()) else (w, big)
        data = _pgm(kind, *dims, maxval, body)
    elif action == "header":
        junk = draw(st.sampled_from(["#" * 3000, "-1", "+5", "1e3", "0x10", "9" * 5000, "", " " * 70000]))
        data = f"{kind}\n{junk} {h}\n{maxval}\n".encode() + body
    elif action == "comment":
        data = f"{kind}\n# {draw(st.text(max_size=80))}\n{w} {h}\n{maxval}\n".encode("utf-8", "replace") + body
    elif action == "tokens" and kind in ("P2", "P3"):
        extra = draw(
            st.lists(st.sampled_from(["-3", "99999999999999999999999", "abc", "1.5", "+2", "0x1"]), min_size=1)
        )
        data = _pgm(kind, w, h, maxval, " ".join(extra).encode() + b" " + body)
    return data


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


@st.composite
def png_image(draw: st.DrawFn) -> bytes:
    """A small PNG (gray, gray+alpha, RGB, RGBA, palette), then truncated, inflated or corrupted."""
    w, h = draw(st.integers(1, 10)), draw(st.integers(1, 10))
    color_type, channels = draw(st.sampled_from([(0, 1), (4, 2), (2, 3), (6, 4), (3, 1)]))
    raw = b"".join(b"\0" + bytes(draw(st.integers(0, 255)) for _ in range(w * channels)) for _ in range(h))
    ihdr = struct.pack(">IIBBBBB", w, h, 8, color_type, 0, 0, 0)
    palette = _chunk(b"PLTE", bytes(range(256)) * 3) if color_type == 3 else b""
    action = draw(st.sampled_from(["keep", "truncate", "inflate", "flip", "badcrc"]))
    if action == "inflate":
        big = draw(st.sampled_from([20000, 100000, 2**31 - 1, 9000]))
        ihdr = struct.pack(">IIBBBBB", big, draw(st.sampled_from([h, big])), 8, color_type, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + palette + _chunk(b"IDAT", zlib.compress(raw))
    data = _damage(draw, data + _chunk(b"IEND", b""), action, keep=8)  # flips past the signature
    if action == "badcrc":
        data = data[:29] + b"\0\0\0\0" + data[33:]
    return data


# --- the tests ---------------------------------------------------------------------------------


@FUZZ
@given(text=map_yaml())
def test_fuzz_map_yaml(text: str) -> None:
    """Hostile map YAML over a valid 3 x 2 image."""
    image = _pgm("P5", 3, 2, 255, bytes([254, 0, 205, 254, 254, 0]))
    run_case(text, "m.pgm", image)


@FUZZ
@given(image=pnm_image(), yaml_text=st.one_of(st.just(""), map_yaml()))
def test_fuzz_pnm_images(image: bytes, yaml_text: str) -> None:
    """Truncated, inflated and corrupted PGM/PPM images under a valid (or hostile) YAML."""
    text = (
        yaml_text
        if yaml_text and "image: m.pgm" in yaml_text
        else "\n".join(f"{k}: {v}" for k, v in _good_fields("m.pgm").items())
    )
    run_case(text, "m.pgm", image)


@FUZZ
@given(image=png_image(), mode=st.sampled_from(["trinary", "scale", "raw"]))
def test_fuzz_png_images(image: bytes, mode: str) -> None:
    """Truncated, inflated (Pillow's bomb limit) and corrupted PNGs in each map mode."""
    fields = _good_fields("m.png") | {"mode": mode}
    if mode == "scale":
        fields |= {"occupied_thresh": "0.65", "free_thresh": "0.25"}
    run_case("\n".join(f"{k}: {v}" for k, v in fields.items()), "m.png", image)
