"""The benchmarks' verdict (bench/_verdict.py): one summary line, exit 1 when a target is missed.

bench_maps printed "MISSED" beside a figure and still exited 0, while the README says a benchmark
exits 1 when it misses a target. These tests check the verdict's rules and that each bench script
ends with it; they time nothing (the targets themselves are the benchmarks' business).
"""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from bench._verdict import Verdict
from tests.helpers import REPO

BENCHES = ["bench_spec", "bench_maps", "bench_store", "bench_bags", "bench_supervisor"]


def test_every_target_met_is_exit_0_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    v = Verdict("bench_x")
    assert v.at_most("load", 1.2, 1.5) == "ok"
    assert v.at_least("fill", 60.0, 50) == "ok"
    assert v.holds("verify", True, "no problem") == "ok"
    assert v.finish() == 0
    assert capsys.readouterr().out == "bench_x: all 3 targets met\n"


def test_a_missed_target_is_exit_1_naming_it(capsys: pytest.CaptureFixture[str]) -> None:
    v = Verdict("bench_x")
    assert v.at_most("load", 1.2, 1.5) == "ok"
    assert v.at_most("memory", 7.25, 6, " B/cell") == "MISSED"
    assert v.at_least("fill", 12.0, 50) == "MISSED"
    assert v.finish() == 1
    assert capsys.readouterr().out == (
        "bench_x: 2 of 3 targets missed: memory (7.25 B/cell, target <= 6 B/cell); fill (12x, target >= 50x)\n"
    )


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_figure_that_is_no_number_misses(value: float) -> None:
    v = Verdict("bench_x")
    assert v.at_least("ratio", value, 0.6) == "MISSED"  # inf: a baseline of zero, no measurement
    assert v.at_most("ratio", value, 3.0) == "MISSED"
    assert v.finish() == 1


def test_no_target_measured_is_no_pass() -> None:
    assert Verdict("bench_x").finish() == 1


@pytest.mark.parametrize("name", BENCHES)
def test_each_bench_ends_with_the_verdict(name: str) -> None:
    """main() returns verdict.finish(): the one summary line and its exit code."""
    tree = ast.parse((REPO / "bench" / f"{name}.py").read_text(encoding="utf-8"))
    [main] = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "main"]
    returns = [n for n in ast.walk(main) if isinstance(n, ast.Return)]
    assert returns and all(ast.unparse(r.value) == "verdict.finish()" for r in returns if r.value), name


def test_bench_maps_exits_1_when_it_misses_a_target() -> None:
    """A 240-cell map: the parts that run in a second or two; the summary decides the exit code."""
    proc = subprocess.run(
        [sys.executable, "-m", "bench.bench_maps", "--size", "240", "--only", "mask", "--only", "fill"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("bench_maps: "), proc.stdout + proc.stderr
    assert proc.returncode == (1 if "missed" in last else 0), (proc.returncode, last)
    assert ("MISSED" in proc.stdout) == (proc.returncode == 1)
    assert "3 targets" in last
