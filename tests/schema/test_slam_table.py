"""The committed slam_toolbox table is generated from the 2.6.10 C++ source and must not go stale."""

from __future__ import annotations

from pathlib import Path

import pytest

from mapkeeper.schema import _slamgen
from mapkeeper.schema._slamsource import scan_source
from mapkeeper.schema.slam import BOUNDS, CHOICES, DERIVED, table
from tests.helpers import shared_path


def test_committed_table_is_up_to_date() -> None:
    """Regenerated from ../shared/reference/slam_toolbox-2.6.10/source: any difference fails."""
    reference = shared_path("reference/slam_toolbox-2.6.10")
    committed = _slamgen.module_path("2.6.10").read_text(encoding="utf-8")
    assert committed == _slamgen.generate(reference, "2.6.10"), (
        "mapkeeper/schema/slam_2_6_10.py is stale: run "
        "`python -m mapkeeper.schema._slamgen ../shared/reference/slam_toolbox-2.6.10`"
    )
    assert "DO NOT EDIT" in committed.splitlines()[2]
    assert "reference/slam_toolbox-2.6.10/source" in committed.splitlines()[2]


def test_scan_queue_size_is_the_int_member_of_the_source() -> None:
    """include/slam_toolbox/slam_toolbox_common.hpp:148 `int throttle_scans_, scan_queue_size_;`, declared from
    that member at src/slam_toolbox_common.cpp:155-156 (`scan_queue_size_ = 1.0;` truncates to 1)."""
    p = table("2.6.10").params["scan_queue_size"]
    assert (p.type, p.code_default, p.default) == ("int", 1, "1")
    assert p.type_from == "include/slam_toolbox/slam_toolbox_common.hpp:148"
    assert p.declared_at == ("src/slam_toolbox_common.cpp:156",)


def test_every_declare_parameter_of_the_source_is_in_the_table() -> None:
    source = shared_path("reference/slam_toolbox-2.6.10/source")
    found, _ = scan_source(source)
    calls = sum(
        f.read_text(encoding="utf-8").count("declare_parameter(")
        for top in ("src", "lib", "solvers")
        for f in (source / top).rglob("*")
        if f.suffix in (".cpp", ".hpp", ".h")
    )
    assert sum(len(p.declarations) for p in found.values()) == calls
    slam_node = {name for node, name in found if node == "slam_toolbox"}
    assert slam_node == set(table("2.6.10").params)
    other_nodes = {name for node, name in found if node != "slam_toolbox"}
    assert other_nodes == {"resolution", "min_pass_through", "occupancy_threshold"}  # map_merging's own


def test_a_csv_that_disagrees_with_the_source_stops_the_generator() -> None:
    reference = shared_path("reference/slam_toolbox-2.6.10")
    csv_text = (reference / "parameters.csv").read_text(encoding="utf-8")
    found, _ = scan_source(reference / "source")
    params = list(table("2.6.10").params.values())
    others = {k: v for k, v in found.items() if v.node != "slam_toolbox"}
    assert _slamgen.cross_check(csv_text, params, others) == []
    wrong = csv_text.replace("scan_queue_size,int,1,", "scan_queue_size,double,1.0,")
    assert wrong != csv_text
    assert _slamgen.cross_check(wrong, params, others) == [
        "scan_queue_size: parameters.csv says double, the source declares int "
        "(include/slam_toolbox/slam_toolbox_common.hpp:148)",
        "scan_queue_size: parameters.csv default '1.0', the code's 1 (src/slam_toolbox_common.cpp:156)",
    ]
    dropped = "\n".join(line for line in csv_text.splitlines() if not line.startswith("mode,"))
    assert _slamgen.cross_check(dropped, params, others) == [
        "mode: declared in solvers/ceres_solver.cpp:42, not in parameters.csv"
    ]


_CPP = """
namespace demo
{
/*****/
Demo::Demo(rclcpp::NodeOptions options)
: Node("demo_node", "", options)
{
  queue_ = 1.0;   // an int member: C++ truncates
  queue_ = this->declare_parameter("queue", queue_);
  double tmp = 0.5;
  tmp = this->declare_parameter("timeout", tmp);
  tmp = this->declare_parameter("interval", tmp);
  this->declare_parameter("pose", rclcpp::ParameterType::PARAMETER_DOUBLE_ARRAY);
  name_ = this->declare_parameter("name", std::string("a;b"));
}
}  // namespace demo
"""
_HPP = """
class Demo : public rclcpp::Node
{
public:
  explicit Demo(rclcpp::NodeOptions options);
protected:
  std::string name_;
  int throttle_, queue_;
};
"""


def test_the_source_reader_types_members_locals_chains_and_enums(tmp_path: Path) -> None:
    (tmp_path / "src").mkdir()
    (tmp_path / "include").mkdir()
    (tmp_path / "src" / "demo.cpp").write_text(_CPP)
    (tmp_path / "include" / "demo.hpp").write_text(_HPP)
    found, files = scan_source(tmp_path)
    assert files == ["include/demo.hpp", "src/demo.cpp"]
    got = {name: (p.type, p.declarations[0].default, p.declarations[0].default_from) for (_, name), p in found.items()}
    assert got == {
        "queue": ("int", 1, ""),
        "timeout": ("double", 0.5, ""),
        "interval": ("double", None, "timeout"),
        "pose": ("double_array", None, ""),
        "name": ("string", "a;b", ""),
    }
    assert {node for node, _ in found} == {"demo_node"}
    assert found[("demo_node", "queue")].declarations[0].type_from == "include/demo.hpp:8"


def test_the_source_reader_refuses_what_it_cannot_type(tmp_path: Path) -> None:
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "demo.cpp").write_text(
        'void Demo::f()\n{\n  auto x = compute();\n  x = this->declare_parameter("x", x);\n}\n'
    )
    with pytest.raises(ValueError, match="unsupported C\\+\\+ type auto"):
        scan_source(tmp_path)


def test_integer_parameters_are_the_ones_field_notes_name() -> None:
    ints = {n for n, p in table("2.6.10").params.items() if p.type == "int"}
    assert ints == {
        "scan_queue_size",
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
