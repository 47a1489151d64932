"""The graph-size plot of the report as inline SVG: size over time, remaps marked, refused saves crossed.

Plain SVG elements with presentation attributes and classes only (no script, no style attribute), so the
page's Content-Security-Policy can forbid everything but its one hashed stylesheet and data: images.
Versions of one map identity are joined by a line; a version that starts a new identity (a remap, or a
restore of another map) gets a dashed vertical marker; a refused save is a red cross at the size it
would have had.
"""

from __future__ import annotations

import datetime
import math
from html import escape

from mapkeeper.report.data import Report, VersionEntry

__all__ = ["graph_plot"]

WIDTH, HEIGHT = 880, 280
LEFT, RIGHT, TOP, BOTTOM = 64, 24, 28, 44
MIN_GAP = 14.0
"""Pixels between two marks at least (saves of one second would hide each other)."""
IDENTITY_COLOURS = ("#1f5fbf", "#7a3fb5", "#0f7f6f", "#b5651d", "#4b5563")


def _t(iso: str) -> float | None:
    try:
        return datetime.datetime.strptime(iso, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=datetime.timezone.utc).timestamp()
    except ValueError:
        return None


def _nice_step(span: float, ticks: int) -> float:
    raw = span / max(1, ticks)
    mag = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1.0
    return next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)


def _time_label(t: float, span: float) -> str:
    d = datetime.datetime.fromtimestamp(t, datetime.timezone.utc)
    return d.strftime("%H:%M:%S" if span < 3600 else "%H:%M" if span < 86400 else "%m-%d %H:%M")


def _mb(n: float) -> str:
    return f"{n / 1e6:.2f} MB"


class _Axes:
    """Map-frame (seconds, bytes) -> SVG pixels."""

    def __init__(self, t0: float, t1: float, top_bytes: float) -> None:
        if t1 - t0 < 2.0:
            t0, t1 = t0 - 1.0, t1 + 1.0
        pad = (t1 - t0) * 0.04
        self.t0, self.t1 = t0 - pad, t1 + pad
        self.top = top_bytes

    def x(self, t: float) -> float:
        return LEFT + (t - self.t0) / (self.t1 - self.t0) * (WIDTH - LEFT - RIGHT)

    def y(self, b: float) -> float:
        return HEIGHT - BOTTOM - b / self.top * (HEIGHT - TOP - BOTTOM)


def _grid(ax: _Axes) -> list[str]:
    out: list[str] = []
    step = _nice_step(ax.top, 4)
    b = 0.0
    while b <= ax.top + 1e-9:
        y = ax.y(b)
        out.append(f'<line class="grid" x1="{LEFT}" x2="{WIDTH - RIGHT}" y1="{y:.1f}" y2="{y:.1f}"/>')
        out.append(f'<text class="tick" x="{LEFT - 6}" y="{y + 4:.1f}" text-anchor="end">{b / 1e6:g} MB</text>')
        b += step
    span = ax.t1 - ax.t0
    tstep = max(1.0, _nice_step(span, 5))
    t = math.ceil(ax.t0 / tstep) * tstep
    while t <= ax.t1:
        x = ax.x(t)
        out.append(f'<line class="grid" x1="{x:.1f}" x2="{x:.1f}" y1="{TOP}" y2="{HEIGHT - BOTTOM}"/>')
        label = escape(_time_label(t, span))
        out.append(f'<text class="tick" x="{x:.1f}" y="{HEIGHT - BOTTOM + 16}" text-anchor="middle">{label}</text>')
        t += tstep
    out.append(f'<text class="axis" x="{LEFT}" y="{TOP - 10}">graph pair size</text>')
    out.append(f'<text class="axis" x="{WIDTH - RIGHT}" y="{HEIGHT - 6}" text-anchor="end">time (UTC)</text>')
    return out


def _placed(ax: _Axes, times: list[tuple[str, float]]) -> dict[str, float]:
    """x of each mark by its time, nudged apart (in time order) so that marks of one second stay visible."""
    xs: dict[str, float] = {}
    last = -math.inf
    for key, t in sorted(times, key=lambda kt: kt[1]):
        x = max(ax.x(t), last + MIN_GAP)
        xs[key] = last = x
    right = WIDTH - RIGHT
    if last > right:  # squeeze back into the plot, keeping the order
        lo = min(xs.values())
        scale = (right - lo) / (last - lo) if last > lo else 1.0
        xs = {k: lo + (x - lo) * scale for k, x in xs.items()}
    return xs


def _series(
    points: list[tuple[VersionEntry, float]], xs: dict[str, float], ax: _Axes, colours: dict[str, str]
) -> list[str]:
    """One line per run of versions of one identity, in sequence order."""
    out: list[str] = []
    run: list[str] = []
    ident: str | None = None
    for v, _ in [*points, (None, 0.0)]:
        if run and (v is None or v.identity != ident):
            out.append(f'<polyline class="line" fill="none" stroke="{colours[ident or ""]}" points="{" ".join(run)}"/>')
            run = []
        if v is not None:
            run.append(f"{xs[v.stamp]:.1f},{ax.y(v.graph_bytes):.1f}")
            ident = v.identity
    return out


def _remap(v: VersionEntry, x: float, colour: str) -> str:
    label = escape(f"{v.why}: new identity {v.identity}")
    near_right = x > WIDTH - RIGHT - 7 * len(label)
    tx, anchor = (x - 5, "end") if near_right else (x + 5, "start")
    return (
        f'<g class="remap" data-stamp="{escape(v.stamp)}"><line x1="{x:.1f}" x2="{x:.1f}" y1="{TOP}" '
        f'y2="{HEIGHT - BOTTOM}" stroke="{colour}" stroke-dasharray="5 4"/><text class="remap-label" x="{tx:.1f}" '
        f'y="{TOP + 12}" text-anchor="{anchor}" fill="{colour}">{label}</text></g>'
    )


def graph_plot(report: Report) -> str:
    """The ``<svg>`` (every version's graph size over its creation time, remaps and refusals marked) and its key."""
    points = [(v, t) for v in reversed(report.versions) if (t := _t(v.created)) is not None]
    refused = [
        (q, t) for q in reversed(report.quarantine) if q.graph_bytes is not None and (t := _t(q.refused)) is not None
    ]
    head = (
        f'<svg id="growth-plot" xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {WIDTH} {HEIGHT}" '
        'role="img" aria-labelledby="growth-plot-title">'
        '<title id="growth-plot-title">Graph size over time</title>'
    )
    times = [(v.stamp, t) for v, t in points] + [(f"q:{q.stamp}", t) for q, t in refused]
    if not times:
        return head + '<text class="axis" x="24" y="40">no versions to plot</text></svg>'
    sizes = [v.graph_bytes for v, _ in points] + [q.graph_bytes or 0 for q, _ in refused]
    ax = _Axes(min(t for _, t in times), max(t for _, t in times), max(sizes) * 1.15 or 1.0)
    xs = _placed(ax, times)
    colours: dict[str, str] = {}
    for ident in dict.fromkeys(v.identity for v, _ in points):
        colours[ident] = IDENTITY_COLOURS[len(colours) % len(IDENTITY_COLOURS)]
    out = [head, *_grid(ax), *_series(points, xs, ax, colours)]
    out += [_remap(v, xs[v.stamp], colours[v.identity]) for i, (v, _) in enumerate(points) if i and v.new_identity]
    for v, _ in points:
        tip = escape(f"{v.stamp} · {v.why} · {_mb(v.graph_bytes)} · {v.identity}")
        out.append(
            f'<circle class="{"version kept" if v.kept else "version"}" data-stamp="{escape(v.stamp)}" '
            f'cx="{xs[v.stamp]:.1f}" cy="{ax.y(v.graph_bytes):.1f}" r="{5.5 if v.kept else 4}" '
            f'fill="{colours[v.identity]}"><title>{tip}</title></circle>'
        )
    for q, _ in refused:
        x, y = xs[f"q:{q.stamp}"], ax.y(q.graph_bytes or 0)
        tip = escape(f"refused {q.stamp}: {q.reason} · {_mb(q.graph_bytes or 0)}")
        out.append(
            f'<g class="refused" data-stamp="{escape(q.stamp)}"><title>{tip}</title>'
            f'<line x1="{x - 5:.1f}" y1="{y - 5:.1f}" x2="{x + 5:.1f}" y2="{y + 5:.1f}"/>'
            f'<line x1="{x - 5:.1f}" y1="{y + 5:.1f}" x2="{x + 5:.1f}" y2="{y - 5:.1f}"/></g>'
        )
    out.append("</svg>")
    return "".join(out) + _legend(colours, bool(refused))


def _legend(colours: dict[str, str], refused: bool) -> str:
    """The plot's key as HTML below it (it wraps; each mark a tiny inline SVG): identities, kept, refused."""

    def mark(inner: str) -> str:
        return f'<svg class="mark" viewBox="-6 -6 12 12" width="12" height="12">{inner}</svg>'

    items = [(mark(f'<circle r="4.5" fill="{c}"/>'), f"identity {ident}") for ident, c in colours.items()]
    items.append((mark('<circle class="kept-mark" r="4.5" fill="#fff"/>'), "kept version"))
    items.append((mark('<line class="remap-mark" x1="0" y1="-6" x2="0" y2="6"/>'), "new identity (remap)"))
    if refused:
        cross = '<line x1="-4" y1="-4" x2="4" y2="4"/><line x1="-4" y1="4" x2="4" y2="-4"/>'
        items.append((mark(f'<g class="refused-mark">{cross}</g>'), "refused save (its staged size)"))
    return '<div class="plot-legend">' + "".join(f"<span>{m}{escape(t)}</span>" for m, t in items) + "</div>"
