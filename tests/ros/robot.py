"""The rendered robot as the real nodes see it: a render of specs/rosorin.yaml installed as an overlay.

The rendered launch files find their configuration with get_package_share_directory(robot.package)
(mapkeeper/templates/launch/*.j2), so the render is installed as that package in an overlay prefix
(an ament index marker, share/<package>/config and share/<package>/launch; ament_index_python
packages.py reads exactly these), prepended to AMENT_PREFIX_PATH.

The one change to the spec: maps.directory points into the test's folder (the robot's
/home/<user>/maps does not exist here), so that the keepout branch of the kept-map launch file,
which starts only when the live mask exists, runs too.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from tests.helpers import REPO, run_cli

SPEC = REPO / "specs" / "rosorin.yaml"


@dataclass(frozen=True)
class LaunchNode:
    """The keyword arguments one launch_ros Node(...) of a rendered launch file was built with."""

    package: str
    executable: str
    name: str
    namespace: str
    parameters: tuple[Any, ...]
    remappings: tuple[tuple[str, str], ...]

    @property
    def fqn(self) -> str:
        return (self.namespace.rstrip("/") + "/" + self.name) if self.namespace else "/" + self.name


@dataclass(frozen=True)
class RenderedRobot:
    """A render in ``out`` installed as package ``package`` under ``overlay``; maps in ``maps``."""

    spec: dict[str, Any]
    spec_path: Path
    out: Path
    overlay: Path
    maps: Path

    @property
    def package(self) -> str:
        return str(self.spec["robot"]["package"])

    def launch_files(self) -> list[Path]:
        """Every rendered launch file (whatever the templates render: not a fixed list)."""
        return sorted((self.out / "launch").glob("*.launch.py"))

    def config(self, name: str) -> dict[str, Any]:
        data = yaml.safe_load((self.out / "config" / name).read_text())
        assert isinstance(data, dict), name
        return data

    def env(self, base: dict[str, str]) -> dict[str, str]:
        """base with the overlay first on AMENT_PREFIX_PATH."""
        return {**base, "AMENT_PREFIX_PATH": f"{self.overlay}:{base.get('AMENT_PREFIX_PATH', '')}".rstrip(":")}


def render_robot(tmp: Path) -> RenderedRobot:
    """Render specs/rosorin.yaml (maps.directory moved into tmp) and install it as an overlay package."""
    spec = yaml.safe_load(SPEC.read_text())
    maps = tmp / "maps"
    maps.mkdir(parents=True)
    spec["maps"]["directory"] = str(maps)
    spec_path = tmp / "rosorin.yaml"
    spec_path.write_text(yaml.safe_dump(spec, sort_keys=False))
    out = tmp / "render"
    res = run_cli("render", spec_path, "--out", out)
    assert res.code == 0, res.err
    overlay = tmp / "overlay"
    package = str(spec["robot"]["package"])
    index = overlay / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / package).write_text("")
    share = overlay / "share" / package
    share.mkdir(parents=True)
    for sub in ("config", "launch"):
        shutil.copytree(out / sub, share / sub)
    install_keepout_mask(maps, spec)
    return RenderedRobot(spec=spec, spec_path=spec_path, out=out, overlay=overlay, maps=maps)


def install_keepout_mask(maps: Path, spec: dict[str, Any]) -> Path:
    """maps/example_room_keepout as the live map's mask (<live>_keepout.yaml, navigation's name rule)."""
    live = str(spec["maps"]["live"])
    src_yaml = REPO / "maps" / "example_room_keepout.yaml"
    data = yaml.safe_load(src_yaml.read_text())
    image = REPO / "maps" / str(data["image"])
    shutil.copyfile(image, maps / image.name)
    dest = maps / f"{live}_keepout.yaml"
    dest.write_text(src_yaml.read_text())
    return dest


def launch_nodes(robot: RenderedRobot, path: Path) -> list[LaunchNode]:
    """The Node actions generate_launch_description() of a launch file creates, with their arguments.

    The file runs for real (its conditions, such as the keepout mask's existence, are evaluated here)
    with launch_ros's Node replaced by a recorder; entities other than Nodes are ignored.
    """
    import importlib.util
    import os

    recorded: list[LaunchNode] = []

    def recorder(**kw: Any) -> object:
        recorded.append(
            LaunchNode(
                package=str(kw["package"]),
                executable=str(kw["executable"]),
                name=str(kw.get("name", kw["executable"])),
                namespace=str(kw.get("namespace") or ""),
                parameters=tuple(kw.get("parameters") or ()),
                remappings=tuple((str(a), str(b)) for a, b in kw.get("remappings") or ()),
            )
        )
        return object()

    saved = os.environ.get("AMENT_PREFIX_PATH", "")
    os.environ["AMENT_PREFIX_PATH"] = robot.env({"AMENT_PREFIX_PATH": saved})["AMENT_PREFIX_PATH"]
    try:
        module_spec = importlib.util.spec_from_file_location(f"rendered_{path.stem.replace('.', '_')}", path)
        assert module_spec is not None and module_spec.loader is not None
        module = importlib.util.module_from_spec(module_spec)
        module_spec.loader.exec_module(module)
        module.Node = recorder  # type: ignore[attr-defined]
        module.generate_launch_description()
    finally:
        os.environ["AMENT_PREFIX_PATH"] = saved
    return recorded


def expected_parameters(node: LaunchNode) -> dict[str, Any]:
    """The parameters the node gets, merged in order as launch_ros does (later wins).

    A path element is a parameters file: its section for the node's name, its full name, or ``/**``
    (rcl's yaml parser matches the same keys); a dict element is taken as it is.
    """
    merged: dict[str, Any] = {}
    for element in node.parameters:
        if isinstance(element, dict):
            merged.update(element)
            continue
        data = yaml.safe_load(Path(str(element)).read_text())
        assert isinstance(data, dict), f"{element}: not a parameters file"
        for key in ("/**", node.name, node.fqn.lstrip("/"), node.fqn):
            section = data.get(key)
            if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
                merged.update(section["ros__parameters"])
    return merged


def node_argv(node: LaunchNode, *, extra_params: dict[str, Any] | None = None) -> list[str]:
    """`ros2 run` arguments that start a launch file's Node as launch_ros would (name, files, values)."""
    import json

    argv = ["ros2", "run", node.package, node.executable, "--ros-args", "-r", f"__node:={node.name}"]
    if node.namespace:
        argv += ["-r", f"__ns:={node.namespace}"]
    for a, b in node.remappings:
        argv += ["-r", f"{a}:={b}"]
    for element in node.parameters:
        if isinstance(element, dict):
            for k, v in element.items():
                argv += ["-p", f"{k}:={json.dumps(v)}"]
        else:
            argv += ["--params-file", str(element)]
    for k, v in (extra_params or {}).items():
        argv += ["-p", f"{k}:={json.dumps(v)}"]
    return argv
