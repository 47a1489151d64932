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

import hashlib
import json
import math
import os
import re
import stat
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mapkeeper import __version__
from mapkeeper.errors import RenderError
from mapkeeper.fsutil import atomic_write_text, fsync_dir
from mapkeeper.mapfolder import HISTORY, MapFolder
from mapkeeper.onrobot import ON_ROBOT, RESOLVED, resolved_spec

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
    "context",
    "diff_tree",
    "environment",
    "manifest",
    "render",
    "render_generator",
    "write_tree",
]

TEMPLATES = Path(__file__).with_name("templates")
MANIFEST = "MANIFEST.json"

_CACHE_FORMAT = 2
_EXECUTABLE = 0o755
_REGULAR = 0o644


@dataclass(frozen=True)
class Generator:
    """One generator: templates -> output paths (paths may use the spec's service names)."""

    name: str
    outputs: Callable[[Mapping[str, Any]], dict[str, str]]
    """``context -> {output path: template name}``."""


def _outputs_slam(ctx: Mapping[str, Any]) -> dict[str, str]:
    return {"config/slam.yaml": "config/slam.yaml.j2"}


def _outputs_launch(ctx: Mapping[str, Any]) -> dict[str, str]:
    return {f"launch/{n}": f"launch/{n}.j2" for n in ("slam.launch.py", "nav.launch.py", "nav_slam.launch.py")}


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
    if _PLAIN.fullmatch(value) and not value.endswith(":") and value.lower() not in _RESERVED:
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


def context(loaded: LoadedSpec) -> dict[str, Any]:
    """Every value the templates print, computed once from the spec (its slam set was resolved by the loader)."""
    spec = loaded.spec
    slam = spec.resolved_slam
    robot = spec.robot
    maps = spec.maps
    services = spec.services
    d = maps.directory
    folder = MapFolder.from_maps(maps)
    ros_setup = f"/opt/ros/{robot.ros_distro}/setup.bash"
    ws_setup = f"{robot.workspace}/install/setup.bash"
    spec_on_robot = f"{ON_ROBOT['spec_dir']}/{robot.name}.yaml"
    supervise = [ON_ROBOT["cli"], "supervise", "--spec", spec_on_robot]
    if services.supervisor_backend == "sim":
        supervise.append("--sim")
    kept_params: dict[str, Any] = dict(slam.kept_map_parameters)
    units = {
        "base": services.base,
        "navigation": services.navigation,
        "exploration": services.exploration,
        "supervisor": services.supervisor,
    }
    ros_prefix = f"/opt/ros/{robot.ros_distro}"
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
        "maps": maps,
        "names": folder.to_json(),
        "paths": {
            "maps": d,
            "kept": f"{d}/{maps.kept}",
            "live": f"{d}/{maps.live}",
            "original": f"{d}/{maps.original}",
            "keepout_mask": f"{d}/{folder.keepout_mask_name}",
            "last_pose": f"{d}/{maps.last_pose}",
            "home_pose": f"{d}/{maps.home_pose}",
            "history": f"{d}/{HISTORY}",
            "ros_setup": ros_setup,
            "ws_setup": ws_setup,
            "ros_prefix": ros_prefix,
            "ros_python": f"{ros_prefix}/lib/python3.10/site-packages:{ros_prefix}/local/lib/python3.10/dist-packages",
            "ros_lib": f"{ros_prefix}/lib/aarch64-linux-gnu:{ros_prefix}/lib/x86_64-linux-gnu:{ros_prefix}/lib",
            "setup_dir": f"{robot.home}/setup",
            "cli": ON_ROBOT["cli"],
            "spec": spec_on_robot,
        },
        "supervise": supervise,
        "watchdog": _time_span(services.watchdog_s),
        "ros_backend": services.supervisor_backend == "ros2",
    }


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


def manifest(files: Mapping[str, str]) -> str:
    """MANIFEST.json: relative path -> sha256 of each rendered file (sorted, one trailing newline)."""
    digests = {p: hashlib.sha256(t.encode("utf-8")).hexdigest() for p, t in sorted(files.items()) if p != MANIFEST}
    return json.dumps(digests, indent=2, sort_keys=True) + "\n"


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


def file_mode(path: str) -> int:
    """Scripts are executable; everything else is a plain file."""
    return _EXECUTABLE if path.startswith("scripts/") else _REGULAR


def write_tree(files: Mapping[str, str], out: Path) -> list[Path]:
    """Write rendered ``files`` under ``out`` atomically (each file: temp + fsync + rename)."""
    out = Path(out)
    for rel in files:
        if rel.startswith("/") or ".." in Path(rel).parts:
            raise RenderError(f"refusing to write outside the output folder: {rel}")
    written: list[Path] = []
    folders: dict[Path, None] = {}
    for rel in sorted(files):
        target = out / rel
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            # each file is fsynced before its rename; each folder's entries are made durable once, below
            atomic_write_text(target, files[rel], mode=file_mode(rel), sync_dir=False)
        except OSError as exc:
            raise RenderError(f"cannot write {rel}: {exc.strerror or exc}", path=out) from None
        written.append(target)
        folders[target.parent] = None
    for folder in folders:
        fsync_dir(folder)
    return written


@dataclass(frozen=True)
class ChangedFile:
    """A file whose deployed text differs from the rendered one."""

    path: str
    diff: str
    hand_edited: bool


@dataclass(frozen=True)
class Drift:
    """What differs between rendered files and a folder of deployed ones."""

    changed: tuple[ChangedFile, ...]
    missing: tuple[str, ...]
    added: tuple[str, ...]

    @property
    def clean(self) -> bool:
        """True when the folder holds exactly what would be rendered."""
        return not (self.changed or self.missing or self.added)

    def to_json(self) -> dict[str, Any]:
        """One JSON-able document."""
        return {
            "drift": not self.clean,
            "changed": [{"path": c.path, "hand_edited": c.hand_edited, "diff": c.diff} for c in self.changed],
            "missing": list(self.missing),
            "added": list(self.added),
        }


def _deployed_manifest(folder: Path) -> dict[str, str]:
    try:
        data = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def diff_tree(files: Mapping[str, str], folder: Path) -> Drift:
    """Compare rendered ``files`` with ``folder``; hand edits are flagged against the folder's own MANIFEST.json."""
    import difflib

    deployed = _deployed_manifest(folder)
    changed: list[ChangedFile] = []
    missing: list[str] = []
    for rel in sorted(files):
        target = folder / rel
        try:
            mode = target.stat().st_mode
        except FileNotFoundError:
            missing.append(rel)
            continue
        if not stat.S_ISREG(mode):  # a folder, a FIFO (reading it would wait for ever), a device
            kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file"
            note = f"{folder}/{rel}: is {kind}; render writes a file here\n"
            changed.append(ChangedFile(rel, note, rel in deployed))
            continue
        current = target.read_bytes()
        want = files[rel].encode("utf-8")
        if current == want:
            continue
        digest = hashlib.sha256(current).hexdigest()
        hand_edited = rel != MANIFEST and rel in deployed and deployed[rel] != digest
        text = current.decode("utf-8", errors="replace")
        diff = "".join(
            difflib.unified_diff(
                text.splitlines(keepends=True),
                files[rel].splitlines(keepends=True),
                fromfile=f"{folder}/{rel}",
                tofile=f"rendered/{rel}",
            )
        )
        changed.append(ChangedFile(rel, diff, hand_edited))
    added = sorted(p for p in deployed if p not in files and (folder / p).exists())
    return Drift(tuple(changed), tuple(missing), tuple(added))


if __name__ == "__main__":  # pragma: no cover - debugging aid: python -m mapkeeper.render SPEC
    from mapkeeper.schema import load_spec

    for p, t in render(load_spec(sys.argv[1])).items():
        sys.stdout.write(f"==> {p}\n{t}")
