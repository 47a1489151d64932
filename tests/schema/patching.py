"""Specs for tests: the seed spec with a patch merged in (tiny inline fixtures instead of copies)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from mapkeeper.schema import LoadedSpec, parse_spec
from tests.helpers import REPO

SEED_SPEC = REPO / "specs" / "rosorin.yaml"

__all__ = ["SEED_SPEC", "deep_merge", "load_patched", "merged_spec", "patched_spec_text"]


def deep_merge(base: Any, patch: Any) -> Any:
    """``patch`` merged into ``base`` (mappings merge key by key; ``null`` in the patch deletes a key)."""
    if isinstance(base, dict) and isinstance(patch, dict):
        out = dict(base)
        for k, v in patch.items():
            if v is None:
                out.pop(k, None)
            else:
                out[k] = deep_merge(base.get(k), v)
        return out
    return patch


def patched_spec_text(patch: dict[str, Any]) -> str:
    """The seed spec with ``patch`` merged in, as YAML text."""
    data = yaml.safe_load(SEED_SPEC.read_text(encoding="utf-8"))
    return yaml.safe_dump(deep_merge(data, patch), sort_keys=False)


def load_patched(patch: dict[str, Any], path: Path = Path("robot.yaml")) -> LoadedSpec:
    """Validate the patched seed spec as if read from ``path`` (SpecError when invalid)."""
    return parse_spec(patched_spec_text(patch), path)


def merged_spec(fragment: dict[str, Any]) -> dict[str, Any]:
    """The seed spec with the fragment merged in as the import's header says: frames and lidar merge,
    slam.overrides and slam.kept_map_parameters are replaced, start_order is taken when given."""
    data: dict[str, Any] = yaml.safe_load(SEED_SPEC.read_text(encoding="utf-8"))
    data["frames"].update(fragment["frames"])
    data["lidar"].update(fragment["lidar"])
    slam = fragment["slam"]
    data["slam"]["overrides"] = slam["overrides"]
    data["slam"]["kept_map_parameters"] = slam["kept_map_parameters"]
    if "start_order" in slam:
        data["slam"]["start_order"] = slam["start_order"]
    return data


def seed_slam_block() -> tuple[dict[str, Any], list[str]]:
    """The seed report's slam.yaml block as a flat mapping + its raw parameter lines.

    The report's text lost the block's indentation; parameter lines are ``name: value  # comment``.
    """
    from tests.helpers import shared_path

    lines = shared_path("seed/slam-and-map-keeping.txt").read_text(encoding="utf-8").splitlines()
    start = lines.index("slam_toolbox:")
    assert lines[start + 1] == "ros__parameters:"
    body: list[str] = []
    for line in lines[start + 2 :]:
        if line.startswith("#") or not line.strip():
            continue
        if ":" not in line or " " in line.split(":", 1)[0]:
            break  # the prose after the block
        body.append(line)
    params = yaml.safe_load("\n".join(body))
    assert isinstance(params, dict)
    assert len(params) == len(body), "a parameter appears twice in the seed block"
    return params, body


def seed_slam_yaml() -> str:
    """The seed's slam.yaml as a file on the robot would hold it (indentation restored)."""
    _, body = seed_slam_block()
    return "slam_toolbox:\n  ros__parameters:\n" + "".join(f"    {line}\n" for line in body)
