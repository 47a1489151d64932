"""Making a report end to end: from a robot's maps folder or from a backup bundle, to data and a page.

A bundle is unpacked into a fresh temporary folder (``$TMPDIR``), checked there as `maps import` checks
it (:func:`mapkeeper.store.unpack_for_reading`), read through a :class:`MapStore` on that folder and
removed again, whatever happens: nothing is extracted anywhere else and nothing is restored.
"""

from __future__ import annotations

import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from mapkeeper.report import Report, collect, paint, render_html
from mapkeeper.report.page import render_page
from mapkeeper.store import MapStore, unpack_for_reading

__all__ = ["Made", "from_bundle", "from_store"]


@dataclass(frozen=True)
class Made:
    """A report's data and, when asked for, its page."""

    report: Report
    html: str | None


def _title(robot: str, bundle: bool) -> str:
    return f"{robot}: map history" + (" (backup bundle)" if bundle else "")


def from_store(store: MapStore, *, robot: str, page: bool) -> Made:
    """The report of a live maps folder (``page``: also render the HTML with its pictures).

    With a page, ``verify`` (hashing every file: hashlib releases the GIL) runs on a worker thread while
    the pictures are drawn (numpy releases it too): on a robot's two or four cores the page costs about
    the larger of the two instead of their sum.
    """
    if not page:
        return Made(collect(store, robot=robot), None)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="mapkeeper-verify") as pool:
        verifying = pool.submit(store.verify)
        pics, notes = paint(collect(store, robot=robot, verified=[]), store.root)
        report = collect(store, robot=robot, verified=verifying.result())
    return Made(report, render_page(report, pics.get, title=_title(robot, False), notes=notes))


def from_bundle(bundle: Path, like: MapStore, *, robot: str, page: bool) -> Made:
    """The report of a backup bundle, read with the names of the store ``like`` (the robot's spec)."""
    with tempfile.TemporaryDirectory(prefix="mapkeeper-report-") as tmp:
        root = Path(tmp)
        index = unpack_for_reading(bundle, root)
        store = MapStore(
            root,
            kept=like.kept,
            live=like.live,
            original=like.original,
            history=like.history,
            guard=like.guard,
            live_formats=like.live_formats,
            home_pose=like.folder.home_pose,
            last_pose=like.folder.last_pose,
        )
        try:
            report = collect(store, robot=robot, bundle=index)
            html = render_html(report, root, title=_title(robot, True)) if page else None
        finally:
            store.close()
    return Made(report, html)
