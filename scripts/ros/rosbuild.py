"""Build ROS 2 Humble (core, slam_toolbox 2.6.10, the Nav2 stack) from ../shared/ros-humble, cached.

    python3 scripts/ros/rosbuild.py ensure            unpack the cached prefix, building it first if absent
    python3 scripts/ros/rosbuild.py build [--resume] [--first PKG...]  (re)build into the prefix, cache it
    python3 scripts/ros/rosbuild.py key               print the cache key
    python3 scripts/ros/rosbuild.py check             check an installed prefix (libraries, executables)
    python3 scripts/ros/rosbuild.py runtime-debs      write runtime-debs.txt: the Debian packages it needs

Test scaffolding like scripts/lab/, not product: the ros test stage (tests/ros, ``bash scripts/dev.sh
ros``) runs the real nodes from this prefix.

What it does, from the facts of ../shared/FIELD_NOTES.md "Building ROS 2 Humble here":
- checks ../shared/ros-humble/SHA256SUMS and unpacks ros-humble-src.tar.xz into a workspace under
  /var/tmp/mapkeeper-ros (once per source hash);
- applies scripts/ros/patches/*.patch (each file's first line says why) and writes a COLCON_IGNORE, with
  its reason, into every package scripts/ros/colcon-ignore.txt names; a patch that changed since the
  last run is reverted and reapplied, so the workspace (and colcon's incremental build) is reused;
- installs the missing Debian packages of scripts/ros/apt-packages.txt (apt-get update first);
- runs colcon with Debian's /usr/bin/python3 (a pyenv python on PATH would make CMake pick it; rclpy's
  C extension must match the interpreter that imports it) into the fixed prefix /opt/ros/humble;
- checks that rmw_cyclonedds_cpp, the slam_toolbox executables and the Nav2 nodes were installed
  (rmw_cyclonedds_cpp silently skips itself when CycloneDDS is not found);
- caches the prefix as /var/cache/mapkeeper-ros/ros-humble-KEY.tar.zst. KEY hashes the sources' SHA256,
  the patches, the ignore list, the package targets, the build flags and the prefix; the tarball is
  bound to that fixed prefix (colcon's setup files and CMake configs name it), so it always unpacks
  there, and a second run only unpacks it (seconds), or does nothing when the prefix already carries
  the key.

Environment overrides: MAPKEEPER_SHARED (../shared, as for the tests), MAPKEEPER_ROS_SRC (the folder with
ros-humble-src.tar.xz, default $MAPKEEPER_SHARED/ros-humble), MAPKEEPER_ROS_PREFIX,
MAPKEEPER_ROS_WORK, MAPKEEPER_ROS_CACHE.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
SHARED = Path(os.environ.get("MAPKEEPER_SHARED", str(REPO.parent / "shared")))
SRC_DIR = Path(os.environ.get("MAPKEEPER_ROS_SRC", str(SHARED / "ros-humble")))
PREFIX = Path(os.environ.get("MAPKEEPER_ROS_PREFIX", "/opt/ros/humble"))
WORK = Path(os.environ.get("MAPKEEPER_ROS_WORK", "/var/tmp/mapkeeper-ros"))
CACHE_DIR = Path(os.environ.get("MAPKEEPER_ROS_CACHE", "/var/cache/mapkeeper-ros"))
TARBALL_NAME = "ros-humble-src.tar.xz"
PATCH_DIR = HERE / "patches"
IGNORE_FILE = HERE / "colcon-ignore.txt"
APT_FILE = HERE / "apt-packages.txt"
KEY_FILE = ".mapkeeper-ros.json"  # inside the prefix: the key it was built with and the build figures
SYSTEM_PYTHON = "/usr/bin/python3"
BUILD_VERSION = "1"  # bump when this script's build steps change in a way the key does not see

# What the tests and the robots run: the core with the CLI, slam_toolbox, and the Nav2 stack that
# nav2_bringup's humble navigation_launch.py starts (the navigation2 metapackage pulls in the exported
# Nav2 packages). colcon's --packages-up-to adds their dependencies (178 packages).
TARGETS = (
    "rclpy",
    "rmw_cyclonedds_cpp",
    "launch_ros",
    "ros2cli",
    "ros2launch",
    "ros2param",
    "ros2lifecycle",
    "ros2service",
    "ros2topic",
    "ros2node",
    "ros2interface",
    "ros2run",
    "ros2pkg",
    "ros2action",
    "tf2_ros_py",
    "slam_toolbox",
    "navigation2",
    "nav2_bringup",
)
CMAKE_ARGS = (
    "-DBUILD_TESTING=OFF",
    "-DCMAKE_BUILD_TYPE=Release",
    # GCC 12 (Debian) warns on maybe-uninitialized get_parameter() locals in Nav2, whose nav2_package()
    # adds -Werror; the robots' GCC 11 does not (FIELD_NOTES).
    "-DCMAKE_CXX_FLAGS=-Wno-error=maybe-uninitialized",
    # BehaviorTree.CPP v3.8's examples, tests and tools are not needed (its own options).
    "-DBUILD_EXAMPLES=OFF",
    "-DBUILD_UNIT_TESTS=OFF",
    "-DBUILD_TOOLS=OFF",
    f"-DPython3_EXECUTABLE={SYSTEM_PYTHON}",
    f"-DPYTHON_EXECUTABLE={SYSTEM_PYTHON}",
)
PARALLEL_WORKERS = "2"

# What a usable prefix must contain (relative to it).
REQUIRED_FILES = (
    "setup.bash",
    "lib/librmw_cyclonedds_cpp.so",
    "lib/slam_toolbox/async_slam_toolbox_node",
    "lib/slam_toolbox/sync_slam_toolbox_node",
    "lib/slam_toolbox/localization_slam_toolbox_node",
    "lib/slam_toolbox/map_and_localization_slam_toolbox_node",
    "lib/nav2_map_server/map_server",
    "lib/nav2_map_server/map_saver_server",
    "lib/nav2_map_server/costmap_filter_info_server",
    "lib/nav2_controller/controller_server",
    "lib/nav2_planner/planner_server",
    "lib/nav2_smoother/smoother_server",
    "lib/nav2_behaviors/behavior_server",
    "lib/nav2_bt_navigator/bt_navigator",
    "lib/nav2_waypoint_follower/waypoint_follower",
    "lib/nav2_velocity_smoother/velocity_smoother",
    "lib/nav2_lifecycle_manager/lifecycle_manager",
    "lib/nav2_costmap_2d/nav2_costmap_2d",
    "lib/libnav2_costmap_2d_core.so",
    "lib/liblayers.so",
    "lib/libfilters.so",
    "lib/libdwb_core.so",
    "lib/libnav2_navfn_planner.so",
    "share/nav2_bringup/launch/navigation_launch.py",
    "share/nav2_bringup/params/nav2_params.yaml",
    "bin/ros2",
)


class BuildError(Exception):
    """A step of the build failed; the message says which and where its log is."""


def _log(msg: str) -> None:
    print(f"rosbuild: {msg}", file=sys.stderr, flush=True)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _patches() -> list[Path]:
    return sorted(PATCH_DIR.glob("*.patch"))


def ignore_list() -> dict[str, str]:
    """The packages to leave out, name -> reason, from colcon-ignore.txt."""
    out: dict[str, str] = {}
    for raw in IGNORE_FILE.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        name, _, reason = line.partition("#")
        if not reason.strip():
            raise BuildError(f"{IGNORE_FILE}: {name.strip()!r} has no reason (NAME  # reason)")
        out[name.strip()] = reason.strip()
    return out


def apt_packages() -> list[str]:
    """The Debian packages of apt-packages.txt."""
    names: list[str] = []
    for raw in APT_FILE.read_text().splitlines():
        names.extend(raw.partition("#")[0].split())
    return names


def verified_source_sha() -> str:
    """The source tarball's SHA256 after checking it against SHA256SUMS (BuildError when it differs)."""
    sums = SRC_DIR / "SHA256SUMS"
    tarball = SRC_DIR / TARBALL_NAME
    if not sums.is_file() or not tarball.is_file():
        raise BuildError(f"{SRC_DIR}: no {TARBALL_NAME} with SHA256SUMS (set MAPKEEPER_ROS_SRC)")
    want = ""
    for line in sums.read_text().splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].lstrip("*") == TARBALL_NAME:
            want = parts[0]
    if not want:
        raise BuildError(f"{sums}: no line for {TARBALL_NAME}")
    got = _sha256(tarball)
    if got != want:
        raise BuildError(f"{tarball}: SHA256 {got} does not match SHA256SUMS ({want})")
    return got


def cache_key(source_sha: str) -> str:
    """Hash of everything that decides the prefix's content."""
    h = hashlib.sha256()
    h.update(f"v{BUILD_VERSION}\nsrc {source_sha}\nprefix {PREFIX}\npython {SYSTEM_PYTHON}\n".encode())
    for patch in _patches():
        h.update(f"patch {patch.name} {_sha256(patch)}\n".encode())
    for name in sorted(ignore_list()):
        h.update(f"ignore {name}\n".encode())
    h.update(("targets " + " ".join(TARGETS) + "\n").encode())
    h.update(("cmake " + " ".join(CMAKE_ARGS) + f"\nworkers {PARALLEL_WORKERS}\n").encode())
    return h.hexdigest()[:16]


def cached_tarball(key: str) -> Path:
    return CACHE_DIR / f"ros-humble-{key}.tar.zst"


def installed_key() -> str | None:
    """The key the prefix was built or unpacked with, or None."""
    try:
        data = json.loads((PREFIX / KEY_FILE).read_text())
    except (OSError, ValueError):
        return None
    key = data.get("key") if isinstance(data, dict) else None
    return key if isinstance(key, str) else None


@contextlib.contextmanager
def _locked() -> Iterator[None]:
    """One build/unpack at a time on this machine (a second caller waits)."""
    WORK.mkdir(parents=True, exist_ok=True)
    with (WORK / ".lock").open("w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            _log(f"waiting for another build/unpack ({WORK / '.lock'})")
            fcntl.flock(f, fcntl.LOCK_EX)
        yield


def _run(argv: Sequence[str], **kw: object) -> None:
    proc = subprocess.run(list(argv), check=False, **kw)  # type: ignore[call-overload]
    if proc.returncode != 0:
        raise BuildError(f"{' '.join(argv[:3])}... exited {proc.returncode}")


def ensure_apt() -> None:
    """Install the missing Debian packages (apt-get update first); BuildError when not root."""
    missing = []
    for name in apt_packages():
        q = subprocess.run(["dpkg-query", "-W", "-f=${Status}", name], capture_output=True, text=True, check=False)
        if "install ok installed" not in q.stdout:
            missing.append(name)
    if not missing:
        return
    if os.geteuid() != 0:
        raise BuildError(f"missing Debian packages (install them as root): {' '.join(missing)}")
    _log(f"installing {' '.join(missing)}")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    _run(["apt-get", "update", "-qq"], env=env)
    _run(["apt-get", "install", "-y", "-qq", "--no-install-recommends", *missing], env=env)


def _package_dirs(src: Path) -> dict[str, Path]:
    """Package name -> folder, from every package.xml under src."""
    found: dict[str, Path] = {}
    for xml in src.rglob("package.xml"):
        m = re.search(r"<name>\s*([^<\s]+)\s*</name>", xml.read_text(errors="replace"))
        if m:
            found.setdefault(m.group(1), xml.parent)
    return found


def prepare_workspace(source_sha: str) -> Path:
    """Unpack (once per source hash), patch and ignore; returns the workspace folder."""
    ws = WORK / f"ws-{source_sha[:12]}"
    src = ws / "src"
    if not (ws / ".unpacked").is_file():
        shutil.rmtree(ws, ignore_errors=True)
        ws.mkdir(parents=True)
        _log(f"unpacking {SRC_DIR / TARBALL_NAME} into {ws}")
        _run(["tar", "-C", str(ws), "-xJf", str(SRC_DIR / TARBALL_NAME)])
        if not src.is_dir():
            raise BuildError(f"{TARBALL_NAME} has no src/ folder")
        (ws / ".unpacked").write_text(source_sha + "\n")
    applied = ws / "applied-patches"
    applied.mkdir(exist_ok=True)
    current = {p.name: p.read_bytes() for p in _patches()}
    # Revert (newest first) what is no longer wanted as it is, then apply what is missing.
    for old in sorted(applied.glob("*.patch"), reverse=True):
        if current.get(old.name) != old.read_bytes():
            _log(f"reverting {old.name} (changed or removed)")
            _run(["patch", "-d", str(src), "-p1", "-R", "-s", "-i", str(old)])
            old.unlink()
    for patch in _patches():
        if not (applied / patch.name).is_file():
            _log(f"applying {patch.name}: {patch.read_text().splitlines()[0]}")
            _run(["patch", "-d", str(src), "-p1", "--forward", "-s", "-i", str(patch)])
            shutil.copyfile(patch, applied / patch.name)
    dirs = _package_dirs(src)
    for stale in src.rglob("COLCON_IGNORE"):
        if stale.read_text().startswith("mapkeeper:"):
            stale.unlink()
    for name, reason in ignore_list().items():
        if name not in dirs:
            raise BuildError(f"{IGNORE_FILE}: package {name!r} is not in the sources")
        (dirs[name] / "COLCON_IGNORE").write_text(f"mapkeeper: {reason}\n")
    return ws


def build_env() -> dict[str, str]:
    """The environment colcon runs in: Debian's python first, no pyenv, no other ROS sourced."""
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("PYENV", "AMENT_", "COLCON_", "ROS_", "CMAKE_PREFIX"))
        and k not in {"PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "LD_LIBRARY_PATH"}
    }
    path = [p for p in os.environ.get("PATH", "").split(":") if p and ".pyenv" not in p and "/.venv" not in p]
    env["PATH"] = ":".join(["/usr/bin", *[p for p in path if p != "/usr/bin"]])
    # colcon evaluates package.xml conditions ($ROS_VERSION == 2: BehaviorTree.CPP's rclcpp and
    # ament_index_cpp dependencies) from its own environment, before ros_environment is sourced.
    env.update(ROS_VERSION="2", ROS_DISTRO="humble", ROS_PYTHON_VERSION="3")
    # colcon-cmake runs make with -j<cpus> -l<cpus> unless MAKEFLAGS says otherwise; on a machine others
    # load, -l2 holds every package to one compiler at a time. Two jobs per worker, no load limit
    # (four compilers at about 1.5 GB each at the peak).
    env["MAKEFLAGS"] = "-j2"
    return env


def colcon_argv(ws: Path, *, resume: bool, targets: Sequence[str] = TARGETS) -> list[str]:
    argv = [
        "/usr/bin/colcon",
        "--log-base",
        str(ws / "log"),
        "build",
        "--base-paths",
        str(ws / "src"),
        "--build-base",
        str(ws / "build"),
        "--install-base",
        str(PREFIX),
        "--merge-install",
        "--parallel-workers",
        PARALLEL_WORKERS,
        "--event-handlers",
        "desktop_notification-",
        "status-",
        "--packages-up-to",
        *targets,
    ]
    if resume:
        argv.append("--packages-skip-build-finished")
    return [*argv, "--cmake-args", *CMAKE_ARGS]


def check_prefix(prefix: Path = PREFIX) -> list[str]:
    """What a usable prefix lacks (empty when complete), including rclpy under Debian's python."""
    problems = [f"{prefix / rel} missing" for rel in REQUIRED_FILES if not (prefix / rel).exists()]
    if problems:
        return problems
    probe = subprocess.run(
        [
            "bash",
            "-c",
            f'source "{prefix}/setup.bash" && {SYSTEM_PYTHON} -c "import rclpy, slam_toolbox.srv, nav2_msgs.msg"',
        ],
        capture_output=True,
        text=True,
        check=False,
        env=build_env(),
    )
    if probe.returncode != 0:
        problems.append(f"rclpy does not import under {SYSTEM_PYTHON}: {probe.stderr.strip()[-400:]}")
    return problems


def _figures(prefix: Path) -> dict[str, int]:
    packages = prefix / "share" / "colcon-core" / "packages"
    size = sum(p.lstat().st_size for p in prefix.rglob("*") if p.is_file() and not p.is_symlink())
    return {"packages": len(list(packages.iterdir())) if packages.is_dir() else 0, "install_bytes": size}


def _write_tarball(key: str) -> Path:
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    tarball = cached_tarball(key)
    fd, tmp_name = tempfile.mkstemp(dir=CACHE_DIR, suffix=".tmp")
    os.close(fd)
    _run(["tar", "-C", str(PREFIX), "--numeric-owner", "-I", "zstd -T0 -10", "-cf", tmp_name, "."])
    Path(tmp_name).replace(tarball)
    for old in CACHE_DIR.glob("ros-humble-*.tar.zst"):
        if old != tarball:
            old.unlink()
    return tarball


def build(*, resume: bool = False, apt: bool = True, first: Sequence[str] = ()) -> dict[str, object]:
    """Build into PREFIX, check it, cache it; returns the figures recorded in the prefix.

    ``first``: packages to build (with their dependencies) before the rest, so that what a test
    needs is there early; the result is the same.
    """
    source_sha = verified_source_sha()
    key = cache_key(source_sha)
    if apt:
        ensure_apt()
    ws = prepare_workspace(source_sha)
    if not resume and PREFIX.exists() and installed_key() not in (None, key):
        # A prefix unpacked for another key would mix two builds; colcon's build folder stays.
        _log(f"removing {PREFIX} (built for key {installed_key()}, want {key})")
        shutil.rmtree(PREFIX)
    (PREFIX / KEY_FILE).unlink(missing_ok=True)
    t0 = time.monotonic()
    runs = [colcon_argv(ws, resume=True, targets=first)] if first else []
    runs.append(colcon_argv(ws, resume=resume or bool(first)))
    for argv in runs:
        _log(f"building into {PREFIX} (key {key}): {' '.join(argv)}")
        proc = subprocess.run(argv, cwd=ws, env=build_env(), check=False)
        if proc.returncode != 0:
            break
    seconds = round(time.monotonic() - t0)
    if proc.returncode != 0:
        raise BuildError(
            f"colcon build failed after {seconds} s (logs: {ws / 'log' / 'latest_build'}); "
            "fix the cause, then rerun with --resume"
        )
    problems = check_prefix()
    if problems:
        raise BuildError("the prefix is incomplete: " + "; ".join(problems))
    figures: dict[str, object] = {"key": key, "build_seconds": seconds, "resumed": resume, **_figures(PREFIX)}
    (PREFIX / KEY_FILE).write_text(json.dumps(figures, indent=1) + "\n")
    t1 = time.monotonic()
    tarball = _write_tarball(key)
    figures["tarball_bytes"] = tarball.stat().st_size
    figures["tarball_seconds"] = round(time.monotonic() - t1)
    _log(f"built in {seconds} s: {json.dumps(figures)}; cached in {tarball}")
    return figures


def unpack(key: str) -> float:
    """Replace PREFIX with the cached tarball for key; returns the seconds it took."""
    t0 = time.monotonic()
    shutil.rmtree(PREFIX, ignore_errors=True)
    PREFIX.mkdir(parents=True)
    _run(["tar", "-C", str(PREFIX), "--numeric-owner", "-I", "zstd -T0", "-xf", str(cached_tarball(key))])
    return time.monotonic() - t0


def ensure(*, apt: bool = True) -> dict[str, object]:
    """The prefix for the current key: already there, unpacked from the cache, or built."""
    source_sha = verified_source_sha()
    key = cache_key(source_sha)
    if installed_key() == key and not check_prefix():
        return {"key": key, "action": "present", "prefix": str(PREFIX)}
    if cached_tarball(key).is_file():
        seconds = unpack(key)
        problems = check_prefix()
        if problems:
            raise BuildError(f"{cached_tarball(key)} unpacked incomplete: " + "; ".join(problems))
        _log(f"unpacked {cached_tarball(key)} into {PREFIX} in {seconds:.1f} s")
        return {"key": key, "action": "unpacked", "seconds": round(seconds, 1), "prefix": str(PREFIX)}
    return {**build(apt=apt), "action": "built", "prefix": str(PREFIX)}


RUNTIME_DEBS = HERE / "runtime-debs.txt"
# rosdep keys of the installed package.xml files whose Debian 12 package has another name; keys that
# are neither (python3-flake8, python3-pycodestyle: ament's linters; python3-importlib-resources: the
# standard library on 3.11) are not run-time needs of the prefix.
ROSDEP_DEBIAN = {"python3-lark-parser": "python3-lark", "python3-catkin-pkg-modules": "python3-catkin-pkg"}


def _elf_files(prefix: Path) -> list[Path]:
    """Shared libraries and executables of the prefix (ELF files, symlinks skipped)."""
    out = []
    for p in sorted(prefix.rglob("*")):
        if p.is_symlink() or not p.is_file():
            continue
        with p.open("rb") as f:
            if f.read(4) == b"\x7fELF":
                out.append(p)
    return out


def _owner_packages(paths: set[str]) -> dict[str, str]:
    """Debian package owning each library path (merged /usr: /lib paths are tried as /usr/lib too)."""
    candidates: dict[str, list[str]] = {}
    for path in sorted(paths):
        forms = [path, os.path.realpath(path)]
        for c in list(forms):
            if c.startswith("/usr/lib/"):
                forms.append(c[len("/usr") :])
            elif c.startswith("/lib/"):
                forms.append("/usr" + c)
        candidates[path] = forms
    every = sorted({c for forms in candidates.values() for c in forms})
    # one query for all: dpkg-query prints "pkg[, pkg]: path" for the paths it knows
    q = subprocess.run(["dpkg-query", "-S", *every], capture_output=True, text=True, check=False)
    owner_of: dict[str, str] = {}
    for line in q.stdout.splitlines():
        pkgs, sep, where = line.partition(": ")
        if sep:
            owner_of[where.strip()] = pkgs.split(",")[0].split(":")[0].strip()
    owners: dict[str, str] = {}
    for path, forms in candidates.items():
        found = [owner_of[c] for c in forms if c in owner_of]
        if not found:
            raise BuildError(f"no Debian package owns {path} (needed by the prefix)")
        owners[path] = found[0]
    return owners


def runtime_debs(prefix: Path = PREFIX) -> dict[str, str]:
    """Debian packages the built prefix needs at run time, name -> why (an example user).

    - shared libraries: ldd over every ELF file of the prefix, libraries outside the prefix mapped to
      their package with dpkg-query -S;
    - Python modules: the python3-* keys of the installed packages' package.xml (exec_depend/depend),
      rosdep keys that are Debian package names here; plus python3 itself.
    """
    env = {**os.environ, "LD_LIBRARY_PATH": str(prefix / "lib")}
    needed: dict[str, str] = {}
    missing: list[str] = []
    for elf in _elf_files(prefix):
        q = subprocess.run(["ldd", str(elf)], capture_output=True, text=True, check=False, env=env)
        for line in q.stdout.splitlines():
            name, sep, rest = line.strip().partition(" => ")
            if not sep:
                continue
            target = rest.split(" (", 1)[0].strip()
            if target == "not found":
                missing.append(f"{elf.relative_to(prefix)}: {name}")
            elif not target.startswith(str(prefix) + "/"):
                needed.setdefault(target, str(elf.relative_to(prefix)))
    if missing:
        raise BuildError("libraries not found: " + "; ".join(missing[:10]))
    debs: dict[str, str] = {}
    for path, pkg in _owner_packages(set(needed)).items():
        debs.setdefault(pkg, f"{Path(path).name} (for {needed[path]})")
    keys = re.compile(r"<(?:exec_depend|depend)(?:\s[^>]*)?>\s*(python3-[A-Za-z0-9.+-]+)\s*</")
    for xml in sorted((prefix / "share").glob("*/package.xml")):
        for key in keys.findall(xml.read_text(errors="replace")):
            deb = ROSDEP_DEBIAN.get(key, key)
            q = subprocess.run(["dpkg-query", "-W", "-f=${Status}", deb], capture_output=True, text=True, check=False)
            if "install ok installed" in q.stdout:
                debs.setdefault(deb, f"Python module (exec_depend {key} of {xml.parent.name})")
    debs.setdefault("python3", "the interpreter rclpy and the ros2 CLI are built for (/usr/bin/python3)")
    return dict(sorted(debs.items()))


def write_runtime_debs(debs: dict[str, str], path: Path = RUNTIME_DEBS) -> None:
    lines = [
        "# DO NOT EDIT: generated by `python3 scripts/ros/rosbuild.py runtime-debs` from the built prefix.",
        "# Debian packages the ROS 2 Humble prefix needs at run time (ldd over its libraries and executables,",
        "# dpkg-query -S; python3-* exec_depends of its package.xml files). For a lab robot's root tree.",
        "# One package a line: NAME  # an example of what needs it.",
    ]
    lines += [f"{name}  # {why}" for name, why in debs.items()]
    path.write_text("\n".join(lines) + "\n")


def read_runtime_debs(path: Path = RUNTIME_DEBS) -> list[str]:
    """The package names of the committed runtime-debs.txt."""
    return [ln.partition("#")[0].strip() for ln in path.read_text().splitlines() if ln.partition("#")[0].strip()]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="rosbuild.py", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_ensure = sub.add_parser("ensure", help="unpack the cached prefix, building it first when absent")
    p_build = sub.add_parser("build", help="(re)build into the prefix and cache it")
    p_build.add_argument("--resume", action="store_true", help="skip packages colcon already finished")
    p_build.add_argument("--first", nargs="+", default=[], metavar="PKG", help="build these (up to) first")
    for p in (p_ensure, p_build):
        p.add_argument("--no-apt", action="store_true", help="do not install missing Debian packages")
    sub.add_parser("key", help="print the cache key")
    sub.add_parser("check", help="check the installed prefix; exit 1 when incomplete")
    p_debs = sub.add_parser("runtime-debs", help="write scripts/ros/runtime-debs.txt from the installed prefix")
    p_debs.add_argument("--check", action="store_true", help="exit 1 when the committed list is stale")
    args = parser.parse_args(argv)
    try:
        if args.cmd == "key":
            print(cache_key(verified_source_sha()))
            return 0
        if args.cmd == "check":
            problems = check_prefix()
            for problem in problems:
                print(problem)
            return 1 if problems else 0
        if args.cmd == "runtime-debs":
            debs = runtime_debs()
            if args.check:
                stale = sorted(set(debs) ^ set(read_runtime_debs()))
                for name in stale:
                    print(f"{RUNTIME_DEBS}: stale: {name}")
                return 1 if stale else 0
            write_runtime_debs(debs)
            print(json.dumps(sorted(debs)))
            return 0
        with _locked():
            if args.cmd == "build":
                result = build(resume=args.resume, apt=not args.no_apt, first=args.first)
            else:
                result = ensure(apt=not args.no_apt)
    except BuildError as exc:
        _log(f"error: {exc}")
        return 1
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
