"""The committed slam_toolbox table is generated from ../shared/reference and must not go stale."""

from __future__ import annotations

from mapkeeper.schema import _slamgen
from mapkeeper.schema.slam import BOUNDS, CHOICES, DERIVED, table
from tests.helpers import shared_path


def test_committed_table_is_up_to_date() -> None:
    reference = shared_path("reference/slam_toolbox-2.6.10")
    committed = _slamgen.module_path("2.6.10").read_text(encoding="utf-8")
    assert committed == _slamgen.generate(reference, "2.6.10"), (
        "mapkeeper/schema/slam_2_6_10.py is stale: run "
        "`python -m mapkeeper.schema._slamgen ../shared/reference/slam_toolbox-2.6.10`"
    )
    assert "DO NOT EDIT" in committed.splitlines()[2]


def test_integer_parameters_are_the_ones_field_notes_name() -> None:
    ints = {n for n, p in table("2.6.10").params.items() if p.type == "int"}
    assert ints == {
        "throttle_scans",
        "scan_buffer_size",
        "loop_match_minimum_chain_size",
        "min_pass_through",
        "stack_size_to_use",
    }


def test_stock_file_values_are_typed_as_declared() -> None:
    tbl = table("2.6.10")
    for name, value in tbl.stock_values().items():
        declared = tbl.params[name].type
        expected = {"double": float, "int": int, "bool": bool, "string": str}[declared]
        assert type(value) is expected, name
    assert tbl.stock_values()["tf_buffer_duration"] == 30.0  # `30.` in the stock file


def test_the_stock_values_are_inside_the_bounds_and_choices() -> None:
    tbl = table("2.6.10")
    for name, value in tbl.stock_values().items():
        if name in BOUNDS:
            lo, hi, _ = BOUNDS[name]
            assert lo <= value <= hi, name
        if name in CHOICES:
            assert value in CHOICES[name], name


def test_tables_name_only_declared_parameters() -> None:
    params = table("2.6.10").params
    assert set(BOUNDS) <= set(params)
    assert set(CHOICES) <= set(params)
    assert set(DERIVED) <= set(params)
    numeric = {n for n, p in params.items() if p.type in {"double", "int"} and p.kind == "node"}
    assert numeric <= set(BOUNDS), numeric - set(BOUNDS)
