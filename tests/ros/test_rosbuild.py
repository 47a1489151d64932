"""The ROS 2 build's inputs (scripts/ros/): fast checks that run in the default stage (no ros marker).

The build itself is checked by the ros stage (test_prefix.py); these keep its patches, ignore list and
cache key honest without building anything: every patch says why and applies to the pinned sources,
every ignored package exists there, and the cache key moves with every input.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from scripts.ros import rosbuild
from tests.helpers import need_tool, shared_path


def _patch_targets(patch: Path) -> list[str]:
    """Files a patch changes that exist before it (a new file's first hunk starts at -0,0)."""
    found = re.findall(r"^--- a/(\S+).*\n\+\+\+ .*\n@@ -(\d+)", patch.read_text(), re.M)
    return sorted({name for name, start in found if start != "0"})


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The pinned tarball's package.xml files and the files the patches touch, unpacked."""
    need_tool("tar")
    tarball = shared_path("ros-humble/ros-humble-src.tar.xz")
    out = tmp_path_factory.mktemp("src")
    members = [f"src/{t}" for p in rosbuild._patches() for t in _patch_targets(p)]
    subprocess.run(
        ["tar", "-C", str(out), "-xJf", str(tarball), "--wildcards", "src/*package.xml", *members], check=True
    )
    return out / "src"


def test_every_patch_says_why_on_its_first_line() -> None:
    patches = rosbuild._patches()
    assert [p.name for p in patches] == [
        "0001-libyaml_vendor-use-system-libyaml.patch",
        "0002-slam_toolbox-optional-rviz-plugin.patch",
        "0003-nav2_waypoint_follower-optional-photo-plugin.patch",
    ]
    for p in patches:
        first = p.read_text().splitlines()[0]
        assert first.startswith("Why: ") and len(first) > 40, p.name


def test_patches_apply_to_the_pinned_sources(sources: Path) -> None:
    need_tool("patch")
    for p in rosbuild._patches():
        res = subprocess.run(
            ["patch", "-d", str(sources), "-p1", "--dry-run", "--forward", "-i", str(p)],
            capture_output=True,
            text=True,
            check=False,
        )
        assert res.returncode == 0, f"{p.name}: {res.stdout}{res.stderr}"


def test_every_ignored_package_is_in_the_sources_with_a_reason(sources: Path) -> None:
    dirs = rosbuild._package_dirs(sources)
    ignored = rosbuild.ignore_list()
    assert ignored and all(reason for reason in ignored.values())
    assert sorted(set(ignored) - set(dirs)) == []
    for name in rosbuild.TARGETS:
        assert name in dirs and name not in ignored, name


def test_ignore_list_rejects_a_line_without_reason(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bad = tmp_path / "ignore.txt"
    bad.write_text("test_msgs\n")
    monkeypatch.setattr(rosbuild, "IGNORE_FILE", bad)
    with pytest.raises(rosbuild.BuildError, match=r"test_msgs.*no reason"):
        rosbuild.ignore_list()


def test_cache_key_moves_with_each_input(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    base = rosbuild.cache_key("a" * 64)
    assert rosbuild.cache_key("a" * 64) == base
    assert rosbuild.cache_key("b" * 64) != base
    monkeypatch.setattr(rosbuild, "CMAKE_ARGS", (*rosbuild.CMAKE_ARGS, "-DX=1"))
    flags = rosbuild.cache_key("a" * 64)
    assert flags != base
    monkeypatch.undo()
    patches = tmp_path / "patches"
    patches.mkdir()
    for p in rosbuild._patches():
        (patches / p.name).write_bytes(p.read_bytes())
    monkeypatch.setattr(rosbuild, "PATCH_DIR", patches)
    assert rosbuild.cache_key("a" * 64) == base
    first = sorted(patches.iterdir())[0]
    first.write_text(first.read_text() + "\n")
    assert rosbuild.cache_key("a" * 64) not in {base, flags}
    monkeypatch.undo()
    ignore = tmp_path / "ignore.txt"
    ignore.write_text(rosbuild.IGNORE_FILE.read_text() + "tf2_eigen  # not needed\n")
    monkeypatch.setattr(rosbuild, "IGNORE_FILE", ignore)
    assert rosbuild.cache_key("a" * 64) not in {base, flags}


def test_source_checksum_is_verified(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / rosbuild.TARBALL_NAME).write_bytes(b"not the sources")
    (tmp_path / "SHA256SUMS").write_text(f"{'0' * 64}  {rosbuild.TARBALL_NAME}\n")
    monkeypatch.setattr(rosbuild, "SRC_DIR", tmp_path)
    with pytest.raises(rosbuild.BuildError, match="does not match SHA256SUMS"):
        rosbuild.verified_source_sha()


def test_build_uses_debians_python_and_the_documented_flags(tmp_path: Path) -> None:
    argv = rosbuild.colcon_argv(tmp_path, resume=True)
    assert argv[0] == "/usr/bin/colcon"
    cmake = argv[argv.index("--cmake-args") + 1 :]
    for flag in (
        "-DBUILD_TESTING=OFF",
        "-DCMAKE_BUILD_TYPE=Release",
        "-DCMAKE_CXX_FLAGS=-Wno-error=maybe-uninitialized",
        "-DBUILD_EXAMPLES=OFF",
        "-DBUILD_UNIT_TESTS=OFF",
        "-DBUILD_TOOLS=OFF",
        "-DPython3_EXECUTABLE=/usr/bin/python3",
    ):
        assert flag in cmake
    assert argv[argv.index("--parallel-workers") + 1] == "2"
    assert "--merge-install" in argv and "--packages-skip-build-finished" in argv[: argv.index("--cmake-args")]
    env = rosbuild.build_env()
    assert env["PATH"].split(":")[0] == "/usr/bin"
    assert ".pyenv" not in env["PATH"] and "PYTHONPATH" not in env
    assert env["ROS_VERSION"] == "2"
