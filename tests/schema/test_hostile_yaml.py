"""Hostile and broken spec files (issue 14.6, 14.9, 14.10, 14.11): exit 2 with file:line: field: reason.

Never a traceback, never a hang, nothing written. The checks live in the loader's one composition
step (``compose_node``), which the import of a robot's slam.yaml shares.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from mapkeeper.errors import SpecError
from mapkeeper.schema import parse_spec
from mapkeeper.schema.loader import MAX_NODES, compose_node
from tests.helpers import run_cli
from tests.schema.patching import SEED_SPEC


def _bomb() -> str:
    """The classic 'billion laughs' in 369 bytes: 9^9 strings once the aliases are expanded."""
    text = 'a: &a ["lolol", "lolol", "lolol", "lolol", "lolol", "lolol", "lolol", "lolol", "lolol"]\n'
    prev = "a"
    for name in "bcdefghi":
        text += f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]\n"
        prev = name
    return text + "\n"


def test_an_alias_bomb_is_refused_in_well_under_a_second(tmp_path: Path) -> None:
    text = _bomb()
    assert len(text.encode()) == 369
    start = time.process_time()
    with pytest.raises(SpecError) as exc:
        compose_node(text, Path("bomb.yaml"))
    assert time.process_time() - start < 0.1
    assert f"more than {MAX_NODES} YAML nodes once its aliases are expanded" in str(exc.value)
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(text)
    r = run_cli("validate", bomb, timeout=20)
    assert r.code == 2, r.err
    assert r.err.startswith(f"error: {bomb}:") and "alias bomb" in r.err
    assert "Traceback" not in r.err and r.out == f"{bomb}: invalid (1 problem)\n"


def test_a_recursive_alias_is_refused() -> None:
    with pytest.raises(SpecError, match="recursive YAML structure"):
        compose_node("robot: &r\n  name: x\n  again: *r\n", Path("x.yaml"))
    with pytest.raises(SpecError, match="recursive YAML structure"):
        compose_node("a: &a [1, *a]\n", Path("x.yaml"))


def test_deep_nesting_is_refused_without_a_recursion_error() -> None:
    deep = "".join(f"{'  ' * i}k{i}:\n" for i in range(200)) + f"{'  ' * 200}v: 1\n"
    with pytest.raises(SpecError, match="nested deeper than 64 levels"):
        compose_node(deep, Path("x.yaml"))
    with pytest.raises(SpecError, match="not valid YAML"):
        compose_node("a: " + "[" * 5000 + "]" * 5000, Path("x.yaml"))


def _spec_text(old: str, new: str) -> str:
    text = SEED_SPEC.read_text(encoding="utf-8")
    assert old in text, old
    return text.replace(old, new, 1)


_SEED_LINES = SEED_SPEC.read_text(encoding="utf-8").splitlines()


def _line(prefix: str) -> int:
    return next(i for i, line in enumerate(_SEED_LINES, start=1) if line.startswith(prefix))


@pytest.mark.parametrize(
    ("old", "new", "where", "why"),
    [
        # a key YAML reads as an int, a bool, null, a list
        (
            "  user: burgerbarn\n",
            "  user: burgerbarn\n  1: one\n",
            "  user:",
            "robot: the key '1' is read as an integer",
        ),
        (
            "  user: burgerbarn\n",
            "  user: burgerbarn\n  true: yes\n",
            "  user:",
            "robot: the key 'true' is read as a boolean",
        ),
        ("  user: burgerbarn\n", "  user: burgerbarn\n  null: x\n", "  user:", "robot: the key 'null' is read as null"),
        (
            "  user: burgerbarn\n",
            "  user: burgerbarn\n  ? [a, b]\n  : x\n",
            "  user:",
            "robot: a mapping key must be text",
        ),
        # merge keys, unknown tags, explicit types that do not parse
        ("  user: burgerbarn\n", "  user: burgerbarn\n  <<: {host: other}\n", "  user:", "robot: '<<' merge keys"),
        ("  user: burgerbarn\n", "  user: !evil burgerbarn\n", "  user:", "robot.user: YAML tag !evil is not allowed"),
        ("  user: burgerbarn\n", "  user: !!python/name:os.system x\n", "  user:", "YAML tag tag:yaml.org,2002:python"),
        (
            "  range_max: 7.94",
            "  range_max: !!float abc",
            "  range_max:",
            "lidar.range_max: 'abc' is not a number",
        ),
        ("  range_max: 7.94", "  range_max: !!timestamp x", "  range_max:", "lidar.range_max: YAML tag"),
        (
            "  range_max: 7.94",
            "  range_max: !!bool maybe",
            "  range_max:",
            "lidar.range_max: 'maybe' is not a boolean",
        ),
        ("  original: room_20260928", "  original: 2026-09-28", "  original:", "maps.original: YAML tag"),
        ("  history: 10\n", "  history: !!set {a, b}\n", "  history:", "maps.history: YAML tag"),
        # integers beyond 64 bits, before Python's 4300-digit limit and after it
        ("  history: 10\n", f"  history: {'9' * 5000}\n", "  history:", "maps.history: an integer of 5000 digits"),
        ("  history: 10\n", "  history: 9223372036854775808\n", "  history:", "maps.history: 9223372036854775808 is"),
        (
            "      value: 0.2\n",
            f"      value: {'4' * 400}\n",
            "      value: 0.2",
            "slam.overrides.minimum_travel_distance.value: an integer of 400 digits",
        ),
    ],
)
def test_yaml_that_is_no_plain_data_is_refused_with_file_line_and_field(
    old: str, new: str, where: str, why: str, tmp_path: Path
) -> None:
    spec = tmp_path / "robot.yaml"
    spec.write_text(_spec_text(old, new), encoding="utf-8")
    out = tmp_path / "out"
    r = run_cli("render", spec, "--out", out)
    assert r.code == 2, r.err
    assert r.err.startswith(f"error: {spec}:"), r.err
    assert why in r.err, r.err
    line = int(r.err.removeprefix(f"error: {spec}:").split(":", 1)[0])
    assert _line(where) <= line <= _line(where) + 2, r.err
    assert "Traceback" not in r.err and r.out == ""
    assert not out.exists()


@pytest.mark.parametrize("command", ["validate", "import"])  # import reads through the same read_text_file
def test_validate_refuses_a_fifo_a_folder_and_a_device_without_waiting(command: str, tmp_path: Path) -> None:
    fifo = tmp_path / "robot.yaml"
    os.mkfifo(fifo)
    for target, kind in (
        (fifo, "a FIFO (named pipe)"),
        (tmp_path, "a directory"),
        (Path("/dev/zero"), "a character device"),
    ):
        r = run_cli(command, target, timeout=20)
        assert r.code == 2, r.err
        assert f"{target}: is {kind}, not a regular file" in r.err
        assert "Traceback" not in r.err


def test_a_file_that_is_not_utf8_or_too_large_is_refused(tmp_path: Path) -> None:
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"robot:\n  name: caf\xe9\n")
    r = run_cli("validate", latin)
    assert r.code == 2 and "not UTF-8 text (byte 0xe9 at offset 18)" in r.err
    big = tmp_path / "big.yaml"
    big.write_bytes(b"# " + b"x" * (2 << 20) + b"\n")
    r = run_cli("validate", big)
    assert r.code == 2 and "larger than 1 MiB" in r.err


@pytest.mark.parametrize(
    ("old", "new", "field", "why"),
    [
        ("  history: 10\n", "  history: true\n", "maps.history", "Input should be a valid integer"),
        ("  history: 10\n", "  history: 10.0\n", "maps.history", "Input should be a valid integer"),
        ("  history: 10\n", '  history: "10"\n', "maps.history", "Input should be a valid integer"),
        ("  free_min: 250\n", "  free_min: true\n", "keepout.free_min", "Input should be a valid integer"),
        ("  enabled: true\n  home:", "  enabled: 1\n  home:", "keepout.enabled", "Input should be a valid boolean"),
        ("  enabled: true\n  home:", '  enabled: "yes"\n  home:', "keepout.enabled", "Input should be a valid boolean"),
        ("    negate: 0\n", "    negate: false\n", "keepout.mask.negate", "False is not an integer"),
        ("  connectivity: 4\n", "  connectivity: 4.0\n", "keepout.connectivity", "4.0 is not an integer"),
        ("spec_version: 1\n", "spec_version: true\n", "spec_version", "True is not an integer"),
        ("  home: [-0.17, 0.07]\n", "  home: [true, 0.07]\n", "keepout.home.0", "Input should be a valid number"),
        ("    min_ratio: 0.5\n", "    min_ratio: false\n", "keeping.growth_guard.min_ratio", "valid number"),
        ("    slack_bytes: 1048576\n", "    slack_bytes: 1048576.0\n", "keeping.growth_guard.slack_bytes", "integer"),
        (
            "    require_unplugged: true\n",
            "    require_unplugged: 1\n",
            "keeping.mapping.require_unplugged",
            "valid boolean",
        ),
    ],
)
def test_numbers_and_booleans_are_strict(old: str, new: str, field: str, why: str) -> None:
    """`history: true` must not mean 1 (it would keep a single version), nor `enabled: 1` mean true."""
    with pytest.raises(SpecError) as exc:
        parse_spec(_spec_text(old, new), Path("robot.yaml"))
    assert f": {field}: " in str(exc.value) and why in str(exc.value), str(exc.value)


def test_an_integer_still_counts_as_a_float() -> None:
    loaded = parse_spec(_spec_text("  watchdog_s: 30.0\n", "  watchdog_s: 30\n"), Path("robot.yaml"))
    assert loaded.spec.services.watchdog_s == 30.0 and type(loaded.spec.services.watchdog_s) is float


@pytest.mark.parametrize("value", ["0.0004", "0.5", "0", "3601", "1e300", "-1"])
def test_a_watchdog_that_would_be_off_or_meaningless_is_refused(value: str) -> None:
    """Below 0.0005 s the unit says WatchdogSec=0 (off); 1e300 is a value systemd's parse_sec refuses with
    -ERANGE and ignores (src/basic/time-util.c: parse_time, `l >= USEC_INFINITY / multiplier`), also off."""
    with pytest.raises(SpecError) as exc:
        parse_spec(_spec_text("  watchdog_s: 30.0\n", f"  watchdog_s: {value}\n"), Path("robot.yaml"))
    assert ": services.watchdog_s: " in str(exc.value)


@pytest.mark.parametrize(("value", "ms"), [("1", "1"), ("12.5", "12500ms"), ("3600", "3600")])
def test_a_watchdog_in_bounds_renders_as_systemd_reads_it(value: str, ms: str) -> None:
    from mapkeeper.render import context

    loaded = parse_spec(_spec_text("  watchdog_s: 30.0\n", f"  watchdog_s: {value}\n"), Path("robot.yaml"))
    assert context(loaded)["watchdog"] == ms


@pytest.mark.parametrize(
    ("old", "value", "field"),
    [
        ("  directory: /home/burgerbarn/maps\n", "//", "maps.directory"),
        ("  directory: /home/burgerbarn/maps\n", "/home/../etc", "maps.directory"),
        ("  directory: /home/burgerbarn/maps\n", "//home/burgerbarn/maps", "maps.directory"),
        ("  directory: /home/burgerbarn/maps\n", "/home/burgerbarn/./maps", "maps.directory"),
        ("  directory: /home/burgerbarn/maps\n", "/home/burgerbarn/maps/", "maps.directory"),
        ("  home: /home/burgerbarn\n", "/home//burgerbarn", "robot.home"),
        ("  workspace: /home/burgerbarn/ros2_ws\n", "/home/burgerbarn/ros2_ws/..", "robot.workspace"),
    ],
)
def test_paths_must_be_normalised_absolute_paths(old: str, value: str, field: str) -> None:
    new = old.split(":", maxsplit=1)[0] + f": {value}\n"
    with pytest.raises(SpecError) as exc:
        parse_spec(_spec_text(old, new), Path("robot.yaml"))
    assert f": {field}: {value!r} is not a normalised absolute path" in str(exc.value)


@pytest.mark.parametrize(
    ("old", "field"),
    [("  base: rosorin-base\n", "services.base"), ("  kept: room\n", "maps.kept"), ("  name: rosorin\n", "robot.name")],
)
def test_a_name_too_long_for_a_file_or_unit_is_refused_before_anything_is_written(
    old: str, field: str, tmp_path: Path
) -> None:
    """A 300-character unit name made render write 8 of its 12 files before the 9th failed (issue 14.8)."""
    spec = tmp_path / "robot.yaml"
    spec.write_text(_spec_text(old, old.split(":", maxsplit=1)[0] + ": " + "u" * 300 + "\n"), encoding="utf-8")
    out = tmp_path / "out"
    r = run_cli("render", spec, "--out", out)
    assert r.code == 2, r.err
    assert f": {field}: 300 characters: names become file names" in r.err
    assert not out.exists()


@pytest.mark.parametrize(("raw", "code"), [("\x00", "U+0000"), ("\x1b", "U+001B"), ("\x7f", "U+007F")])
def test_a_raw_control_character_in_the_file_is_one_line_with_line_and_column(
    raw: str, code: str, tmp_path: Path
) -> None:
    """PyYAML's reader error is two lines (`in "<unicode string>", position 294`) without a line number."""
    spec = tmp_path / "robot.yaml"
    spec.write_text(_spec_text("  host: rosorin-wifi\n", f"  host: rosorin{raw}wifi\n"), encoding="utf-8")
    for args in (("validate", spec), ("render", spec, "--out", tmp_path / "out")):
        r = run_cli(*args)
        assert r.code == 2, r.err
        assert r.err == (
            f"error: {spec}:{_line('  host:')}: not valid YAML: control characters are not allowed: {code} at "
            'column 16 (where a text needs one, write it as an escape in double quotes, e.g. "\\x01")\n'
        )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.yaml"]
