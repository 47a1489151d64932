"""The report as one self-contained HTML file: no network, no script, no external font, pictures inlined.

The page is static HTML5 with one stylesheet and inline SVG. Its Content-Security-Policy (a ``<meta>``
before anything that could load) allows exactly that stylesheet (by its sha256) and ``data:`` images:
``default-src 'none'`` forbids every fetch, script, font, frame and connection, so a page that was
tampered with to load something is refused by the browser, and opening it offline loses nothing.
Every text from the store is escaped (a note or a refusal's detail is data, never markup).
"""

from __future__ import annotations

import base64
import hashlib
from collections.abc import Callable, Iterable
from html import escape

from mapkeeper.report.data import Piece, QuarantineEntry, Report, StoreState, VersionEntry
from mapkeeper.report.pictures import Picture
from mapkeeper.report.plot import graph_plot

__all__ = ["CSS", "content_security_policy", "render_page"]

CSS = """
:root { --ink: #1c2430; --muted: #5b6675; --line: #d8dee6; --card: #ffffff; --bg: #f3f5f8;
  --ok: #16794c; --bad: #b42318; --warn: #9a5b00; --accent: #1f5fbf; }
* { box-sizing: border-box; }
body { margin: 0; background: var(--bg); color: var(--ink);
  font: 15px/1.45 system-ui, -apple-system, "Segoe UI", "DejaVu Sans", Roboto, Helvetica, Arial, sans-serif; }
main { max-width: 1180px; margin: 0 auto; padding: 24px 28px 48px; }
h1 { font-size: 26px; margin: 0 0 4px; }
h2 { font-size: 19px; margin: 32px 0 12px; padding-bottom: 6px; border-bottom: 2px solid var(--line); }
h3 { font-size: 16px; margin: 0 0 6px; }
.sub { color: var(--muted); margin: 0 0 18px; }
code, .mono { font-family: "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 13px; }
.cards { display: grid; grid-template-columns: repeat(auto-fit, minmax(165px, 1fr)); gap: 12px; }
.card { background: var(--card); border: 1px solid var(--line); border-radius: 8px; padding: 12px 14px; }
.card .k { color: var(--muted); font-size: 12px; text-transform: uppercase; letter-spacing: .04em; }
.card .v { font-size: 15px; font-weight: 600; overflow-wrap: anywhere; }
.card .n { color: var(--muted); font-size: 13px; overflow-wrap: anywhere; }
.ok { color: var(--ok); } .bad { color: var(--bad); } .warn { color: var(--warn); }
.badge { display: inline-block; border-radius: 999px; padding: 1px 9px; font-size: 12px; font-weight: 600;
  border: 1px solid currentColor; margin-left: 6px; vertical-align: 2px; }
.badge.kept { color: var(--accent); } .badge.ok { color: var(--ok); } .badge.bad { color: var(--bad); }
.badge.remap { color: #7a3fb5; }
.stale { background: #fdecea; border: 1px solid #f5b5ae; border-radius: 8px; padding: 10px 14px; }
.stale li { color: var(--bad); margin: 4px 0; }
.stale strong { color: var(--bad); }
.fine { color: var(--ok); }
.plot { background: var(--card); border: 1px solid var(--line); border-radius: 8px; padding: 8px; }
#growth-plot { width: 100%; height: auto; display: block; }
#growth-plot .grid { stroke: #e6eaef; stroke-width: 1; }
#growth-plot .tick, #growth-plot .axis, #growth-plot .legend { font-size: 11px; fill: var(--muted); }
#growth-plot .axis { font-size: 12px; }
#growth-plot .remap-label { font-size: 11px; font-weight: 600; }
#growth-plot .line { stroke-width: 2; }
#growth-plot .version { stroke: #fff; stroke-width: 1.5; }
#growth-plot .version.kept { stroke: var(--ink); stroke-width: 2; }
#growth-plot .refused line { stroke: var(--bad); stroke-width: 2.5; }
.plot-legend { display: flex; flex-wrap: wrap; gap: 4px 18px; color: var(--muted); font-size: 12px;
  padding: 2px 8px 4px; }
.plot-legend .mark { vertical-align: -1px; margin-right: 5px; }
.plot-legend .kept-mark { stroke: var(--ink); stroke-width: 2; }
.plot-legend .remap-mark { stroke: #7a3fb5; stroke-width: 2; stroke-dasharray: 3 2; }
.plot-legend .refused-mark line { stroke: var(--bad); stroke-width: 2.5; }
.row { display: grid; grid-template-columns: 380px 1fr; gap: 18px; background: var(--card);
  border: 1px solid var(--line); border-radius: 8px; padding: 14px; margin-bottom: 14px; }
.row.kept { border: 2px solid var(--accent); }
.pic { display: flex; flex-direction: column; align-items: center; justify-content: flex-start; gap: 4px; }
.thumb { max-width: 360px; height: auto; border: 1px solid var(--line); background: #cdcdcd;
  image-rendering: pixelated; }
.thumb.none { width: 360px; height: 160px; display: flex; align-items: center; justify-content: center;
  color: var(--muted); background: #eef1f4; padding: 12px; text-align: center; font-size: 13px; }
.drawn { color: var(--muted); font-size: 12px; text-align: center; }
table.facts { border-collapse: collapse; width: 100%; }
table.facts th { text-align: left; color: var(--muted); font-weight: 500; padding: 3px 12px 3px 0;
  width: 190px; vertical-align: top; font-size: 13px; }
table.facts td { padding: 3px 0; vertical-align: top; overflow-wrap: anywhere; }
.grow { font-weight: 600; }
.pair { display: grid; grid-template-columns: 1fr 1fr; gap: 8px 20px; background: var(--card);
  border: 1px solid var(--line); border-left: 5px solid var(--bad); border-radius: 8px; padding: 14px;
  margin-bottom: 14px; }
.pair > header { grid-column: 1 / -1; }
.pair > .side { min-width: 0; }
.pair > .would-replace { border-left: 1px dashed var(--line); padding-left: 20px; }
.reason { color: var(--bad); font-weight: 700; font-size: 16px; }
.detail { margin: 4px 0 8px; }
.legend-line { color: var(--muted); font-size: 13px; margin: 6px 0 0; }
.swatch { display: inline-block; width: 11px; height: 11px; border-radius: 2px; vertical-align: -1px;
  margin: 0 4px 0 10px; }
.sw-keepout { background: #e88a8a; } .sw-loose { background: #ffd08a; } .sw-home { background: #00a000; }
.sw-last { background: #005aff; }
footer { color: var(--muted); font-size: 12px; margin-top: 32px; }
@media (max-width: 820px) { .row, .pair { grid-template-columns: 1fr; } }
@media print { body { background: #fff; } .row, .pair, .card, .plot { break-inside: avoid; } }
"""


def content_security_policy(css: str = CSS) -> str:
    """The page's policy: nothing may load but its own stylesheet (by hash) and ``data:`` images."""
    digest = base64.b64encode(hashlib.sha256(css.encode("utf-8")).digest()).decode("ascii")
    return (
        f"default-src 'none'; img-src data:; style-src 'sha256-{digest}'; "
        "base-uri 'none'; form-action 'none'; frame-src 'none'; object-src 'none'"
    )


def _size(n: int | None) -> str:
    """Bytes for people: kB below a megabyte, MB above (decimal units, as `maps list`)."""
    if n is None:
        return "–"
    return f"{n / 1e3:.1f} kB" if abs(n) < 1e6 else f"{n / 1e6:.2f} MB"


def _signed(n: int | None, base: int | None = None) -> str:
    if n is None:
        return "–"
    pct = f" ({100 * n / base:+.0f} %)" if base else ""
    return ("+" if n >= 0 else "-") + _size(abs(n)) + pct


def _facts(rows: Iterable[tuple[str, str]]) -> str:
    """A two-column table; values are already escaped HTML."""
    return '<table class="facts">' + "".join(f"<tr><th>{escape(k)}</th><td>{v}</td></tr>" for k, v in rows) + "</table>"


def _thumb(pic: Picture | None, alt: str, missing: str) -> str:
    if pic is None or pic.error or not pic.png:
        text = pic.error if pic is not None and pic.error else missing
        return f'<div class="pic"><div class="thumb none">{escape(text)}</div></div>'
    names = {"keepout": "keepout mask", "home": "home pose", "last": "last pose"}
    drawn = ", ".join(names[k] for k in pic.drawn) or "no keepout mask or pose made for this map"
    return (
        f'<div class="pic"><img class="thumb" src="{pic.data_uri()}" width="{pic.width}" height="{pic.height}" '
        f'alt="{escape(alt)}"><div class="drawn">drawn: {escape(drawn)}</div></div>'
    )


def _supervisor_line(s: StoreState) -> str:
    if s.source == "bundle":
        return "not known (a bundle)"
    return "running" if s.supervisor else "none running"


def _state(report: Report) -> str:
    s = report.state
    verify = (
        '<span class="ok">ok</span>' if s.verify_ok else f'<span class="bad">{len(s.verify_problems)} problem(s)</span>'
    )
    disk = "not known (a bundle)" if s.free_bytes is None else f"{s.free_bytes / 1e9:.2f} GB free"
    disk_note = "" if s.total_bytes is None else f"of {s.total_bytes / 1e9:.1f} GB on the maps filesystem"
    cards = [
        ("kept version", escape(s.kept or "none"), escape(s.identity or "no map installed")),
        ("verify", verify, escape(s.verify_how)),
        ("free disk", escape(disk), escape(disk_note)),
        ("store lock", escape(s.lock_holder or "free"), escape(s.lock_note)),
        ("supervisor", escape(_supervisor_line(s)), escape(s.supervisor or "")),
        ("history", f"{len(report.versions)} version(s)", f"{len(report.quarantine)} refused save(s) in quarantine"),
    ]
    out = ['<section id="state"><div class="cards">']
    for k, v, n in cards:
        out.append(
            f'<div class="card"><div class="k">{escape(k)}</div><div class="v">{v}</div><div class="n">{n}</div></div>'
        )
    out.append("</div>")
    if s.verify_problems:
        out.append(
            '<ul class="problems bad">'
            + "".join(f"<li><code>{escape(p)}</code></li>" for p in s.verify_problems)
            + "</ul>"
        )
    if s.legacy_files:
        out.append(f'<p class="warn">not managed by the store yet: {escape(", ".join(s.legacy_files))}</p>')
    out.append("</section>")
    return "".join(out)


def _stale(report: Report, notes: Iterable[str]) -> str:
    out = ['<section id="stale"><h2>Keepout mask and poses</h2>']
    out += [f'<p class="warn">{escape(n)}</p>' for n in notes]
    kept = report.state.identity
    if report.stale:
        out.append('<div class="stale"><ul>')
        for p in report.stale:
            made = f"made for {p.identity}" if p.identity else "carries no map identity"
            out.append(
                f'<li class="stale-piece"><strong>{escape(p.name)}</strong> ({escape(_kind(p))}) {escape(made)}, '
                f"but the kept map is {escape(kept or 'none')}: it would sit in the wrong place. "
                f"{escape(_fix(p))}</li>"
            )
        out.append("</ul></div>")
    fine = [p for p in report.pieces if not p.stale and p.identity is not None and p.identity == kept]
    unknown = [p for p in report.pieces if not p.stale and p not in fine]
    if fine:
        names = ", ".join(f"{p.name} ({_kind(p)})" for p in fine)
        out.append(f'<p class="fine">made for the kept map: {escape(names)}</p>')
    if unknown:
        names = ", ".join(f"{p.name} ({_kind(p)})" for p in unknown)
        out.append(f'<p class="warn">no map identity to check against: {escape(names)}</p>')
    if not report.pieces:
        out.append('<p class="sub">no keepout mask, home pose or last pose in the maps folder</p>')
    out.append("</section>")
    return "".join(out)


def _kind(p: Piece) -> str:
    return {"keepout": "keepout mask", "home": "home pose", "last": "last pose"}[p.kind]


def _fix(p: Piece) -> str:
    return {
        "keepout": "Make a new mask: mapkeeper keepout make, then mapkeeper maps stamp.",
        "home": "Set home again on the kept map, then mapkeeper maps stamp.",
        "last": "The supervisor does not start from it; it is rewritten once the pose is confirmed.",
    }[p.kind]


def _version(v: VersionEntry, pic: Picture | None, report: Report) -> str:
    badges = ""
    if v.kept:
        badges += '<span class="badge kept">kept</span>'
    badges += '<span class="badge ok">verified</span>' if v.verified else '<span class="badge bad">NOT verified</span>'
    if v.new_identity:
        badges += f'<span class="badge remap">{"first map" if v.growth_vs is None else "new identity"}</span>'
    base = report.version(v.growth_vs)
    growth = "–"
    if v.growth_bytes is not None:
        growth = f'<span class="grow">{escape(_signed(v.growth_bytes, base.graph_bytes if base else None))}</span>'
        growth += f" vs {escape(v.growth_vs or '')}"
    motion = f"{v.driven_m:.2f} m driven, {v.turned_rad:.2f} rad turned"
    per_m = v.growth_per_m
    vs_motion = "–" if per_m is None else f"{per_m / 1e3:+.1f} kB per metre driven"
    if v.allowed_bytes is not None and v.growth_bytes is not None:
        share = 100 * v.growth_bytes / v.allowed_bytes if v.allowed_bytes else 0.0
        vs_motion += f"; the guard allowed {_size(v.allowed_bytes)} ({share:.0f} % used)"
    rows = [
        ("why saved", escape(v.why) + (f" (from {escape(v.restored_from)})" if v.restored_from else "")),
        ("created", escape(v.created)),
        ("graph (.posegraph)", escape(_size(v.posegraph_bytes))),
        ("data (.data)", escape(_size(v.data_bytes))),
        ("live image", escape(_size(v.image_bytes))),
        ("growth", growth),
        ("motion", escape(motion)),
        ("growth vs distance", escape(vs_motion)),
        ("identity", f"<code>{escape(v.identity)}</code>"),
        (
            "verified",
            '<span class="ok">every file matches its manifest</span>'
            if v.verified
            else '<span class="bad">' + "<br>".join(escape(p) for p in v.problems) + "</span>",
        ),
    ]
    if v.note:
        rows.append(("note", escape(v.note)))
    thumb = _thumb(pic, f"live image of {v.stamp}", "no live image in this version")
    cls = "row version kept" if v.kept else "row version"
    return (
        f'<article class="{cls}" id="v-{escape(v.stamp)}" data-stamp="{escape(v.stamp)}" data-seq="{v.seq}">'
        f'{thumb}<div><h3><span class="mono">{escape(v.stamp)}</span>{badges}</h3>{_facts(rows)}</div></article>'
    )


def _refused(q: QuarantineEntry, pic: Picture | None, kept_pic: Picture | None, report: Report) -> str:
    base = report.version(q.would_replace)
    motion = (
        "not recorded"
        if q.driven_m is None
        else f"{q.driven_m:.2f} m driven, {(q.turned_rad or 0.0):.2f} rad turned since the last save"
    )
    rows = [
        ("refused", escape(q.refused)),
        ("save", escape(q.why or "not recorded")),
        ("staged graph pair", escape(_size(q.graph_bytes))),
        ("growth vs kept", escape(_signed(q.growth_bytes, base.graph_bytes if base else None))),
        ("motion", escape(motion)),
        ("kept aside in", f"<code>history/quarantine/{escape(q.stamp)}</code>"),
    ]
    head = (
        f'<header><div class="reason">refused: {escape(q.reason)}</div>'
        f'<p class="detail">{escape(q.detail)}</p></header>'
    )
    left = (
        f'<div class="side refused-save"><h3>the refused save <span class="mono">{escape(q.stamp)}</span></h3>'
        f"{_thumb(pic, f'refused save {q.stamp}', 'no image was staged')}{_facts(rows)}</div>"
    )
    if base is not None:
        kept_rows = [
            ("why saved", escape(base.why)),
            ("created", escape(base.created)),
            ("graph pair", escape(_size(base.graph_bytes))),
            ("identity", f"<code>{escape(base.identity)}</code>"),
        ]
        right = (
            f'<div class="side would-replace"><h3>would have replaced <a href="#v-{escape(base.stamp)}" class="mono">'
            f"{escape(base.stamp)}</a></h3>{_thumb(kept_pic, f'kept version {base.stamp}', 'no live image')}"
            f"{_facts(kept_rows)}</div>"
        )
    else:
        why = (
            f"{q.would_replace} is no longer in history (rotated out)"
            if q.would_replace
            else "which version was kept then is not recorded (quarantined by an older mapkeeper, or nothing was kept)"
        )
        right = f'<div class="side would-replace"><h3>would have replaced</h3><p class="sub">{escape(why)}</p></div>'
    return f'<article class="pair quarantined" data-stamp="{escape(q.stamp)}">{head}{left}{right}</article>'


def _quarantine(report: Report, pictures: Callable[[str], Picture | None]) -> str:
    out = ['<section id="quarantine"><h2>Refused saves (quarantine)</h2>']
    if report.state.source == "bundle":
        out.append('<p class="sub">a backup bundle carries the versions only, not the robot\'s quarantine</p>')
    elif not report.quarantine:
        out.append('<p class="sub fine">no save was refused</p>')
    for q in report.quarantine:
        out.append(_refused(q, pictures(f"q:{q.stamp}"), pictures(q.would_replace or ""), report))
    out.append("</section>")
    return "".join(out)


def render_page(
    report: Report, pictures: Callable[[str], Picture | None], *, title: str, notes: Iterable[str] = ()
) -> str:
    """The whole HTML document. ``pictures(stamp)`` is a version's thumbnail, ``pictures("q:" + stamp)`` a
    refused save's; ``notes`` are warnings shown with the keepout mask and poses."""
    s = report.state
    where = f"backup bundle {s.root}" if s.source == "bundle" else f"map store {s.root}"
    bundle = ""
    if s.bundle:
        bundle = f" · bundle made {escape(str(s.bundle.get('created')))} from {escape(str(s.bundle.get('source')))}"
    legend = (
        '<p class="legend-line">pictures as <code>mapkeeper map show</code> draws them: '
        '<span class="swatch sw-keepout"></span>keepout (as Nav2 applies the mask)'
        '<span class="swatch sw-loose"></span>free space the mask leaves unconstrained'
        '<span class="swatch sw-home"></span>home pose<span class="swatch sw-last"></span>last pose</p>'
    )
    versions = "".join(_version(v, pictures(v.stamp), report) for v in report.versions)
    if not versions:
        versions = '<p class="sub">no versions yet: install the first map with mapkeeper maps install-first</p>'
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{escape(content_security_policy())}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<meta name="referrer" content="no-referrer">'
        f"<title>{escape(title)}</title><style>{CSS}</style></head><body><main>"
        f"<h1>{escape(title)}</h1>"
        f'<p class="sub">{escape(where)}{bundle} · report made {escape(s.generated)} by mapkeeper maps report</p>'
        f"{_state(report)}{_stale(report, notes)}"
        '<section id="growth"><h2>Graph size over time</h2>'
        f'<div class="plot">{graph_plot(report)}</div></section>'
        f"{_quarantine(report, pictures)}"
        f'<section id="versions"><h2>Every version, newest first</h2>{legend}{versions}</section>'
        "<footer>One self-contained file: no script, no network; the pictures are inlined.</footer>"
        "</main></body></html>\n"
    )
