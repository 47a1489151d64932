"""Reading the store's history: which versions exist, which one is kept, the next stamp and sequence number.

Read-only: nothing here writes. Manifests are immutable, so each is read once per process and cached by
(inode, mtime, size) of its file.
"""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

from mapkeeper.errors import StoreError
from mapkeeper.mapfolder import QUARANTINE, MapFolder
from mapkeeper.store._fs import utc_now
from mapkeeper.store.checkout import Pointer, read_current
from mapkeeper.store.version import MANIFEST, Version, read_manifest

__all__ = ["History"]


class History:
    """The versions in ``history/`` and the ``current`` pointer of one maps folder."""

    def __init__(self, folder: MapFolder) -> None:
        self.folder = folder
        self._manifests: dict[str, tuple[tuple[int, int, int], Version]] = {}

    def current_stamp(self) -> str | None:
        """The kept stamp ``.mapkeeper/current`` names, or None (no link, or not the store's own pointer).

        Only ``checkout/<stamp>`` (or the older ``../history/<stamp>``) resolving inside the store counts
        (issue 14.5).
        """
        return self.current_pointer().stamp

    def current_pointer(self) -> Pointer:
        """What ``.mapkeeper/current`` says (:class:`~mapkeeper.store.checkout.Pointer`)."""
        return read_current(self.folder)

    def version_dirs(self) -> list[Path]:
        """Every folder of ``history/`` that may be a version (not quarantine, not a temporary)."""
        d = self.folder.history_dir
        if not d.is_dir():
            return []
        return [p for p in d.iterdir() if not p.name.startswith(".") and p.name != QUARANTINE]

    def versions(self) -> list[Version]:
        """Every complete version in history (the kept one included, marked ``kept``), newest first."""
        kept = self.current_stamp()
        found: list[Version] = []
        for d in self.version_dirs():
            try:
                st = (d / MANIFEST).stat()
                ino = (st.st_ino, st.st_mtime_ns, st.st_size)
            except OSError:
                continue  # not a folder, or no manifest: not a complete version
            cached = self._manifests.get(d.name)
            if cached is None or cached[0] != ino:  # manifests are immutable: one read per version
                with contextlib.suppress(StoreError):
                    cached = (ino, read_manifest(d))
                    self._manifests[d.name] = cached
            if cached is not None and cached[0] == ino:
                v = cached[1]
                found.append(dataclasses.replace(v, kept=True) if d.name == kept else v)
        return sorted(found, key=lambda v: (v.seq, v.stamp), reverse=True)

    def kept_version(self) -> Version | None:
        """The version at the kept paths now, or None (no map installed yet, or files not yet adopted)."""
        stamp = self.current_stamp()
        if stamp is None:
            return None
        return next((v for v in self.versions() if v.stamp == stamp), None)

    def version(self, stamp: str) -> Version:
        """The version ``stamp``; StoreError listing the known stamps when there is none."""
        versions = self.versions()
        for v in versions:
            if v.stamp == stamp:
                return v
        known = ", ".join(v.stamp for v in versions[:12]) or "none"
        raise StoreError(f"no version {stamp!r} in history (known: {known})", path=self.folder.history_dir)

    def new_stamp(self) -> str:
        """A fresh UTC stamp, ``_2``, ``_3``... when one was already used this second (history or quarantine)."""
        base = utc_now().strftime("%Y%m%d_%H%M%S")
        stamp, n = base, 1
        while (self.folder.history_dir / stamp).exists() or (self.folder.quarantine_dir / stamp).exists():
            n += 1
            stamp = f"{base}_{n}"
        return stamp

    def next_seq(self) -> int:
        """The sequence number of the next version (order never comes from the clock)."""
        return max((v.seq for v in self.versions()), default=0) + 1
