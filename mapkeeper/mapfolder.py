"""The one owner of the maps folder's names: which file is called what, and why.

Everything that names a file in the maps folder (the store, render and the nav launch template, the
keepout tools, the supervisor and the mapper) asks this module; nothing else spells a suffix or a
naming rule. It imports nothing heavy (no numpy, no pydantic), so the schema, render, maps, store and
components can all import it, and ``mapkeeper validate`` pays nothing for it.

The rules, and where they come from:

* A pose graph is ``<base>.posegraph`` + ``<base>.data``: slam_toolbox's serialize_map / deserialize_map
  append these to the file name they are given (slam_toolbox 2.6.10
  include/slam_toolbox/serialization.hpp:44-45 and :60-69).
* The keepout mask of a map ``<name>.yaml`` is ``<name>_keepout.yaml`` beside it: the robot's navigation
  looks for it next to the live image (the seed, chapter "keepout": ``room_live_keepout.yaml``).
* An identity sidecar is ``<file>.mapid`` (see :mod:`mapkeeper.store`).
* The store's own folders: ``history/`` (versions), ``history/quarantine/`` and ``.mapkeeper/``
  (``current``, ``checkout/``, ``objects/``, ``staging/``, ``lock``, ``supervisor.lock``,
  ``replaced/``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from mapkeeper.errors import StoreError

__all__ = [
    "GRAPH_SUFFIXES",
    "HISTORY",
    "IDENTITY_SUFFIX",
    "IMAGE_FORMATS",
    "KEEPOUT_SUFFIX",
    "META",
    "QUARANTINE",
    "MapFolder",
    "MapsNames",
    "graph_files",
    "keepout_mask_name",
]

GRAPH_SUFFIXES = (".posegraph", ".data")
"""What serialize_map appends to its file name, in the order it writes them (serialization.hpp:44-45)."""
KEEPOUT_SUFFIX = "_keepout"
"""``<map>.yaml`` -> ``<map>_keepout.yaml``: the mask navigation serves with that map."""
IMAGE_FORMATS = ("pgm", "png")
"""The image formats a live image may have (map_saver writes pgm; the seed's localizer needs png)."""
IDENTITY_SUFFIX = ".mapid"
META = ".mapkeeper"
HISTORY = "history"
QUARANTINE = "quarantine"


def graph_files(base: str) -> tuple[str, str]:
    """``(<base>.posegraph, <base>.data)`` for a graph base name or path string (no extension)."""
    return base + GRAPH_SUFFIXES[0], base + GRAPH_SUFFIXES[1]


def keepout_mask_name(map_name: str) -> str:
    """The mask file name of a map: ``room_live.yaml`` (or ``room_live``) -> ``room_live_keepout.yaml``."""
    stem = map_name[: -len(".yaml")] if map_name.endswith(".yaml") else map_name
    return f"{stem}{KEEPOUT_SUFFIX}.yaml"


class MapsNames(Protocol):
    """The name fields of the spec's ``maps`` section (schema.models.Maps has them)."""

    @property
    def directory(self) -> str: ...
    @property
    def kept(self) -> str: ...
    @property
    def live(self) -> str: ...
    @property
    def original(self) -> str: ...
    @property
    def last_pose(self) -> str: ...
    @property
    def home_pose(self) -> str: ...


@dataclass(frozen=True)
class MapFolder:
    """The maps folder of one robot and every name in it (see the module docstring for the rules)."""

    root: Path
    original: str
    kept: str = "room"
    live: str = "room_live"
    last_pose: str = "last_pose.json"
    home_pose: str = "home_pose.json"

    @classmethod
    def from_maps(cls, maps: MapsNames, root: Path | None = None) -> MapFolder:
        """The folder a spec's ``maps`` section describes (``root`` overrides ``maps.directory``)."""
        return cls(
            Path(maps.directory) if root is None else Path(root),
            kept=maps.kept,
            live=maps.live,
            original=maps.original,
            last_pose=maps.last_pose,
            home_pose=maps.home_pose,
        )

    # --------------------------------------------------------------------------- names (strings)
    @property
    def graph_names(self) -> tuple[str, str]:
        """``(<kept>.posegraph, <kept>.data)``: the kept pair slam_toolbox loads."""
        return graph_files(self.kept)

    @property
    def original_graph_names(self) -> tuple[str, str]:
        """``(<original>.posegraph, <original>.data)``: the first map, never touched."""
        return graph_files(self.original)

    @property
    def live_yaml_name(self) -> str:
        """``<live>.yaml``: the live image's YAML (the localizer's map, the keepout mask's name source)."""
        return f"{self.live}.yaml"

    @property
    def live_names(self) -> tuple[str, ...]:
        """``<live>.yaml`` and every image format the live image may have."""
        return (self.live_yaml_name, *(f"{self.live}.{f}" for f in IMAGE_FORMATS))

    @property
    def managed_names(self) -> tuple[str, ...]:
        """The names at the folder's top that the store links into the kept version."""
        return (*self.graph_names, *self.live_names)

    @property
    def keepout_mask_name(self) -> str:
        """``<live>_keepout.yaml``: the mask navigation serves beside the live image."""
        return keepout_mask_name(self.live)

    # ----------------------------------------------------------------------------- paths
    @property
    def kept_base(self) -> Path:
        """``<root>/<kept>``: the graph base path deserialize_map and map_file_name take."""
        return self.root / self.kept

    @property
    def kept_paths(self) -> tuple[Path, Path]:
        """The two files slam_toolbox loads (``map_file_name: <root>/<kept>``)."""
        a, b = self.graph_names
        return self.root / a, self.root / b

    @property
    def keepout_mask(self) -> Path:
        """``<root>/<live>_keepout.yaml``."""
        return self.root / self.keepout_mask_name

    @property
    def last_pose_path(self) -> Path:
        """Where the supervisor remembers the last confirmed pose."""
        return self.root / self.last_pose

    @property
    def home_pose_path(self) -> Path:
        """The home pose, set by hand."""
        return self.root / self.home_pose

    @staticmethod
    def identity_file(path: Path) -> Path:
        """The identity sidecar of a mask or pose file: ``<file>.mapid``."""
        return path.with_name(path.name + IDENTITY_SUFFIX)

    @property
    def meta(self) -> Path:
        """``.mapkeeper/``: the store's private folder."""
        return self.root / META

    @property
    def objects(self) -> Path:
        """Content-addressed file bodies, ``.mapkeeper/objects/<sha256>``."""
        return self.meta / "objects"

    @property
    def staging(self) -> Path:
        """Where saves are written before they are verified."""
        return self.meta / "staging"

    @property
    def current(self) -> Path:
        """THE pointer: ``.mapkeeper/current -> checkout/<stamp>``, the kept copy of ``history/<stamp>``."""
        return self.meta / "current"

    @property
    def checkout_dir(self) -> Path:
        """``.mapkeeper/checkout/<stamp>/``: the kept version's files as copies of their own (never history's)."""
        return self.meta / "checkout"

    @property
    def lock_file(self) -> Path:
        """The store lock (flock), held by one writer for one operation."""
        return self.meta / "lock"

    @property
    def supervisor_lock_file(self) -> Path:
        """The supervisor's lock (flock), held for the supervisor process's whole life."""
        return self.meta / "supervisor.lock"

    @property
    def replaced(self) -> Path:
        """Where a foreign file at a managed name is kept before it is replaced."""
        return self.meta / "replaced"

    @property
    def history_dir(self) -> Path:
        """``history/``: one folder per version."""
        return self.root / HISTORY

    @property
    def quarantine_dir(self) -> Path:
        """``history/quarantine/``: refused saves and interrupted versions."""
        return self.history_dir / QUARANTINE

    def current_link(self, name: str) -> str:
        """The relative link target of a managed name: ``.mapkeeper/current/<name>``."""
        return f"{META}/current/{name}"

    # ---------------------------------------------------------------------------- checks
    def require(self) -> Path:
        """The root, or StoreError when the folder does not exist (the one place that says so)."""
        if not self.root.is_dir():
            raise StoreError("the maps directory does not exist (maps.directory in the spec)", path=self.root)
        return self.root

    def to_json(self) -> dict[str, object]:
        """The folder's names as plain data, for render's context and the resolved spec the playbooks read."""
        return {
            "directory": str(self.root),
            "kept_graph": list(self.graph_names),
            "original_graph": list(self.original_graph_names),
            "live_yaml": self.live_yaml_name,
            "live_images": [f"{self.live}.{f}" for f in IMAGE_FORMATS],
            "keepout_mask": self.keepout_mask_name,
            "keepout_stem": self.keepout_mask_name[: -len(".yaml")],
            "last_pose": self.last_pose,
            "home_pose": self.home_pose,
            "history": HISTORY,
        }
