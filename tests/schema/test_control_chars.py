"""No control character reaches a rendered file: every string of the spec refuses them (issue 14.3).

The string fields are found by walking the models (never hand-listed); each one gets every C0/C1
control character, DEL and the Unicode line separators, and the spec must be refused naming that
field, with exit 2 and nothing written.
"""

from __future__ import annotations

import json
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import pytest
import yaml
from pydantic import BaseModel

from mapkeeper.cli import main
from mapkeeper.errors import SpecError
from mapkeeper.schema import RobotSpec, load_spec, parse_spec
from mapkeeper.schema._types import has_control
from tests.helpers import run_cli
from tests.schema.patching import SEED_SPEC

CONTROL = [chr(c) for c in (*range(0x20), 0x7F, *range(0x80, 0xA0), 0x2028, 0x2029)]
_TOKEN = "CONTROLTARGET"

Path_ = tuple[str | int, ...]


def _holds_str(annotation: Any) -> bool:
    """Whether a field's annotation can hold a free string (Literal choices are not free)."""
    if annotation is str:
        return True
    if typing.get_origin(annotation) is Literal:
        return False
    return any(_holds_str(a) for a in typing.get_args(annotation))


def _string_fields_of_models() -> set[tuple[str, str]]:
    """(model, field) of every field of the spec's models that holds a string, keys of a mapping included."""
    out: set[tuple[str, str]] = set()
    todo: list[type[BaseModel]] = [RobotSpec]
    seen: set[type[BaseModel]] = set()
    while todo:
        model = todo.pop()
        if model in seen:
            continue
        seen.add(model)
        for name, field in model.model_fields.items():
            if _holds_str(field.annotation):
                out.add((model.__name__, name))
            stack = [field.annotation]
            while stack:
                a = stack.pop()
                if isinstance(a, type) and issubclass(a, BaseModel):
                    todo.append(a)
                stack.extend(typing.get_args(a))
    return out


def _walk(value: Any, path: Path_, owner: tuple[str, str]) -> Iterator[tuple[Path_, str, tuple[str, str]]]:
    """(path, "value" | "key", owning field) of every string in a validated model's values."""
    if isinstance(value, BaseModel):
        for name in type(value).model_fields:
            yield from _walk(getattr(value, name), (*path, name), (type(value).__name__, name))
    elif isinstance(value, dict):
        for k, v in value.items():
            yield (*path, k), "key", owner
            yield from _walk(v, (*path, k), owner)
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            yield from _walk(v, (*path, i), owner)
    elif isinstance(value, str):
        yield path, "value", owner


def _seed_strings() -> list[tuple[Path_, str]]:
    """Every free string of the seed spec (with its defaults): values and mapping keys, Literal choices left out."""
    loaded = load_spec(SEED_SPEC)
    fields = _string_fields_of_models()
    return [(p, kind) for p, kind, owner in _walk(loaded.spec, (), ("RobotSpec", "")) if owner in fields]


def test_the_walk_reaches_every_string_field_of_the_models() -> None:
    loaded = load_spec(SEED_SPEC)
    owners = {owner for _, _, owner in _walk(loaded.spec, (), ("RobotSpec", ""))}
    missing = _string_fields_of_models() - owners
    assert not missing, f"the seed spec sets no string in {sorted(missing)}: give the walk one"


def _data() -> dict[str, Any]:
    # every default applied, so that fields the seed file leaves out get their control characters too
    data = load_spec(SEED_SPEC).spec.model_dump(mode="json")
    assert isinstance(data, dict)
    return data


def _with_token(path: Path_, kind: str) -> tuple[str, str]:
    """The spec as YAML with the string (or key) at ``path`` replaced by a token; and the original string."""
    data = _data()
    parent: Any = data
    for part in path[:-1]:
        parent = parent[part]
    last = path[-1]
    if kind == "key":
        assert isinstance(last, str)
        original = last
        parent[_TOKEN] = parent.pop(last)
    else:
        original = parent[last]
        parent[last] = _TOKEN
    return yaml.safe_dump(data, sort_keys=False), original


def _variants(original: str, ch: str) -> list[str]:
    variants = [original[:1] + ch + original[1:]]
    if ch in "\r\n":
        variants.append(original + ch)  # a `$` pattern would let a final newline through
    return variants


def _field(path: Path_) -> str:
    return ".".join(repr(p) if isinstance(p, str) and has_control(p) else str(p) for p in path)


@pytest.mark.parametrize(
    ("path", "kind"), _seed_strings(), ids=lambda v: ".".join(map(str, v)) if isinstance(v, tuple) else v
)
def test_every_control_character_in_every_string_is_refused_naming_the_field(path: Path_, kind: str) -> None:
    text, original = _with_token(path, kind)
    for ch in CONTROL:
        for bad in _variants(original, ch):
            where = (*path[:-1], bad) if kind == "key" else path
            with pytest.raises(SpecError) as exc:
                parse_spec(text.replace(_TOKEN, json.dumps(bad)), Path("robot.yaml"))
            message = str(exc.value)
            assert f": {_field(where)}: contains the control character {ch!r}" in message, (repr(bad), message)
            assert not any(has_control(line) for line in message.split("\n")), "the message itself stays clean"


@pytest.mark.parametrize(
    ("path", "kind"), _seed_strings(), ids=lambda v: ".".join(map(str, v)) if isinstance(v, tuple) else v
)
def test_render_refuses_a_carriage_return_in_every_string_and_writes_nothing(
    path: Path_, kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, original = _with_token(path, kind)
    spec = tmp_path / "robot.yaml"
    spec.write_text(text.replace(_TOKEN, json.dumps(original[:1] + "\rUser=root" + original[1:])), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["render", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{spec}:" in err and "contains the control character '\\r'" in err
    assert "\r" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("patch", "replacement", "name"),
    [
        ("  home: /home/burgerbarn\n", '  home: "/home/u\\rExecStartPre=+/tmp/x"\n', "robot.home"),
        ("  directory: /home/burgerbarn/maps\n", '  directory: "/home/u/maps\\rUser=root"\n', "maps.directory"),
        (
            "      reason: small rooms, slow robot\n",
            '      reason: "small rooms\\rmap_file_name: /tmp/evil"\n',
            "slam.overrides.minimum_travel_distance.reason",
        ),
        ("  base: rosorin-base\n", '  base: "rosorin\\n"\n', "services.base"),
    ],
)
def test_the_injections_of_the_issue_are_refused(patch: str, replacement: str, name: str, tmp_path: Path) -> None:
    """robot.home and maps.directory would add systemd directives, a reason extra keys to slam.yaml, and
    services.base a unit file named `rosorin\\n.service`."""
    text = SEED_SPEC.read_text(encoding="utf-8")
    assert patch in text
    spec = tmp_path / "robot.yaml"
    spec.write_text(text.replace(patch, replacement, 1), encoding="utf-8")
    out = tmp_path / "out"
    r = run_cli("render", spec, "--out", out)
    assert r.code == 2, r.err
    line = text.splitlines().index(patch.rstrip("\n")) + 1
    assert f"{spec}:{line}: {name}: contains the control character" in r.err
    assert "Traceback" not in r.err
    assert not out.exists()
