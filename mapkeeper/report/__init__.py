"""`mapkeeper maps report`: a robot's map history as one self-contained HTML page (and as JSON).

Why a package of its own: the report only reads. It sees the store through :class:`MapStore`'s public
read API (versions, verify, identities, quarantine, lock holder) and draws with the picture
`mapkeeper map show` makes (:func:`mapkeeper.maps.preview.render_map`), so neither the store nor the
map code learns about HTML, and the CLI's `maps` group stays a thin dispatcher.

Rooms: :mod:`.data` (what the report says, the ``--json`` document), :mod:`.pictures` (thumbnails, each
distinct picture made once), :mod:`.plot` (the inline SVG of graph size over time) and :mod:`.page`
(the HTML and its Content-Security-Policy). A backup bundle is read through
:func:`mapkeeper.store.unpack_for_reading`: unpacked into a temporary folder and checked exactly as
`maps import` checks it, never restored.
"""

from __future__ import annotations

from pathlib import Path

from mapkeeper.report.data import FORMAT, Piece, QuarantineEntry, Report, StoreState, VersionEntry, collect
from mapkeeper.report.page import content_security_policy, render_page
from mapkeeper.report.pictures import Painter, Picture

__all__ = [
    "FORMAT",
    "Picture",
    "Piece",
    "QuarantineEntry",
    "Report",
    "StoreState",
    "VersionEntry",
    "collect",
    "content_security_policy",
    "paint",
    "pictures_of",
    "render_html",
]


def pictures_of(report: Report, painter: Painter) -> dict[str, Picture]:
    """Every thumbnail of the report: by version stamp, and ``q:<stamp>`` for a refused save.

    A refused save would have continued the map it was weighed against, so it is drawn with that
    version's pieces; one that started a new identity (a remap) gets none.
    """
    pics: dict[str, Picture] = {}
    for v in report.versions:
        if v.image is not None:
            pics[v.stamp] = painter.picture(v.path / v.image, painter.overlays(v.identity, v.kept))
    for q in report.quarantine:
        if q.image is None:
            continue
        base = report.version(q.would_replace)
        continues = base is not None and q.why not in ("remap", "first map")
        overlays = painter.overlays(base.identity, base.kept) if continues and base is not None else ()
        pics[f"q:{q.stamp}"] = painter.picture(q.path / q.image, overlays)
    return pics


def paint(report: Report, root: Path) -> tuple[dict[str, Picture], list[str]]:
    """Every thumbnail of the report (:func:`pictures_of`) and the notes about the pieces (a mask that does
    not load); the keepout mask is read from the maps folder ``root``."""
    painter = Painter(root, report.pieces)
    return pictures_of(report, painter), ([painter.mask_error] if painter.mask_error else [])


def render_html(report: Report, root: Path, *, title: str) -> str:
    """The report's HTML page with its pictures (see :func:`paint`)."""
    pics, notes = paint(report, root)
    return render_page(report, pics.get, title=title, notes=notes)
