"""The playbooks against real robots: booted systemd containers reached over SSH with pinned host keys.

The tests run in file order and build on each other (one lab per session): deploy one robot (its own
hand-written launch files and slam.yaml are kept as backups), prove that a rerun touches nothing and runs
nothing on the robot but the probe, report drift, install its first map and a keepout mask (from a spec
without maps.live), refuse a package whose setup.py does not install what the launch files open, deploy
the fleet, find drift on exactly the one hand-edited robot of five, back up robot1 and restore the bundle
on robot2, then show that a bad bundle leaves robot2's kept map and navigation as they were.
"""

from __future__ import annotations

import io
import json
import re
import tarfile
from pathlib import Path

import pytest
import yaml

from mapkeeper.onrobot import GENERATED_MARK, ON_ROBOT
from scripts.lab import robotlab
from tests.e2e.conftest import ROBOTS, LabControl
from tests.helpers import REPO, run_cli

SERVICES = ("rosorin-base", "rosorin-nav", "rosorin-mapkeeper")
ORIGINAL = "room_20260928"
PACKAGE = "rosorin_base"
HAND_WRITTEN = ("launch/nav.launch.py", "launch/nav_slam.launch.py", "config/slam.yaml")
RENDER_CACHE = REPO / ".cache" / "playbooks" / "render"


def _package(n: int) -> str:
    return f"/home/lab{n}/ros2_ws/src/{PACKAGE}"


def _launch_opens(lab: LabControl, robot: str) -> list[str]:
    """What the robot's rendered launch files open (spec.resolved.json, render output on the controller)."""
    doc = json.loads((RENDER_CACHE / robot / "spec.resolved.json").read_text(encoding="utf-8"))
    opens: list[str] = doc["launch_opens"]
    # absolute paths in the package folder the deploy writes, not the share folder setup.py fills (issue 10.3)
    assert opens and all(p.startswith(f"/home/{lab.lab.robot(robot).user}/ros2_ws/src/") for p in opens)
    return opens


def _backups(lab: LabControl, robot: str, path: str) -> list[str]:
    """The backups Ansible's copy kept of ``path`` (``<path>.<pid>.<date>@<time>~``), oldest first."""
    out = lab.out(robot, f"ls -1tr {path}.*~ 2>/dev/null || true")
    return out.split() if out else []


def _assert_hand_written_files_kept(lab: LabControl, robot: str, n: int, out: str) -> None:
    """Each hand-written file is replaced by mapkeeper's and kept, unchanged, in a backup the play named."""
    own = robotlab.robot_package(PACKAGE)
    for rel in HAND_WRITTEN:
        path = f"{_package(n)}/{rel}"
        assert GENERATED_MARK in lab.out(robot, f"head -3 {path}")
        backups = _backups(lab, robot, path)
        assert len(backups) == 1, (path, backups)
        assert lab.out(robot, f"cat {backups[0]}") == own[rel].rstrip("\n")
        assert f"{path} was not written by mapkeeper" in out and backups[0] in out


def _assert_launch_paths_present(lab: LabControl, robot: str) -> None:
    for path in _launch_opens(lab, robot):
        lab.out(robot, f"test -f {path}")


def _first_map(folder: Path) -> Path:
    """A first map as slam_toolbox + map_saver leave it: graph pair, PGM image and its YAML (a 2 x 1.5 m room)."""
    folder.mkdir(parents=True, exist_ok=True)
    w, h = 40, 30
    rows = []
    for y in range(h):
        rows.append(bytes(0 if x in (0, w - 1) or y in (0, h - 1) else 254 for x in range(w)))
    (folder / f"{ORIGINAL}.pgm").write_bytes(b"P5\n%d %d\n255\n" % (w, h) + b"".join(rows))
    (folder / f"{ORIGINAL}.yaml").write_text(
        f"image: {ORIGINAL}.pgm\nmode: trinary\nresolution: 0.05\norigin: [-1.0, -0.75, 0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        encoding="utf-8",
    )
    # Pose-graph bytes stand for slam_toolbox's boost archives: the store only moves and checksums them.
    (folder / f"{ORIGINAL}.posegraph").write_bytes(bytes(range(256)) * 160)
    (folder / f"{ORIGINAL}.data").write_bytes(bytes(reversed(range(256))) * 24)
    return folder


def _units_active(lab: LabControl, robot: str) -> None:
    assert lab.active(robot, SERVICES) == ["active"] * len(SERVICES), lab.out(
        robot, "systemctl status --no-pager rosorin-base rosorin-nav rosorin-mapkeeper | tail -40 || true"
    )


def test_deploy_installs_files_units_and_the_supervisor(lab: LabControl) -> None:
    r = lab.play("deploy.yml", limit="robot1")
    assert r.rc == 0, r.out[-4000:]
    assert r.failed("robot1") == 0 and r.changed("robot1") > 0
    # 10.2: the robot's own nav.launch.py, nav_slam.launch.py and slam.yaml are kept beside mapkeeper's
    _assert_hand_written_files_kept(lab, "robot1", 1, r.out)
    # 10.3: every path the rendered launch files open exists after the deploy
    _assert_launch_paths_present(lab, "robot1")
    home = "/home/lab1"
    for path in (
        f"{home}/ros2_ws/src/rosorin_base/config/slam.yaml",
        f"{home}/ros2_ws/src/rosorin_base/config/keepout.yaml",
        f"{home}/ros2_ws/src/rosorin_base/launch/nav.launch.py",
        f"{home}/setup/install_live_map.sh",
        "/etc/systemd/system/rosorin-mapkeeper.service",
        "/etc/systemd/system/rosorin-explore.service",
        "/etc/mapkeeper/robot1.yaml",
        "/opt/mapkeeper/venv/bin/mapkeeper",
    ):
        lab.out("robot1", f"test -s {path}")
    assert lab.out("robot1", f"stat -c %U {home}/ros2_ws/src/rosorin_base/config/slam.yaml") == "lab1"
    assert lab.out("robot1", f"stat -c %a {home}/setup/install_live_map.sh") == "755"
    _units_active(lab, "robot1")
    assert lab.out("robot1", "systemctl show rosorin-mapkeeper -p Type --value") == "notify"
    exec_start = lab.out("robot1", "systemctl show rosorin-mapkeeper -p ExecStart --value")
    assert "supervise" in exec_start and "--sim" in exec_start
    pid = lab.out("robot1", "systemctl show rosorin-mapkeeper -p MainPID --value")
    assert "mapkeeper supervise" in lab.out("robot1", f"tr '\\0' ' ' < /proc/{pid}/cmdline")
    # The venv uses the distro's numpy (--system-site-packages), not a wheel.
    for dist in ("numpy", "scipy"):
        at = lab.out("robot1", f"/opt/mapkeeper/venv/bin/python -c 'import {dist}; print({dist}.__file__)'")
        assert at.startswith("/usr/lib/python3/dist-packages/"), at
    # The lab's stand-ins for held L4T packages are still held.
    assert lab.out("robot1", "dpkg --get-selections | grep -c hold") == "2"


def test_second_deploy_changes_nothing_and_runs_nothing_but_the_probe(lab: LabControl) -> None:
    rendered = (RENDER_CACHE / "robot1" / "spec.resolved.json").stat().st_mtime_ns
    wheels = sorted((p.name, p.stat().st_mtime_ns) for p in (REPO / ".cache" / "playbooks").glob("wheel*/*"))
    r = lab.play("deploy.yml", limit="robot1")
    assert r.rc == 0, r.out[-4000:]
    assert r.changed("robot1") == 0, r.out[-6000:]
    # 16.2: one module call on the robot (every other answer comes from it), nothing rebuilt on the controller
    assert r.ran_on_robot("robot1") == ["mapkeeper_probe"], r.ran_on_robot("robot1")
    assert (RENDER_CACHE / "robot1" / "spec.resolved.json").stat().st_mtime_ns == rendered
    assert sorted((p.name, p.stat().st_mtime_ns) for p in (REPO / ".cache" / "playbooks").glob("wheel*/*")) == wheels
    for rel in HAND_WRITTEN:  # no second backup of anything
        assert len(_backups(lab, "robot1", f"{_package(1)}/{rel}")) == 1


def test_check_diff_reports_drift_and_changes_nothing(lab: LabControl) -> None:
    slam = "/home/lab1/ros2_ws/src/rosorin_base/config/slam.yaml"
    clean = lab.play("deploy.yml", limit="robot1", check=True)
    assert clean.rc == 0 and clean.changed("robot1") == 0, clean.out[-4000:]

    lab.out("robot1", f"sed -i 's/max_laser_range: 8.0/max_laser_range: 12.0/' {slam}")
    edited = lab.sha256("robot1", slam)
    nav_pid = lab.out("robot1", "systemctl show rosorin-nav -p MainPID --value")
    base_pid = lab.out("robot1", "systemctl show rosorin-base -p MainPID --value")
    drift = lab.play("deploy.yml", limit="robot1", check=True)
    assert drift.rc == 0 and drift.changed("robot1") > 0, drift.out[-4000:]
    assert "-    max_laser_range: 12.0" in drift.out or "-max_laser_range: 12.0" in drift.out.replace(" ", "")
    assert lab.sha256("robot1", slam) == edited, "--check changed the file"
    assert lab.out("robot1", "systemctl show rosorin-nav -p MainPID --value") == nav_pid

    fix = lab.play("deploy.yml", limit="robot1")
    assert fix.rc == 0, fix.out[-4000:]
    assert "max_laser_range: 8.0" in lab.out("robot1", f"grep max_laser_range {slam}")
    # the hand edit is kept too (every copy keeps a backup), but it was mapkeeper's file: no adoption notice
    newest = _backups(lab, "robot1", slam)[-1]
    assert lab.out("robot1", f"sha256sum {newest}").split()[0] == edited
    assert "was not written by mapkeeper" not in fix.out
    # Only the service whose files changed restarted: navigation yes, the base no.
    assert lab.out("robot1", "systemctl show rosorin-nav -p MainPID --value") != nav_pid
    assert lab.out("robot1", "systemctl show rosorin-base -p MainPID --value") == base_pid
    _units_active(lab, "robot1")


def test_install_map_once_then_never_again(lab: LabControl) -> None:
    first = _first_map(lab.work / "first-map")
    kept = "/home/lab1/maps/room.posegraph"
    r = lab.play("install_map.yml", limit="robot1", extra={"mapkeeper_maps_first_map_dir": str(first)})
    assert r.rc == 0, r.out[-4000:]
    assert r.changed("robot1") > 0
    graph = lab.sha256("robot1", kept)
    assert graph == lab.sha256("robot1", f"/home/lab1/maps/{ORIGINAL}.posegraph")
    stamp = lab.out("robot1", f"stat -L -c %Y:%i {kept}")

    again = lab.play("install_map.yml", limit="robot1", extra={"mapkeeper_maps_first_map_dir": str(first)})
    assert again.rc == 0, again.out[-4000:]
    assert again.changed("robot1") == 0, again.out[-4000:]
    assert "kept graph exists" in again.out
    assert lab.sha256("robot1", kept) == graph
    assert lab.out("robot1", f"stat -L -c %Y:%i {kept}") == stamp


def test_keepout_installs_a_checked_mask_under_the_live_name(lab: LabControl) -> None:
    first = lab.work / "first-map"
    masks = lab.work / "masks"
    masks.mkdir()
    made = run_cli(
        "keepout", "make", first / f"{ORIGINAL}.yaml", "--spec", lab.lab.robot("robot1").spec,
        "-o", masks / f"{ORIGINAL}_keepout.yaml",
    )  # fmt: skip
    assert made.code == 0, made.err
    # 12.3: a spec that leaves maps.live to the model's default (room_live) works like one that spells it
    spec = yaml.safe_load(Path(lab.lab.robot("robot1").spec).read_text(encoding="utf-8"))
    del spec["maps"]["live"]
    no_live = lab.work / "robot1-no-live.yaml"
    no_live.write_text(yaml.safe_dump(spec, sort_keys=False), encoding="utf-8")
    assert run_cli("validate", no_live).code == 0
    r = lab.play(
        "keepout.yml",
        limit="robot1",
        extra={"mapkeeper_maps_keepout_mask": str(masks / f"{ORIGINAL}_keepout.yaml"), "mapkeeper_spec": str(no_live)},
    )
    assert r.rc == 0, r.out[-4000:]
    installed = lab.out("robot1", "cat /home/lab1/maps/room_live_keepout.yaml")
    assert "image: room_live_keepout.pgm" in installed and "resolution: 0.05" in installed
    # stamped with the kept map's identity, so the supervisor and `maps stamp --check` accept it
    ident = lab.out("robot1", "cat /home/lab1/maps/room_live_keepout.yaml.mapid")
    assert '"map_identity": "' in ident
    image = lab.sha256("robot1", "/home/lab1/maps/room_live_keepout.pgm")

    # A mask placed 20 m away leaves every free cell unconstrained: it fails the check and is not installed.
    wrong = masks / "wrong" / f"{ORIGINAL}_keepout.yaml"
    wrong.parent.mkdir()
    elsewhere = re.sub(r"(?m)^origin:.*$", "origin: [20.0, 20.0, 0]", installed)
    assert elsewhere != installed
    wrong.write_text(elsewhere.replace("room_live_keepout.pgm", f"{ORIGINAL}_keepout.pgm"))
    (wrong.parent / f"{ORIGINAL}_keepout.pgm").write_bytes((masks / f"{ORIGINAL}_keepout.pgm").read_bytes())
    bad = lab.play("keepout.yml", limit="robot1", extra={"mapkeeper_maps_keepout_mask": str(wrong)})
    assert bad.rc != 0 and "Check the mask against the robot's current map" in bad.out
    assert "resolution: 0.05" in lab.out("robot1", "cat /home/lab1/maps/room_live_keepout.yaml")
    assert lab.sha256("robot1", "/home/lab1/maps/room_live_keepout.pgm") == image
    assert lab.out("robot1", "ls -A /home/lab1/.cache/mapkeeper") == ""


def test_every_launch_path_exists_whatever_the_packages_setup_py_installs(lab: LabControl) -> None:
    """Issue 10.3: config/keepout.yaml reached the share folder only if setup.py installed config/*. The rendered
    launch files and units name their files by absolute path in the package folder the deploy writes, so a
    setup.py that installs only config/slam.yaml (the seed's, chapter 11) changes nothing."""
    setup_py = f"{_package(5)}/setup.py"
    own = lab.out("robot5", f"cat {setup_py}")
    explicit = own.replace("glob('config/*.yaml')", "['config/slam.yaml']")
    assert explicit != own
    lab.out("robot5", f"cat > {setup_py} <<'EOF'\n{explicit}\nEOF")
    try:
        r = lab.play("deploy.yml", limit="robot5")
        assert r.rc == 0, r.out[-4000:]
        share_keepout = f"/home/lab5/ros2_ws/install/{PACKAGE}/share/{PACKAGE}/config/keepout.yaml"
        assert lab.out("robot5", f"test -e {share_keepout} && echo installed || echo absent") == "absent"
        _assert_launch_paths_present(lab, "robot5")
        assert f"{_package(5)}/config/keepout.yaml" in _launch_opens(lab, "robot5")
        _units_active(lab, "robot5")
        lab.out("robot5", f"test ! -e {ON_ROBOT['restart_pending']}")
    finally:
        lab.out("robot5", f"cat > {setup_py} <<'EOF'\n{own}\nEOF")


def test_fleet_of_five_with_forks_5(lab: LabControl) -> None:
    r = lab.play("deploy.yml", "--forks", "5")
    assert r.rc == 0, r.out[-6000:]
    hosts = [f"robot{i + 1}" for i in range(ROBOTS)]
    assert sorted(r.recap) == hosts
    for n, host in enumerate(hosts, start=1):
        assert r.failed(host) == 0
        _units_active(lab, host)
        _assert_launch_paths_present(lab, host)
        if host not in {"robot1", "robot5"}:  # deployed here for the first time
            _assert_hand_written_files_kept(lab, host, n, r.out)
    assert r.changed("robot1") == 0 and r.changed("robot5") == 0  # already deployed: left alone


def test_check_diff_over_the_fleet_reports_the_one_hand_edited_robot(lab: LabControl) -> None:
    nav = f"{_package(3)}/launch/nav.launch.py"
    lab.out("robot3", f"sed -i 's/output=.screen./output=\"log\"/' {nav}")
    edited = lab.sha256("robot3", nav)
    r = lab.play("deploy.yml", "--forks", "5", check=True)
    assert r.rc == 0, r.out[-4000:]
    assert r.changed("robot3") > 0
    assert {h: r.changed(h) for h in r.recap if h != "robot3"} == {h: 0 for h in r.recap if h != "robot3"}
    assert f"--- before: {nav}" in r.out and '-            output="log",' in r.out
    assert r.out.count("--- before: ") == 1, "a diff for another file or robot"
    assert lab.sha256("robot3", nav) == edited
    fix = lab.play("deploy.yml", limit="robot3")
    assert fix.rc == 0 and fix.changed("robot3") > 0, fix.out[-4000:]


@pytest.fixture(scope="module")
def backup(lab: LabControl) -> Path:
    """robot1's store, backed up by backup_maps.yml into a dated folder on the controller."""
    dest = lab.work / "backups"
    r = lab.play("backup_maps.yml", limit="robot1", extra={"backup_dir": str(dest)})
    assert r.rc == 0, r.out[-4000:]
    (bundle,) = dest.glob("*/robot1/maps.tar")
    return bundle


def test_backup_lands_in_a_dated_folder_with_its_checksum(lab: LabControl, backup: Path) -> None:
    import hashlib

    sums = (backup.parent / "SHA256SUMS").read_text(encoding="utf-8").split()
    assert sums == [hashlib.sha256(backup.read_bytes()).hexdigest(), "maps.tar"]
    assert backup.parent.parent.name.endswith("Z") and len(backup.parent.parent.name) == 16
    info = json.loads((backup.parent / "export.json").read_text(encoding="utf-8"))
    assert info["robot"] == "robot1" and info["kept"]
    page = (backup.parent / "report.html").read_text(encoding="utf-8")  # maps report --from-bundle
    assert page.startswith("<!DOCTYPE html>") and "(backup bundle)" in page and f'data-stamp="{info["kept"]}"' in page
    assert lab.out("robot1", "ls -A /home/lab1/.cache/mapkeeper") == ""


def test_restore_the_backup_on_another_robot(lab: LabControl, backup: Path) -> None:
    r = lab.play(
        "restore_map.yml",
        limit="robot2",
        extra={"mapkeeper_maps_restore_backup": str(backup), "mapkeeper_maps_restore_confirm": "false"},
    )
    assert r.rc == 0, r.out[-4000:]
    for name in ("room.posegraph", "room.data"):
        assert lab.sha256("robot2", f"/home/lab2/maps/{name}") == lab.sha256("robot1", f"/home/lab1/maps/{name}")
    _units_active(lab, "robot2")


def test_restore_refuses_unclear_inputs_before_touching_a_robot(lab: LabControl, backup: Path) -> None:
    nav_pid = lab.out("robot2", "systemctl show rosorin-nav -p MainPID --value")
    r = lab.play(
        "restore_map.yml",
        extra={"mapkeeper_maps_restore_backup": str(backup), "mapkeeper_maps_restore_confirm": "false"},
    )
    assert r.rc != 0 and "one robot at a time" in r.out
    both = lab.play(
        "restore_map.yml",
        limit="robot2",
        extra={
            "mapkeeper_maps_restore_backup": str(backup),
            "mapkeeper_maps_restore_version": "20260101_000000",
            "mapkeeper_maps_restore_confirm": "false",
        },
    )
    assert both.rc != 0 and "exactly one source" in both.out
    assert lab.out("robot2", "systemctl show rosorin-nav -p MainPID --value") == nav_pid


def test_failed_restore_keeps_the_kept_map_and_navigation(lab: LabControl, backup: Path) -> None:
    bad = lab.work / "bad" / "maps.tar"
    bad.parent.mkdir(parents=True)
    with tarfile.open(backup) as src, tarfile.open(bad, "w") as dst:
        flipped = False
        for member in src.getmembers():
            data = src.extractfile(member).read() if member.isfile() else None  # type: ignore[union-attr]
            if data is not None and not flipped and member.name.endswith(".posegraph"):
                data = bytes([data[0] ^ 0xFF]) + data[1:]  # same size, different bytes: a bad checksum
                flipped = True
            dst.addfile(member, io.BytesIO(data) if data is not None else None)
        assert flipped, "the bundle holds no pose graph to corrupt"
    kept = {n: lab.sha256("robot2", f"/home/lab2/maps/{n}") for n in ("room.posegraph", "room.data")}

    r = lab.play(
        "restore_map.yml",
        limit="robot2",
        extra={"mapkeeper_maps_restore_backup": str(bad), "mapkeeper_maps_restore_confirm": "false"},
    )
    assert r.rc != 0, r.out[-4000:]
    assert "Import the bundle" in r.out and "Start navigation and the supervisor again" in r.out
    assert {n: lab.sha256("robot2", f"/home/lab2/maps/{n}") for n in kept} == kept
    _units_active(lab, "robot2")
