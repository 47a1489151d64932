"""The report's HTML: self-contained (a strict CSP, nothing external, pictures inlined), escaped, complete."""

from __future__ import annotations

import base64
import hashlib
import io
import re
from html.parser import HTMLParser
from pathlib import Path

from PIL import Image

from mapkeeper.report import collect, render_html
from mapkeeper.report.page import CSS
from mapkeeper.report.pictures import Painter
from tests.report.conftest import History


class Page(HTMLParser):
    """Every start tag with its attributes, in document order, and the text of <style>."""

    def __init__(self, text: str) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.style = ""
        self._in_style = False
        self.text: list[str] = []
        self.feed(text)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, {k: v or "" for k, v in attrs}))
        self._in_style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        self._in_style = False

    def handle_data(self, data: str) -> None:
        if self._in_style:
            self.style += data
        self.text.append(data)

    def all(self, tag: str, cls: str | None = None) -> list[dict[str, str]]:
        return [a for t, a in self.tags if t == tag and (cls is None or cls in a.get("class", "").split())]


def page_of(history: History) -> tuple[str, Page]:
    r = collect(history.store, robot="rosorin")
    html = render_html(r, history.store.root, title="rosorin: map history")
    return html, Page(html)


def test_a_strict_policy_first_and_nothing_that_loads(history: History) -> None:
    _, page = page_of(history)
    first_tags = [t for t, _ in page.tags[:4]]
    assert first_tags[:3] == ["html", "head", "meta"] and page.tags[3][1].get("http-equiv") == "Content-Security-Policy"
    policy = page.tags[3][1]["content"]
    digest = base64.b64encode(hashlib.sha256(page.style.encode()).digest()).decode()
    assert page.style == CSS
    assert policy.startswith("default-src 'none'; img-src data:; ")
    assert f"style-src 'sha256-{digest}'" in policy and "script-src" not in policy and "unsafe" not in policy
    assert not page.all("script") and not page.all("link") and not page.all("iframe") and not page.all("object")
    for tag, attrs in page.tags:
        for name in ("src", "href", "srcset", "poster", "data", "action"):
            value = attrs.get(name)
            if value is not None:
                assert value.startswith(("data:image/png;base64,", "#")), (tag, name, value[:60])
        assert "style" not in attrs, f"<{tag} style=...> would need 'unsafe-inline'"
    assert not re.search(r"url\(|@import|@font-face", CSS)


def test_a_thumbnail_per_version_and_per_refused_save(history: History) -> None:
    _, page = page_of(history)
    versions = page.all("article", "version")
    assert [a["data-stamp"] for a in versions] == [v.stamp for v in history.store.versions()]
    assert [int(a["data-seq"]) for a in versions] == sorted((int(a["data-seq"]) for a in versions), reverse=True)
    thumbs = page.all("img", "thumb")
    assert len(thumbs) == len(versions) + 2  # each version, and the refused save beside the kept one it faced
    for img in thumbs:
        png = base64.b64decode(img["src"].split(",", 1)[1])
        with Image.open(io.BytesIO(png)) as im:
            assert im.format == "PNG" and im.size == (int(img["width"]), int(img["height"]))
            assert max(im.size) <= 360
    [pair] = page.all("article", "quarantined")
    assert pair["data-stamp"] == history.store.quarantined()[0].stamp
    assert "refused: graph grew too much" in "".join(page.text)


def test_the_plot_marks_every_version_the_remap_and_the_refusal(history: History) -> None:
    _, page = page_of(history)
    assert len(page.all("svg")) >= 1 and page.all("svg")[0]["id"] == "growth-plot"
    circles = page.all("circle", "version")
    assert sorted(c["data-stamp"] for c in circles) == sorted(v.stamp for v in history.store.versions())
    assert [g["data-stamp"] for g in page.all("g", "remap")] == [history.remap.stamp]
    assert [g["data-stamp"] for g in page.all("g", "refused")] == [history.store.quarantined()[0].stamp]
    kept = page.all("circle", "kept")
    assert [c["data-stamp"] for c in kept] == [history.saves[-1].stamp]


def test_stale_pieces_are_named_in_red(history: History) -> None:
    html, page = page_of(history)
    assert len(page.all("li", "stale-piece")) == 2
    section = html.split('<section id="stale">', 1)[1].split("</section>", 1)[0]
    assert "room_live_keepout.yaml" in section and "home_pose.json" in section
    assert f"made for {history.first.identity}, but the kept map is {history.remap.identity}" in section
    assert ".stale li { color: var(--bad)" in CSS


def test_pieces_are_drawn_only_on_versions_of_their_map(history: History) -> None:
    r = collect(history.store, robot="rosorin")
    painter = Painter(history.store.root, r.pieces)
    by_stamp = {v.stamp: v for v in r.versions}
    first, remap = by_stamp[history.first.stamp], by_stamp[history.remap.stamp]
    assert painter.overlays(first.identity, first.kept) == ("keepout", "home")
    assert painter.overlays(remap.identity, remap.kept) == ("last",)
    a = painter.picture(first.path / "room_live.yaml", ("keepout", "home"))
    b = painter.picture(by_stamp[history.saves[0].stamp].path / "room_live.yaml", ("keepout", "home"))
    assert a is b, "versions linking the same image get the one picture"
    assert a.drawn == ("keepout", "home") and a.png != painter.picture(first.path / "room_live.yaml", ()).png


def test_store_text_is_escaped(history: History) -> None:
    q = history.store.quarantine_dir / "20300101_000000"
    q.mkdir()
    (q / "REASON.txt").write_text(
        'image does not load: <img src="http://192.0.2.1/x.png"><script>alert(1)</script>\n', encoding="utf-8"
    )
    html, page = page_of(history)
    assert "<script>" not in html and 'src="http://' not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert not page.all("script") and all(i["src"].startswith("data:") for i in page.all("img"))


def test_an_empty_store_and_a_mask_that_does_not_load(tmp_path: Path) -> None:
    from tests.store.storekit import make_store

    maps = tmp_path / "maps"
    maps.mkdir()
    (maps / "room_live_keepout.yaml").write_text("image: missing.pgm\n", encoding="utf-8")
    store = make_store(maps)
    r = collect(store, robot="r1")
    html = render_html(r, maps, title="r1")
    assert "no versions yet" in html and "no save was refused" in html
    assert "the keepout mask does not load" in html
    assert "no map identity to check against: room_live_keepout.yaml (keepout mask)" in html
