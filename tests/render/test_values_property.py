"""Property tests of the value writers: whatever a spec holds reads back with the same value and type."""

from __future__ import annotations

import ast

import yaml
from hypothesis import example, given
from hypothesis import strategies as st

from mapkeeper.render import py_literal, yaml_value

_floats = st.floats(allow_nan=False, allow_infinity=False)
_scalars = st.one_of(st.booleans(), st.integers(min_value=-(2**62), max_value=2**62), _floats, st.text(max_size=30))


@example("\n")
@example("a\n")
@example("/home/u\n")
@given(_scalars)
def test_yaml_value_reads_back_identically(value: object) -> None:
    back = yaml.safe_load(f"k: {yaml_value(value)}")["k"]
    assert back == value
    assert type(back) is type(value)


@given(st.lists(_floats, max_size=5))
def test_yaml_float_lists_stay_floats(values: list[float]) -> None:
    back = yaml.safe_load(f"k: {yaml_value(values)}")["k"]
    assert back == values
    assert all(type(v) is float for v in back)


@given(st.dictionaries(st.text(max_size=10), st.one_of(_scalars, st.lists(_floats, max_size=3)), max_size=4))
def test_py_literal_reads_back_identically(value: dict[str, object]) -> None:
    back = ast.literal_eval(py_literal(value))
    assert back == value
    assert {k: type(v) for k, v in back.items()} == {k: type(v) for k, v in value.items()}
