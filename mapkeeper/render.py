"""Render a validated spec into the robot's files: ``spec -> {relative path: text}``.

Rendering is pure and deterministic: the same spec gives byte-identical output
on any machine and in any directory (headers name the robot and the spec's
hash, never a path or a time). Writing is a separate step that renders
everything first, so nothing is written when any template fails, and then
writes each file atomically.

Templates live in ``mapkeeper/templates/`` and contain no logic beyond loops
and ifs: every value they print is computed here, in :func:`context`, and
formatted by the filters registered in :func:`environment`.
"""

from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mapkeeper import __version__
from mapkeeper.errors import RenderError
from mapkeeper.mapfolder import HISTORY, MapFolder
from mapkeeper.onrobot import ON_ROBOT, RESOLVED, package_dir, resolved_spec
from mapkeeper.rendertree import (
    MANIFEST,
    ChangedFile,
    Drift,
    check_tree,
    diff_tree,
    file_mode,
    manifest,
    write_tree,
)
from mapkeeper.schema.models import Navigation
from mapkeeper.schema.nav2 import nest, resolve_nav2
from mapkeeper.schema.nav2_nodes import LIFECYCLE_MANAGER, LIFECYCLE_NODES, NAV2_BRINGUP, NODES, PROCESSES
from mapkeeper.store.version import MANIFEST as VERSION_MANIFEST

if TYPE_CHECKING:
    import jinja2

    from mapkeeper.schema import LoadedSpec

__all__ = [
    "GENERATORS",
    "MANIFEST",
    "ON_ROBOT",
    "RESOLVED",
    "ChangedFile",
    "Drift",
    "Generator",
    "check_tree",
    "context",
    "diff_tree",
    "environment",
    "file_mode",
    "manifest",
    "render",
    "render_generator",
    "write_tree",
]

TEMPLATES = Path(__file__).with_name("templates")
LAUNCH_FILES = ("slam.launch.py", "nav.launch.py", "nav_slam.launch.py")

IDENTITY_KEYS = {"kept": "identity", "mask": "map_identity"}
"""Where the launch file finds the two identities it compares: the manifest.json of the version
``.mapkeeper/current`` names (``identity``, mapkeeper/store/version.py Version.to_json) and the mask's
``.mapid`` sidecar (``map_identity``, mapkeeper/store/identity.py stamp_identity);
tests/render/test_keepout_identity.py runs the rendered check against a folder the store made."""

_CACHE_FORMAT = 3


@dataclass(frozen=True)
class Generator:
    """One generator: templates -> output paths (paths may use the spec's service names)."""

    name: str
    outputs: Callable[[Mapping[str, Any]], dict[str, str]]
    """``context -> {output path: template name}``."""


def _outputs_slam(ctx: Mapping[str, Any]) -> dict[str, str]:
    return {"config/slam.yaml": "config/slam.yaml.j2"}


def _outputs_nav2(ctx: Mapping[str, Any]) -> dict[str, str]:
    return {"config/nav2.yaml": "config/nav2.yaml.j2"}


def _outputs_launch(ctx: Mapping[str, Any]) -> dict[str, str]:
    return {f"launch/{n}": f"launch/{n}.j2" for n in LAUNCH_FILES}


def _outputs_keepout(ctx: Mapping[str, Any]) -> dict[str, str]:
    return {"config/keepout.yaml": "config/keepout.yaml.j2"}


def _outputs_systemd(ctx: Mapping[str, Any]) -> dict[str, str]:
    units = ctx["units"]
    return {f"systemd/{units[kind]}.service": f"systemd/{kind}.service.j2" for kind in sorted(units)}


def _outputs_scripts(ctx: Mapping[str, Any]) -> dict[str, str]:
    return {f"scripts/{n}": f"scripts/{n}.j2" for n in ("install_live_map.sh", "explore_run.sh")}


GENERATORS: dict[str, Generator] = {
    g.name: g
    for g in (
        Generator("slam_yaml", _outputs_slam),
        Generator("nav2", _outputs_nav2),
        Generator("launch", _outputs_launch),
        Generator("keepout", _outputs_keepout),
        Generator("systemd", _outputs_systemd),
        Generator("scripts", _outputs_scripts),
    )
}
"""Every generator, by name (the golden cases in tests/render/cases/ have one folder per generator)."""


# ---------------------------------------------------------------------------------------------- filters


def yaml_value(value: Any) -> str:
    """A parameter value as ROS's YAML parser must read it: floats always with a decimal point."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{value!r} cannot be written for ROS")
        text = repr(value)
        if "e" in text and "." not in text.split("e")[0]:
            mantissa, exp = text.split("e")
            text = f"{mantissa}.0e{exp}"  # YAML 1.1 reads 1e-05 as a string
        return text
    if isinstance(value, str):
        return _yaml_str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(yaml_value(v) for v in value) + "]"
    raise TypeError(f"no YAML form for {type(value).__name__}")


# A plain scalar that starts with a letter, '_' or '/' cannot be read as a number or a date; of YAML 1.1's
# other implicit types only these words remain (ROS's parser, libyaml-based, reads them as bools/null too).
_PLAIN = re.compile(r"[A-Za-z_/][A-Za-z0-9_/.:~-]*")
_RESERVED = frozenset({"y", "n", "yes", "no", "on", "off", "true", "false", "null"})


# Matched with fullmatch: `$` would also match before a final newline, and '\n' single-quoted reads back as ' '.
_SINGLE_QUOTABLE = re.compile(r"[\x20-\x7e\xa0-\ud7ff\ue000-\ufffd]*")


def _yaml_str(value: str) -> str:
    from mapkeeper.schema.rclscalar import rcl_scalar

    # rcl types a plain scalar itself (parse.c get_value 74-207): `inf` or `nan` would reach a node as a double
    plain_for_rcl = rcl_scalar(value, quoted=False)[0] == "string"
    if _PLAIN.fullmatch(value) and not value.endswith(":") and value.lower() not in _RESERVED and plain_for_rcl:
        return value
    if _SINGLE_QUOTABLE.fullmatch(value):
        return "'" + value.replace("'", "''") + "'"
    # newlines and control characters: YAML's double-quoted style with escapes, as PyYAML writes it
    import yaml

    text = yaml.safe_dump(value, default_style='"', width=2**31, allow_unicode=True)
    return text.removesuffix("\n...\n").rstrip("\n")


def py_literal(value: Any) -> str:
    """A value as a Python literal in a launch file (floats stay floats: 8.0, [0.0, 0.0, 0.0])."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{py_literal(k)}: {py_literal(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(py_literal(v) for v in value) + "]"
    if isinstance(value, bool | int | float | str):
        return repr(value)
    raise TypeError(f"no Python literal for {type(value).__name__}")


def ros_block(params: Mapping[str, Any], node_keys: tuple[str, ...] | list[str]) -> str:
    """One node's block of a ROS 2 parameter file: ``node_keys`` then ``ros__parameters``, nested by '.'.

    rcl joins nested keys with '.' (parse.c 665-725), so ``a.b: 1`` and ``a: {b: 1}`` are one parameter;
    the block is written nested, as Nav2's own files are. A name that is also the prefix of others (``a`` and
    ``a.b``) stays joined at its parent's level.
    """
    lines: list[str] = []
    for depth, key in enumerate(node_keys):
        lines.append(f"{'  ' * depth}{key}:")
    base = len(node_keys)
    lines.append(f"{'  ' * base}ros__parameters:")
    tree = nest(dict(params))
    stack: list[tuple[int, str, Any]] = [(base + 1, k, v) for k, v in reversed(tree.items())]
    while stack:
        depth, key, value = stack.pop()
        if isinstance(value, dict):
            lines.append(f"{'  ' * depth}{key}:")
            stack.extend((depth + 1, k, v) for k, v in reversed(value.items()))
        else:
            lines.append(f"{'  ' * depth}{key}: {yaml_value(value)}")
    return "\n".join(lines)


def trailing_comment(comment: str) -> str:
    """`` # comment`` after a value, or nothing."""
    return f" {comment}" if comment else ""


def shell_word(value: str) -> str:
    """A word for bash: bare when it holds only safe characters, else single-quoted."""
    if re.fullmatch(r"[A-Za-z0-9_./:=@%+-]+", value):
        return value
    return "'" + value.replace("'", "'\\''") + "'"


def _header(lines: list[str]) -> Callable[[str], str]:
    """``header(prefix)`` for the templates: the DO NOT EDIT lines behind the file's comment prefix.

    A function in the context, not a filter: Jinja folds filters on constants at compile time, and the
    compiled template (cached on disk) would keep the first spec's hash.
    """

    def header(prefix: str) -> str:
        return "\n".join(f"{prefix} {line}" for line in lines)

    return header


_FILTERS: dict[str, Callable[..., Any]] = {
    "yaml_value": yaml_value,
    "py": py_literal,
    "trailing_comment": trailing_comment,
    "sh": shell_word,
    "ros_block": ros_block,
}


def _bytecode_cache() -> jinja2.BytecodeCache | None:
    """Compiled templates cached per user, like .pyc files (keyed by each template's source hash).

    Compiling the dozen templates is most of a cold `mapkeeper render`; where no cache folder can be
    made (read-only home, sandbox) templates are simply compiled each time.
    """
    import jinja2

    if os.environ.get("MAPKEEPER_NO_TEMPLATE_CACHE"):
        return None
    base = os.environ.get("MAPKEEPER_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME") or "~/.cache"
    # The folder names the format: compiled templates depend on the filters' code, not just the source.
    folder = Path(base).expanduser() / "mapkeeper" / f"templates-{__version__}-{_CACHE_FORMAT}"
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError:
        return None
    if not os.access(folder, os.W_OK):
        return None
    return jinja2.FileSystemBytecodeCache(str(folder))


def environment() -> jinja2.Environment:
    """The one Jinja environment: StrictUndefined, trailing newlines kept, filters registered here."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES)),
        bytecode_cache=_bytecode_cache(),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )
    env.filters.update(_FILTERS)
    return env


# ---------------------------------------------------------------------------------------------- context


def _paths(loaded: LoadedSpec, folder: MapFolder) -> dict[str, Any]:
    """Every on-robot path a rendered file names (absolute: units and launch files expand nothing)."""
    robot, maps = loaded.spec.robot, loaded.spec.maps
    d = maps.directory
    ros_prefix = f"/opt/ros/{robot.ros_distro}"
    package = package_dir(robot.workspace, robot.package)
    config = f"{package}/config"
    return {
        "maps": d,
        "kept": f"{d}/{maps.kept}",
        "live": f"{d}/{maps.live}",
        "original": f"{d}/{maps.original}",
        "keepout_mask": f"{d}/{folder.keepout_mask_name}",
        "keepout_mask_id": str(MapFolder.identity_file(folder.keepout_mask)),
        "kept_pointer": str(folder.current),
        "last_pose": f"{d}/{maps.last_pose}",
        "home_pose": f"{d}/{maps.home_pose}",
        "history": f"{d}/{HISTORY}",
        "ros_setup": f"{ros_prefix}/setup.bash",
        "ws_setup": f"{robot.workspace}/install/setup.bash",
        "ros_prefix": ros_prefix,
        "ros_python": f"{ros_prefix}/lib/python3.10/site-packages:{ros_prefix}/local/lib/python3.10/dist-packages",
        "ros_lib": f"{ros_prefix}/lib/aarch64-linux-gnu:{ros_prefix}/lib/x86_64-linux-gnu:{ros_prefix}/lib",
        "setup_dir": f"{robot.home}/setup",
        "cli": ON_ROBOT["cli"],
        "spec": f"{ON_ROBOT['spec_dir']}/{robot.name}.yaml",
        # The package folder is where the deploy puts config/ and launch/; the launch files open their
        # configuration there by absolute path, so nothing depends on what the package's setup.py installs.
        "package_dir": package,
        "slam_params": f"{config}/slam.yaml",
        "nav2_params": f"{config}/nav2.yaml",
        "keepout_params": f"{config}/keepout.yaml",
        "launch": {n: f"{package}/launch/{n}" for n in LAUNCH_FILES},
    }


_NAV2_SOURCES = {
    "spec": "the robot's own (navigation.nav2_params)",
    "stock": "nav2_bringup's params/nav2_params.yaml",
}


def _nav2_context(loaded: LoadedSpec) -> dict[str, Any]:
    """Nav2's rendered parameters, its launched servers and their lifecycle manager (schema.nav2)."""
    spec = loaded.spec
    nav = spec.navigation or Navigation()
    resolved = resolve_nav2(spec)
    cmd_vel = spec.topics.cmd_vel
    servers = [
        {
            "name": p.name,
            "package": p.package,
            "executable": p.executable,
            # the smoother's output is the robot's own cmd_vel topic (navigation_launch.py 182-183)
            "remappings": [(a, cmd_vel if b == "cmd_vel" else b) for a, b in p.remap_cmd_vel],
        }
        for p in PROCESSES
    ]
    return {
        "blocks": [
            {
                "keys": list(i.yaml_path),
                "params": resolved.blocks[i.key],
                "source": _NAV2_SOURCES[resolved.sources[i.key]],
            }
            for i in NODES
        ],
        "sources": resolved.sources,
        "stock_version": NAV2_BRINGUP,
        "keepout": resolved.keepout,
        "servers": servers,
        "lifecycle_manager": LIFECYCLE_MANAGER,
        # nav2_lifecycle_manager/src/lifecycle_manager.cpp:42-46, written out: a respawned server is
        # noticed by its broken bond and the stack brought up again once all servers answer
        "lifecycle": {
            "node_names": list(LIFECYCLE_NODES),
            "bond_timeout": 4.0,
            "attempt_respawn_reconnection": True,
            "bond_respawn_max_duration": 10.0,
        },
        "autostart": nav.autostart,
        "respawn_delay": float(nav.respawn_delay_s),
        "service_timeout": _seconds(nav.service_timeout_s),
        "explore_timeout": _seconds(nav.explore_timeout_s),
    }


def _launch_opens(paths: Mapping[str, Any], keepout_enabled: bool) -> dict[str, list[str]]:
    """launch file -> every path it opens whenever it starts (what the deploy must have put in place).

    Files in the maps folder that a launch file only looks for (the keepout mask and its identity, the
    kept version's manifest, the pose files: ``os.path.exists`` / ``try``) are not listed.
    """
    nav = [paths["slam_params"], paths["nav2_params"]]
    return {
        "launch/slam.launch.py": [paths["slam_params"]],
        "launch/nav.launch.py": [*nav, paths["keepout_params"]] if keepout_enabled else nav,
        "launch/nav_slam.launch.py": nav,
    }


def context(loaded: LoadedSpec) -> dict[str, Any]:
    """Every value the templates print, computed once from the spec (its slam set was resolved by the loader)."""
    spec = loaded.spec
    slam = spec.resolved_slam
    robot = spec.robot
    maps = spec.maps
    services = spec.services
    folder = MapFolder.from_maps(maps)
    paths = _paths(loaded, folder)
    supervise = [ON_ROBOT["cli"], "supervise", "--spec", paths["spec"]]
    if services.supervisor_backend == "sim":
        supervise.append("--sim")
    kept_params: dict[str, Any] = dict(slam.kept_map_parameters)
    units = {
        "base": services.base,
        "navigation": services.navigation,
        "exploration": services.exploration,
        "supervisor": services.supervisor,
    }
    header_lines = [
        f"DO NOT EDIT: generated by mapkeeper {__version__} from the spec of robot {robot.name} "
        f"(sha256 {loaded.short_hash}).",
        "Change the spec and run `mapkeeper render`; `mapkeeper diff` shows hand edits.",
    ]
    return {
        "version": __version__,
        "spec_sha256": loaded.sha256,
        "header_lines": header_lines,
        "header": _header(header_lines),
        "robot": robot,
        "lidar": spec.lidar,
        "frames": spec.frames,
        "topics": spec.topics,
        "keepout": spec.keepout,
        "keeping": spec.keeping,
        "services": services,
        "units": units,
        "unit_files": {k: f"{v}.service" for k, v in units.items()},
        "slam": {
            "version": slam.version,
            "mapping_node": spec.slam.mapping_node,
            "kept_map_node": spec.slam.kept_map_node,
            "start_order": spec.slam.start_order,
            "seed_order": spec.slam.start_order == "seed",
            "lines": slam.lines,
            "kept_map_parameters": kept_params,
            "changes": slam.changes,
        },
        "nav2": _nav2_context(loaded),
        "maps": maps,
        "names": folder.to_json(),
        "version_manifest": VERSION_MANIFEST,
        "identity_keys": IDENTITY_KEYS,
        "paths": paths,
        "launch_opens": _launch_opens(paths, spec.keepout.enabled),
        "ros_env": {"ROS_DOMAIN_ID": str(robot.ros_domain_id), "RMW_IMPLEMENTATION": robot.rmw_implementation},
        "hardening": _hardening(paths, robot.home),
        "supervise": supervise,
        "watchdog": _time_span(services.watchdog_s),
        "ros_backend": services.supervisor_backend == "ros2",
    }


def _hardening(paths: Mapping[str, Any], home: str) -> dict[str, dict[str, Any]]:
    """What each ROS unit may write and use (templates/systemd/_ros_hardening.j2 says why for each)."""
    return {
        # the robot's own driver, lidar reader and EKF: its devices, and its home (the driver keeps its state
        # there, e.g. the seed's ~/battery/plugged.json)
        "base": {"writable": [home], "private_devices": False, "own_code": True},
        # slam_toolbox writes the graphs the supervisor asks for into the store's staging folder
        "navigation": {"writable": [paths["maps"]], "private_devices": True, "own_code": False},
        # the robot's own explorer, nav_slam.launch.py and `mapkeeper maps commit-remap`
        "exploration": {"writable": [paths["maps"]], "private_devices": True, "own_code": True},
    }


def _seconds(seconds: float) -> int:
    """Whole seconds for `timeout` and the scripts (at least 1: `timeout 0` would wait for ever)."""
    return max(1, math.ceil(seconds))


def _time_span(seconds: float) -> str:
    """A systemd time span: whole seconds as ``30``, anything finer in milliseconds (``12500ms``)."""
    ms = round(seconds * 1000)
    return str(ms // 1000) if ms % 1000 == 0 else f"{ms}ms"


# ---------------------------------------------------------------------------------------------- render


def _template_error(exc: BaseException, template: str) -> RenderError:
    """A RenderError naming the template file and line (from a syntax error or the rendering traceback)."""
    import jinja2

    if isinstance(exc, jinja2.TemplateSyntaxError):
        return RenderError(f"template error: {exc.message}", path=TEMPLATES / template, line=exc.lineno)
    line: int | None = None
    tb = exc.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code.co_filename.endswith(".j2"):
            line = tb.tb_lineno
        tb = tb.tb_next
    return RenderError(f"template error: {exc}", path=TEMPLATES / template, line=line)


def render_generator(name: str, ctx: Mapping[str, Any], env: jinja2.Environment | None = None) -> dict[str, str]:
    """The files of one generator: ``{relative path: text}``."""
    import jinja2

    env = env if env is not None else environment()
    out: dict[str, str] = {}
    for path, template in GENERATORS[name].outputs(ctx).items():
        try:
            text = env.get_template(template).render(ctx)
        except jinja2.TemplateError as exc:
            raise _template_error(exc, template) from None
        except (TypeError, ValueError) as exc:
            raise _template_error(exc, template) from None
        out[path] = text
    return out


def render(loaded: LoadedSpec) -> dict[str, str]:
    """Every file of the robot, plus spec.resolved.json and MANIFEST.json, sorted by path.

    Pure: no I/O besides reading templates.
    """
    ctx = context(loaded)
    env = environment()
    files: dict[str, str] = {}
    for name in GENERATORS:
        files.update(render_generator(name, ctx, env))
    files[RESOLVED] = resolved_spec(loaded, ctx, files)  # what the playbooks read (mapkeeper/onrobot.py)
    files[MANIFEST] = manifest(files)
    return dict(sorted(files.items()))


if __name__ == "__main__":  # pragma: no cover - debugging aid: python -m mapkeeper.render SPEC
    from mapkeeper.schema import load_spec

    for p, t in render(load_spec(sys.argv[1])).items():
        sys.stdout.write(f"==> {p}\n{t}")
