"""The report of a simulated day, opened in a real headless Chromium with no network at all.

The day (tests/report/day.py: mapper, drives, a refused save, a remap) runs once for the module. Chromium
runs in a network namespace of its own (``unshare --net``: not even a loopback that is up) and emulates
offline on top, driven over a pipe (tests/report/cdp.py). The test reads the DOM (versions in order, the
refused save's reason, a thumbnail per version that decoded, the plot, the stale pieces in red), the
requests the page made (none but the file itself and its data: images), the console and CSP reports
(none), and the screenshot's pixels (the stylesheet allowed by its hash really styled the page). A
tampered copy that tries to load from the network shows that these checks catch a load.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from PIL import Image

from tests.helpers import need, run_cli
from tests.report.cdp import Chromium, find_chromium
from tests.report.day import Day, simulated_day

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def day(tmp_path_factory: pytest.TempPathFactory) -> Day:
    return simulated_day(tmp_path_factory.mktemp("day"))


@pytest.fixture(scope="module")
def report(day: Day, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "report.html"
    r = run_cli("maps", "report", "--spec", day.spec, "-o", out, env=day.env)
    assert r.code == 0, r.err
    return out


@pytest.fixture
def browser() -> Iterator[Chromium]:
    exe = find_chromium()
    need(exe is not None, "needs Debian's chromium package (as root `bash scripts/dev.sh test` installs it)")
    assert exe is not None
    with Chromium(exe, no_network=os.geteuid() == 0) as b:
        yield b


def external_loads(b: Chromium, page: str) -> list[str]:
    """Every request the page made other than the file itself and its inlined data: images."""
    urls = [p["request"]["url"] for p in b.of("Network.requestWillBeSent")]
    return [u for u in urls if u != page and not u.startswith("data:")]


def complaints(b: Chromium) -> list[str]:
    """Console errors and warnings, and CSP reports (a refused load, a refused style)."""
    logs = [e["entry"]["text"] for e in b.of("Log.entryAdded") if e["entry"]["level"] in ("error", "warning")]
    console = [
        " ".join(str(a.get("value", a.get("description", ""))) for a in e.get("args", []))
        for e in b.of("Runtime.consoleAPICalled")
        if e.get("type") in ("error", "warning")
    ]
    return logs + console + [str(e) for e in b.of("Runtime.exceptionThrown")]


DOM = """(() => {
  const versions = [...document.querySelectorAll('article.version')];
  const rect = (el) => { const r = el.getBoundingClientRect(); return [r.left, r.top + scrollY, r.width, r.height]; };
  const stale = document.querySelector('#stale .stale');
  return {
    stamps: versions.map(a => a.dataset.stamp),
    seqs: versions.map(a => Number(a.dataset.seq)),
    thumbs: versions.map(a => { const i = a.querySelector('img.thumb');
      return i ? [i.complete, i.naturalWidth, i.naturalHeight, i.src.slice(0, 22)] : null; }),
    firstThumb: rect(versions[0].querySelector('img.thumb')),
    reasons: [...document.querySelectorAll('article.quarantined .reason')].map(e => e.textContent),
    sideBySide: [...document.querySelectorAll('article.quarantined')].map(a =>
      [...a.querySelectorAll('img.thumb')].map(i => Math.round(i.getBoundingClientRect().top))),
    plot: { svg: !!document.querySelector('svg#growth-plot'),
            width: document.querySelector('svg#growth-plot').getBoundingClientRect().width,
            points: document.querySelectorAll('#growth-plot circle.version').length,
            remaps: [...document.querySelectorAll('#growth-plot g.remap')].map(g => g.dataset.stamp),
            refused: document.querySelectorAll('#growth-plot g.refused').length },
    stale: [...document.querySelectorAll('li.stale-piece strong')].map(s => [s.textContent, getComputedStyle(s).color]),
    staleBox: stale ? rect(stale) : null,
    background: getComputedStyle(document.body).backgroundColor,
    resources: performance.getEntriesByType('resource').map(e => e.name),
    scripts: document.scripts.length,
    csp: document.querySelector('meta[http-equiv="Content-Security-Policy"]').content,
  };
})()"""


def test_the_report_of_a_day_in_a_real_browser_offline(
    day: Day, report: Path, browser: Chromium, tmp_path: Path
) -> None:
    t0 = time.monotonic()
    url = report.resolve().as_uri()
    load_s = browser.open(url)
    dom: dict[str, Any] = browser.evaluate(DOM)
    shot = tmp_path / "report.png"
    size = browser.screenshot(shot)
    browser.drain(0.5)
    listed = json.loads(run_cli("maps", "list", "--spec", day.spec, "--json", env=day.env).out)

    # versions newest first, a decoded thumbnail each
    assert dom["stamps"] == [v["stamp"] for v in listed["versions"]] and len(dom["stamps"]) >= 5
    assert dom["seqs"] == sorted(dom["seqs"], reverse=True)
    assert all(t is not None and t[0] and t[1] > 0 and t[2] > 0 for t in dom["thumbs"]), dom["thumbs"]
    assert {t[3] for t in dom["thumbs"]} == {"data:image/png;base64,"}
    # the refused save with its reason, beside the version it would have replaced (pictures level)
    assert dom["reasons"] == [f"refused: {day.refused_reason}"] and day.refused_reason == "graph grew too much"
    assert [len(set(tops)) for tops in dom["sideBySide"]] == [1] and [len(t) for t in dom["sideBySide"]] == [2]
    # the plot: a point per version, the remap marked, the refusal crossed
    plot = dom["plot"]
    assert plot["svg"] and plot["width"] > 600 and plot["points"] == len(dom["stamps"]) and plot["refused"] == 1
    remap = next(v for v in listed["versions"] if v["why"] == "remap")
    assert plot["remaps"] == [remap["stamp"]] and remap["identity"] == day.remap_identity
    # the stale pieces, named in red
    assert [name for name, _ in dom["stale"]] == ["room_live_keepout.yaml", "home_pose.json"]
    assert {colour for _, colour in dom["stale"]} == {"rgb(180, 35, 24)"}

    # nothing but the file and its data: images; no complaint; no script; the hashed stylesheet applied
    assert external_loads(browser, url) == [] and all(r.startswith("data:") for r in dom["resources"])
    assert complaints(browser) == []
    assert dom["scripts"] == 0 and dom["csp"].startswith("default-src 'none'; img-src data:;")
    assert dom["background"] == "rgb(243, 245, 248)"

    # the screenshot: the whole page, styled (the stale box's pink), a real map picture in the first thumbnail
    with Image.open(shot) as im:
        assert im.size == size and size[0] == 1280 and size[1] > 2000
        rgb = im.convert("RGB")
        x, y, w, h = (int(v) for v in dom["staleBox"])
        box = rgb.crop((x + 4, y + 4, x + w - 4, y + h - 4))
        assert max(box.getcolors(1 << 20) or [(0, (0, 0, 0))])[1] == (253, 236, 234), "the stale box is pink"
        x, y, w, h = (int(v) for v in dom["firstThumb"])
        colours = {c for _, c in rgb.crop((x, y, x + w, y + h)).getcolors(1 << 20) or []}
        assert (254, 254, 254) in colours and (0, 0, 0) in colours, "free and occupied cells drawn"
    print(f"\nbrowser: page loaded in {load_s:.2f} s, checks and screenshot {time.monotonic() - t0:.2f} s: {shot}")


def test_the_checks_catch_a_page_that_loads_from_the_network(report: Path, browser: Chromium, tmp_path: Path) -> None:
    tampered = tmp_path / "tampered.html"
    html = report.read_text(encoding="utf-8")
    inject = (
        '<img src="http://192.0.2.1/pixel.png"><script src="https://192.0.2.1/x.js"></script>'
        '<link rel="stylesheet" href="http://192.0.2.1/x.css"><p style="color: red">inline style</p>'
    )
    tampered.write_text(html.replace("<main>", "<main>" + inject, 1), encoding="utf-8")
    url = tampered.resolve().as_uri()
    browser.open(url)
    browser.drain(1.0)
    loads = external_loads(browser, url)
    assert "http://192.0.2.1/pixel.png" in loads and "https://192.0.2.1/x.js" in loads
    blocked = {p.get("blockedReason") for p in browser.of("Network.loadingFailed")}
    assert "csp" in blocked, browser.of("Network.loadingFailed")
    assert not [p for p in browser.of("Network.responseReceived") if p["response"]["url"].startswith("http")]
    said = " ".join(complaints(browser))
    assert "Content Security Policy" in said
    assert browser.evaluate("getComputedStyle(document.querySelector('main > p')).color") != "rgb(255, 0, 0)"
