"""The map store: the kept pose graph, its history, atomic saves, restore. It must never lose a map.

The robot's whole memory of its room is one slam_toolbox pose-graph pair
(``room.posegraph`` + ``room.data``, 4 to 14 MB). slam_toolbox writes that pair in
place with no temporary file and loads it by base name (``map_file_name`` /
``deserialize_map``), so the store keeps every version immutable and only ever
moves one pointer.

Layout of the maps directory (``maps.directory`` in the spec)::

    room.posegraph  -> .mapkeeper/current/room.posegraph     fixed relative symlinks: the paths
    room.data       -> .mapkeeper/current/room.data          slam_toolbox loads, never rewritten
    room_live.yaml  -> .mapkeeper/current/room_live.yaml     live image (localizer, keepout name)
    room_live.pgm   -> .mapkeeper/current/room_live.pgm      (and .png per maps.live_formats)
    room_20260928.*                                          the original: never touched
    room_live_keepout.yaml(.mapid), home_pose.json(.mapid)   map identity sidecars (see below)
    history/<stamp>/manifest.json + files                    immutable versions, newest N kept
    history/quarantine/<stamp>/REASON.txt + files            refused saves, newest N kept
    .mapkeeper/current -> checkout/<stamp>                   THE pointer: the kept version
    .mapkeeper/checkout/<stamp>/                             the kept version's own copy (not history's
                                                             inodes: a write through a kept name, even
                                                             as root, never reaches history; 10.9)
    .mapkeeper/objects/<sha256>                              content-addressed file bodies (0444)
    .mapkeeper/staging/<id>/                                 where serialize_map / save_map write
    .mapkeeper/lock                                          writer flock; holder's owner + pid inside
    .mapkeeper/supervisor.lock                               flock held for a supervisor's life (14.2)

Why an interruption at any instant leaves the old or the new complete pair:

* A save never writes near the kept paths. ``begin_save`` hands out a staging
  folder; slam_toolbox serializes into it, map_saver writes the image there.
* ``commit`` verifies the staged files (the guards; the live image made what
  navigation must load, see :mod:`.images`), hashes and fsyncs them, hard-links each
  into ``objects/<sha256>`` (an existing identical object is reused: ten saves of
  an unchanged 13.5 MB graph cost one copy in history), hard-links the objects into
  ``history/.tmp-<stamp>/`` with a manifest (fsynced) and renames that folder to
  ``history/<stamp>``. Meanwhile a worker copies the staged files into
  ``checkout/.tmp-*`` (flushed), renamed to ``checkout/<stamp>``. Then
  ``.mapkeeper/current`` is swapped to it with one ``rename(2)`` of a fresh symlink,
  and the directory fsynced. That rename is the commit point. Before it, ``current``
  names the old complete version; after it, the new one. The kept names go through
  ``current``, so ``room.posegraph`` and ``room.data`` always resolve into the same
  version: never a mix, never nothing.
* Only then is history rotated: the kept version plus the newest ``maps.history``
  others stay. A doomed folder is renamed to ``.del-*`` first, so no half version
  is ever visible; freeing its blocks and dropping unreferenced objects (link
  count 1) runs on a worker thread, off the save's critical path. The flush of
  the staged files also runs there, while ``commit`` checks the image and hashes.
* Whatever a killed writer left (staging folders, ``.tmp-*`` / ``.del-*`` folders,
  a complete version newer than ``current`` that never became kept) is cleaned
  up, or quarantined, by the next writer under the lock. A ``current`` that is
  lost or not the store's (deleted, dropped by a copy, pointing outside) makes the
  next writer keep the newest version of history that verifies (nothing is
  quarantined then); a kept copy written through is made again from history.

slam_toolbox reading through the symlinks just opens the path; the kernel
resolves the links. It resolves each file separately, so a pointer swap between
its open of ``.posegraph`` and of ``.data`` could hand it two versions: that is
why saves and restores take the store lock and restore refuses while
navigation runs. Stored files and the kept copy are read-only (0444), so a process
that still serializes to the kept base name (the seed's old supervisor did) fails
with a permission error; as root it would rewrite only the kept copy, which
``verify`` names and the next writer puts back.

Stamps are UTC (``YYYYmmdd_HHMMSS``, ``_2``... within one second); order comes
from each manifest's ``seq``, never from the clock. Run as root (a playbook,
``sudo mapkeeper maps restore``), the store hands what it made to the owner of
the maps folder, so the supervisor can still rotate it.

A map identity (``<first map name>@<sha256[:12] of its graph>``) is recorded in
every manifest; each save inherits it, a remap makes a new one. A keepout mask or
home pose carries the identity it was made for in a ``<file>.mapid`` sidecar;
:meth:`MapStore.check_identity` refuses one made for another map (another frame).
"""

from __future__ import annotations

from mapkeeper.store._fs import StoreDiskFull, StoreNotWritable, SupervisorRunning
from mapkeeper.store.bundle import (
    BundleIndex,
    ExportResult,
    ImportResult,
    export_store,
    import_bundle,
    unpack_for_reading,
)
from mapkeeper.store.core import (
    GuardRefused,
    IdentityMismatch,
    MapStore,
    RemapResult,
    RestoreResult,
    SaveTransaction,
)
from mapkeeper.store.quarantine import Quarantined
from mapkeeper.store.version import FileEntry, Problem, Version

__all__ = [
    "BundleIndex",
    "ExportResult",
    "FileEntry",
    "GuardRefused",
    "IdentityMismatch",
    "ImportResult",
    "MapStore",
    "Problem",
    "Quarantined",
    "RemapResult",
    "RestoreResult",
    "SaveTransaction",
    "StoreDiskFull",
    "StoreNotWritable",
    "SupervisorRunning",
    "Version",
    "export_store",
    "import_bundle",
    "unpack_for_reading",
]
